"""Geometry of replay: distances of flown points to planned polylines and to the
structure. Points are ``(m, 3)`` float arrays in one metric frame."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np


def point_polyline_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point to a polyline.

    points : (m, 3) float; poly : (n, 3) float (n >= 1). Returns (m,) float.
    """
    return nearest_segment(points, poly)[0]


def nearest_segment(points: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point (m, 3): its distance to a polyline (n, 3) and the length of the
    polyline segment nearest to it. Returns ((m,) float, (m,) float)."""
    points = np.asarray(points, float).reshape(-1, 3)
    poly = np.asarray(poly, float).reshape(-1, 3)
    if len(poly) == 1:
        return np.linalg.norm(points - poly[0], axis=1), np.zeros(len(points))
    a, b = poly[:-1], poly[1:]
    ab = b - a
    L2 = np.maximum((ab * ab).sum(1), 1e-12)
    t = np.clip(((points[:, None, :] - a[None]) * ab[None]).sum(2) / L2[None], 0.0, 1.0)
    d = np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2)
    i = d.argmin(1)
    return d[np.arange(len(points)), i], np.sqrt(L2[i])


def load_structure(path_or_bytes: Path | bytes):
    """The structure's mesh (or point cloud) from a model file or the bytes of a PLY."""
    import trimesh

    if isinstance(path_or_bytes, (bytes, bytearray)):
        geom = trimesh.load(io.BytesIO(path_or_bytes), file_type="ply", process=False)
    else:
        geom = trimesh.load(str(path_or_bytes), process=False)
    if isinstance(geom, trimesh.Scene):
        geom = geom.dump(concatenate=True)
    return geom


def structure_distance(geom, pts_model: np.ndarray) -> np.ndarray:
    """Distance of each point (planning frame, (m, 3)) to a mesh (or to a point cloud)."""
    import trimesh
    from scipy.spatial import cKDTree

    if len(pts_model) == 0:
        return np.zeros(0)
    faces = getattr(geom, "faces", None)
    if faces is not None and len(faces) > 0:
        _, dist, _ = trimesh.proximity.closest_point(geom, pts_model)
        return np.asarray(dist)
    verts = np.asarray(geom.vertices)
    return cKDTree(verts).query(pts_model)[0]

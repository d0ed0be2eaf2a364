"""Horizontal slicing of a mesh (paper eq. 5 and the plane range before it): plane heights and
section samples."""

from __future__ import annotations

import math

import numpy as np


def slice_heights(z_min: float, z_max: float, h_f: float, delta_h: float, *, mode: str = "full") -> np.ndarray:
    """Heights of the slicing planes lambda_j.

    ``paper``: from ``z_min + h_f/2`` to ``z_max - h_f/2`` in steps of ``delta_h``, as the
    paper writes it (the top band can be left uncovered when the height is not a
    multiple of delta_h). ``full``: the same number of steps rounded up, spread evenly
    so the last plane is exactly at ``z_max - h_f/2`` (spacing <= delta_h).
    Both: a structure lower than h_f gets one plane at mid-height (the formation's
    footprint then covers it whole, centred); its section is then taken at several
    heights (:func:`band_cut_heights`), and the viewpoints may fly higher than the plane
    (:mod:`planner.viewpoints`, ``min_drone_height_m``).

    Returns (k,) float, increasing.
    """
    lo, hi = z_min + h_f / 2.0, z_max - h_f / 2.0
    if hi <= lo + 1e-9:
        return np.array([0.5 * (z_min + z_max)])
    if mode == "paper":
        return np.arange(lo, hi + 1e-9, delta_h)
    n = int(math.ceil((hi - lo) / delta_h - 1e-9))
    return np.linspace(lo, hi, n + 1)


def band_cut_heights(z_min: float, z_max: float, *, spacing_m: float = 2.0, max_cuts: int = 8) -> np.ndarray:
    """Heights at which to cut a structure lower than h_f (one band covers it whole).

    A single mid-height plane misses what only exists above or below it (the deck of a
    bridge over the mid-height of its piers, a parapet, a plinth), although the
    formation's footprint covers the whole height. So the band is cut at up to
    ``max_cuts`` evenly spread heights (about ``spacing_m`` apart, at least 3, strictly
    inside [z_min, z_max]) and the sections are merged (:func:`band_section_samples`).

    Returns (k,) float, increasing.
    """
    height = float(z_max) - float(z_min)
    k = int(np.clip(math.ceil(height / spacing_m), 3, max_cuts))
    return float(z_min) + (np.arange(k) + 0.5) * height / k


def band_section_samples(
    vertices: np.ndarray,
    faces: np.ndarray,
    face_normals: np.ndarray,
    z_cuts: np.ndarray,
    z_plane: float,
    spacing_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The sections at every height of ``z_cuts`` merged into one, placed at ``z_plane``.

    Points of the different cuts that fall in the same ``spacing_m`` grid cell with a
    similar normal (same octant) are merged, as within one section
    (:func:`section_samples`). Returns ``points (k, 3)`` (z = ``z_plane``) and unit
    horizontal ``normals (k, 3)``.
    """
    pts, nrm = [], []
    for z in np.asarray(z_cuts, float):
        p, n = section_samples(vertices, faces, face_normals, float(z), spacing_m)
        pts.append(p)
        nrm.append(n)
    p = np.concatenate(pts) if pts else np.zeros((0, 3))
    n = np.concatenate(nrm) if nrm else np.zeros((0, 3))
    if len(p) == 0:
        return p, n
    p = p.copy()
    p[:, 2] = float(z_plane)
    return _thin(p, n, spacing_m)


def _thin(pts: np.ndarray, nn: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One point per (xy grid cell, normal octant), positions and normals averaged."""
    cell = np.floor(pts[:, :2] / spacing_m).astype(np.int64)
    # keep opposite-facing walls in the same cell apart (thin walls)
    octant = np.floor((np.arctan2(nn[:, 1], nn[:, 0]) + math.pi) / (math.pi / 4)).astype(np.int64)
    key = np.column_stack([cell, octant])
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    cnt = np.bincount(inv)
    p_out = np.column_stack([np.bincount(inv, pts[:, c]) for c in range(3)]) / cnt[:, None]
    n_out = np.column_stack([np.bincount(inv, nn[:, c]) for c in range(3)])
    norm = np.linalg.norm(n_out, axis=1)
    ok = norm > 1e-9
    return p_out[ok], n_out[ok] / norm[ok, None]


def section_segments(vertices: np.ndarray, faces: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Segments where the plane at height z cuts the triangles (C_j, eq. 5).

    vertices : (n, 3) float; faces : (m, 3) int.

    Returns
    -------
    segments : (k, 2, 3) float, face : (k,) int (the face each segment lies on).
    """
    zs = vertices[:, 2][faces] - z
    zs[zs == 0.0] = 1e-9  # a vertex on the plane counts as just above it
    above = zs > 0
    n_above = above.sum(axis=1)
    cut = np.nonzero((n_above == 1) | (n_above == 2))[0]
    if len(cut) == 0:
        return np.zeros((0, 2, 3)), np.zeros(0, dtype=np.int64)
    f = faces[cut]
    s = zs[cut]
    pts = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        sa, sb = s[:, a], s[:, b]
        cross = (sa > 0) != (sb > 0)
        t = np.where(cross, sa / np.where(cross, sa - sb, 1.0), np.nan)
        va, vb = vertices[f[:, a]], vertices[f[:, b]]
        pts.append(va + (vb - va) * t[:, None])
    pts = np.stack(pts, axis=1)  # (k, 3 edges, 3), NaN rows for the edge not crossed
    good = ~np.isnan(pts[:, :, 0])
    order = np.argsort(~good, axis=1, kind="stable")[:, :2]
    seg = np.take_along_axis(pts, order[:, :, None], axis=1)
    return seg, cut


def section_samples(
    vertices: np.ndarray,
    faces: np.ndarray,
    face_normals: np.ndarray,
    z: float,
    spacing_m: float,
    *,
    min_horizontal: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing_m`` along the section at height z, with horizontal normals.

    Faces whose normal is nearly vertical (horizontal part below ``min_horizontal``)
    are skipped: no drone can face them from the side. Points are thinned to one per
    ``spacing_m`` grid cell (so dense meshes give as many as coarse ones).

    Returns
    -------
    points : (k, 3) float, normals : (k, 3) float, unit and horizontal.
    """
    seg, face = section_segments(vertices, faces, z)
    if len(seg) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    n = face_normals[face].copy()
    n[:, 2] = 0.0
    nh = np.linalg.norm(n, axis=1)
    keep = nh >= min_horizontal
    seg, n, nh = seg[keep], n[keep], nh[keep]
    if len(seg) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    n /= nh[:, None]
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    k = np.maximum(np.ceil(length / spacing_m).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(seg)), k)
    start = np.cumsum(k) - k
    j = np.arange(k.sum()) - np.repeat(start, k)
    t = (j + 0.5) / k[idx]
    pts = seg[idx, 0] + (seg[idx, 1] - seg[idx, 0]) * t[:, None]
    nn = n[idx]
    # one point per grid cell, normals averaged (so coincident walls do not pile up)
    return _thin(pts, nn, spacing_m)

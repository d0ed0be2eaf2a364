"""Loading 3D models (STL, PLY mesh or point cloud, OBJ) into the planning frame.

This module is the planner's only file-reading edge. The planning frame is metres, z up.
Steps, in this order: read (trimesh), check for NaN/empty, units and ``scale``,
``up_axis`` to z, ``rotate_z_deg`` about z, ``transform`` (4 x 4, row-major, applied to
column vectors), clean (:mod:`planner.mesh`), check flat / millimetres, and with
``ground`` shift the lowest point to z = 0.

A point cloud becomes a splat mesh (:func:`planner.mesh.splat_mesh`, squares as wide as
1.5 times the larger of the down-sampling voxel and the median spacing of the kept
points); its raw points (those the outlier filter kept, in the planning frame) travel
with it in ``mesh.metadata`` (:data:`planner.occupancy.CLOUD_POINTS_KEY`, with their
median spacing under :data:`planner.occupancy.CLOUD_SPACING_KEY`): clearance and the
inside test measure against them, not only against the splats, which have gaps.

``up_axis: y`` maps (x, y, z) -> (x, -z, y) (a +90 deg turn about x, as the Turtle
Tower's authors do); ``up_axis: x`` maps (x, y, z) -> (y, z, x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from planner import mesh as mesh_mod
from planner import procedural
from planner.errors import ModelError, ParamError
from planner.occupancy import CLOUD_POINTS_KEY, CLOUD_SPACING_KEY
from planner.validation import check_choice, check_number, check_vector

UNITS_TO_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "ft": 0.3048, "in": 0.0254}
FORMATS = ("stl", "ply", "obj")
#: A structure larger than this (metres, after units) is taken for a unit mistake.
MAX_EXTENT_M = 5000.0
#: Thinnest extent (metres) of something a drone can inspect all around.
MIN_EXTENT_M = 0.01
#: Fewest points a point cloud may keep after down-sampling and outlier removal.
MIN_CLOUD_POINTS = 10

UP_AXIS = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
    "x": np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]]),
}


@dataclass(frozen=True)
class ModelSpec:
    """Where the model comes from and how to bring it into the planning frame (metres, z up).

    Exactly one of ``path`` (a model file) or ``procedural`` (a model built in code:
    ``small_tower``, ``twin_tower``) is given. ``voxel_m`` is the point-cloud
    down-sampling voxel (``None``: the largest extent / 300).
    """

    path: str | None = None
    procedural: str | None = None
    units: str = "m"
    up_axis: str = "z"
    scale: float = 1.0
    rotate_z_deg: float = 0.0
    transform: tuple[float, ...] | None = None  # 16 numbers, row-major 4x4, applied last
    ground: bool = True  # shift so that the lowest point is at z = 0
    voxel_m: float | None = None

    def __post_init__(self) -> None:
        if (self.path is None) == (self.procedural is None):
            raise ParamError("path", "give exactly one of model.path or model.procedural")
        if self.procedural is not None:
            check_choice("procedural", self.procedural, procedural.PROCEDURAL)
        check_choice("units", self.units, UNITS_TO_M)
        check_choice("up_axis", self.up_axis, ("x", "y", "z"))
        check_number("scale", self.scale, lo=0, lo_open=True)
        check_number("rotate_z_deg", self.rotate_z_deg, lo=-360, hi=360)
        if self.transform is not None:
            check_vector("transform", self.transform, 16)
            m = np.asarray(self.transform, float).reshape(4, 4)
            if abs(np.linalg.det(m[:3, :3])) < 1e-12:
                raise ParamError("transform", "must have an invertible 3 x 3 part")
        if not isinstance(self.ground, bool):
            raise ParamError("ground", f"must be true or false, got {self.ground!r}")
        if self.voxel_m is not None:
            check_number("voxel_m", self.voxel_m, lo=0, lo_open=True)

    @property
    def label(self) -> str:
        return self.path if self.path is not None else f"procedural:{self.procedural}"


def frame_matrix(spec: ModelSpec) -> np.ndarray:
    """The 4 x 4 matrix (column vectors) from file coordinates to the planning frame,
    without the ground shift."""
    s = UNITS_TO_M[spec.units] * spec.scale
    a = math.radians(spec.rotate_z_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])
    m = np.eye(4)
    m[:3, :3] = rz @ UP_AXIS[spec.up_axis] * s
    if spec.transform is not None:
        m = np.asarray(spec.transform, float).reshape(4, 4) @ m
    return m


def read_geometry(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a model file: ``(vertices (n, 3) float, faces (m, 3) int or None for a cloud)``."""
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"{p}: model file not found")
    ext = p.suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise ModelError(f"{p}: unknown model format {p.suffix!r} (allowed: .stl, .ply, .obj)")
    try:
        loaded = trimesh.load(str(p), file_type=ext, process=False)
    except Exception as e:  # trimesh raises many kinds on a broken file
        raise ModelError(f"{p}: cannot read the {ext.upper()} model: {e}") from e
    if isinstance(loaded, trimesh.Scene):
        geoms = list(loaded.dump()) if len(loaded.geometry) else []
        meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        clouds = [g for g in geoms if isinstance(g, trimesh.PointCloud)]
        if meshes:
            loaded = trimesh.util.concatenate(meshes)
        elif clouds:
            loaded = trimesh.PointCloud(np.concatenate([c.vertices for c in clouds]))
        else:
            raise ModelError(f"{p}: the model is empty (no faces, no points)")
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=float)
    faces = getattr(loaded, "faces", None)
    if faces is not None:
        faces = np.asarray(faces, dtype=np.int64)
        if len(faces) == 0:
            faces = None
    if len(vertices) == 0:
        raise ModelError(f"{p}: the model is empty (no faces, no points)")
    return vertices, faces


def to_planning_frame(
    vertices: np.ndarray, faces: np.ndarray | None, spec: ModelSpec
) -> trimesh.Trimesh:
    """Bring raw geometry into the planning frame and clean it (pure, no file access).

    vertices : (n, 3) float in file units; faces : (m, 3) int, or None for a point cloud.
    Raises :class:`ModelError` (naming ``spec.label``) for NaN, empty, flat or
    obviously wrong-unit models.
    """
    label = spec.label
    v = np.asarray(vertices, dtype=float)
    if len(v) == 0:
        raise ModelError(f"{label}: the model is empty (no faces, no points)")
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v)).any(axis=1).sum())
        raise ModelError(f"{label}: {bad} vertices have NaN or infinite coordinates")
    m = frame_matrix(spec)
    v = v @ m[:3, :3].T + m[:3, 3]
    extent = np.ptp(v, axis=0)
    if extent.max() > MAX_EXTENT_M:
        hint = ""
        if spec.units == "m":
            hint = "looks like millimetres: set model.units: mm"
        elif spec.units == "cm":
            hint = "looks like millimetres: set model.units: mm"
        else:
            hint = "check model.units and model.scale"
        raise ModelError(
            f"{label}: the model is {extent.max() / 1000:.1f} km across in model.units "
            f"{spec.units!r} ({hint})"
        )
    raw = None
    if faces is None:
        try:
            pts, normals, voxel, raw = mesh_mod.clean_point_cloud(v, voxel_m=spec.voxel_m, min_points=MIN_CLOUD_POINTS,
                                                                  return_raw=True)
        except ModelError as e:
            raise ModelError(f"{label}: {e}") from e
        # splats as wide as the gaps between the kept points (a sparse scan), at least
        # 1.5 voxels: the splat mesh is the surface the planner slices and sees
        spacing = mesh_mod.point_spacing_m(pts)
        surface = mesh_mod.splat_mesh(pts, normals, max(1.5 * voxel, 1.5 * spacing))
    else:
        if faces.min() < 0 or faces.max() >= len(v):
            raise ModelError(f"{label}: faces refer to vertices that do not exist")
        surface = mesh_mod.clean_mesh(trimesh.Trimesh(v, faces, process=False))
        if len(surface.faces) == 0:
            raise ModelError(f"{label}: the model is empty (no faces with an area)")
    extent = surface.extents
    if extent.min() < MIN_EXTENT_M:
        axis = "xyz"[int(np.argmin(extent))]
        raise ModelError(
            f"{label}: the model is flat ({extent.min():.3g} m along {axis}): "
            "a flat model cannot be inspected all around"
        )
    if spec.ground:
        shift = -surface.bounds[0, 2]
        surface.apply_translation([0.0, 0.0, shift])
        if raw is not None:
            raw = raw + [0.0, 0.0, shift]
    if raw is not None:
        # the structure itself, for clearance and the inside test (planner.occupancy)
        surface.metadata[CLOUD_POINTS_KEY] = raw
        surface.metadata[CLOUD_SPACING_KEY] = mesh_mod.point_spacing_m(raw)
    return surface


def load_model(spec: ModelSpec) -> trimesh.Trimesh:
    """Load (file or procedural), transform and clean the model named by ``spec``."""
    if spec.procedural is not None:
        built = procedural.build(spec.procedural)
        return to_planning_frame(built.vertices, built.faces, spec)
    vertices, faces = read_geometry(spec.path)
    return to_planning_frame(vertices, faces, spec)

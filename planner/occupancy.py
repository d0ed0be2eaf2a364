"""Inside / outside of a structure that need not be watertight: a closed voxel occupancy.

The ray-parity test (:meth:`planner.raycast.SegmentIndex.inside`) needs closed parts:
a mesh with holes, a splat mesh made from a point cloud (squares with gaps between
them) or a scan with missing patches has no inside to count crossings of. This module
decides "inside the structure" without that assumption:

1. **Occupied voxels.** Dense deterministic samples of the surface
   (:func:`planner.routing.field.surface_samples`, every half voxel) and, for a point
   cloud, its points mark the voxels of a grid over the model plus a pad.
2. **Closing.** The occupied voxels are dilated by a ball of radius ``close_m`` (a
   whole number of voxels, at least one), so that gaps up to about ``2 close_m`` wide
   (sampling gaps, cracks, missing triangles, the space between a cloud's points) are
   sealed.
3. **Flood fill from outside.** The free voxels reached (6-connected) from the grid's
   sides and top are outside. The bottom of the grid is the ground (the model's lowest
   point, or a lower ``floor_z_m``): a building without a floor is closed by it.
4. **Enclosed** = free after the dilation but not reached: the inside of the
   structure (:meth:`Occupancy.inside`). **Solid** = not reached at all: the dilated
   surface and what it encloses (:meth:`Occupancy.in_solid`). Points in the dilated
   band are within about ``close_m`` of the surface and are judged by their distance to
   it, not by the inside test.

Choices: the closing seals openings narrower than about ``2 close_m`` only; a real
opening (a courtyard, a tunnel wider than that) stays outside, as it should. The
default ``close_m`` is one voxel for meshes and, for point clouds, twice the median
spacing of the points (a scan's holes between neighbouring points), at least one voxel.
An opening narrower than the seal is treated as solid: conservative for safety (no
drone flies into it), and no camera at the working distance could see into it anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.ndimage as ndi

from planner.errors import PlannerError
from planner.validation import check_number

#: Key of the cleaned point cloud (raw points kept by the outlier filter, (k, 3) float,
#: planning frame) in ``mesh.metadata`` of a splat mesh (:func:`planner.model_io.to_planning_frame`).
CLOUD_POINTS_KEY = "cloud_points_m"
#: Key of the median spacing (m) of those points in ``mesh.metadata``.
CLOUD_SPACING_KEY = "cloud_spacing_m"


@dataclass(frozen=True)
class Occupancy:
    """A closed voxel occupancy of a structure (see the module docstring).

    origin_m : (3,) float, centre of voxel (0, 0, 0); voxel_m : voxel edge (m).
    enclosed : (nx, ny, nz) bool, free voxels the outside flood fill does not reach
        (the inside of the structure).
    solid : (nx, ny, nz) bool, enclosed or occupied after the closing.
    close_m : radius of the closing; floor_z_m : the ground (bottom of the grid).
    """

    origin_m: np.ndarray
    voxel_m: float
    enclosed: np.ndarray
    solid: np.ndarray
    close_m: float
    floor_z_m: float

    def _cells(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        idx = np.rint((p - self.origin_m) / self.voxel_m).astype(np.int64)
        shape = np.array(self.solid.shape)
        ok = np.all((idx >= 0) & (idx < shape), axis=1)
        return idx, ok

    def inside(self, points_m: np.ndarray) -> np.ndarray:
        """(m,) bool: the point's voxel is enclosed by the structure, or it is below the
        ground. Points outside the grid are outside. points_m : (m, 3) float."""
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        idx, ok = self._cells(p)
        out = np.zeros(len(p), dtype=bool)
        if ok.any():
            i = idx[ok]
            out[ok] = self.enclosed[i[:, 0], i[:, 1], i[:, 2]]
        out |= p[:, 2] < self.floor_z_m - 0.5 * self.voxel_m
        return out

    def in_solid(self, points_m: np.ndarray) -> np.ndarray:
        """(m,) bool: the point's voxel is solid (enclosed or within the closed surface)."""
        idx, ok = self._cells(points_m)
        out = np.zeros(len(idx), dtype=bool)
        if ok.any():
            i = idx[ok]
            out[ok] = self.solid[i[:, 0], i[:, 1], i[:, 2]]
        return out


def cloud_points(mesh: Any) -> np.ndarray | None:
    """The raw points of a point-cloud model ((k, 3) float, planning frame), or None."""
    meta = getattr(mesh, "metadata", None) or {}
    pts = meta.get(CLOUD_POINTS_KEY)
    if pts is None:
        return None
    return np.asarray(pts, dtype=np.float64).reshape(-1, 3)


def structure_points(mesh: Any, spacing_m: float) -> np.ndarray:
    """Points on the structure: dense deterministic surface samples of ``mesh`` every
    ``spacing_m`` (:func:`planner.routing.field.surface_samples`) plus, for a point
    cloud, its raw points. Returns (k, 3) float."""
    from planner.routing.field import surface_samples

    parts = [surface_samples(mesh, spacing_m)] if len(mesh.faces) else []
    cloud = cloud_points(mesh)
    if cloud is not None and len(cloud):
        parts.append(cloud)
    if not parts:
        raise PlannerError("the structure has neither faces nor points")
    return np.vstack(parts)


def default_close_m(mesh: Any, voxel_m: float) -> float:
    """The closing radius: one voxel for a mesh; for a point cloud at least twice the
    median spacing of its points (``mesh.metadata``), and at least one voxel."""
    meta = getattr(mesh, "metadata", None) or {}
    spacing = float(meta.get(CLOUD_SPACING_KEY, 0.0) or 0.0)
    return max(float(voxel_m), 2.0 * spacing)


def occupied_grid(points_m: np.ndarray, *, voxel_m: float, lo_m: np.ndarray,
                  shape: tuple[int, int, int]) -> np.ndarray:
    """(nx, ny, nz) bool: the voxels of the grid ``lo_m`` + voxel * index holding a point
    of ``points_m`` ((k, 3) float; points off the grid are ignored)."""
    shape_a = np.asarray(shape, dtype=np.int64)
    idx = np.rint((np.asarray(points_m, dtype=np.float64) - lo_m) / voxel_m).astype(np.int64)
    idx = idx[np.all((idx >= 0) & (idx < shape_a), axis=1)]
    occ = np.zeros(tuple(shape_a), dtype=bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return occ


def close_and_fill(occupied: np.ndarray, *, voxel_m: float, close_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Steps 2-4 of the module docstring on an occupied grid ((nx, ny, nz) bool).

    Returns ``(wall, enclosed)``, both (nx, ny, nz) bool: the occupied voxels dilated by
    a ball of radius ``close_m`` (at least one voxel: the 6-neighbourhood), and the free
    voxels the flood fill does not reach. The flood fill starts from the sides and the
    top, not from the bottom (the ground).
    """
    r = max(1, int(math.ceil(close_m / voxel_m - 1e-9)))
    if r == 1:
        wall = ndi.binary_dilation(occupied)
    else:
        g = np.arange(-r, r + 1)
        ball = (g[:, None, None] ** 2 + g[None, :, None] ** 2 + g[None, None, :] ** 2) <= r * r
        wall = ndi.binary_dilation(occupied, structure=ball)
    free = ~wall
    labels, _ = ndi.label(free)
    seeds = np.unique(np.concatenate([
        labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(), labels[:, -1].ravel(),
        labels[:, :, -1].ravel(),
    ]))
    seeds = seeds[seeds > 0]
    enclosed = free & ~np.isin(labels, seeds)
    return wall, enclosed


def build_occupancy(
    mesh: Any,
    *,
    voxel_m: float,
    close_m: float | None = None,
    floor_z_m: float | None = None,
    pad_m: float = 0.0,
    max_voxels: int = 40_000_000,
) -> Occupancy:
    """The closed occupancy of ``mesh`` (trimesh.Trimesh, planning frame; a splat mesh
    also uses its cloud's raw points, :func:`cloud_points`).

    voxel_m : voxel edge; enlarged (x 1.15 steps) until the grid has at most
        ``max_voxels`` voxels. close_m : closing radius (default :func:`default_close_m`).
    floor_z_m : the ground (default: the model's lowest z). pad_m : free space kept
        around the model (beyond the closing's own pad).
    """
    check_number("voxel_m", voxel_m, lo=0, lo_open=True)
    bounds = np.asarray(mesh.bounds, dtype=np.float64)
    if not np.all(np.isfinite(bounds)):
        raise PlannerError("the occupancy needs a model with finite bounds")
    v = float(voxel_m)
    c = default_close_m(mesh, v) if close_m is None else float(close_m)
    floor = bounds[0, 2] if floor_z_m is None else min(float(floor_z_m), bounds[0, 2])
    for _ in range(80):
        pad = float(pad_m) + c + 3 * v
        lo = np.array([bounds[0, 0] - pad, bounds[0, 1] - pad, floor])
        hi = bounds[1] + pad
        shape = tuple((np.ceil((hi - lo) / v).astype(np.int64) + 1).tolist())
        if int(np.prod(shape)) <= max_voxels:
            break
        v *= 1.15
    c = max(c, v)
    occ = occupied_grid(structure_points(mesh, 0.5 * v), voxel_m=v, lo_m=lo, shape=shape)
    wall, enclosed = close_and_fill(occ, voxel_m=v, close_m=c)
    solid = wall | enclosed  # what the outside flood fill does not reach
    return Occupancy(origin_m=lo, voxel_m=v, enclosed=enclosed, solid=solid, close_m=c, floor_z_m=float(floor))


__all__ = [
    "CLOUD_POINTS_KEY", "CLOUD_SPACING_KEY", "Occupancy", "build_occupancy", "close_and_fill", "cloud_points",
    "default_close_m", "occupied_grid", "structure_points",
]

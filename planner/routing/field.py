"""The voxel distance field of the structure and the clear-segment tests on it.

1. **Distance field** (:func:`build_field`). The surface is sampled densely and
   deterministically (every vertex, every edge at ``voxel_m / 2``, and about
   ``4 area / voxel_m**2`` low-discrepancy points inside each face; for a point cloud
   also its raw points, :func:`planner.occupancy.structure_points`), the samples mark
   the voxels of a grid that covers the model plus a pad, and
   ``scipy.ndimage.distance_transform_edt`` gives the distance of every voxel centre to
   the nearest marked voxel. Voxels enclosed by the structure get distance -1: the
   inside of a building is blocked even far from its walls. Inside is decided by the
   closed occupancy of :mod:`planner.occupancy` (the marked voxels dilated by the
   closing radius, one voxel for a mesh, twice the point spacing for a cloud, then a
   6-connected flood fill of the free space from the grid's sides and top), so a mesh
   with holes or a scan with gaps still has an inside. The bottom of the grid is the
   ground (the lowest point of the model, viewpoints or home): the fill does not start
   there, so a building without a floor is closed by the ground, and everything below
   it is blocked. Disjoint parts need nothing special. The voxel is ``clearance / 12``
   clipped to [0.25, 2] m, enlarged so that the grid stays under ``max_voxels``.
   ``z_range_m`` is the band of heights the routed legs may use (the roadmap's transit
   nodes are kept inside it, :func:`planner.routing.roadmap.transit_nodes`; a route
   joins nodes and end points by straight segments, so it stays in the band when its
   end points are in it).
   Lookups are trilinear. The field is within about one voxel of the exact distance,
   so segments are held to ``clearance_m + tol_m`` (``tol_m = 1.5 voxel_m``) and the
   tests check the exact distance (trimesh) against ``clearance_m``.
2. **Clear segment** (:func:`segments_clear`): every point of the segment has field
   distance >= ``required`` = ``min(clearance_m + tol_m, d(a) - voxel_m / 2,
   d(b) - voxel_m / 2)``. A leg may thus never come closer to the structure than its
   nearer end (viewpoints are at ``clearance_frac * d`` >= 18 m by default, a little
   less than the formation clearance of ~19 m), nor than the clearance. All segments
   are marched together by sphere tracing (step ``max(d - required, voxel_m / 2)``), so
   a leg far from the structure costs a few lookups. :func:`segments_min_distance`
   gives the least field distance along each segment (sampled every half voxel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.ndimage as ndi

from planner.errors import PlannerError
from planner.occupancy import (
    close_and_fill,
    default_close_m,
    occupied_grid,
    structure_points,
)
from planner.validation import check_number


@dataclass(frozen=True)
class DistanceField:
    """Distance to the structure on a voxel grid (see the module docstring).

    origin_m : (3,) float, centre of voxel (0, 0, 0); voxel_m : voxel edge.
    dist_m : (nx, ny, nz) float32, distance of each voxel centre to the surface;
        -1 inside the structure.
    bounds_m : (2, 3) float, the model's bounding box (lower bound of the distance
        outside the grid).
    clearance_m : the leader's clearance; tol_m : 1.5 voxel, the field's error bound.
    z_range_m : (lowest, highest) z the routes' transit nodes may take (planning frame;
        (-inf, inf): no band), see the module docstring: the band of the virtual leader.
    drone_z_range_m : the same band for a single drone (the leader's widened by the
        formation's vertical reach), for routes of one drone alone
        (:mod:`mission.paths.drone_legs`).
    """

    origin_m: np.ndarray
    voxel_m: float
    dist_m: np.ndarray
    bounds_m: np.ndarray
    clearance_m: float
    tol_m: float
    z_range_m: tuple[float, float] = (-math.inf, math.inf)
    drone_z_range_m: tuple[float, float] = (-math.inf, math.inf)

    @property
    def floor_z_m(self) -> float:
        return float(self.origin_m[2])

    @property
    def required_m(self) -> float:
        """The field distance a leg must keep (clearance + tolerance)."""
        return self.clearance_m + self.tol_m


def _r2_points(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per triangle ``counts[i]`` (u, v) points of the R2 sequence folded into the unit triangle.

    Returns the triangle index of each point and u, v.
    """
    tri = np.repeat(np.arange(len(counts)), counts)
    start = np.cumsum(counts) - counts
    j = np.arange(len(tri)) - np.repeat(start, counts) + 0.5
    g = 1.32471795724474602596  # plastic number
    u = (0.5 + j / g) % 1.0
    v = (0.5 + j / (g * g)) % 1.0
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    return tri, u, v


def surface_samples(mesh: Any, spacing_m: float, *, max_points: int = 30_000_000) -> np.ndarray:
    """Deterministic dense samples of the surface: vertices, edges, face interiors.

    Returns
    -------
    (m, 3) float
    """
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    tri = verts[faces]
    edges = np.unique(np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    e0, e1 = verts[edges[:, 0]], verts[edges[:, 1]]
    elen = np.linalg.norm(e1 - e0, axis=1)
    ecount = np.maximum(np.ceil(elen / spacing_m).astype(np.int64) - 1, 0)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    fcount = np.ceil(area / spacing_m**2).astype(np.int64)
    fcount[area < 0.25 * spacing_m**2] = 1 if len(area) else 0
    total = len(verts) + int(ecount.sum()) + int(fcount.sum())
    if total > max_points:
        raise PlannerError(
            f"the distance field needs {total:,} surface samples at {spacing_m:.2f} m "
            f"(limit {max_points:,}): raise routing.voxel_m"
        )
    ei = np.repeat(np.arange(len(edges)), ecount)
    start = np.cumsum(ecount) - ecount
    k = np.arange(len(ei)) - np.repeat(start, ecount) + 1
    t = k / (ecount[ei] + 1.0)
    pe = e0[ei] + t[:, None] * (e1[ei] - e0[ei])
    fi, u, v = _r2_points(fcount)
    pf = tri[fi, 0] + u[:, None] * (tri[fi, 1] - tri[fi, 0]) + v[:, None] * (tri[fi, 2] - tri[fi, 0])
    return np.vstack([verts, pe, pf])


def build_field(
    mesh: Any,
    clearance_m: float,
    *,
    voxel_m: float | None = None,
    max_voxels: int = 12_000_000,
    floor_z_m: float | None = None,
    pad_m: float | None = None,
    z_range_m: tuple[float, float] | None = None,
    drone_z_range_m: tuple[float, float] | None = None,
    close_m: float | None = None,
) -> DistanceField:
    """Voxel distance field of ``mesh`` (see the module docstring).

    mesh : trimesh.Trimesh (planning frame, metres; a splat mesh also uses its cloud's
        raw points); clearance_m : the leader's clearance.
    floor_z_m : the ground (default: the model's lowest z); nothing below it is free.
    pad_m : free space kept around the model (default: room for the transit shell,
        ``2 clearance + 6 voxels``; beyond it the distance is the one to the bounding box).
    z_range_m, drone_z_range_m : the bands of heights of the routes' transit nodes, for
        the leader and for a single drone (default: none).
    close_m : the closing radius of the inside test (default
        :func:`planner.occupancy.default_close_m`).
    """
    check_number("clearance_m", clearance_m, lo=0, lo_open=True)
    bounds = np.asarray(mesh.bounds, dtype=np.float64)
    if len(mesh.faces) == 0 or not np.all(np.isfinite(bounds)):
        raise PlannerError("the distance field needs a mesh with faces")
    v = float(np.clip(clearance_m / 12.0, 0.25, 2.0)) if voxel_m is None else float(voxel_m)
    floor = bounds[0, 2] if floor_z_m is None else min(float(floor_z_m), bounds[0, 2])
    for _ in range(60):
        pad = 2.0 * clearance_m + 6 * v if pad_m is None else float(pad_m) + 2 * v
        lo = np.array([bounds[0, 0] - pad, bounds[0, 1] - pad, floor])
        hi = bounds[1] + pad
        shape = np.ceil((hi - lo) / v).astype(np.int64) + 1
        if int(np.prod(shape)) <= max_voxels:
            break
        v *= 1.15
    samples = structure_points(mesh, 0.5 * v)
    occ = occupied_grid(np.clip(samples, lo, lo + (shape - 1) * v), voxel_m=v, lo_m=lo, shape=tuple(shape))
    dist = ndi.distance_transform_edt(~occ, sampling=v).astype(np.float32)
    # inside: free voxels that the flood fill from the sides and the top does not reach
    # through the closed surface (planner.occupancy)
    close = default_close_m(mesh, v) if close_m is None else float(close_m)
    _, inside = close_and_fill(occ, voxel_m=v, close_m=close)
    dist[inside] = -1.0
    def band(r):
        return (-math.inf, math.inf) if r is None else (float(r[0]), float(r[1]))

    return DistanceField(origin_m=lo, voxel_m=v, dist_m=dist, bounds_m=bounds, clearance_m=float(clearance_m),
                         tol_m=1.5 * v, z_range_m=band(z_range_m), drone_z_range_m=band(drone_z_range_m))


def field_distance(field: DistanceField, points_m: np.ndarray) -> np.ndarray:
    """Distance to the structure at ``points_m`` ((m, 3) float) -> (m,) float.

    Trilinear inside the grid; outside it, the distance to the model's bounding box (a
    lower bound); -1 inside the structure or below the ground.
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    shape = np.array(field.dist_m.shape)
    q = (p - field.origin_m) / field.voxel_m
    in_grid = np.all((q >= 0) & (q <= shape - 1), axis=1)
    out = np.empty(len(p))
    if in_grid.any():
        qi = q[in_grid]
        i0 = np.minimum(np.floor(qi).astype(np.int64), shape - 2)
        f = qi - i0
        d = field.dist_m
        sy, sz = d.shape[1] * d.shape[2], d.shape[2]
        base = i0[:, 0] * sy + i0[:, 1] * sz + i0[:, 2]
        # the 8 corners in one gather: 000, 100, 010, 110, 001, 101, 011, 111
        offs = np.array([0, sy, sz, sy + sz, 1, sy + 1, sz + 1, sy + sz + 1], dtype=np.int64)
        v = d.reshape(-1)[base[:, None] + offs[None, :]]
        fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
        c00 = v[:, 0] * (1 - fx) + v[:, 1] * fx
        c10 = v[:, 2] * (1 - fx) + v[:, 3] * fx
        c01 = v[:, 4] * (1 - fx) + v[:, 5] * fx
        c11 = v[:, 6] * (1 - fx) + v[:, 7] * fx
        val = (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz
        # any inside corner -> inside (no interpolation across the wall)
        mn = v.min(axis=1)
        out[in_grid] = np.where(mn < 0, -1.0, val)
    if (~in_grid).any():
        po = p[~in_grid]
        gap = np.maximum(np.maximum(field.bounds_m[0] - po, po - field.bounds_m[1]), 0.0)
        out[~in_grid] = np.linalg.norm(gap, axis=1)
    out[p[:, 2] < field.floor_z_m - 1e-9] = -1.0
    return out


def leg_required_m(field: DistanceField, da: np.ndarray, db: np.ndarray) -> np.ndarray:
    """Field distance a leg between ends at field distances ``da``, ``db`` must keep."""
    half = 0.5 * field.voxel_m
    return np.minimum(field.required_m, np.minimum(da, db) - half)


def segments_clear(
    field: DistanceField,
    a_m: np.ndarray,
    b_m: np.ndarray,
    *,
    required_m: np.ndarray | float | None = None,
    chunk: int = 200_000,
) -> np.ndarray:
    """Whether each segment ``a_m[i] -> b_m[i]`` keeps its required field distance.

    a_m, b_m : (m, 3) float. required_m : (m,) or scalar; default
    :func:`leg_required_m` of the ends. Sphere tracing of all segments together.

    Returns
    -------
    (m,) bool
    """
    a = np.asarray(a_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b_m, dtype=np.float64).reshape(-1, 3)
    m = len(a)
    if m == 0:
        return np.zeros(0, dtype=bool)
    if m > chunk:
        req_all = None if required_m is None else np.broadcast_to(np.asarray(required_m, float), (m,))
        return np.concatenate([
            segments_clear(field, a[s:s + chunk], b[s:s + chunk],
                           required_m=None if req_all is None else req_all[s:s + chunk], chunk=chunk)
            for s in range(0, m, chunk)
        ])
    if required_m is None:
        req = leg_required_m(field, field_distance(field, a), field_distance(field, b))
    else:
        req = np.broadcast_to(np.asarray(required_m, dtype=np.float64), (m,)).copy()
    # a leg must at least stay out of the structure
    req = np.maximum(req, 0.0)
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    u = np.divide(seg, length[:, None], out=np.zeros_like(seg), where=length[:, None] > 0)
    hmin = 0.5 * field.voxel_m
    clear = np.ones(m, dtype=bool)
    t = np.zeros(m)
    active = np.arange(m)
    while len(active):
        p = a[active] + t[active, None] * u[active]
        d = field_distance(field, p)
        bad = d < req[active]
        clear[active[bad]] = False
        step = np.maximum(d - req[active], hmin)
        t[active] += step
        keep = ~bad & (t[active] < length[active])
        done_ok = ~bad & ~keep
        # check the end point itself
        if done_ok.any():
            e = active[done_ok]
            clear[e] &= field_distance(field, b[e]) >= req[e]
        active = active[keep]
    return clear


def segments_min_distance(field: DistanceField, a_m: np.ndarray, b_m: np.ndarray, *,
                          chunk_points: int = 2_000_000) -> np.ndarray:
    """Least field distance along each segment (samples every half voxel): (m,) float."""
    a = np.asarray(a_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b_m, dtype=np.float64).reshape(-1, 3)
    m = len(a)
    out = np.full(m, np.inf)
    if m == 0:
        return out
    counts = np.ceil(np.linalg.norm(b - a, axis=1) / (0.5 * field.voxel_m)).astype(np.int64) + 1
    s = 0
    while s < m:
        e = s + 1
        tot = counts[s]
        while e < m and tot + counts[e] <= chunk_points:
            tot += counts[e]
            e += 1
        c = counts[s:e]
        seg = np.repeat(np.arange(e - s), c)
        start = np.cumsum(c) - c
        k = np.arange(len(seg)) - np.repeat(start, c)
        t = k / np.maximum(c[seg] - 1, 1)
        pts = a[s:e][seg] + t[:, None] * (b[s:e][seg] - a[s:e][seg])
        d = field_distance(field, pts)
        mins = np.full(e - s, np.inf)
        np.minimum.at(mins, seg, d)
        out[s:e] = mins
        s = e
    return out


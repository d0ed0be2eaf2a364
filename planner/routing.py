"""Obstacle-aware legs: a distance field of the structure and detours around it.

The paper joins consecutive viewpoints with straight legs; a straight leg between two
faces of a building can cut through it (or graze it). ``routing: mode: detour`` (the
default) keeps the solver's order but replaces every blocked leg by the cheapest clear
polyline through a roadmap; ``mode: straight`` is the paper's, faithful: no detours.

Method (choices where the paper says nothing)
---------------------------------------------
1. **Distance field** (:func:`build_field`). The surface is sampled densely and
   deterministically (every vertex, every edge at ``voxel_m / 2``, and about
   ``4 area / voxel_m**2`` low-discrepancy points inside each face), the samples mark
   the voxels of a grid that covers the model plus a pad, and
   ``scipy.ndimage.distance_transform_edt`` gives the distance of every voxel centre to
   the nearest marked voxel. Voxels enclosed by the structure (not reached by a
   6-connected flood fill of the free space from the grid's sides and top; the surface
   is dilated by one voxel first so that the fill cannot leak through sampling gaps) get
   distance -1: the inside of a building is blocked even far from its walls. The bottom
   of the grid is the ground (the lowest point of the model, viewpoints or home): the
   fill does not start there, so a building without a floor is closed by the ground,
   and everything below it is blocked. Open meshes and disjoint parts need nothing
   special. The voxel is ``clearance / 12`` clipped to [0.25, 2] m, enlarged so that the
   grid stays under ``max_voxels``.
   Lookups are trilinear. The field is within about one voxel of the exact distance,
   so segments are held to ``clearance_m + tol_m`` (``tol_m = 1.5 voxel_m``) and the
   tests check the exact distance (trimesh) against ``clearance_m``.
2. **Clear segment** (:func:`segments_clear`): every point of the segment has field
   distance >= ``required`` = ``min(clearance_m + tol_m, d(a) - voxel_m / 2,
   d(b) - voxel_m / 2)``. A leg may thus never come closer to the structure than its
   nearer end (viewpoints are at ``clearance_frac * d`` >= 18 m by default, a little
   less than the formation clearance of ~19 m), nor than the clearance. All segments
   are marched together by sphere tracing (step ``max(d - required, voxel_m / 2)``), so
   a leg far from the structure costs a few lookups.
3. **Clearance of the whole formation**: the default clearance is the mission's safety
   margin (5 m) plus the largest follower offset from the leader (|Delta_i|, 14.1 m for
   the paper's 2 x 2). Each follower flies straight between its own waypoints
   (leader point + an offset of norm <= |Delta|_max), so by convexity every follower
   stays within |Delta|_max of the leader's leg at all times: a leader leg clear by
   margin + |Delta|_max keeps every follower clear by the margin. This bound is
   conservative (a formation parallel to a wall is as far from it as its leader), and it
   does not hold where rule 2 relaxes the clearance to a viewpoint's own distance: at
   viewpoints closer than the clearance (concave corners, pockets) followers can come
   nearer than the margin, as they already do at the viewpoint itself.
4. **Roadmap** (:func:`build_router`): nodes are the viewpoints plus transit nodes, a
   cubic lattice (spacing ``transit_spacing_m``, default half the clearance, at least
   2 voxels) kept where the field distance is in ``[required + g/4, required + 5g/4]``:
   a shell around the structure that also covers the top. Edges join each node to its
   ``neighbours`` nearest nodes when the segment is clear; the weight is the paper's F
   (``w1 |dxy| + w2 |dz|``), so J stays the objective.
5. **Detours** (:func:`route_legs`): for each blocked leg, Dijkstra
   (``scipy.sparse.csgraph.dijkstra``) on the roadmap, then greedy shortcutting (F is a
   norm, so a shortcut never costs more) and a few rounds of pulling each remaining
   point towards the chord of its neighbours while its segments stay clear (the lattice
   points are not where the cheapest detour turns). A leg with no clear route (a
   viewpoint in a pocket narrower than the clearance) takes the widest route (largest
   least distance) if its straight leg breaks the margin and the route gains at least
   ``tol_m`` (``relaxed``); otherwise it stays straight (``unroutable``). Both are
   reported.
6. **Solver costs** (:func:`routed_costs`): F of the straight leg where clear; for each
   viewpoint's ``refine_k`` nearest blocked pairs the Dijkstra route string-pulled and
   smoothed exactly as the flown legs are (batched, :func:`_shortcut_many`,
   :func:`_smooth_many`): estimate / flown median 1.00 (Turtle Tower 0.83-1.04, twin
   tower 0.88-1.13; the raw Dijkstra F was +8 % median, up to +70 %); other blocked pairs
   Dijkstra x the median ratio; unroutable pairs a bounded search penalty
   (5 F + the costliest flyable pair), never reported as a J.
7. **Pockets** (viewpoints in a pocket narrower than the clearance, e.g. a concave corner
   or a slot): no roadmap route reaches them at the full clearance. A blocked leg to
   such a viewpoint is *relaxed* (rule 5: the widest route, keeping the largest least
   distance tau, if the straight leg comes closer than the margin and the route gains
   ``tol_m``) or stays *unroutable* (flown straight). On both the leader comes closer
   than the clearance (never closer than the nearer viewpoint allows on relaxed
   routes) and followers can come closer than the margin. The pipeline lists every such
   leg in ``routing.tight_legs`` (report.json) with its least distance, the straight
   one, and the distances of its two viewpoints; the mission's clearance check reports
   each drone's leg that breaks the margin.
8. :func:`route_segment` (take-off, transit, return): the straight segment if clear,
   else the roadmap route between both ends joined by their clear edges; a
   :class:`RouteCache` keeps one Dijkstra per distinct end point, so the mission's legs
   that share the form-up point run one search (251 calls -> 38 searches on the twin
   tower export).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.ndimage as ndi
import scipy.sparse
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from planner.cost import pair_cost
from planner.errors import PlannerError
from planner.validation import check_choice, check_number

ROUTING_MODES = ("detour", "straight")


@dataclass(frozen=True)
class RoutingParams:
    """Scenario section ``routing:``: how consecutive viewpoints are joined.

    mode : 'detour' (default: blocked legs go around the structure) | 'straight' (the
        paper's straight legs, faithful).
    margin_m : least distance between any drone and the structure along the legs.
    clearance_m : least distance between the *leader's* legs and the structure; None:
        ``margin_m`` + the largest follower offset |Delta_i| (clears the whole
        formation, see the module docstring).
    voxel_m : distance-field voxel; None: ``clearance / 12`` clipped to [0.25, 2] m.
    max_voxels : the voxel is enlarged until the grid has at most this many voxels.
    transit_spacing_m : lattice spacing of the transit nodes; None: clearance / 2.
    neighbours : roadmap edges per node (k nearest).
    """

    mode: str = "detour"
    margin_m: float = 5.0
    clearance_m: float | None = None
    voxel_m: float | None = None
    max_voxels: int = 12_000_000
    transit_spacing_m: float | None = None
    neighbours: int = 16

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, ROUTING_MODES)
        check_number("margin_m", self.margin_m, lo=0, hi=1000)
        if self.clearance_m is not None:
            check_number("clearance_m", self.clearance_m, lo=0, hi=1000, lo_open=True)
        if self.voxel_m is not None:
            check_number("voxel_m", self.voxel_m, lo=0.05, hi=50)
        check_number("max_voxels", self.max_voxels, lo=1000, hi=500_000_000, integer=True)
        if self.transit_spacing_m is not None:
            check_number("transit_spacing_m", self.transit_spacing_m, lo=0.1, hi=1000)
        check_number("neighbours", self.neighbours, lo=2, hi=100, integer=True)


def formation_clearance_m(params: RoutingParams, offsets_m: np.ndarray | None) -> float:
    """The leader's clearance: ``params.clearance_m`` or margin + max |Delta_i|."""
    if params.clearance_m is not None:
        return float(params.clearance_m)
    reach = 0.0 if offsets_m is None or len(offsets_m) == 0 else float(np.linalg.norm(offsets_m, axis=1).max())
    return float(params.margin_m) + reach


# --------------------------------------------------------------------------- distance field
@dataclass(frozen=True)
class DistanceField:
    """Distance to the structure on a voxel grid (see the module docstring).

    origin_m : (3,) float, centre of voxel (0, 0, 0); voxel_m : voxel edge.
    dist_m : (nx, ny, nz) float32, distance of each voxel centre to the surface;
        -1 inside the structure.
    bounds_m : (2, 3) float, the model's bounding box (lower bound of the distance
        outside the grid).
    clearance_m : the leader's clearance; tol_m : 1.5 voxel, the field's error bound.
    """

    origin_m: np.ndarray
    voxel_m: float
    dist_m: np.ndarray
    bounds_m: np.ndarray
    clearance_m: float
    tol_m: float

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
) -> DistanceField:
    """Voxel distance field of ``mesh`` (see the module docstring).

    mesh : trimesh.Trimesh (planning frame, metres); clearance_m : the leader's clearance.
    floor_z_m : the ground (default: the model's lowest z); nothing below it is free.
    pad_m : free space kept around the model (default: room for the transit shell,
        ``2 clearance + 6 voxels``; beyond it the distance is the one to the bounding box).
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
    samples = surface_samples(mesh, 0.5 * v)
    idx = np.rint((samples - lo) / v).astype(np.int64)
    idx = np.clip(idx, 0, shape - 1)
    occ = np.zeros(tuple(shape), dtype=bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    dist = ndi.distance_transform_edt(~occ, sampling=v).astype(np.float32)
    # inside: free voxels that the flood fill from the sides and the top does not reach
    wall = ndi.binary_dilation(occ)
    free = ~wall
    labels, _ = ndi.label(free)
    seeds = np.unique(np.concatenate([
        labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(), labels[:, -1].ravel(),
        labels[:, :, -1].ravel(),
    ]))
    seeds = seeds[seeds > 0]
    inside = free & ~np.isin(labels, seeds)
    dist[inside] = -1.0
    return DistanceField(origin_m=lo, voxel_m=v, dist_m=dist, bounds_m=bounds,
                         clearance_m=float(clearance_m), tol_m=1.5 * v)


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


# --------------------------------------------------------------------------- roadmap
@dataclass(frozen=True)
class Router:
    """A roadmap around the structure.

    field : the distance field. nodes_m : (k, 3) float, the first ``n_fixed`` are the
    viewpoints (in the order given to :func:`build_router`), then the transit nodes.
    graph : (k, k) scipy.sparse CSR, symmetric, edge weight F (eq. 11) of each clear edge.
    pairs : (e, 2) int, every candidate edge (k nearest neighbours); pair_clear : (e,)
        bool, the clear ones (in ``graph``); pair_min_m : (e,) float, the least field
        distance along each blocked one (inf for clear ones; for the relaxed fallback).
    w1, w2 : the weights of F.
    """

    field: DistanceField
    nodes_m: np.ndarray
    n_fixed: int
    graph: Any
    w1: float
    w2: float
    neighbours: int
    pairs: np.ndarray
    pair_min_m: np.ndarray
    pair_clear: np.ndarray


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


def transit_nodes(field: DistanceField, spacing_m: float) -> np.ndarray:
    """A lattice of transit nodes in a shell at ~required + [g/4, 5g/4] around the structure."""
    lo = field.origin_m
    hi = field.origin_m + (np.array(field.dist_m.shape) - 1) * field.voxel_m
    axes = [np.arange(lo[k] + 0.5 * spacing_m, hi[k], spacing_m) for k in range(3)]
    if any(len(ax) == 0 for ax in axes):
        return np.zeros((0, 3))
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    d = field_distance(field, g)
    req = field.required_m
    keep = (d >= req + 0.25 * spacing_m) & (d <= req + 1.25 * spacing_m)
    return g[keep]


def _edges_csr(nodes: np.ndarray, i: np.ndarray, j: np.ndarray, w1: float, w2: float, k: int):
    w = pair_cost(nodes[i], nodes[j], w1=w1, w2=w2)
    w = np.maximum(w, 1e-9)  # explicit zeros would vanish from the sparse matrix
    g = scipy.sparse.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                                shape=(k, k)).tocsr()
    g.sum_duplicates()
    return g


def _knn_pairs(nodes: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    kk = min(k + 1, len(nodes))
    _, nb = cKDTree(nodes).query(nodes, k=kk)
    nb = np.asarray(nb).reshape(len(nodes), kk)
    i = np.repeat(np.arange(len(nodes)), kk - 1)
    j = nb[:, 1:].ravel()
    ok = j < len(nodes)
    i, j = i[ok], j[ok]
    pairs = np.unique(np.sort(np.column_stack([i, j]), axis=1), axis=0)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return pairs[:, 0], pairs[:, 1]


def build_router(
    field: DistanceField,
    points_m: np.ndarray,
    *,
    w1: float = 1.0,
    w2: float = 2.0,
    transit_spacing_m: float | None = None,
    neighbours: int = 16,
) -> Router:
    """Roadmap of the viewpoints ``points_m`` ((n, 3) float) plus transit nodes."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    g = max(0.5 * field.clearance_m, 2.0 * field.voxel_m) if transit_spacing_m is None else float(transit_spacing_m)
    tn = transit_nodes(field, g)
    nodes = np.vstack([p, tn])
    k = len(nodes)
    if k < 2:
        return Router(field, nodes, len(p), scipy.sparse.csr_matrix((k, k)), w1, w2, neighbours,
                      np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0, bool))
    i, j = _knn_pairs(nodes, neighbours)
    ok = segments_clear(field, nodes[i], nodes[j])
    mins = np.full(len(i), np.inf)  # only the blocked candidates matter (relaxed fallback)
    mins[~ok] = segments_min_distance(field, nodes[i[~ok]], nodes[j[~ok]])
    return Router(field, nodes, len(p), _edges_csr(nodes, i[ok], j[ok], w1, w2, k), w1, w2, neighbours,
                  np.column_stack([i, j]), mins, ok)


def _path(pred: np.ndarray, src: int, dst: int) -> list[int]:
    out = [dst]
    while out[-1] != src:
        nxt = int(pred[out[-1]])
        if nxt < 0:
            return []
        out.append(nxt)
    return out[::-1]


def _shortcut(field: DistanceField, pts: np.ndarray, floor_m: float | None = None) -> np.ndarray:
    """Greedy string pulling: from each kept point, jump to the farthest clear later point.

    ``floor_m`` lowers the required distance (relaxed routes) to at most this value.
    """
    keep = [0]
    i = 0
    n = len(pts)
    while i < n - 1:
        cand = np.arange(n - 1, i, -1)
        req = leg_required_m(field, field_distance(field, pts[[i]]).repeat(len(cand)),
                             field_distance(field, pts[cand]))
        if floor_m is not None:
            req = np.minimum(req, floor_m)
        ok = segments_clear(field, np.repeat(pts[[i]], len(cand), axis=0), pts[cand], required_m=req)
        j = int(cand[np.argmax(ok)]) if ok.any() else i + 1
        keep.append(j)
        i = j
    return pts[keep]


def _smooth(field: DistanceField, poly: np.ndarray, w1: float, w2: float, floor_m: float | None = None,
            *, rounds: int = 6) -> np.ndarray:
    """Pull each intermediate point towards the chord of its neighbours while both of its
    segments stay clear and F does not grow (the roadmap's points lie on a lattice)."""
    p = poly.copy()
    lams = np.array([1.0, 0.5, 0.25, 0.125])
    # the relaxation of leg_required_m holds at the two ends (viewpoints) only: a moved
    # point must keep the full clearance
    end_allow = field_distance(field, p[[0, -1]]) - 0.5 * field.voxel_m
    full = field.required_m

    def allow(i: int) -> float:
        return float(end_allow[0]) if i == 0 else float(end_allow[1]) if i == len(p) - 1 else full
    for _ in range(rounds):
        moved = False
        for i in range(1, len(p) - 1):
            a, b, c = p[i - 1], p[i], p[i + 1]
            ac = c - a
            t = np.clip(np.dot(b - a, ac) / max(np.dot(ac, ac), 1e-12), 0.0, 1.0)
            target = a + t * ac
            cand = b + lams[:, None] * (target - b)
            base = pair_cost(a, b, w1=w1, w2=w2) + pair_cost(b, c, w1=w1, w2=w2)
            gain = base - pair_cost(a, cand, w1=w1, w2=w2) - pair_cost(cand, c, w1=w1, w2=w2)
            if not np.any(gain > 1e-6):
                continue
            k = len(cand)
            ends = np.vstack([np.repeat(a[None], k, 0), cand])
            others = np.vstack([cand, np.repeat(c[None], k, 0)])
            req = np.concatenate([np.full(k, min(full, allow(i - 1))), np.full(k, min(full, allow(i + 1)))])
            if floor_m is not None:
                req = np.minimum(req, floor_m)
            ok = segments_clear(field, ends, others, required_m=req)
            ok = ok[:k] & ok[k:] & (gain > 1e-6)
            if ok.any():
                p[i] = cand[int(np.argmax(ok))]
                moved = True
        if not moved:
            break
    return p


def _route(router: Router, graph: Any, nodes: np.ndarray, src: int, dst: int,
           floor_m: float | None = None) -> np.ndarray | None:
    """Intermediate points ((k, 3) float) of the cheapest clear route src -> dst, None if none."""
    dist, pred = dijkstra(graph, directed=False, indices=src, return_predecessors=True)
    if not np.isfinite(dist[dst]):
        return None
    path = _path(pred, src, dst)
    if not path:
        return None
    pts = _smooth(router.field, _shortcut(router.field, nodes[path], floor_m), router.w1, router.w2, floor_m)
    return pts[1:-1].copy()


def _relaxed_graph(router: Router, src: int, dst: int, above_m: float) -> tuple[Any, float] | None:
    """The roadmap plus the candidate edges keeping >= tau, for the largest tau > ``above_m``
    that joins ``src`` and ``dst`` (the widest detour); None if no tau does."""
    from scipy.sparse.csgraph import connected_components

    extra = ~router.pair_clear & (router.pair_min_m > max(above_m, 0.0))
    taus = np.unique(router.pair_min_m[extra])[::-1]  # descending
    if len(taus) == 0:
        return None
    k = len(router.nodes_m)
    pairs, mins = router.pairs, router.pair_min_m

    def graph_for(tau: float):
        sel = extra & (mins >= tau)
        g = _edges_csr(router.nodes_m, pairs[sel, 0], pairs[sel, 1], router.w1, router.w2, k)
        return (router.graph + g).tocsr()

    def joined(tau: float) -> bool:
        lab = connected_components(graph_for(tau), directed=False)[1]
        return bool(lab[src] == lab[dst])

    if not joined(float(taus[-1])):
        return None
    lo, hi = 0, len(taus) - 1  # find the first (largest) tau that joins
    while lo < hi:
        mid = (lo + hi) // 2
        if joined(float(taus[mid])):
            hi = mid
        else:
            lo = mid + 1
    tau = float(taus[lo])
    return graph_for(tau), tau


def _poly_cost(poly: np.ndarray, w1: float, w2: float) -> float:
    return float(pair_cost(poly[:-1], poly[1:], w1=w1, w2=w2).sum())


def route_legs(router: Router, order: np.ndarray, *, relax_below_m: float = 5.0) -> dict[str, Any]:
    """Detours of the legs ``order[i] -> order[i+1]`` of the viewpoints of ``router``.

    A blocked leg goes along the cheapest clear roadmap route; if there is none (e.g. a
    viewpoint in a pocket narrower than the clearance), along the cheapest of the widest
    routes (largest least distance tau), but only for a straight leg that comes closer
    than ``relax_below_m`` (the safety margin: the leader itself would break it) and if
    it keeps ``tol_m`` more: counted in ``relaxed``; else the leg stays straight
    (``unroutable``: a roadmap detour for a leg that only grazes the formation clearance
    can cost ten times the leg).

    Returns a dict: ``detours`` (tuple of (k, 3) float per leg, k = 0 for straight legs),
    ``blocked``, ``relaxed``, ``unroutable`` ((n-1,) bool), ``leg_cost`` ((n-1,) float:
    F of the leg as flown), ``straight_cost`` ((n-1,) float), ``straight_min_m`` and
    ``flown_min_m`` ((n-1,) float: least field distance of the straight and of the flown
    leg; -1 means through the structure).
    """
    o = np.asarray(order, dtype=np.int64)
    p = router.nodes_m[: router.n_fixed]
    f = router.field
    a, b = p[o[:-1]], p[o[1:]]
    straight = pair_cost(a, b, w1=router.w1, w2=router.w2)
    blocked = ~segments_clear(f, a, b)
    straight_min = segments_min_distance(f, a, b)
    flown_min = straight_min.copy()
    detours: list[np.ndarray] = [np.zeros((0, 3)) for _ in range(len(a))]
    unroutable = np.zeros(len(a), dtype=bool)
    relaxed = np.zeros(len(a), dtype=bool)
    cost = straight.copy()
    legs = np.flatnonzero(blocked)
    srcs = np.unique(o[legs])
    if len(srcs):
        dist_all, pred_all = dijkstra(router.graph, directed=False, indices=srcs, return_predecessors=True)
    # the roadmap routes of every blocked leg, string-pulled and smoothed together
    found: dict[int, np.ndarray] = {}
    raw = []
    for leg in legs:
        src, dst = int(o[leg]), int(o[leg + 1])
        row = int(np.searchsorted(srcs, src))
        if np.isfinite(dist_all[row, dst]):
            path = _path(pred_all[row], src, dst)
            if path:
                raw.append((int(leg), router.nodes_m[path]))
    if raw:
        sm = _smooth_many(f, _shortcut_many(f, [q for _, q in raw]), router.w1, router.w2)
        found = {leg: q[1:-1].copy() for (leg, _), q in zip(raw, sm)}
    for leg in legs:
        src, dst = int(o[leg]), int(o[leg + 1])
        pts = found.get(int(leg))
        if pts is None and straight_min[leg] < relax_below_m:
            rg = _relaxed_graph(router, src, dst, float(straight_min[leg]))
            if rg is not None:
                pts = _route(router, rg[0], router.nodes_m, src, dst, floor_m=rg[1])
                relaxed[leg] = pts is not None
        if pts is None:
            unroutable[leg] = True
            continue
        poly = np.vstack([a[leg], pts, b[leg]])
        m = float(segments_min_distance(f, poly[:-1], poly[1:]).min())
        if relaxed[leg] and m < straight_min[leg] + f.tol_m:  # not worth it: keep the paper's
            unroutable[leg] = True
            relaxed[leg] = False
            continue
        detours[leg] = pts
        flown_min[leg] = m
        cost[leg] = _poly_cost(poly, router.w1, router.w2)
    return {"detours": tuple(detours), "blocked": blocked, "relaxed": relaxed, "unroutable": unroutable,
            "leg_cost": cost, "straight_cost": straight, "straight_min_m": straight_min,
            "flown_min_m": flown_min}


class RouteCache:
    """Reusable searches for :func:`route_segment` (take-off, transit and return legs).

    Holds the KD-tree of the roadmap's nodes and, per end point (rounded to 1 mm), its
    clear edges to the roadmap and one Dijkstra from it (distances and predecessors over
    the roadmap), for the last ``max_sources`` end points. A route a -> b searches from
    whichever end already has a Dijkstra, else from the end seen more often (ties: a),
    and joins the other end through its own clear edges: the route is the same as one
    search over the roadmap plus both ends. Mission legs share one end (the form-up point
    above the launch row), so a whole export runs a handful of searches.
    """

    def __init__(self, router: Router, *, max_sources: int = 64):
        from collections import Counter, OrderedDict

        self.router = router
        self.max_sources = int(max_sources)
        self.tree = cKDTree(router.nodes_m) if len(router.nodes_m) else None
        self._attach: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._search: OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._seen: Counter = Counter()
        self.searches = 0

    @staticmethod
    def key(p_m: np.ndarray) -> bytes:
        return np.round(np.asarray(p_m, dtype=np.float64).reshape(3), 3).tobytes()

    def attach(self, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roadmap nodes joined to ``p_m`` by a clear segment ((m,) int) and their F ((m,) float)."""
        k = self.key(p_m)
        if k not in self._attach:
            r = self.router
            p = np.asarray(p_m, dtype=np.float64).reshape(1, 3)
            kk = min(r.neighbours * 2, len(r.nodes_m))
            if kk == 0:
                self._attach[k] = (np.zeros(0, np.int64), np.zeros(0))
            else:
                _, nb = self.tree.query(p, k=kk)
                j = np.asarray(nb).reshape(-1)
                j = j[j < len(r.nodes_m)]
                ok = segments_clear(r.field, np.repeat(p, len(j), axis=0), r.nodes_m[j])
                j = j[ok]
                w = np.maximum(pair_cost(p, r.nodes_m[j], w1=r.w1, w2=r.w2), 1e-9)
                self._attach[k] = (j, w)
        return self._attach[k]

    def search(self, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dijkstra from ``p_m`` over the roadmap: distances ((k + 1,) float, index k is
        ``p_m`` itself) and predecessors ((k + 1,) int)."""
        key = self.key(p_m)
        if key in self._search:
            self._search.move_to_end(key)
            return self._search[key]
        r = self.router
        k = len(r.nodes_m)
        j, w = self.attach(p_m)
        extra = scipy.sparse.coo_matrix((np.concatenate([w, w]), (np.concatenate([np.full(len(j), k), j]),
                                                                  np.concatenate([j, np.full(len(j), k)]))),
                                        shape=(k + 1, k + 1)).tocsr()
        g = scipy.sparse.block_diag([r.graph, scipy.sparse.csr_matrix((1, 1))]).tocsr() + extra
        dist, pred = dijkstra(g, directed=False, indices=k, return_predecessors=True)
        self.searches += 1
        self._search[key] = (dist, pred)
        while len(self._search) > self.max_sources:
            self._search.popitem(last=False)
        return dist, pred

    def route(self, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
        """:func:`route_segment` with this cache."""
        return self.route_many(np.asarray(a_m, float).reshape(1, 3), np.asarray(b_m, float).reshape(1, 3))[0]

    def route_many(self, starts_m: np.ndarray, ends_m: np.ndarray) -> list[np.ndarray]:
        """:func:`route_segment` of each ``starts_m[i] -> ends_m[i]`` ((m, 3) float each):
        one clear test for all, one Dijkstra per source end point, and the routes
        string-pulled and smoothed together (:func:`_shortcut_many`, :func:`_smooth_many`)."""
        r = self.router
        f = r.field
        a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
        out = [np.zeros((0, 3)) for _ in range(len(a))]
        if len(a) == 0:
            return out
        ka, kb = [self.key(x) for x in a], [self.key(x) for x in b]
        for k in ka + kb:
            self._seen[k] += 1
        if len(r.nodes_m) == 0:
            return out
        clear = segments_clear(f, a, b)
        k_nodes = len(r.nodes_m)
        raw: list[tuple[int, bool, np.ndarray]] = []
        for i in np.flatnonzero(~clear).tolist():
            from_b = kb[i] in self._search and ka[i] not in self._search
            if ka[i] not in self._search and kb[i] not in self._search:
                from_b = self._seen[kb[i]] > self._seen[ka[i]]
            s, t = (b[i], a[i]) if from_b else (a[i], b[i])
            dist, pred = self.search(s)
            j, w = self.attach(t)
            if len(j) == 0:
                continue
            tot = dist[j] + w
            best = int(np.argmin(tot))
            if not np.isfinite(tot[best]):
                continue
            path = _path(pred, k_nodes, int(j[best]))
            if not path:
                continue
            raw.append((i, from_b, np.vstack([s, r.nodes_m[path[1:]], t])))
        if raw:
            sm = _smooth_many(f, _shortcut_many(f, [q for _, _, q in raw]), r.w1, r.w2)
            for (i, from_b, _), q in zip(raw, sm):
                q = q[1:-1]
                out[i] = (q[::-1] if from_b else q).copy()
        return out


def route_segment(router: Router, a_m: np.ndarray, b_m: np.ndarray, *,
                  cache: RouteCache | None = None) -> np.ndarray:
    """Intermediate points ((k, 3) float) of a clear route from ``a_m`` to ``b_m``.

    For legs that are not between viewpoints (take-off, transit to the first viewpoint,
    return). k = 0 if the straight segment is clear or if no route exists (check with
    :func:`segments_clear`). ``cache``: a :class:`RouteCache` of ``router`` reused
    between calls (one Dijkstra per distinct end point instead of one per call).
    """
    return (cache if cache is not None else RouteCache(router)).route(a_m, b_m)


def route_segments(router: Router, starts_m: np.ndarray, ends_m: np.ndarray, *,
                   cache: RouteCache | None = None) -> list[np.ndarray]:
    """:func:`route_segment` of each ``starts_m[i] -> ends_m[i]`` ((m, 3) float each),
    searching once from each shared end point. Returns m arrays (k_i, 3)."""
    a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
    if len(a) != len(b):
        raise PlannerError(f"{len(a)} starts for {len(b)} ends")
    return (cache if cache is not None else RouteCache(router)).route_many(a, b)


def flown_path(points_m: np.ndarray, detours: tuple[np.ndarray, ...] | list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The leader's path as flown: viewpoints with the detour points inserted.

    points_m : (n, 3) float in visiting order; detours : n - 1 arrays (k_i, 3).

    Returns
    -------
    path : (n + sum k_i, 3) float; is_viewpoint : (n + sum k_i,) bool (False for transit points).
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if len(detours) not in (0, max(len(p) - 1, 0)):
        raise PlannerError(f"{len(detours)} detours for {len(p)} points (need {max(len(p) - 1, 0)})")
    parts, flags = [], []
    for i in range(len(p)):
        parts.append(p[i:i + 1])
        flags.append(np.ones(1, bool))
        if i < len(detours) and len(detours[i]):
            d = np.asarray(detours[i], dtype=np.float64).reshape(-1, 3)
            parts.append(d)
            flags.append(np.zeros(len(d), bool))
    if not parts:
        return np.zeros((0, 3)), np.zeros(0, bool)
    return np.vstack(parts), np.concatenate(flags)


def blocked_matrix(field: DistanceField, points_m: np.ndarray) -> np.ndarray:
    """(n, n) bool: the straight leg between viewpoints i and j is blocked (symmetric)."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    i, j = np.triu_indices(n, 1)
    d = field_distance(field, p)
    ok = segments_clear(field, p[i], p[j], required_m=leg_required_m(field, d[i], d[j]))
    out = np.zeros((n, n), dtype=bool)
    out[i[~ok], j[~ok]] = True
    return out | out.T


def _shortcut_many(field: DistanceField, paths: list[np.ndarray]) -> list[np.ndarray]:
    """:func:`_shortcut` of many polylines at once (all paths advance together, one
    :func:`segments_clear` call per round): from each kept point, the farthest clear later
    point. paths : list of (L_i, 3) float. Returns the kept points of each path."""
    if not paths:
        return []
    lens = np.array([len(p) for p in paths], dtype=np.int64)
    start = np.cumsum(lens) - lens
    pts = np.vstack(paths)
    d = field_distance(field, pts)
    cur = np.zeros(len(paths), dtype=np.int64)
    kept = [[0] for _ in paths]
    active = np.flatnonzero(lens > 1)
    while len(active):
        c = cur[active]
        cnt = lens[active] - 1 - c  # candidates: every later point
        owner = np.repeat(np.arange(len(active)), cnt)
        off = np.cumsum(cnt) - cnt
        j = c[owner] + 1 + (np.arange(len(owner)) - off[owner])
        ia = start[active][owner] + c[owner]
        ib = start[active][owner] + j
        ok = segments_clear(field, pts[ia], pts[ib], required_m=leg_required_m(field, d[ia], d[ib]))
        nxt = c + 1
        np.maximum.at(nxt, owner[ok], j[ok])
        cur[active] = nxt
        for k, v in zip(active.tolist(), nxt.tolist()):
            kept[k].append(v)
        active = active[nxt < lens[active] - 1]
    return [p[np.asarray(k)] for p, k in zip(paths, kept)]


def _smooth_many(field: DistanceField, polys: list[np.ndarray], w1: float, w2: float, *,
                 rounds: int = 6) -> list[np.ndarray]:
    """:func:`_smooth` (without ``floor_m``) of many polylines at once: the same moves in
    the same order within each polyline, one :func:`segments_clear` call per position and
    round for all of them."""
    if not polys:
        return []
    lens = np.array([len(q) for q in polys], dtype=np.int64)
    P, L = len(polys), int(lens.max())
    p = np.zeros((P, L, 3))
    for k, q in enumerate(polys):
        p[k, : len(q)] = q
    rows = np.arange(P)
    first = p[:, 0]
    last = p[rows, lens - 1]
    full = field.required_m
    end0 = np.minimum(field_distance(field, first) - 0.5 * field.voxel_m, full)
    end1 = np.minimum(field_distance(field, last) - 0.5 * field.voxel_m, full)
    lams = np.array([1.0, 0.5, 0.25, 0.125])
    nl = len(lams)
    done = lens < 3
    for _ in range(rounds):
        moved = np.zeros(P, dtype=bool)
        for i in range(1, L - 1):
            act = np.flatnonzero(~done & (lens > i + 1))
            if len(act) == 0:
                continue
            a, b, c = p[act, i - 1], p[act, i], p[act, i + 1]
            ac = c - a
            t = np.clip(np.einsum("ij,ij->i", b - a, ac) / np.maximum(np.einsum("ij,ij->i", ac, ac), 1e-12), 0.0, 1.0)
            target = a + t[:, None] * ac
            cand = b[:, None, :] + lams[None, :, None] * (target - b)[:, None, :]  # (m, nl, 3)
            base = pair_cost(a, b, w1=w1, w2=w2) + pair_cost(b, c, w1=w1, w2=w2)
            gain = base[:, None] - pair_cost(a[:, None], cand, w1=w1, w2=w2) - pair_cost(cand, c[:, None], w1=w1, w2=w2)
            good = np.flatnonzero((gain > 1e-6).any(axis=1))
            if len(good) == 0:
                continue
            req_a = np.where(i - 1 == 0, end0[act[good]], full)
            req_c = np.where(i + 1 == lens[act[good]] - 1, end1[act[good]], full)
            cg = cand[good].reshape(-1, 3)
            ag = np.repeat(a[good], nl, axis=0)
            cc = np.repeat(c[good], nl, axis=0)
            ok1 = segments_clear(field, ag, cg, required_m=np.repeat(req_a, nl))
            ok2 = segments_clear(field, cg, cc, required_m=np.repeat(req_c, nl))
            ok = (ok1 & ok2).reshape(-1, nl) & (gain[good] > 1e-6)
            hit = ok.any(axis=1)
            sel = good[hit]
            p[act[sel], i] = cand[sel, np.argmax(ok[hit], axis=1)]
            moved[act[sel]] = True
        done |= ~moved
        if done.all():
            break
    return [p[k, : lens[k]].copy() for k in range(P)]

#: Bytes of Dijkstra rows (float64 distances + int32 predecessors) held at once by
#: :func:`routed_costs`.
ROUTED_ROWS_BYTES = 256 * 2**20


@dataclass(frozen=True)
class RoutedCosts:
    """The solver's cost matrix of the legs as flown, and how it was estimated.

    cost_m : (n, n) float, symmetric, zero diagonal (see :func:`routed_costs`).
    blocked : (n, n) bool, the straight leg is blocked.
    refined : (n, n) bool, blocked pairs whose roadmap route was shortcut (string-pulled)
        as the flown legs are.
    unroutable : (n, n) bool, blocked pairs with no clear roadmap route (pockets): their
        entry is the search penalty ``penalty_factor * F + penalty_m``, not a cost.
    ratio : median (shortcut F / Dijkstra F) over the refined pairs, applied to the other
        blocked pairs (1.0 without refined pairs).
    penalty_factor, penalty_m : the penalty of unroutable pairs.
    """

    cost_m: np.ndarray
    blocked: np.ndarray
    refined: np.ndarray
    unroutable: np.ndarray
    ratio: float
    penalty_factor: float
    penalty_m: float

    def summary(self) -> dict[str, Any]:
        """JSON-able counts and parameters of the estimate."""
        up = np.triu(np.ones(self.blocked.shape, bool), 1)
        return {
            "blocked_pairs": int((self.blocked & up).sum()),
            "refined_pairs": int((self.refined & up).sum()),
            "unroutable_pairs": int((self.unroutable & up).sum()),
            "dijkstra_ratio": float(self.ratio),
            "unroutable_penalty": f"{self.penalty_factor:g} * F + {self.penalty_m:.1f}",
        }


def routed_costs(
    router: Router,
    *,
    blocked: np.ndarray | None = None,
    refine_k: int = 10,
    penalty_factor: float = 5.0,
    max_bytes: int = ROUTED_ROWS_BYTES,
) -> RoutedCosts:
    """The solver's estimate of F of every viewpoint pair's leg as flown.

    * clear straight leg: its F (exact, the leg is flown straight);
    * blocked leg, among each viewpoint's ``refine_k`` nearest blocked pairs (by F, the
      pairs a tour actually uses): Dijkstra's roadmap route, string-pulled
      (:func:`_shortcut_many`, the flown legs' first step; the flown legs are also
      smoothed, so this is a slight upper bound of their F);
    * other blocked legs: Dijkstra's F times the median shortcut/Dijkstra ratio of the
      refined pairs (never below the straight F);
    * no clear roadmap route (``unroutable``: a viewpoint in a pocket narrower than the
      clearance): ``penalty_factor * F + penalty_m`` with ``penalty_m`` the largest
      estimate of a flyable pair, so that a tour takes no more such legs than it must,
      and the shortest ones. A bounded search penalty, not a cost: such legs are flown
      relaxed or straight (:func:`route_legs`) and their F as flown is reported from the
      final polylines. (Turtle Tower, 5 seeds, J as flown: 4403 with this penalty, 4553
      with ``10 F + a typical leg``, 4420 with the former ``10 F + max F`` and Dijkstra
      estimates; 5 tight legs against 6 with the typical-leg penalty.)

    Dijkstra rows are computed in blocks of at most ``max_bytes``.
    """
    from planner.cost import cost_matrix

    p = router.nodes_m[: router.n_fixed]
    n = len(p)
    f = cost_matrix(p, w1=router.w1, w2=router.w2)
    if blocked is None:
        blocked = blocked_matrix(router.field, p)
    blocked = np.asarray(blocked, dtype=bool)
    est = f.copy()
    refined = np.zeros((n, n), dtype=bool)
    rows = np.flatnonzero(blocked.any(axis=1))
    sel = np.zeros((n, n), dtype=bool)
    if refine_k > 0 and len(rows):
        fb = np.where(blocked, f, np.inf)
        kk = min(int(refine_k), n)
        nb = np.argpartition(fb, kk - 1, axis=1)[:, :kk]
        ri = np.repeat(np.arange(n), kk)
        rj = nb.ravel()
        okp = np.isfinite(fb[ri, rj])
        sel[ri[okp], rj[okp]] = True
        sel |= sel.T
        sel = np.triu(sel, 1)
    per = max(1, int(max_bytes // (12 * max(len(router.nodes_m), 1))))
    paths: list[np.ndarray] = []
    pi: list[int] = []
    pj: list[int] = []
    dij: list[float] = []
    for r0 in range(0, len(rows), per):
        rr = rows[r0 : r0 + per]
        dist, pred = dijkstra(router.graph, directed=False, indices=rr, return_predecessors=True)
        dv = dist[:, :n]
        est[rr] = np.where(blocked[rr], dv, f[rr])
        for t, i in enumerate(rr.tolist()):
            for j in np.flatnonzero(sel[i] & np.isfinite(dv[t])).tolist():
                path = _path(pred[t], i, j)
                if len(path) > 2:
                    paths.append(router.nodes_m[path])
                    pi.append(i)
                    pj.append(j)
                    dij.append(float(dv[t, j]))
        del dist, pred
    ratio = 1.0
    if paths:
        short = _smooth_many(router.field, _shortcut_many(router.field, paths), router.w1, router.w2)
        sc = np.array([_poly_cost(s, router.w1, router.w2) for s in short])
        d = np.array(dij)
        sc = np.minimum(sc, d)
        ii, jj = np.array(pi), np.array(pj)
        v = np.maximum(sc, f[ii, jj])
        est[ii, jj] = v
        est[jj, ii] = v
        refined[ii, jj] = refined[jj, ii] = True
        ratio = float(np.median(sc / np.maximum(d, 1e-12)))
    other = blocked & ~refined & np.isfinite(est)
    est[other] = np.maximum(f[other], est[other] * ratio)
    unroutable = blocked & ~np.isfinite(est)
    fin = est[np.isfinite(est)]
    penalty_m = float(fin.max()) if fin.size else 0.0
    est[unroutable] = penalty_factor * f[unroutable] + penalty_m
    est = 0.5 * (est + est.T)  # exactly symmetric (Dijkstra rows agree up to rounding)
    np.fill_diagonal(est, 0.0)
    return RoutedCosts(est, blocked, refined, unroutable, ratio, float(penalty_factor), penalty_m)


def routed_cost_matrix(router: Router, *, blocked: np.ndarray | None = None, **kw: Any) -> np.ndarray:
    """(n, n) float: :attr:`RoutedCosts.cost_m` of :func:`routed_costs` (the solver's
    estimate of F of each leg as flown; a bounded penalty for unroutable pairs)."""
    return routed_costs(router, blocked=blocked, **kw).cost_m


__all__ = [
    "ROUTING_MODES", "RoutingParams", "DistanceField", "Router", "formation_clearance_m", "build_field",
    "field_distance", "segments_clear", "build_router", "route_legs", "route_segment", "blocked_matrix",
    "routed_cost_matrix", "routed_costs", "RoutedCosts", "surface_samples", "segments_min_distance", "flown_path",
    "RouteCache", "route_segments",
]

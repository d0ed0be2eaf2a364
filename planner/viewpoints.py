"""Viewpoint generation (paper eqs. 5-9).

Steps (``mode: paper`` does 1-5, the default ``mode: full`` adds 6):

1. delta_w = w_f - w_o, delta_h = h_f - h_o (eq. 5), with w_o = ``overlap_w * w_f`` and
   h_o = ``overlap_h * h_f``.
2. Slice planes lambda_j (eq. 6, :func:`planner.slicing.slice_heights`).
3. Section points every ``section_spacing_m`` along each plane's cut (eq. 7), each with
   the horizontal part of its face's outward normal.
4. DBSCAN per slice on the xy of those points (``dbscan_eps_m``, ``dbscan_min_samples``):
   one cluster per block (two towers -> two clusters).
5. Offset every point by d along its normal (eq. 8), drop offsets that are inside the
   structure or closer than ``clearance_frac * d`` to any part of the surface (concave
   corners, nearby blocks), order each cluster along its contour and keep evenly
   spaced points at most delta_w apart (the paper's "down-sampling by delta_w").
   The look vector is minus the normal: horizontal, towards the wall.
6. Roofs: slicing never sees upward faces. Exposed upward faces (tilt below
   ``roof_max_tilt_deg``, nothing above them within d) are clustered (DBSCAN in 3D) and
   tiled with viewpoints d above them, looking straight down (0, 0, -1): tiles are
   ``footprint_h * (1 - overlap_h)`` along x (the formation's rows are stacked
   vertically, so along x one camera's footprint counts) and delta_w along y. A tile
   whose centre is too close to a taller part moves to its roof point nearest the
   centre that is clear at d above it.

Choices where the paper is vague: DBSCAN noise points are dropped; a structure lower
than h_f gets one slice at mid-height; clearance is measured against a dense set of
surface samples (error below the sample spacing, a few tens of centimetres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN

from planner.coverage import SegmentIndex, sample_surface
from planner.formation import Formation
from planner.slicing import section_samples, slice_heights
from planner.validation import check_choice, check_number

MODES = ("full", "paper")


@dataclass(frozen=True)
class ViewpointParams:
    """Overlaps between consecutive formation footprints (fractions), DBSCAN settings, mode.

    overlap_w, overlap_h : w_o / w_f and h_o / h_f of eq. 5 (0: footprints touch).
    mode : ``full`` (default; evenly spread slices up to max z - h_f/2 plus roof
        viewpoints) or ``paper`` (eq. 6 slices exactly, no roofs). Both keep the safety
        filter below; ``clearance_frac: 0`` turns its distance part off.
    dbscan_eps_m, dbscan_min_samples : DBSCAN of each slice's section points.
    section_spacing_m : spacing of the section points along the cut.
    clearance_frac : a viewpoint must be at least this times d from every surface.
    roof_max_tilt_deg : faces tilted less than this from horizontal count as roofs.
    """

    overlap_w: float = 0.0
    overlap_h: float = 0.0
    mode: str = "full"
    dbscan_eps_m: float = 5.0
    dbscan_min_samples: int = 4
    section_spacing_m: float = 1.0
    clearance_frac: float = 0.9
    roof_max_tilt_deg: float = 25.0

    def __post_init__(self) -> None:
        check_number("overlap_w", self.overlap_w, lo=0, hi=1, hi_open=True)
        check_number("overlap_h", self.overlap_h, lo=0, hi=1, hi_open=True)
        check_choice("mode", self.mode, MODES)
        check_number("dbscan_eps_m", self.dbscan_eps_m, lo=0, lo_open=True)
        check_number("dbscan_min_samples", self.dbscan_min_samples, lo=1, hi=1000, integer=True)
        check_number("section_spacing_m", self.section_spacing_m, lo=0.01, hi=100)
        check_number("clearance_frac", self.clearance_frac, lo=0, hi=1)
        check_number("roof_max_tilt_deg", self.roof_max_tilt_deg, lo=0, hi=89)


@dataclass(frozen=True)
class Viewpoints:
    """Viewpoints of the virtual leader, in the planning frame (metres, z up).

    positions_m : (n, 3) float, where the leader is.
    look : (n, 3) float, unit vector the cameras look along (towards the surface).
    layer : (n,) int, slice index from the bottom (roof layers come after the slices).
    cluster : (n,) int, DBSCAN cluster id within the layer (several blocks -> several ids).
    roof : (n,) bool, True for roof viewpoints (look straight down), or None.
    heights_m : (k,) float, the slicing planes used.
    """

    positions_m: "np.ndarray"
    look: "np.ndarray"
    layer: "np.ndarray"
    cluster: "np.ndarray"
    roof: "np.ndarray | None" = None
    heights_m: "np.ndarray | None" = None

    def __len__(self) -> int:
        return int(len(self.positions_m))


def contour_order(points: np.ndarray) -> np.ndarray:
    """Order points along their contour by a nearest-neighbour chain. points : (n, 2|3)."""
    n = len(points)
    if n <= 2:
        return np.arange(n)
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    # start at an extreme point (min x then min y) so that the chain begins at an end
    start = int(np.lexsort((points[:, 1], points[:, 0]))[0])
    order = [start]
    used = np.zeros(n, dtype=bool)
    used[start] = True
    cur = start
    for _ in range(n - 1):
        row = np.where(used, np.inf, d[cur])
        cur = int(np.argmin(row))
        used[cur] = True
        order.append(cur)
    return np.asarray(order)


def downsample_contour(points: np.ndarray, spacing_m: float, *, closed_tol_m: float) -> np.ndarray:
    """Indices of points evenly spaced (at most ``spacing_m`` apart) along the contour.

    points : (n, 3) float, one cluster's candidate viewpoints.
    """
    order = contour_order(points[:, :2])
    p = points[order]
    step = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    closing = float(np.linalg.norm(p[-1, :2] - p[0, :2]))
    if closing <= closed_tol_m:  # a closed loop
        perimeter = s[-1] + closing
        k = max(1, int(math.ceil(perimeter / spacing_m - 1e-9)))
        targets = np.arange(k) * perimeter / k
    else:  # an open chain: both ends kept
        k = max(1, int(math.ceil(s[-1] / spacing_m - 1e-9)))
        targets = np.linspace(0.0, s[-1], k + 1)
    idx = np.clip(np.searchsorted(s, targets), 0, len(s) - 1)
    prev = np.clip(idx - 1, 0, len(s) - 1)
    idx = np.where(np.abs(s[prev] - targets) < np.abs(s[idx] - targets), prev, idx)
    return np.unique(order[idx])


def _filter(cand: np.ndarray, tree: cKDTree, index: SegmentIndex, min_clear: float) -> np.ndarray:
    """Mask of candidates far enough from the surface and outside the structure."""
    if len(cand) == 0:
        return np.zeros(0, dtype=bool)
    dist, _ = tree.query(cand)
    ok = dist >= min_clear
    if ok.any():
        ok[np.nonzero(ok)[0][index.inside(cand[ok])]] = False
    return ok


def generate_viewpoints(
    mesh: Any,
    formation: Formation,
    distance_m: float,
    params: ViewpointParams,
    *,
    rng: np.random.Generator,
    index: SegmentIndex | None = None,
    slice_mesh: Any = None,
    clearance_samples: int | None = None,
) -> Viewpoints:
    """Viewpoints and look vectors for the virtual leader (see the module docstring).

    mesh : trimesh.Trimesh, cleaned, planning frame.
    formation : gives h_f, w_f and one camera's footprint.
    distance_m : the working distance d.
    rng : for the surface samples of the clearance test.
    index : ray caster over ``mesh`` (or a proxy of it); built if None.
    slice_mesh : mesh to slice (default ``mesh``).
    clearance_samples : surface samples for the clearance test (default: about one per
        square metre, between 20,000 and 400,000).
    """
    d = float(distance_m)
    delta_w = formation.w_f_m * (1.0 - params.overlap_w)
    delta_h = formation.h_f_m * (1.0 - params.overlap_h)
    sm = mesh if slice_mesh is None else slice_mesh
    if index is None:
        index = SegmentIndex(mesh.triangles)
    if clearance_samples is None:
        clearance_samples = int(np.clip(mesh.area, 20000, 400000))
    surf, _, _ = sample_surface(mesh, clearance_samples, rng)
    surf = np.concatenate([surf, mesh.vertices])
    tree = cKDTree(surf)
    min_clear = params.clearance_frac * d
    z_min, z_max = mesh.bounds[:, 2]
    heights = slice_heights(z_min, z_max, formation.h_f_m, delta_h, mode=params.mode)
    pos, look, layer, cluster, roof = [], [], [], [], []
    vertices, faces, normals = sm.vertices, sm.faces, sm.face_normals
    for j, z in enumerate(heights):
        pts, nrm = section_samples(vertices, faces, normals, float(z), params.section_spacing_m)
        if len(pts) == 0:
            continue
        labels = DBSCAN(eps=params.dbscan_eps_m, min_samples=params.dbscan_min_samples).fit_predict(pts[:, :2])
        for k in range(labels.max() + 1):
            sel = labels == k
            cand = pts[sel] + d * nrm[sel]
            ok = _filter(cand, tree, index, min_clear)
            if not ok.any():
                continue
            cand, cn = cand[ok], nrm[sel][ok]
            keep = downsample_contour(cand, delta_w, closed_tol_m=max(delta_w, 5 * params.section_spacing_m))
            pos.append(cand[keep])
            look.append(-cn[keep])
            layer.append(np.full(len(keep), j))
            cluster.append(np.full(len(keep), k))
            roof.append(np.zeros(len(keep), dtype=bool))
    n_layers = len(heights)
    if params.mode == "full":
        for i, (p, lk, cl) in enumerate(_roof_viewpoints(mesh, formation, d, params, tree, index, rng)):
            pos.append(p)
            look.append(lk)
            layer.append(np.full(len(p), n_layers + i))
            cluster.append(cl)
            roof.append(np.ones(len(p), dtype=bool))
    if not pos:
        empty = np.zeros((0, 3))
        return Viewpoints(empty, empty, np.zeros(0, int), np.zeros(0, int), np.zeros(0, bool), heights)
    return Viewpoints(
        positions_m=np.concatenate(pos),
        look=np.concatenate(look),
        layer=np.concatenate(layer).astype(np.int64),
        cluster=np.concatenate(cluster).astype(np.int64),
        roof=np.concatenate(roof),
        heights_m=heights,
    )


def _roof_viewpoints(mesh, formation: Formation, d: float, params: ViewpointParams,
                     tree: cKDTree, index: SegmentIndex, rng: np.random.Generator):
    """Yield (positions, looks, cluster ids) per roof level, lowest level first."""
    up = mesh.face_normals[:, 2] >= math.cos(math.radians(params.roof_max_tilt_deg))
    if not up.any():
        return
    area_up = float(mesh.area_faces[up].sum())
    s = params.section_spacing_m
    n = int(np.clip(area_up / (4 * s * s), 200, 50000))  # one per (2 s)^2
    sub = mesh.submesh([np.nonzero(up)[0]], append=True)
    pts, _, _ = sample_surface(sub, n, rng)
    # exposed: nothing above within d
    lift = pts + [0.0, 0.0, 1e-3]
    blocked = index.segment_hits(lift, lift + [0.0, 0.0, d])
    pts = pts[~blocked]
    if len(pts) == 0:
        return
    eps = max(params.dbscan_eps_m, 2.5 * s)
    labels = DBSCAN(eps=eps, min_samples=params.dbscan_min_samples).fit_predict(pts)
    groups = [labels == k for k in range(labels.max() + 1)]
    groups.sort(key=lambda g: float(pts[g, 2].mean()))
    tile_x = formation.footprint_h_m * (1.0 - params.overlap_h)
    tile_y = formation.w_f_m * (1.0 - params.overlap_w)
    min_clear = params.clearance_frac * d
    for ci, g in enumerate(groups):
        p = pts[g]
        lo = p[:, :2].min(axis=0)
        span = p[:, :2].max(axis=0) - lo
        nx = max(1, int(math.ceil(span[0] / tile_x - 1e-9)))
        ny = max(1, int(math.ceil(span[1] / tile_y - 1e-9)))
        # tiles centred on the roof's bounding box
        cx = np.floor((p[:, 0] - lo[0]) / max(span[0], 1e-9) * nx).clip(0, nx - 1)
        cy = np.floor((p[:, 1] - lo[1]) / max(span[1], 1e-9) * ny).clip(0, ny - 1)
        key = (cx * ny + cy).astype(np.int64)
        uk, inv = np.unique(key, return_inverse=True)
        inv = inv.ravel()
        cnt = np.bincount(inv)
        centre = np.column_stack([np.bincount(inv, p[:, c]) for c in range(2)]) / cnt[:, None]
        top = np.full(len(uk), -np.inf)
        np.maximum.at(top, inv, p[:, 2])
        cand = np.column_stack([centre, top + d])
        ok = _filter(cand, tree, index, min_clear)
        # a tile whose centre is too close to a taller part (a wall beside a lower roof):
        # take the roof point of that tile that is clear at d above it, nearest the centre
        for t in np.nonzero(~ok)[0]:
            mine = inv == t
            alt = p[mine] + [0.0, 0.0, d]
            good = _filter(alt, tree, index, min_clear)
            if good.any():
                alt = alt[good]
                best = int(np.argmin(np.linalg.norm(alt[:, :2] - centre[t], axis=1)))
                cand[t] = alt[best]
                ok[t] = True
        if not ok.any():
            continue
        cand = cand[ok]
        look = np.tile([0.0, 0.0, -1.0], (len(cand), 1))
        yield cand, look, np.full(len(cand), ci)

"""Viewpoint generation (paper eqs. 4-6).

Steps (``mode: paper`` does 1-5, the default ``mode: full`` adds 6 and 9):

1. delta_w = w_f - w_o, delta_h = h_f - h_o (eq. 4), with w_o = ``overlap_w * w_f`` and
   h_o = ``overlap_h * h_f``.
2. Slice planes lambda_j from min z + h_f/2 to max z - h_f/2 in steps of delta_h (the
   paper's text before eq. 5, :func:`planner.slicing.slice_heights`).
3. Section points every ``section_spacing_m`` along each plane's cut (C_j, eq. 5), each
   with the horizontal part of its face's outward normal.
4. DBSCAN per slice on the xy of those points (``dbscan_eps_m``, ``dbscan_min_samples``):
   one cluster per block (two towers -> two clusters).
5. Offset every point by d along its normal (P = C + d v, eq. 6), drop offsets that are
   inside the structure or closer than ``clearance_frac * d`` to any part of the surface
   (concave corners, nearby blocks), order each cluster along its contour and keep evenly
   spaced points at most delta_w apart (the paper's "down-sampling by delta_w").
   The look vector is minus the normal: horizontal, towards the wall.
6. Roofs and tilted faces (``mode: full``): exposed upward faces tiled with
   viewpoints d above them, looking straight down; faces tilted between a roof and a
   wall tiled in their own plane with viewpoints d along their normal, the formation
   tilted to them (:mod:`planner.roofs`).
7. Followers: every follower of a candidate, as flown, outside the structure and at
   least ``follower_clearance_m`` from it; failing candidates are pushed outward or
   dropped (:mod:`planner.viewpoint_clearance`, ``Viewpoints.follower_report``).
8. Minimum height: every drone at least ``min_drone_height_m`` above the model's base;
   lower viewpoints are lifted (:func:`planner.viewpoint_clearance.lift_to_floor`,
   ``Viewpoints.height_report``).
9. Top-up (``mode: full``): viewpoints where the coverage estimate finds reachable
   surface unseen, until ``target_coverage`` of it or ``topup_max_viewpoints``
   (:mod:`planner.topup`, ``Viewpoints.topup_report``).

Choices where the paper is vague: DBSCAN noise points are dropped; a structure lower
than h_f gets one slice at mid-height, whose section merges cuts at several heights
through the structure (:func:`planner.slicing.band_cut_heights`: a bridge deck above
the mid-height of its piers is still seen), flown at least ``min_drone_height_m`` high
(step 8); clearance is measured against a dense set of
surface samples (error below the sample spacing, a few tens of centimetres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN

from planner.coverage import CoverageParams, sample_surface
from planner.formation import Formation
from planner.occupancy import Occupancy, build_occupancy, cloud_points
from planner.raycast import SegmentIndex
from planner.roofs import roof_viewpoints, tilted_viewpoints
from planner.slicing import (
    band_cut_heights,
    band_section_samples,
    section_samples,
    slice_heights,
)
from planner.validation import check_choice, check_number
from planner.viewpoint_clearance import (
    FollowerCheck,
    filter_with_followers,
    lift_to_floor,
)

MODES = ("full", "paper")
#: Followers are held to ``follower_clearance_m`` plus this, measured exactly (m): the
#: legs leaving a viewpoint then have room before they reach the mission's margin.
FOLLOWER_EXACT_BUFFER_M = 0.5


@dataclass(frozen=True)
class ViewpointParams:
    """Overlaps between consecutive formation footprints (fractions), DBSCAN settings, mode.

    overlap_w, overlap_h : w_o / w_f and h_o / h_f of eq. 4 (0: footprints touch); also
        the overlaps of the roof tiles (delta_h along x, delta_w along y).
    mode : ``full`` (default; evenly spread slices up to max z - h_f/2 plus roof
        viewpoints) or ``paper`` (the paper's slice planes exactly, no roofs). Both keep
        the safety filter below; ``clearance_frac: 0`` turns its distance part off.
    dbscan_eps_m, dbscan_min_samples : DBSCAN of each slice's section points.
    section_spacing_m : spacing of the section points along the cut.
    clearance_frac : a viewpoint must be at least this times d from every surface.
    roof_max_tilt_deg : faces tilted less than this from horizontal count as roofs.
    tilted_max_tilt_deg : faces tilted between ``roof_max_tilt_deg`` and this from
        horizontal, facing up, get viewpoints along their normal (``mode: full``,
        :func:`planner.roofs.tilted_viewpoints`); steeper faces are walls, seen by the
        slices. Equal to ``roof_max_tilt_deg``: no tilted viewpoints.
    follower_clearance_m : every follower at its offset must be at least this far from
        the surface (step 7, :mod:`planner.viewpoint_clearance`; 0 turns the check off),
        plus 0.5 m (:data:`FOLLOWER_EXACT_BUFFER_M`), measured exactly near the threshold.
        The default is the mission's default safety margin.
    min_drone_height_m : every drone at every viewpoint at least this high above the
        model's base (step 8, :mod:`planner.viewpoint_clearance`; viewpoints are
        lifted). The default 3 m passes the mission's default ``min_alt_m`` of 2 m with a
        margin; 0 allows drones down to the base itself.
    target_coverage : the top-up (step 9) stops when this fraction of the reachable
        surface is seen (0: no top-up).
    topup_max_viewpoints : the most viewpoints the top-up adds.
    topup_samples : surface samples the top-up works on (its own, not the coverage
        report's).
    """

    overlap_w: float = 0.0
    overlap_h: float = 0.0
    mode: str = "full"
    dbscan_eps_m: float = 5.0
    dbscan_min_samples: int = 4
    section_spacing_m: float = 1.0
    clearance_frac: float = 0.9
    roof_max_tilt_deg: float = 25.0
    tilted_max_tilt_deg: float = 65.0
    follower_clearance_m: float = 5.0
    min_drone_height_m: float = 3.0
    target_coverage: float = 0.95
    topup_max_viewpoints: int = 200
    topup_samples: int = 10000

    def __post_init__(self) -> None:
        check_number("overlap_w", self.overlap_w, lo=0, hi=1, hi_open=True)
        check_number("overlap_h", self.overlap_h, lo=0, hi=1, hi_open=True)
        check_choice("mode", self.mode, MODES)
        check_number("dbscan_eps_m", self.dbscan_eps_m, lo=0, lo_open=True)
        check_number("dbscan_min_samples", self.dbscan_min_samples, lo=1, hi=1000, integer=True)
        check_number("section_spacing_m", self.section_spacing_m, lo=0.01, hi=100)
        check_number("clearance_frac", self.clearance_frac, lo=0, hi=1)
        check_number("roof_max_tilt_deg", self.roof_max_tilt_deg, lo=0, hi=89)
        check_number("tilted_max_tilt_deg", self.tilted_max_tilt_deg, lo=self.roof_max_tilt_deg, hi=89)
        check_number("follower_clearance_m", self.follower_clearance_m, lo=0, hi=1000)
        check_number("min_drone_height_m", self.min_drone_height_m, lo=0, hi=1000)
        check_number("target_coverage", self.target_coverage, lo=0, hi=1)
        check_number("topup_max_viewpoints", self.topup_max_viewpoints, lo=0, hi=5000, integer=True)
        check_number("topup_samples", self.topup_samples, lo=500, hi=500_000, integer=True)


@dataclass(frozen=True)
class Viewpoints:
    """Viewpoints of the virtual leader, in the planning frame (metres, z up).

    positions_m : (n, 3) float, where the leader is.
    look : (n, 3) float, unit vector the cameras look along (towards the surface).
    layer : (n,) int, slice index from the bottom (roof layers come after the slices,
        then the tilted-face groups, then the top-up).
    cluster : (n,) int, DBSCAN cluster id within the layer (several blocks -> several ids).
    roof : (n,) bool, True for roof and tilted-face viewpoints (tiles of a face, the
        formation tilted to it), or None.
    heights_m : (k,) float, the slicing planes used.
    follower_report : JSON-able counts of the follower check (step 7):
        ``without_check`` (viewpoints the leader-only filter would give),
        ``without_check_failing`` (of those, how many have a follower too close),
        ``moved_outward`` (viewpoints kept farther out), ``roof_moved`` (roof tiles
        moved within the tile), ``dropped_candidates`` (section candidates removed), or
        None when the check is off.
    height_report : JSON-able figures of the minimum height (step 8):
        ``min_drone_height_m``, ``floor_z_m`` (the lowest z any drone may take),
        ``lifted`` (viewpoints lifted), ``max_lift_m``, ``cut_heights_m`` (the heights
        sectioned for a structure lower than h_f, else None).
    topup_report : the top-up's figures (step 9, :func:`planner.topup.topup_viewpoints`),
        or None (``mode: paper``, or no top-up).
    """

    positions_m: "np.ndarray"
    look: "np.ndarray"
    layer: "np.ndarray"
    cluster: "np.ndarray"
    roof: "np.ndarray | None" = None
    heights_m: "np.ndarray | None" = None
    follower_report: "dict | None" = None
    height_report: "dict | None" = None
    topup_report: "dict | None" = None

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


def viewpoint_occupancy(mesh: Any, formation: Formation, params: ViewpointParams) -> Occupancy:
    """The inside test of the viewpoint filters: the closed occupancy of ``mesh``
    (:func:`planner.occupancy.build_occupancy`) with a voxel of a quarter of the smaller
    clearance (the leader's ``clearance_frac * d`` or the followers'
    ``follower_clearance_m``), clipped to [0.25, 2] m and at most 8 million voxels."""
    d = float(formation.distance_m)
    need = [c for c in (params.clearance_frac * d, params.follower_clearance_m) if c > 0]
    voxel = float(np.clip(0.25 * min(need, default=d), 0.25, 2.0))
    return build_occupancy(mesh, voxel_m=voxel, max_voxels=8_000_000)


def generate_viewpoints(
    mesh: Any,
    formation: Formation,
    params: ViewpointParams,
    *,
    rng: np.random.Generator,
    index: SegmentIndex | None = None,
    slice_mesh: Any = None,
    clearance_samples: int | None = None,
    occupancy: Occupancy | None = None,
    coverage: CoverageParams | None = None,
    tolerance_m: float = 0.05,
    ceiling_z_m: float | None = None,
) -> Viewpoints:
    """Viewpoints and look vectors for the virtual leader (see the module docstring).

    mesh : trimesh.Trimesh, cleaned, planning frame.
    formation : gives h_f, w_f, the offsets and the working distance d
        (:attr:`planner.formation.Formation.distance_m`, its camera's: the d its
        footprints were computed for).
    rng : for the surface samples of the clearance test.
    index : ray caster over ``mesh`` (or a proxy of it); built if None.
    slice_mesh : mesh to slice (default ``mesh``).
    clearance_samples : surface samples for the clearance test (default: about one per
        square metre, between 20,000 and 400,000); a point cloud's raw points are added.
    occupancy : the inside test (:mod:`planner.occupancy`); built if None
        (:func:`viewpoint_occupancy`).
    coverage, tolerance_m : the camera test of the top-up (step 9; default
        :class:`planner.coverage.CoverageParams`) and the ray caster's tolerance.
    ceiling_z_m : the highest z a drone may fly at (the mission's ``max_alt_m`` above
        the launch point): tilted-face and top-up viewpoints keep every drone under it
        (the paper's slices and the roofs do not: a structure taller than the limit is
        refused by the mission's altitude check, with the viewpoint named).
    """
    ceiling = math.inf if ceiling_z_m is None else float(ceiling_z_m)
    d = float(formation.distance_m)
    delta_w = formation.w_f_m * (1.0 - params.overlap_w)
    delta_h = formation.h_f_m * (1.0 - params.overlap_h)
    sm = mesh if slice_mesh is None else slice_mesh
    if index is None:
        index = SegmentIndex(mesh.triangles)
    if clearance_samples is None:
        clearance_samples = int(np.clip(mesh.area, 20000, 400000))
    surf, _, _ = sample_surface(mesh, clearance_samples, rng)
    cloud = cloud_points(mesh)
    surf = np.concatenate([surf, mesh.vertices] + ([] if cloud is None else [cloud]))
    tree = cKDTree(surf)
    inside = viewpoint_occupancy(mesh, formation, params) if occupancy is None else occupancy
    min_clear = params.clearance_frac * d
    followers = None
    report = None
    if params.follower_clearance_m > 0 and formation.n_uav > 0:
        spacing = math.sqrt(float(mesh.area) / max(clearance_samples, 1))
        reach = float(np.linalg.norm(formation.offsets_m, axis=1).max())
        followers = FollowerCheck(formation, params.follower_clearance_m + 0.5 * spacing,
                                   need_inside=min_clear - 3.0 * spacing <= reach, mesh=mesh,
                                   exact_min_m=params.follower_clearance_m + FOLLOWER_EXACT_BUFFER_M,
                                   kd_error_m=2.0 * spacing)
        report = {"follower_clearance_m": params.follower_clearance_m, "threshold_m": round(followers.min_m, 3),
                  "without_check": 0, "without_check_failing": 0, "moved_outward": 0, "roof_moved": 0,
                  "dropped_candidates": 0}
    push_m = (0.1 * d, 0.2 * d)
    z_min, z_max = mesh.bounds[:, 2]
    heights = slice_heights(z_min, z_max, formation.h_f_m, delta_h, mode=params.mode)
    floor_z = float(z_min) + params.min_drone_height_m
    low_structure = float(z_max - z_min) <= formation.h_f_m + 1e-9
    cuts = band_cut_heights(z_min, z_max) if low_structure else None
    height_report = {"min_drone_height_m": params.min_drone_height_m, "floor_z_m": round(floor_z, 3),
                     "lifted": 0, "max_lift_m": 0.0,
                     "cut_heights_m": None if cuts is None else [round(float(c), 3) for c in cuts]}
    pos, look, layer, cluster, roof = [], [], [], [], []
    vertices, faces, normals = sm.vertices, sm.faces, sm.face_normals
    for j, z in enumerate(heights):
        if cuts is not None:
            pts, nrm = band_section_samples(vertices, faces, normals, cuts, float(z), params.section_spacing_m)
        else:
            pts, nrm = section_samples(vertices, faces, normals, float(z), params.section_spacing_m)
        if len(pts) == 0:
            continue
        labels = DBSCAN(eps=params.dbscan_eps_m, min_samples=params.dbscan_min_samples).fit_predict(pts[:, :2])
        for k in range(labels.max() + 1):
            sel = labels == k
            cand0, lift = lift_to_floor(pts[sel] + d * nrm[sel], -nrm[sel], formation, floor_z)
            closed_tol = max(delta_w, 5 * params.section_spacing_m)
            ok, cand, moved, lead_ok = filter_with_followers(
                cand0, nrm[sel], -nrm[sel], tree, inside, min_clear, followers, push_m)
            if report is not None and lead_ok.any():
                # what the leader-only filter would have kept, and how many of those fail
                base_c = cand0[lead_ok]
                base_keep = downsample_contour(base_c, delta_w, closed_tol_m=closed_tol)
                report["without_check"] += int(len(base_keep))
                report["without_check_failing"] += int((~followers.ok(
                    base_c[base_keep], -nrm[sel][lead_ok][base_keep], tree, inside)).sum())
                report["dropped_candidates"] += int((lead_ok & ~ok).sum())
            if not ok.any():
                continue
            cand, cn, moved, lift = cand[ok], nrm[sel][ok], moved[ok], lift[ok]
            keep = downsample_contour(cand, delta_w, closed_tol_m=closed_tol)
            height_report["lifted"] += int((lift[keep] > 1e-9).sum())
            height_report["max_lift_m"] = max(height_report["max_lift_m"], float(lift[keep].max(initial=0.0)))
            if report is not None:
                report["moved_outward"] += int(moved[keep].sum())
            pos.append(cand[keep])
            look.append(-cn[keep])
            layer.append(np.full(len(keep), j))
            cluster.append(np.full(len(keep), k))
            roof.append(np.zeros(len(keep), dtype=bool))
    n_layers = len(heights)
    if params.mode == "full":
        for i, (p, lk, cl) in enumerate(roof_viewpoints(mesh, formation, params, tree, index, rng,
                                                         followers=followers, push_m=push_m, report=report,
                                                         floor_z_m=floor_z, height_report=height_report,
                                                         inside=inside)):
            pos.append(p)
            look.append(lk)
            layer.append(np.full(len(p), n_layers + i))
            cluster.append(cl)
            roof.append(np.ones(len(p), dtype=bool))
        n_layers = max([n_layers] + [int(x.max()) + 1 for x in layer if len(x)])
        for i, (p, lk, cl) in enumerate(tilted_viewpoints(mesh, formation, params, tree, index, rng,
                                                           followers=followers, inside=inside, floor_z_m=floor_z,
                                                           height_report=height_report, ceiling_z_m=ceiling)):
            pos.append(p)
            look.append(lk)
            layer.append(np.full(len(p), n_layers + i))
            cluster.append(cl)
            roof.append(np.ones(len(p), dtype=bool))
    topup_report = None
    if params.mode == "full" and params.target_coverage > 0 and params.topup_max_viewpoints > 0:
        from planner.coverage import exposure_samples
        from planner.topup import topup_viewpoints

        cov = CoverageParams() if coverage is None else coverage
        smp = exposure_samples(mesh, params.topup_samples, rng, distance_m=d, index=index, inside=inside,
                               clearance_frac=params.clearance_frac, tree=tree,
                               tree_spacing_m=math.sqrt(float(mesh.area) / max(clearance_samples, 1)),
                               start_m=tolerance_m)
        base_p = np.concatenate(pos) if pos else np.zeros((0, 3))
        base_l = np.concatenate(look) if look else np.zeros((0, 3))
        top = topup_viewpoints(smp, base_p, base_l, formation, params, cov, index=index, tolerance_m=tolerance_m,
                               tree=tree, inside=inside, followers=followers, floor_z_m=floor_z, rng=rng,
                               ceiling_z_m=ceiling)
        topup_report = top.report
        if len(top.positions_m):
            n_layers = max([n_layers] + [int(x.max()) + 1 for x in layer if len(x)])
            pos.append(top.positions_m)
            look.append(top.look)
            layer.append(np.full(len(top.positions_m), n_layers))
            cluster.append(np.zeros(len(top.positions_m), dtype=np.int64))
            roof.append(np.zeros(len(top.positions_m), dtype=bool))
    if not pos:
        empty = np.zeros((0, 3))
        return Viewpoints(empty, empty, np.zeros(0, int), np.zeros(0, int), np.zeros(0, bool), heights, report,
                          height_report, topup_report)
    return Viewpoints(
        positions_m=np.concatenate(pos),
        look=np.concatenate(look),
        layer=np.concatenate(layer).astype(np.int64),
        cluster=np.concatenate(cluster).astype(np.int64),
        roof=np.concatenate(roof),
        heights_m=heights,
        follower_report=report,
        height_report=height_report,
        topup_report=topup_report,
    )

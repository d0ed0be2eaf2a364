"""Roof viewpoints (:mod:`planner.viewpoints`, step 6; ``mode: full`` only).

Roofs: slicing never sees upward faces. Exposed upward faces (tilt below
``roof_max_tilt_deg``, nothing above them within d) are clustered (DBSCAN in 3D) and
tiled with viewpoints d above them, looking straight down (0, 0, -1): tiles are
delta_h along x and delta_w along y, the footprint of the formation actually flown
over a roof (:func:`planner.formation.formation_frames`, tilted: the formation lies
flat at d with its heading snapped to 0 or pi, so its vertical axis, h_f, lies along
x and its width, w_f, along y). A tile whose centre is too close to a taller part
moves to its roof point nearest the centre that is clear at d above it.

With follower checks (step 7, :mod:`planner.viewpoint_clearance`) a tile whose followers
are too close moves to another clear point of the tile, or up by 10 % / 20 % of d; every
candidate is first lifted so that no drone is below the minimum height (step 8).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN

from planner.coverage import sample_surface
from planner.formation import Formation
from planner.raycast import SegmentIndex
from planner.viewpoint_clearance import FollowerCheck, InsideTest, leader_clear, lift_to_floor

if TYPE_CHECKING:
    from planner.viewpoints import ViewpointParams


def roof_viewpoints(mesh, formation: Formation, params: ViewpointParams,
                     tree: cKDTree, index: SegmentIndex, rng: np.random.Generator, *,
                     followers: "FollowerCheck | None" = None, push_m: tuple[float, ...] = (),
                     report: dict | None = None, floor_z_m: float = -math.inf,
                     height_report: dict | None = None, inside: "InsideTest | None" = None):
    """Yield (positions, looks, cluster ids) per roof level, lowest level first.

    With ``followers``, a tile also needs every follower clear (step 7);
    ``report`` gets the roof counts. Every candidate is first lifted so that no drone is
    below ``floor_z_m`` (step 8; ``height_report`` counts them). ``index`` casts the
    exposure rays; ``inside`` (default ``index``) tells candidates inside the structure.
    """
    inside = index if inside is None else inside
    d = float(formation.distance_m)
    down = np.array([0.0, 0.0, -1.0])
    up = np.array([0.0, 0.0, 1.0])

    def lifted(c: np.ndarray) -> np.ndarray:
        return lift_to_floor(c, np.tile(down, (len(c), 1)), formation, floor_z_m)[0]

    def check(c: np.ndarray) -> np.ndarray:
        ok = leader_clear(c, tree, inside, min_clear)
        if followers is not None and ok.any():
            i = np.flatnonzero(ok)
            ok[i] = followers.ok(c[i], np.tile(down, (len(i), 1)), tree, inside)
        return ok

    upf = mesh.face_normals[:, 2] >= math.cos(math.radians(params.roof_max_tilt_deg))
    if not upf.any():
        return
    area_up = float(mesh.area_faces[upf].sum())
    s = params.section_spacing_m
    n = int(np.clip(area_up / (4 * s * s), 200, 50000))  # one per (2 s)^2
    sub = mesh.submesh([np.nonzero(upf)[0]], append=True)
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
    # the flown roof formation (planner.formation.formation_frames, tilted: flat at d,
    # heading 0 or pi) has its vertical axis (h_f) along x and its width (w_f) along y
    tile_x = formation.h_f_m * (1.0 - params.overlap_h)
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
        # each tile's viewpoint above the middle of its points' bounding box: a tile no
        # larger than the flown footprint is then covered whatever its points' shape
        t_lo = np.full((len(uk), 2), np.inf)
        t_hi = np.full((len(uk), 2), -np.inf)
        np.minimum.at(t_lo, inv, p[:, :2])
        np.maximum.at(t_hi, inv, p[:, :2])
        centre = 0.5 * (t_lo + t_hi)
        top = np.full(len(uk), -np.inf)
        np.maximum.at(top, inv, p[:, 2])
        cand, tile_lift = lift_to_floor(np.column_stack([centre, top + d]), np.tile(down, (len(uk), 1)),
                                        formation, floor_z_m)
        ok = check(cand)
        lead_ok = leader_clear(cand, tree, inside, min_clear) if followers is not None else ok
        if report is not None:
            report["without_check"] += int(lead_ok.sum())
            report["without_check_failing"] += int((lead_ok & ~ok).sum())
        # a tile whose centre is too close to a taller part (a wall beside a lower roof),
        # or whose followers are: take the roof point of that tile that is clear at d
        # above it, nearest the centre; failing that (followers), a little higher
        for t in np.nonzero(~ok)[0]:
            mine = inv == t
            alt = lifted(p[mine] + [0.0, 0.0, d])
            good = check(alt)
            if good.any():
                alt = alt[good]
                best = int(np.argmin(np.linalg.norm(alt[:, :2] - centre[t], axis=1)))
                cand[t] = alt[best]
                ok[t] = True
                if report is not None and lead_ok[t]:
                    report["roof_moved"] += 1
                continue
            if followers is not None and lead_ok[t]:
                for push in push_m:
                    c2 = cand[t] + push * up
                    if check(c2[None])[0]:
                        cand[t] = c2
                        ok[t] = True
                        if report is not None:
                            report["moved_outward"] += 1
                        break
        if not ok.any():
            continue
        cand = cand[ok]
        if height_report is not None:  # tiles lifted by the floor (step 8)
            rise = tile_lift[ok]
            height_report["lifted"] += int((rise > 1e-9).sum())
            height_report["max_lift_m"] = max(height_report["max_lift_m"], float(rise.max(initial=0.0)))
        look = np.tile([0.0, 0.0, -1.0], (len(cand), 1))
        yield cand, look, np.full(len(cand), ci)

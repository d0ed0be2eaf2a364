"""Roof and tilted-face viewpoints (:mod:`planner.viewpoints`, step 6; ``mode: full`` only).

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

Tilted faces (:func:`tilted_viewpoints`): faces tilted between ``roof_max_tilt_deg`` and
``tilted_max_tilt_deg`` from horizontal (a solar panel, a pitched roof, a dam's face),
facing up, exposed along their normal (nothing within d), are grouped by direction
(normals within 30 degrees of azimuth and 15 degrees of tilt) and by place (DBSCAN in
3D); a group with at least a tenth of a tile's area of face (:data:`MIN_GROUP_FRAC`;
smaller facets are the top-up's) is tiled in its own plane with viewpoints d along its mean normal,
looking along minus the normal: the formation is tilted to the face
(:func:`planner.formation.formation_frames`: heading the look's, its plane parallel to
the face), so its width w_f lies along the face's horizontal and h_f up its slope; the
tiles are delta_w x delta_h there. Every drone must keep ``follower_clearance_m`` and the
leader half of d (not ``clearance_frac * d``: over a field of parallel panels a
viewpoint d along one panel's normal is nearer the next row than d; the camera still
sees its own tile unoccluded, which is checked). A slice at the same height would see
such a face only at its edge, from the side.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN

from planner.coverage import sample_surface
from planner.formation import Formation, follower_positions, formation_frames
from planner.raycast import SegmentIndex
from planner.viewpoint_clearance import (
    FollowerCheck,
    InsideTest,
    leader_clear,
    lift_to_floor,
)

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


#: The leader of a tilted-face viewpoint keeps at least this fraction of d from every
#: surface (see the module docstring).
TILTED_LEADER_FRAC = 0.5
#: A group of tilted faces gets viewpoints only with at least this fraction of a tile's
#: area (delta_w x delta_h) of face: smaller facets are left to the coverage top-up,
#: which adds a viewpoint only where it sees enough.
MIN_GROUP_FRAC = 0.1
#: A tile of a group gets a viewpoint only if face fills this fraction of it (of the
#: part of the tile the group spans).
MIN_TILE_FRAC = 0.25


def tilted_viewpoints(mesh, formation: Formation, params: ViewpointParams, tree: cKDTree, index: SegmentIndex,
                      rng: np.random.Generator, *, followers: "FollowerCheck | None" = None,
                      inside: "InsideTest | None" = None, floor_z_m: float = -math.inf,
                      height_report: dict | None = None, ceiling_z_m: float = math.inf):
    """Yield (positions, looks, cluster ids) per group of tilted faces (see the module
    docstring), lowest group first; ``index`` casts the exposure and line-of-sight rays,
    ``inside`` (default ``index``) tells candidates inside the structure; no drone above
    ``ceiling_z_m`` (the mission's ``max_alt_m``)."""
    inside = index if inside is None else inside
    if params.tilted_max_tilt_deg <= params.roof_max_tilt_deg:
        return
    d = float(formation.distance_m)
    nz = mesh.face_normals[:, 2]
    sel = (nz < math.cos(math.radians(params.roof_max_tilt_deg))) & (
        nz > math.cos(math.radians(params.tilted_max_tilt_deg)))
    if not sel.any():
        return
    area = float(mesh.area_faces[sel].sum())
    s = params.section_spacing_m
    n = int(np.clip(area / (4 * s * s), 200, 50000))
    sub = mesh.submesh([np.nonzero(sel)[0]], append=True)
    pts, nrm, _ = sample_surface(sub, n, rng)
    start = pts + 1e-3 * nrm
    exposed = ~index.segment_hits(start, start + d * nrm)
    pts, nrm = pts[exposed], nrm[exposed]
    if len(pts) == 0:
        return
    az = np.floor((np.arctan2(nrm[:, 1], nrm[:, 0]) + math.pi) / (math.pi / 6)).astype(np.int64) % 12
    tilt = np.floor(np.arccos(np.clip(nrm[:, 2], -1, 1)) / (math.pi / 12)).astype(np.int64)
    tile_w = formation.w_f_m * (1.0 - params.overlap_w)
    tile_h = formation.h_f_m * (1.0 - params.overlap_h)
    min_clear = TILTED_LEADER_FRAC * d
    per_sample = area / n  # m2 of face per sample
    min_group = MIN_GROUP_FRAC * tile_w * tile_h / per_sample
    eps = max(params.dbscan_eps_m, 2.5 * s)
    groups = []
    for key in np.unique(np.column_stack([az, tilt]), axis=0):
        g = np.flatnonzero((az == key[0]) & (tilt == key[1]))
        if len(g) < params.dbscan_min_samples:
            continue
        labels = DBSCAN(eps=eps, min_samples=params.dbscan_min_samples).fit_predict(pts[g])
        groups += [g[labels == k] for k in range(labels.max() + 1) if (labels == k).sum() >= min_group]
    groups.sort(key=lambda g: float(pts[g, 2].mean()))
    for ci, g in enumerate(groups):
        nbar = nrm[g].mean(axis=0)
        nbar /= np.linalg.norm(nbar)
        look = -nbar
        frame = formation_frames(look[None, :]).frames[0]  # columns: look, left, up (tilted)
        left, upv = frame[:, 1], frame[:, 2]
        p = pts[g]
        uv = np.column_stack([p @ left, p @ upv])
        h = p @ nbar
        lo = uv.min(axis=0)
        span = uv.max(axis=0) - lo
        nu = max(1, int(math.ceil(span[0] / tile_w - 1e-9)))
        nv = max(1, int(math.ceil(span[1] / tile_h - 1e-9)))
        cu = np.floor((uv[:, 0] - lo[0]) / max(span[0], 1e-9) * nu).clip(0, nu - 1)
        cv = np.floor((uv[:, 1] - lo[1]) / max(span[1], 1e-9) * nv).clip(0, nv - 1)
        _, inv, counts = np.unique((cu * nv + cv).astype(np.int64), return_inverse=True, return_counts=True)
        inv = inv.ravel()
        # a tile with little face in it (for the part of the tile the group spans: a
        # panel 6 m up the slope fills a 34 m tile's width only) is left to the top-up
        clip_u = min(tile_w, max(float(span[0]), 1e-9))
        clip_v = min(tile_h, max(float(span[1]), 1e-9))
        big = counts >= MIN_TILE_FRAC * clip_u * clip_v / per_sample
        if not big.any():
            continue
        keep_pt = big[inv]
        p, uv, h = p[keep_pt], uv[keep_pt], h[keep_pt]
        _, inv = np.unique(inv[keep_pt], return_inverse=True)
        inv = inv.ravel()
        k = int(inv.max()) + 1
        t_lo = np.full((k, 2), np.inf)
        t_hi = np.full((k, 2), -np.inf)
        np.minimum.at(t_lo, inv, uv)
        np.maximum.at(t_hi, inv, uv)
        top = np.full(k, -np.inf)
        np.maximum.at(top, inv, h)
        centre = 0.5 * (t_lo + t_hi)
        cand = centre[:, :1] * left + centre[:, 1:] * upv + (top + d)[:, None] * nbar
        looks = np.tile(look, (k, 1))
        cand, lift = lift_to_floor(cand, looks, formation, floor_z_m)
        top = np.maximum(follower_positions(cand, looks, formation)[:, :, 2].max(axis=1), cand[:, 2])
        ok = leader_clear(cand, tree, inside, min_clear) & (top <= ceiling_z_m)
        if followers is not None and ok.any():
            i = np.flatnonzero(ok)
            ok[i] = followers.ok(cand[i], looks[i], tree, inside)
        # the camera must see its tile: the ray from the viewpoint to the tile's middle is free
        if ok.any():
            i = np.flatnonzero(ok)
            mid = np.array([p[inv == t][np.argmin(np.linalg.norm(uv[inv == t] - centre[t], axis=1))] for t in i])
            ok[i] = ~index.segment_hits(cand[i], mid + 1e-2 * nbar)
        if not ok.any():
            continue
        if height_report is not None:
            height_report["lifted"] += int((lift[ok] > 1e-9).sum())
            height_report["max_lift_m"] = max(height_report["max_lift_m"], float(lift[ok].max(initial=0.0)))
        yield cand[ok], looks[ok], np.full(int(ok.sum()), ci)

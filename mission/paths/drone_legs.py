"""Per-drone routes on inspection legs that pass closer than the margin to the structure.

The planner routes the *virtual leader* at the formation's clearance; in pockets
narrower than that clearance it leaves the leader's leg straight, and a follower's own
straight leg can then pass closer than ``mission.safety_margin_m``.
:func:`route_drone_legs` routes each such drone leg alone at the margin and gives the
other drones as many extra points along their own legs, so that "same index, same
moment" still holds for the synchronised speeds and the separation check. Then, with
the structure's exact distance (``surface``), every leg still closer than the margin is
split at its closest point pushed away from the structure
(:func:`mission.paths.leg_repair.repair_legs`): the field the roadmap runs on is only
good to 1.5 voxels, the exact distance decides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DroneLegRoutes:
    """Inspection sequence with per-drone routes on legs too close to the structure.

    points_m : (n_uav, s2, 3) float, the new sequence (inserted points included).
    source : (s2,) int, for each point the index of the original sequence point it
        comes from (inserted points: the leg's start), to carry yaw / pitch / slots.
    inserted : (s2,) bool, True for the inserted (no photo, transit) points.
    report : JSON-able summary (legs found, routed, left straight, points inserted).
    """

    points_m: np.ndarray
    source: np.ndarray
    inserted: np.ndarray
    report: dict


def _resample_polyline(poly: np.ndarray, fracs: np.ndarray) -> np.ndarray:
    """Points of ``poly`` ((m, 3) float) at arc-length fractions ``fracs`` ((k,) in (0, 1))."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 1e-12:
        return np.repeat(poly[:1], len(fracs), axis=0)
    t = np.asarray(fracs) * s[-1]
    return np.column_stack([np.interp(t, s, poly[:, k]) for k in range(3)])


def _pad_polyline(poly: np.ndarray, k: int) -> np.ndarray:
    """``poly`` ((m, 3) float) with midpoints added on its longest segments until it has
    ``k`` interior points (its own corners are kept, so the route stays clear)."""
    q = np.asarray(poly, dtype=np.float64)
    while len(q) - 2 < k:
        seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
        g = int(np.argmax(seg))
        q = np.vstack([q[: g + 1], 0.5 * (q[g] + q[g + 1]), q[g + 1 :]])
    return q


def _fracs(poly: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.cumsum(seg)
    return s[:-1] / max(s[-1], 1e-12)


def _pad_leg(a: np.ndarray, b: np.ndarray, routes: dict[int, np.ndarray]) -> np.ndarray:
    """(n_uav, k, 3) extra points of one leg ``a -> b`` ((n_uav, 3) each): each routed
    drone's route (padded to the longest), the others along their straight leg at the
    arc-length fractions of the longest route."""
    k = max(len(r) - 2 for r in routes.values())
    longest = max(routes.values(), key=lambda r: (len(r), float(np.linalg.norm(np.diff(r, axis=0), axis=1).sum())))
    fr = _fracs(longest)
    extra = np.empty((len(a), k, 3))
    for i in range(len(a)):
        if i in routes:
            extra[i] = _pad_polyline(routes[i], k)[1:-1]
        else:
            extra[i] = _resample_polyline(np.vstack([a[i], b[i]]), fr)
    return extra


def leg_separation(a: np.ndarray, extra: np.ndarray, b: np.ndarray) -> float:
    """Least distance between two drones flying the sub-legs ``a -> extra -> b``
    together (each sub-leg synchronised: drones start and arrive together, positions
    linear in the same parameter)."""
    path = np.concatenate([a[:, None], extra, b[:, None]], axis=1)  # (n, k + 2, 3)
    best = np.inf
    n = len(a)
    for i in range(n):
        for j in range(i + 1, n):
            d0 = path[i, :-1] - path[j, :-1]
            d1 = path[i, 1:] - path[j, 1:]
            dd = d1 - d0
            den = (dd * dd).sum(axis=1)
            u = np.clip(np.divide(-(d0 * dd).sum(axis=1), den, out=np.zeros_like(den), where=den > 1e-12), 0, 1)
            best = min(best, float(np.linalg.norm(d0 + u[:, None] * dd, axis=1).min()))
    return best


def route_drone_legs(points_m: np.ndarray, router, margin_m: float, *,
                     min_separation_m: float | None = None, passes: int = 2, surface=None,
                     step_m: float = 0.5, movable: np.ndarray | None = None) -> DroneLegRoutes:
    """Route each drone's leg that passes closer than ``margin_m`` around the structure.

    The planner routes the *leader* at the formation's clearance; in pockets narrower
    than that clearance (``routing.tight_legs``) legs stay straight and a follower's
    straight leg can pass closer than the mission margin. Here each drone's leg
    ``points_m[i, j] -> points_m[i, j + 1]`` is tested on the planner's distance field
    (least field distance < ``margin_m + field.tol_m``, the field's error bound) and
    routed with :func:`planner.routing.route_segment` on a second roadmap whose
    clearance is ``margin_m`` (same field, built once, only when a leg needs it). The
    other drones get the same number of extra points along their own leg (at the
    arc-length fractions of the longest route, so that indices stay aligned for the
    synchronised speeds and the separation check). A leg whose route is not found
    stays straight (the clearance check reports it).

    Parameters
    ----------
    points_m : (n_uav, s, 3) float
    router : planner.routing.Router or None (None: no roadmap routing, only the repair)
    margin_m : float
    min_separation_m : float or None
        A leg's routes are kept only if the drones stay this far apart on it (all the
        routes of the leg together, else a single one); None: not tested.
    surface : mission.paths.checks.SurfaceIndex or None
        The structure's exact distance for the final repair
        (:func:`mission.paths.leg_repair.repair_legs`, legs sampled every ``step_m``);
        None: no repair.
    movable : (s,) bool or None
        Points that carry no photo (the planner's detour points): the repair may move
        them; the points inserted here are movable too.

    Returns
    -------
    DroneLegRoutes
    """
    routes = _route_on_field(points_m, router, margin_m, min_separation_m=min_separation_m, passes=passes)
    if surface is None or routes.points_m.shape[1] < 2:
        return routes
    from mission.paths.leg_repair import repair_legs

    mov = routes.inserted.copy()
    if movable is not None:
        mov |= np.asarray(movable, dtype=bool)[routes.source]
    band = None if router is None else router.field.drone_z_range_m
    p, src, ins, rep = repair_legs(routes.points_m, surface, margin_m=margin_m, step_m=step_m,
                                   min_separation_m=min_separation_m, movable=mov, z_range_m=band)
    report = dict(routes.report)
    report["exact_repair"] = rep
    return DroneLegRoutes(p, routes.source[src], routes.inserted[src] | ins, report)


def _route_on_field(points_m: np.ndarray, router, margin_m: float, *, min_separation_m: float | None,
                    passes: int) -> DroneLegRoutes:
    """The roadmap part of :func:`route_drone_legs` (no repair)."""
    import dataclasses

    from planner.routing import (
        RouteCache,
        build_router,
        segments_clear,
        segments_min_distance,
    )

    p = np.asarray(points_m, dtype=np.float64)
    n_uav, s = p.shape[:2]
    if router is None:
        report = {"legs_close": 0, "drone_legs_close": 0, "drone_legs_routed": 0, "legs_routed": 0,
                  "points_inserted": 0, "clearance_m": float(margin_m), "rejected_for_separation": 0}
        return DroneLegRoutes(p, np.arange(s), np.zeros(s, bool), report)
    field = router.field
    thresh = float(margin_m) + float(field.tol_m)
    a = p[:, :-1].reshape(-1, 3)
    b = p[:, 1:].reshape(-1, 3)
    dmin = segments_min_distance(field, a, b).reshape(n_uav, s - 1) if s > 1 else np.zeros((n_uav, 0))
    bad = dmin < thresh
    report = {"legs_close": int(bad.any(axis=0).sum()), "drone_legs_close": int(bad.sum()),
              "drone_legs_routed": 0, "legs_routed": 0, "points_inserted": 0, "clearance_m": float(margin_m),
              "rejected_for_separation": 0}
    # one drone alone: the margin, and the single drone's band of heights
    f2 = dataclasses.replace(field, clearance_m=float(margin_m), z_range_m=field.drone_z_range_m)
    if bad.any():
        # legs that already keep the margin's required distance (relaxed near their ends,
        # :func:`planner.routing.leg_required_m`) have no route: skip the roadmap for them
        ii, jj = np.nonzero(bad)
        bad[ii, jj] = ~segments_clear(f2, p[ii, jj], p[ii, jj + 1])
    if not bad.any():
        return DroneLegRoutes(p, np.arange(s), np.zeros(s, bool), report)
    r2 = build_router(f2, np.zeros((0, 3)), w1=router.w1, w2=router.w2, neighbours=router.neighbours)
    cache = RouteCache(r2)
    src_all, ins_all = np.arange(s), np.zeros(s, bool)
    tried = np.zeros_like(bad)
    for _ in range(max(1, int(passes))):
        p, src, ins = _route_pass(p, bad, tried, dmin, cache, min_separation_m, report)
        src_all, ins_all = src_all[src], ins_all[src] | ins
        if not ins.any():
            break
        s = p.shape[1]
        dmin = segments_min_distance(field, p[:, :-1].reshape(-1, 3), p[:, 1:].reshape(-1, 3)).reshape(n_uav, s - 1)
        # a leg is tried once: inserted sub-legs are new, the others keep their mark
        tried = np.zeros((n_uav, s - 1), bool)
        old = ~ins[:-1] & ~ins[1:] & (np.diff(src) == 1)
        tried[:, old] = True
        bad = dmin < thresh
        ii, jj = np.nonzero(bad)
        bad[ii, jj] = ~segments_clear(f2, p[ii, jj], p[ii, jj + 1])
    return DroneLegRoutes(p, src_all, ins_all, report)


def _route_pass(p, bad, tried, dmin, cache, min_separation_m, report):
    """One pass of :func:`route_drone_legs` over the legs of ``p`` ((n_uav, s, 3) float)."""
    n_uav, s = p.shape[:2]
    cols: list[np.ndarray] = []
    src: list[int] = []
    ins: list[bool] = []
    for j in range(s):
        cols.append(p[:, j])
        src.append(j)
        ins.append(False)
        if j == s - 1 or not bad[:, j].any():
            continue
        routes = {}
        for i in np.flatnonzero(bad[:, j] & ~tried[:, j]).tolist():
            q = cache.route(p[i, j], p[i, j + 1])
            if len(q):
                routes[i] = np.vstack([p[i, j], q, p[i, j + 1]])
        extra = None
        # all routes together, else each one alone (closest leg first): keep the first
        # set whose synchronised legs keep the drones ``min_separation_m`` apart
        tries = [routes] + [{i: routes[i]} for i in sorted(routes, key=lambda i: dmin[i, j])] if len(routes) > 1 else [routes]
        for sel in tries:
            if not sel:
                continue
            cand = _pad_leg(p[:, j], p[:, j + 1], sel)
            if min_separation_m is None or leg_separation(p[:, j], cand, p[:, j + 1]) >= min_separation_m:
                extra = cand
                routes = sel
                break
            report["rejected_for_separation"] += 1
        if extra is None:
            continue
        k = extra.shape[1]
        for t in range(k):
            cols.append(extra[:, t])
            src.append(j)
            ins.append(True)
        report["drone_legs_routed"] += len(routes)
        report["legs_routed"] += 1
        report["points_inserted"] += k
    return np.stack(cols, axis=1), np.asarray(src), np.asarray(ins, dtype=bool)


__all__ = ["DroneLegRoutes", "leg_separation", "route_drone_legs"]

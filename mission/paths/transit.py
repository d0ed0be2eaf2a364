"""Take-off and return legs: transit layers, and routes around the structure.

The direct legs (:func:`transit_legs`): after NAV_TAKEOFF each drone climbs (or
descends) above its launch point to its own transit layer (:func:`transit_layers`),
flies level to above or below its first slot and moves vertically onto it; the return
is the mirror image from the last slot to above the launch point.

Around the structure (``mission.route_over``, the default): with the planner's router
(``PlanResult.router``, see :class:`TransitRouter`) the direct legs are kept when
every drone's leg is clear of the structure by ``safety_margin_m`` (checked on the
router's distance field); otherwise the approach (resp. the return) is flown *in
formation* around the structure::

    launch -> takeoff -> own layer above launch -> own layer above/below its form-up
    slot -> form-up slot F_i = s + o_i -> q_1 + o_i ... q_k + o_i -> first viewpoint

where ``s`` is the virtual leader above the launch points' centre at the first
viewpoint's height, ``q_1..q_k`` are the intermediate points of
:func:`planner.routing.route_segment` from ``s`` to the first viewpoint (the return is
the mirror image from the last viewpoint), and ``o_i`` is the drone's slot offset at
that viewpoint. Every drone gets the same k points, so "same index, same moment" holds;
on the routed part all drones fly the same translation of the leader's legs at the same
speed (the formation is rigid), so the separation is the formation's and, the router's
clearance being ``margin + max |o_i|``, every drone keeps the margin by convexity
(except near the viewpoint itself, where the router relaxes to the viewpoint's own
distance). The form-up is done above the launch points, away from the structure,
with the same layer rule as the direct transit (a vertical move onto the form-up slot,
so no drone descends under an overhang onto a viewpoint). A leg the router cannot
clear (a viewpoint in a pocket narrower than the clearance) is routed to the roadmap
node next to the viewpoint that keeps every drone's last leg farthest from the
structure, or keeps the direct legs if they stay farther; the clearance check reports
what remains.
Without a router (hand-made plans) ``route_over`` raises the level legs over the
structure (:class:`mission.paths.checks.ObstacleTops`), within ``max_alt_m``.

Altitudes: the transit layers stay within ``[min_alt_m, max_alt_m]`` above each drone's
launch point whenever the slots they join do (:func:`transit_layers`: a stack that
would rise above the ceiling is moved down under it, the drones then descend onto their
slots), and the planner's routes keep to the same band (its transit nodes,
:func:`planner.routing.roadmap.transit_nodes`). With the structure's exact distance
(``TransitRouter.surface``) the approach and the return are measured leg by leg and a
leg that still comes closer than the margin is split at its closest point, pushed away
from the structure (:func:`mission.paths.leg_repair.repair_legs`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def transit_layers(
    target_z_m: np.ndarray,
    launch_z_m: np.ndarray,
    params,
    *,
    clear_z_m: float | None = None,
) -> np.ndarray:
    """Each drone's altitude (planning-frame z) for its level transit or return leg.

    Drones fly level legs at distinct altitudes, ``transit_layer_spacing_m`` apart, and
    change height only on vertical legs (above their launch points, which are
    ``launch_spacing_m`` apart, or above/below their formation slots). All drones fly
    the same leg at the same time (synchronised speeds), so on a level leg they are
    separated vertically and on a vertical leg horizontally; two drones whose slots share
    a vertical line (the rows of a 2 x 2 formation) get layers in the order of their
    slots' heights, so they never pass each other on that line.

    ``target_z_m`` : (n_uav,) float, the height of each drone's first (or last) slot;
    ``launch_z_m`` : (n_uav,) float. The lowest layer is ``launch z + transit_alt_m``,
    or with ``transit_alt_m`` None the lowest target height. ``clear_z_m`` (the height
    that clears the structure under the level legs, from
    :class:`mission.paths.checks.ObstacleTops`) raises the layers over the structure when
    the highest layer stays within ``max_alt_m``; otherwise the direct legs are kept
    and the clearance check reports them.

    Altitude band: a stack whose highest layer would be above ``max_alt_m`` over its
    drone's launch point is moved down until it is not (the drones then descend onto
    their slots; the order of the layers, and so the rule above, is kept), but never
    below ``min_alt_m``; with too narrow a band the layers are squeezed between the two
    (never closer than ``min_separation_m``). So a 96 m tower whose highest viewpoint is
    at 115.5 m is approached and left under 120 m.
    """
    tz = np.asarray(target_z_m, dtype=np.float64)
    lz = np.asarray(launch_z_m, dtype=np.float64)
    spacing = params.transit_layer_spacing_m
    if spacing is None:
        spacing = params.min_separation_m + 2.0
    base = float(tz.min()) if params.transit_alt_m is None else float((lz + params.transit_alt_m).max())
    rank = np.argsort(np.argsort(tz, kind="stable"), kind="stable")
    n = len(tz)
    if clear_z_m is not None and math.isfinite(clear_z_m) and clear_z_m > base:
        if clear_z_m + (n - 1) * spacing - float(lz.min()) <= params.max_alt_m:
            base = float(clear_z_m)
    return _within_band(base + rank * spacing, lz, params, spacing)


def _within_band(layers: np.ndarray, launch_z_m: np.ndarray, params, spacing: float) -> np.ndarray:
    """``layers`` ((n,) float) moved into ``[launch z + min_alt_m, launch z + max_alt_m]``
    of every drone, their order kept (see :func:`transit_layers`)."""
    lz = np.asarray(launch_z_m, dtype=np.float64)
    ceiling = float((lz + params.max_alt_m).min())
    floor = float((lz + params.min_alt_m).max())
    out = np.asarray(layers, dtype=np.float64).copy()
    over = float(out.max()) - ceiling
    if over > 0:
        out -= over
    under = floor - float(out.min())
    if under > 0:
        out += under
        if float(out.max()) > ceiling and len(out) > 1:  # squeeze the stack into the band
            rank = np.argsort(np.argsort(out, kind="stable"), kind="stable")
            step = max((ceiling - floor) / (len(out) - 1), float(params.min_separation_m))
            step = min(step, spacing)
            out = floor + rank * step
    return out


class TransitRouter:
    """Clear-leg tests and routes for the take-off / return legs (planner's router).

    Parameters
    ----------
    router : planner.routing.Router
        ``PlanResult.router``: its distance field and roadmap (clearance sized for the
        whole formation).
    margin_m : float
        The mission's safety margin: a drone's direct leg is clear when its field
        distance stays >= ``margin_m + field.tol_m`` (the field's error bound).

    surface : mission.paths.checks.SurfaceIndex or None
        The structure's exact distance: the approach and return legs that still come
        closer than the margin are split away from it (:meth:`repair`); None: no repair.
    step_m : sample spacing of that measure along the legs.

    Results are cached: :func:`split_sorties` rebuilds the same take-off and return for
    many trial sorties.
    """

    def __init__(self, router: Any, margin_m: float, *, surface: Any = None, step_m: float = 0.5,
                 min_separation_m: float | None = None):
        self.router = router
        self.margin_m = float(margin_m)
        self.surface = surface
        self.step_m = float(step_m)
        self.min_separation_m = min_separation_m
        self._repaired: dict[bytes, np.ndarray] = {}
        self._clear: dict[bytes, bool] = {}
        self._route: dict[bytes, np.ndarray | None] = {}
        self.route_calls = 0
        self._cache = None  # planner.routing.RouteCache: one Dijkstra per distinct end point

    @property
    def cache(self):
        """The :class:`planner.routing.RouteCache` shared by every route of this mission."""
        if self._cache is None:
            from planner.routing import RouteCache

            self._cache = RouteCache(self.router)
        return self._cache

    @property
    def route_searches(self) -> int:
        """Dijkstra searches run so far (``route_calls`` is the number of routes asked for)."""
        return 0 if self._cache is None else self._cache.searches

    @staticmethod
    def _key(*arrays: np.ndarray) -> bytes:
        return b"".join(np.round(np.asarray(a, dtype=np.float64), 3).tobytes() for a in arrays)

    def legs_clear(self, path_m: np.ndarray) -> bool:
        """Do all legs of every drone's polyline ``path_m`` ((n_uav, p, 3)) keep the margin?"""
        from planner.routing import segments_clear

        p = np.asarray(path_m, dtype=np.float64)
        key = self._key(p)
        if key not in self._clear:
            a, b = p[:, :-1].reshape(-1, 3), p[:, 1:].reshape(-1, 3)
            f = self.router.field
            self._clear[key] = bool(segments_clear(f, a, b, required_m=self.margin_m + f.tol_m).all())
        return self._clear[key]

    def route(self, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray | None:
        """Intermediate points ((k, 3) float) of the leader's clear route a -> b; None if none.

        k = 0: the straight leader leg is clear (at the formation's clearance).
        """
        from planner.routing import segments_clear

        key = self._key(a_m, b_m)
        if key not in self._route:
            a = np.asarray(a_m, dtype=np.float64).reshape(1, 3)
            b = np.asarray(b_m, dtype=np.float64).reshape(1, 3)
            self.route_calls += 1
            pts = np.asarray(self.cache.route(a[0], b[0]), dtype=np.float64).reshape(-1, 3)
            if len(pts) == 0 and not segments_clear(self.router.field, a, b)[0]:
                self._route[key] = None  # blocked and no route
            else:
                self._route[key] = pts
        r = self._route[key]
        return None if r is None else r.copy()

    def prefetch(self, starts_m: np.ndarray, ends_m: np.ndarray) -> None:
        """Route every ``starts_m[i] -> ends_m[i]`` ((m, 3) float each) at once (batched:
        :meth:`planner.routing.RouteCache.route_many`) into the cache of :meth:`route`,
        both ways (a route reversed is the route back). Pairs already cached are skipped."""
        from planner.routing import segments_clear

        a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
        todo = [i for i in range(len(a)) if self._key(a[i], b[i]) not in self._route]
        if not todo:
            return
        a, b = a[todo], b[todo]
        pts = self.cache.route_many(a, b)
        clear = segments_clear(self.router.field, a, b)
        for i in range(len(a)):
            q = np.asarray(pts[i], dtype=np.float64).reshape(-1, 3)
            fwd = None if len(q) == 0 and not clear[i] else q
            self._route.setdefault(self._key(a[i], b[i]), fwd)
            self._route.setdefault(self._key(b[i], a[i]), None if fwd is None else fwd[::-1].copy())
        self.route_calls += len(a)

    def route_near(self, free_m: np.ndarray, vp_m: np.ndarray, offsets_m: np.ndarray | None = None, *,
                   candidates: int = 96, tries: int = 8) -> np.ndarray | None:
        """Points from ``free_m`` to a point c next to ``vp_m`` when no clear route reaches
        ``vp_m`` itself (a viewpoint in a pocket narrower than the clearance).

        Candidates c: the ``candidates`` roadmap nodes nearest to ``vp_m`` and points
        straight above it (0.5 to 4 clearances up: roof viewpoints are open above). The
        ``tries`` whose last legs ``c + o_i -> vp_m + o_i`` (``offsets_m`` (n_uav, 3),
        each drone's offset; none: the leader's only) keep the largest least field
        distance are routed from ``free_m``; the one whose whole polyline (every drone)
        stays farthest from the structure is returned (its points end on c, so only the
        last leg is relaxed). None if none is reachable.
        """
        from planner.routing import segments_min_distance

        o = np.zeros((1, 3)) if offsets_m is None else np.asarray(offsets_m, dtype=np.float64).reshape(-1, 3)
        key = self._key(free_m, vp_m, o, np.array([candidates, tries]))
        if key in self._route:
            r = self._route[key]
            return None if r is None else r.copy()
        nodes = self.router.nodes_m
        vp = np.asarray(vp_m, dtype=np.float64).reshape(3)
        free = np.asarray(free_m, dtype=np.float64).reshape(3)
        k = min(candidates, len(nodes))
        dist, idx = self.cache.tree.query(vp, k=k)
        idx = np.atleast_1d(idx)[np.atleast_1d(dist) > 1e-6]
        above = vp[None, :] + np.outer([0.5, 1.0, 1.5, 2.0, 3.0, 4.0], [0.0, 0.0, self.router.field.clearance_m])
        lo_z, hi_z = self.router.field.z_range_m  # the leader's band of heights
        above = above[(above[:, 2] >= lo_z) & (above[:, 2] <= hi_z)]
        c = np.vstack([nodes[idx], above])
        f = self.router.field
        a = (c[:, None, :] + o[None]).reshape(-1, 3)
        b = np.broadcast_to(vp[None, None, :] + o[None], (len(c), len(o), 3)).reshape(-1, 3)
        mins = segments_min_distance(f, a, b).reshape(len(c), len(o)).min(axis=1)
        out, best = None, -np.inf
        for j in np.argsort(-mins, kind="stable")[:tries]:
            q = self.route(free, c[j])
            if q is None:
                continue
            lead = np.vstack([free, q, c[j], vp])
            poly = lead[None, :, :] + o[:, None, :]
            m = float(segments_min_distance(f, poly[:, :-1].reshape(-1, 3), poly[:, 1:].reshape(-1, 3)).min())
            if m > best:
                out, best = np.vstack([q, c[j][None]]), m
        self._route[key] = out
        return None if out is None else out.copy()

    def repair(self, poly_m: np.ndarray) -> np.ndarray:
        """``poly_m`` ((n_uav, p, 3) float, every drone's polyline, ends fixed) with each
        leg closer than the margin split away from the structure
        (:func:`mission.paths.leg_repair.repair_legs`); unchanged without ``surface``."""
        p = np.asarray(poly_m, dtype=np.float64)
        if self.surface is None or p.shape[1] < 2:
            return p
        key = self._key(p)
        if key not in self._repaired:
            from mission.paths.leg_repair import repair_legs

            movable = np.ones(p.shape[1], dtype=bool)  # every transit point (the ends are kept)
            self._repaired[key] = repair_legs(p, self.surface, margin_m=self.margin_m, step_m=self.step_m,
                                              min_separation_m=self.min_separation_m, movable=movable,
                                              z_range_m=self.router.field.drone_z_range_m)[0]
        return self._repaired[key].copy()

    def min_distance(self, path_m: np.ndarray) -> float:
        """Least field distance along every drone's polyline ``path_m`` ((n_uav, p, 3))."""
        from planner.routing import segments_min_distance

        p = np.asarray(path_m, dtype=np.float64)
        return float(segments_min_distance(self.router.field, p[:, :-1].reshape(-1, 3), p[:, 1:].reshape(-1, 3)).min())


def formup_leader(launch_m: np.ndarray, lead_m: np.ndarray) -> np.ndarray:
    """The virtual leader's form-up (break-up) point: above the launch points' centre, at
    the height of the leader ``lead_m`` ((3,) float) at the first (last) viewpoint."""
    launch = np.asarray(launch_m, dtype=np.float64)
    return np.array([launch[:, 0].mean(), launch[:, 1].mean(), float(np.asarray(lead_m, dtype=np.float64)[2])])


def transit_legs(
    slot_m: np.ndarray,
    lead_m: np.ndarray,
    launch: np.ndarray,
    takeoff: np.ndarray,
    *,
    params,
    obstacles,
    transit: TransitRouter | None,
    inbound: bool,
) -> tuple[list[np.ndarray], bool, bool]:
    """The waypoints between take-off and the first slot (``inbound``) or between the
    last slot and the landing, each (n_uav, 3); see the module docstring.

    slot_m : (n_uav, 3) float, every drone's first (last) inspection waypoint.
    lead_m : (3,) float, the virtual leader there.
    launch, takeoff : (n_uav, 3) float, the launch points and the NAV_TAKEOFF points.
    params : MissionParams. obstacles : ObstacleTops or None (raise level legs over the
    structure, without a router). transit : TransitRouter or None (route around it).

    Returns ``(points, routed, unroutable)``: the legs' end points, each (n_uav, 3);
    whether they go around the structure; whether no clear route reached the slot.
    """
    pts, routed, bad = _transit_legs(slot_m, lead_m, launch, takeoff, params=params, obstacles=obstacles,
                                     transit=transit, inbound=inbound)
    if transit is None or transit.surface is None:
        return pts, routed, bad
    # the exact distance decides: split what still grazes the structure (ends fixed)
    poly = np.stack([takeoff, *pts, slot_m] if inbound else [slot_m, *pts], axis=1)
    fixed = transit.repair(poly)
    inner = fixed[:, 1:-1] if inbound else fixed[:, 1:]
    return [inner[:, k] for k in range(inner.shape[1])], routed, bad


def _transit_legs(slot_m, lead_m, launch, takeoff, *, params, obstacles, transit, inbound):
    """:func:`transit_legs` without the final repair."""
    lz = launch[:, 2]
    lxy = launch[:, :2]

    def direct(clear_z: float | None) -> list[np.ndarray]:
        layer = transit_layers(slot_m[:, 2], lz, params, clear_z_m=clear_z)
        a, b = np.column_stack([lxy, layer]), np.column_stack([slot_m[:, :2], layer])
        return [a, b] if inbound else [b, a]

    if transit is None:
        clear_z = None
        if obstacles is not None:
            a, b = (lxy, slot_m[:, :2]) if inbound else (slot_m[:, :2], lxy)
            clear_z = obstacles.clear_height(a, b, params.safety_margin_m)
        return direct(clear_z), False, False
    pts = direct(None)
    # every drone's polyline from take-off to its first slot (last slot to above launch)
    poly = np.stack([takeoff, *pts, slot_m] if inbound else [slot_m, *pts], axis=1)
    if transit.legs_clear(poly):
        return pts, False, False
    s = formup_leader(launch, lead_m)  # leader above the launch row
    o = slot_m - np.asarray(lead_m, dtype=np.float64)[None, :]  # each drone's slot offset
    form = s[None, :] + o  # form-up (break-up) slots above the launch row
    layer = transit_layers(form[:, 2], lz, params)
    a, b = np.column_stack([lxy, layer]), np.column_stack([form[:, :2], layer])

    def legs(q: np.ndarray) -> list[np.ndarray]:
        route = [qj[None, :] + o for qj in q]
        return [a, b, form, *route] if inbound else [*route, form, b, a]

    q = transit.route(s, lead_m) if inbound else transit.route(lead_m, s)
    if q is not None:
        return legs(q), True, False
    # no clear route reaches the viewpoint: route next to it, and keep whichever of that
    # and the direct legs stays farther from the structure (the check reports the rest)
    q = transit.route_near(s, lead_m, o)
    if q is None:
        return pts, False, True
    q = q if inbound else q[::-1]
    near = legs(q)
    p_near = np.stack([*near, slot_m] if inbound else [slot_m, *near], axis=1)
    if transit.min_distance(p_near) > transit.min_distance(poly):
        return near, True, True
    return pts, False, True


__all__ = ["TransitRouter", "formup_leader", "transit_layers", "transit_legs"]

"""Whole flights: take-off, transit, inspection, return and landing, split into sorties.

Every drone flies the same sequence of formation waypoints (the same index is the same
moment of the flight for all of them):

==========  =====================================================================
launch      index 0: the drone's own launch point on the ground (its home; not a
            mission item)
takeoff     NAV_TAKEOFF straight up to ``takeoff_alt_m``
transit     up (or down) above the launch point to the drone's own transit layer,
            then level to above/below its first slot (the next leg, vertical, ends on
            the first viewpoint); layers keep the drones apart, see transit_layers
inspect     the formation's viewpoints of this sortie, each with a photo
return      up or down from the last viewpoint to the drone's return layer, then
            level back to above the own launch point
land        NAV_LAND onto the own launch point
==========  =====================================================================

Transit around the structure (``mission.route_over``, the default)
-------------------------------------------------------------------
With the planner's router (``PlanResult.router``, see :class:`TransitRouter`) the
direct legs above are kept when every drone's leg is clear of the structure by
``safety_margin_m`` (checked on the router's distance field); otherwise the approach
(resp. the return) is flown *in formation* around the structure::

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

A mission longer than the battery allows (``VehicleProfile.sortie_budget_s``) is split
into consecutive sorties, greedily: each sortie takes as many viewpoints as fit with
its own take-off, transit, return and landing. All drones split at the same viewpoint
(the formation flies every sortie together).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.errors import CheckError
from mission.paths.sync import LegTiming, sync_from_profile

log = logging.getLogger(__name__)

#: Below this height ArduCopter's NAV_LAND descends at LAND_SPEED (LAND_ALT_LOW, 10 m).
LAND_ALT_LOW_M = 10.0


@dataclass(frozen=True)
class SortiePath:
    """One sortie of every drone.

    index : 1-based sortie number.
    start, stop : the part ``start:stop`` of the inspection sequence flown (viewpoints in
        visiting order with the planner's detour points between them).
    points_m : (n_uav, m, 3) float, each drone's path; index 0 is its launch point.
    kinds : (m,) str, 'launch', 'takeoff', 'transit', 'inspect', 'return', 'land'.
    order_pos : (m,) int, position in the visiting order of inspection waypoints, -1 else.
    seq_index : (m,) int, index in the inspection sequence (viewpoints and detours), -1 else.
    yaw_rad : (m,) float, vehicle heading (planning frame, CCW from +x).
    gimbal_pitch_deg : (m,) float, commanded gimbal pitch (0 = forward on transit).
    photo : (m,) bool.
    timing : LegTiming of the m - 1 legs (leg j ends at waypoint j + 1).
    hold_s : (n_uav, m) float, whole seconds to hover on arrival (sync + photo hold).
    wait_s : (n_uav, m) float, the part of ``hold_s`` that waits for the slowest drone.
    flight_time_s : (n_uav,) float; distance_m : (n_uav,) float (3D path length).
    routed_in, routed_out : the approach / return was flown in formation around the
        structure (see the module docstring).
    unroutable : 'in' and/or 'out' when the direct legs are blocked and no clear route
        reaches the viewpoint itself (a pocket): the formation then flies a route to the
        roadmap node next to it (:meth:`TransitRouter.route_near`) or the direct legs,
        whichever stays farther from the structure; the clearance check reports the rest.
    """

    index: int
    start: int
    stop: int
    points_m: np.ndarray
    kinds: tuple[str, ...]
    order_pos: np.ndarray
    seq_index: np.ndarray
    yaw_rad: np.ndarray
    gimbal_pitch_deg: np.ndarray
    photo: np.ndarray
    timing: LegTiming
    hold_s: np.ndarray
    wait_s: np.ndarray
    flight_time_s: np.ndarray
    distance_m: np.ndarray
    routed_in: bool = False
    routed_out: bool = False
    unroutable: tuple[str, ...] = ()

    @property
    def time_s(self) -> float:
        """The sortie's duration: its slowest drone's flight time."""
        return float(self.flight_time_s.max())


def land_time_s(height_m: np.ndarray, descent_rate_m_s: float, land_speed_m_s: float) -> np.ndarray:
    """NAV_LAND duration from ``height_m``: fast down to 10 m, then at the landing speed."""
    h = np.maximum(np.asarray(height_m, dtype=np.float64), 0.0)
    return np.maximum(h - LAND_ALT_LOW_M, 0.0) / descent_rate_m_s + np.minimum(h, LAND_ALT_LOW_M) / land_speed_m_s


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
    return base + rank * spacing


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

    Results are cached: :func:`split_sorties` rebuilds the same take-off and return for
    many trial sorties.
    """

    def __init__(self, router: Any, margin_m: float):
        self.router = router
        self.margin_m = float(margin_m)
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

    def min_distance(self, path_m: np.ndarray) -> float:
        """Least field distance along every drone's polyline ``path_m`` ((n_uav, p, 3))."""
        from planner.routing import segments_min_distance

        p = np.asarray(path_m, dtype=np.float64)
        return float(segments_min_distance(self.router.field, p[:, :-1].reshape(-1, 3), p[:, 1:].reshape(-1, 3)).min())


def build_sortie(
    inspect_m: np.ndarray,
    yaw_rad: np.ndarray,
    pitch_deg: np.ndarray,
    launch_m: np.ndarray,
    start: int,
    stop: int,
    params,
    profile,
    *,
    index: int = 1,
    obstacles=None,
    seq_vp: np.ndarray | None = None,
    transit: "TransitRouter | None" = None,
    leader_m: np.ndarray | None = None,
) -> SortiePath:
    """Assemble one sortie over the viewpoints ``start:stop``.

    Parameters
    ----------
    inspect_m : (n_uav, n, 3) float
        Every drone's inspection waypoints in visiting order.
    yaw_rad : (n,) float
        Formation heading at each viewpoint.
    pitch_deg : (n,) float
        Gimbal pitch at each viewpoint (already clamped to the gimbal's range).
    launch_m : (n_uav, 3) float
        Launch points.
    start, stop : int
        Viewpoints of this sortie (``0 <= start < stop <= n``).
    params : MissionParams
    profile : VehicleProfile
    index : int
        1-based sortie number.
    obstacles : mission.paths.checks.ObstacleTops or None
        If given, level transit/return legs that would cross the structure are raised
        over it (see :func:`transit_layers`).
    seq_vp : (n,) int or None
        Position in the visiting order of each element of the inspection sequence, -1
        for the planner's detour points between viewpoints (flown as 'transit'
        waypoints without a photo). None: every element is a viewpoint.
    transit : TransitRouter or None
        Route the take-off / return legs around the structure where the direct ones are
        blocked (see the module docstring); takes precedence over ``obstacles``.
    leader_m : (n, 3) float or None
        The virtual leader along the inspection sequence (the routed legs are the
        leader's plus each drone's offset); None: the mean of the drones' waypoints.

    Returns
    -------
    SortiePath
    """
    ins = np.asarray(inspect_m, dtype=np.float64)[:, start:stop]
    vp_all = np.arange(np.asarray(inspect_m).shape[1]) if seq_vp is None else np.asarray(seq_vp, dtype=np.int64)
    vp = vp_all[start:stop]
    launch = np.asarray(launch_m, dtype=np.float64)
    n_uav, k = ins.shape[0], ins.shape[1]
    if k == 0:
        raise ValueError("a sortie needs at least one viewpoint")
    lz = launch[:, 2]
    cols: list[np.ndarray] = []
    kinds: list[str] = []

    def add(points: np.ndarray, kind: str) -> None:
        cols.append(points)
        kinds.append(kind)

    add(launch, "launch")
    takeoff = np.column_stack([launch[:, :2], lz + params.takeoff_alt_m])
    add(takeoff, "takeoff")
    first, last = ins[:, 0], ins[:, -1]
    if leader_m is None:
        lead = np.asarray(inspect_m, dtype=np.float64).mean(axis=0)
    else:
        lead = np.asarray(leader_m, dtype=np.float64).reshape(-1, 3)
    lead_first, lead_last = lead[start], lead[stop - 1]
    legs_kw = dict(params=params, obstacles=obstacles, transit=transit)
    pts_in, routed_in, bad_in = _transit_legs(first, lead_first, launch, takeoff, inbound=True, **legs_kw)
    pts_out, routed_out, bad_out = _transit_legs(last, lead_last, launch, takeoff, inbound=False, **legs_kw)
    for q in pts_in:
        add(q, "transit")
    n_before = len(cols)
    for j in range(k):
        add(ins[:, j], "inspect" if vp[j] >= 0 else "transit")
    for q in pts_out:
        add(q, "return")
    add(launch, "land")
    pts = np.stack(cols, axis=1)
    m = pts.shape[1]

    yaw_v = np.asarray(yaw_rad, dtype=np.float64)[start:stop]
    pitch_v = np.asarray(pitch_deg, dtype=np.float64)[start:stop]
    yaw = np.empty(m)
    pitch = np.zeros(m)
    order_pos = np.full(m, -1, dtype=np.int64)
    photo = np.zeros(m, dtype=bool)
    yaw[:n_before] = yaw_v[0]
    yaw[n_before : n_before + k] = yaw_v
    yaw[n_before + k :] = yaw_v[-1]
    pitch[n_before : n_before + k] = pitch_v
    order_pos[n_before : n_before + k] = vp
    seq_index = np.full(m, -1, dtype=np.int64)
    seq_index[n_before : n_before + k] = np.arange(start, stop)
    photo[n_before : n_before + k] = vp >= 0

    timing = sync_from_profile(pts, profile)
    # the landing leg follows NAV_LAND's own profile, not the waypoint controller's
    h_land = pts[:, -2, 2] - pts[:, -1, 2]
    t_land = land_time_s(h_land, profile.descent_rate_m_s, profile.land_speed_m_s)
    leg_t = timing.leg_time_s.copy()
    arrival = timing.arrival_s.copy()
    arrival[:, -1] = t_land
    leg_t[-1] = t_land.max()
    spread = arrival.max(axis=0) - arrival.min(axis=0)
    timing = LegTiming(
        leg_time_s=leg_t,
        speed_m_s=timing.speed_m_s,
        arrival_s=arrival,
        spread_s=spread,
        unsynced_spread_s=timing.unsynced_spread_s,
        horiz_m=timing.horiz_m,
        dz_m=timing.dz_m,
    )
    hold = np.zeros((n_uav, m))
    # wait for the slowest drone on every leg but the landing (whole seconds: ArduPilot
    # stores NAV_WAYPOINT's hold time as an integer)
    wait = np.rint(leg_t[None, :-1] - arrival[:, :-1])
    hold[:, 1:-1] = np.maximum(wait, 0.0)
    hold[:, 1] = 0.0  # NAV_TAKEOFF has no hold time
    waits = hold.copy()
    hold[:, photo] += math.ceil(profile.hold_s)
    flight = arrival.sum(axis=1) + hold.sum(axis=1)
    dist = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1)
    return SortiePath(
        index=index,
        start=start,
        stop=stop,
        points_m=pts,
        kinds=tuple(kinds),
        order_pos=order_pos,
        seq_index=seq_index,
        yaw_rad=yaw,
        gimbal_pitch_deg=pitch,
        photo=photo,
        timing=timing,
        hold_s=hold,
        wait_s=waits,
        flight_time_s=flight,
        distance_m=dist,
        routed_in=routed_in,
        routed_out=routed_out,
        unroutable=tuple(w for w, bad in (("in", bad_in), ("out", bad_out)) if bad),
    )


def formup_leader(launch_m: np.ndarray, lead_m: np.ndarray) -> np.ndarray:
    """The virtual leader's form-up (break-up) point: above the launch points' centre, at
    the height of the leader ``lead_m`` ((3,) float) at the first (last) viewpoint."""
    launch = np.asarray(launch_m, dtype=np.float64)
    return np.array([launch[:, 0].mean(), launch[:, 1].mean(), float(np.asarray(lead_m, dtype=np.float64)[2])])


def _transit_legs(
    slot_m: np.ndarray,
    lead_m: np.ndarray,
    launch: np.ndarray,
    takeoff: np.ndarray,
    *,
    params,
    obstacles,
    transit: "TransitRouter | None",
    inbound: bool,
) -> tuple[list[np.ndarray], bool, bool]:
    """The waypoints between take-off and the first slot (``inbound``) or between the
    last slot and the landing, each (n_uav, 3); see the module docstring.

    slot_m : (n_uav, 3) float, every drone's first (last) inspection waypoint.
    lead_m : (3,) float, the virtual leader there.

    Returns ``(points, routed, unroutable)``.
    """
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


def _transit_min_m(transit: TransitRouter, s: SortiePath) -> dict[str, float]:
    """Least field distance of every drone along the unroutable approach ('in': take-off
    to the first viewpoint) and return ('out': last viewpoint to above the launch)."""
    k = np.array(s.kinds)
    ins = np.flatnonzero(k == "inspect")
    out = {}
    for leg in s.unroutable:
        part = slice(1, int(ins[0]) + 1) if leg == "in" else slice(int(ins[-1]), len(k) - 1)
        p = s.points_m[:, part]
        if p.shape[1] >= 2:
            out[leg] = transit.min_distance(p)
    return out


def split_sorties(
    inspect_m: np.ndarray,
    yaw_rad: np.ndarray,
    pitch_deg: np.ndarray,
    launch_m: np.ndarray,
    params,
    profile,
    *,
    obstacles=None,
    seq_vp: np.ndarray | None = None,
    transit: TransitRouter | None = None,
    leader_m: np.ndarray | None = None,
) -> tuple[list[SortiePath], dict]:
    """Split the inspection into sorties that each fit the battery budget.

    Parameters are those of :func:`build_sortie` without ``start``/``stop``. Sorties
    start and end on viewpoints; the detour points of a leg cut by a sortie break are
    not flown (that leg is replaced by a return home and a new take-off).

    Returns
    -------
    sorties : list of SortiePath
    report : dict
        The endurance check: budget, per-sortie times, number of sorties, pass/fail.

    Raises
    ------
    CheckError
        If a sortie with a single viewpoint already exceeds the budget and
        'endurance' is in ``params.fail_on``.
    """
    n = np.asarray(inspect_m).shape[1]
    vp_all = np.arange(n) if seq_vp is None else np.asarray(seq_vp, dtype=np.int64)
    is_vp = vp_all >= 0
    vp_idx = np.flatnonzero(is_vp)  # sorties start and end on viewpoints
    budget = profile.sortie_budget_s
    kw = dict(seq_vp=vp_all, leader_m=leader_m)
    if transit is not None:
        # the trial sorties below start and end on every viewpoint: route the leader's
        # approach / return of each at once (one batch instead of one search per trial)
        lead = (np.asarray(inspect_m, dtype=np.float64).mean(axis=0) if leader_m is None
                else np.asarray(leader_m, dtype=np.float64).reshape(-1, 3))
        launch = np.asarray(launch_m, dtype=np.float64)
        ends = lead[vp_idx]
        transit.prefetch(np.array([formup_leader(launch, e) for e in ends]).reshape(-1, 3), ends)
    whole = build_sortie(inspect_m, yaw_rad, pitch_deg, launch_m, int(vp_idx[0]), int(vp_idx[-1]) + 1, params, profile,
                         index=1, obstacles=obstacles, transit=transit, **kw)
    sorties: list[SortiePath] = []
    too_long: list[int] = []
    direct: list[int] = []
    if whole.time_s <= budget:
        sorties.append(whole)
    else:
        pos = 0  # index into vp_idx of the sortie's first viewpoint
        while pos < len(vp_idx):
            k = len(sorties) + 1
            obs, tr = obstacles, transit
            start = int(vp_idx[pos])
            best = build_sortie(inspect_m, yaw_rad, pitch_deg, launch_m, start, start + 1, params, profile, index=k,
                                obstacles=obs, transit=tr, **kw)
            if best.time_s > budget and (obs is not None or tr is not None):
                # flying over / around the structure does not fit the battery: fly the
                # direct transit (the clearance check reports it) rather than give up
                obs = tr = None
                best = build_sortie(inspect_m, yaw_rad, pitch_deg, launch_m, start, start + 1, params, profile, index=k, **kw)
                direct.append(k)
            if best.time_s > budget:
                too_long.append(best.index)
            last = pos
            while last + 1 < len(vp_idx):
                stop = int(vp_idx[last + 1]) + 1
                trial = build_sortie(inspect_m, yaw_rad, pitch_deg, launch_m, start, stop, params, profile, index=k,
                                     obstacles=obs, transit=tr, **kw)
                if trial.time_s > budget:
                    break
                best, last = trial, last + 1
            sorties.append(best)
            pos = last + 1
    report = {
        "budget_s": budget,
        "endurance_s": profile.endurance_s,
        "reserve_fraction": profile.reserve_fraction,
        "single_sortie_time_s": whole.time_s,
        "sorties": len(sorties),
        "sortie_time_s": [s.time_s for s in sorties],
        "flight_time_s_per_drone": [float(sum(s.flight_time_s[i] for s in sorties)) for i in range(whole.points_m.shape[0])],
        "direct_transit_sorties": direct,
        "pass": not too_long,
    }
    if transit is not None or obstacles is not None:
        report["transit"] = {
            "method": "formation route around the structure (planner router)" if transit is not None
            else "level legs raised over the structure (ObstacleTops)",
            "routed_approaches": [s.index for s in sorties if s.routed_in],
            "routed_returns": [s.index for s in sorties if s.routed_out],
            "unroutable": [{"sortie": s.index, "legs": list(s.unroutable),
                            **({} if transit is None else {"min_distance_m": _transit_min_m(transit, s)})}
                           for s in sorties if s.unroutable],
        }
        if transit is not None:
            report["transit"]["route_calls"] = transit.route_calls
            report["transit"]["route_searches"] = transit.route_searches
    if too_long:
        msg = (
            f"endurance: sortie {too_long[0]} with a single viewpoint needs "
            f"{max(sorties[i - 1].time_s for i in too_long):.0f} s, more than the budget "
            f"{budget:.0f} s (vehicle.endurance_s * (1 - reserve_fraction)); launch closer or "
            f"raise vehicle.endurance_s"
        )
        report["message"] = msg
        if "endurance" in params.fail_on:
            raise CheckError(msg)
    return sorties, report


__all__ = ["LAND_ALT_LOW_M", "SortiePath", "TransitRouter", "formup_leader", "land_time_s", "transit_layers", "build_sortie", "split_sorties"]

"""Whole flights: take-off, transit, inspection, return and landing, split into sorties.

Every drone flies the same sequence of formation waypoints (the same index is the same
moment of the flight for all of them):

==========  =====================================================================
launch      index 0: the drone's own launch point on the ground (its home; not a
            mission item)
takeoff     NAV_TAKEOFF straight up to ``takeoff_alt_m``
transit     up (or down) above the launch point to the drone's own transit layer,
            then level to above/below its first slot (the next leg, vertical, ends on
            the first viewpoint); layers keep the drones apart
            (:func:`mission.paths.transit.transit_layers`)
inspect     the formation's viewpoints of this sortie, each drone with a photo where its
            footprint holds structure (and a hold at every viewpoint)
return      up or down from the last viewpoint to the drone's return layer, then
            level back to above the own launch point
land        NAV_LAND onto the own launch point
==========  =====================================================================

The take-off and return legs (direct, or around the structure in formation) are
:mod:`mission.paths.transit`'s.

A mission longer than the battery allows (``VehicleProfile.sortie_budget_s``) is split
into consecutive sorties, greedily: each sortie takes as many viewpoints as fit with
its own take-off, transit, return and landing. All drones split at the same viewpoint
(the formation flies every sortie together).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from mission.errors import CheckError, MissionError
from mission.paths.separation import check_separation, hold_clearance
from mission.paths.settle import AimPlan, aim_plan
from mission.paths.sync import MIN_HORIZONTAL_SHARE, LegTiming, absorb_waits, sync_from_profile
from mission.paths.timeline import Schedule, common_departures, fleet_schedule
from mission.paths.transit import TransitRouter, formup_leader, transit_legs
from planner.formation import Camera

log = logging.getLogger(__name__)

#: Working distance of the ROI points when the caller gives none (the default camera's d).
DEFAULT_AIM_DISTANCE_M = Camera().distance_m
#: Below this height ArduCopter's NAV_LAND descends at LAND_SPEED (LAND_ALT_LOW, 10 m).
LAND_ALT_LOW_M = 10.0
#: Every drone stops this long (whole seconds, as ArduPilot stores a hold) at a waypoint
#: before a leg some drone flies (nearly) vertically (see :func:`build_sortie`).
SETTLE_HOLD_S = 1.0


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
    yaw_rad : (n_uav, m) float, each drone's vehicle heading (planning frame, CCW from +x).
    gimbal_pitch_deg : (n_uav, m) float, its commanded gimbal pitch (0 = forward on transit).
    photo : (n_uav, m) bool, it takes a photo there (a drone whose footprint holds no
        structure at a viewpoint flies its slot and holds, without a photo).
    gimbal_yaw_deg : (n_uav, m) float, its gimbal yaw relative to the nose, clockwise
        positive (0 without a gimbal yaw axis), or None: 0 everywhere.
    viewpoint : (m,) bool, the waypoint is a viewpoint (every drone holds there, photo or
        not, so the formation stays in step), or None: where any drone takes a photo.
    timing : LegTiming of the m - 1 legs (leg j ends at waypoint j + 1).
    hold_s : (n_uav, m) float, whole seconds to hover on arrival: the sync wait plus the
        hold every drone makes there (at a viewpoint the slowest drone's settle time plus
        ``VehicleProfile.hold_s``, :mod:`mission.paths.settle`; :data:`SETTLE_HOLD_S`
        before a leg some drone flies vertically).
    wait_s : (n_uav, m) float, the part of ``hold_s`` that waits for the slowest drone.
    flight_time_s : (n_uav,) float; distance_m : (n_uav,) float (3D path length).
    routed_in, routed_out : the approach / return was flown in formation around the
        structure (see the module docstring).
    unroutable : 'in' and/or 'out' when the direct legs are blocked and no clear route
        reaches the viewpoint itself (a pocket): the formation then flies a route to the
        roadmap node next to it (:meth:`TransitRouter.route_near`) or the direct legs,
        whichever stays farther from the structure; the clearance check reports the rest.
    schedule : the planned clock (:func:`mission.paths.timeline.fleet_schedule`, with the
        moved waits of :func:`place_waits`).
    hold_clearance_m : (n_uav, m) float, :func:`mission.paths.separation.hold_clearance`:
        a drone may be made to wait at waypoint w where it is at least the required
        separation (``hold_safe``).
    waits_moved : the sync waits :func:`place_waits` moved, one dict each.
    aim : how each camera is aimed at each waypoint and the settle times
        (:class:`mission.paths.settle.AimPlan`; None only for sorties built by hand).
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
    schedule: Schedule | None = None
    hold_clearance_m: np.ndarray | None = None
    waits_moved: tuple[dict, ...] = ()
    gimbal_yaw_deg: np.ndarray | None = None
    viewpoint: np.ndarray | None = None
    aim: AimPlan | None = None

    def __post_init__(self) -> None:
        u, m = self.points_m.shape[:2]
        for name in ("yaw_rad", "gimbal_pitch_deg", "photo", "gimbal_yaw_deg"):
            a = getattr(self, name)
            if a is None:
                a = np.zeros((u, m))
            a = np.asarray(a)
            if a.shape == (m,):  # one value for every drone
                a = np.broadcast_to(a, (u, m)).copy()
            if a.shape != (u, m):
                raise MissionError(f"SortiePath.{name}: expected shape {(u, m)} (drones, waypoints), got {a.shape}")
            object.__setattr__(self, name, a)
        if self.viewpoint is None:
            object.__setattr__(self, "viewpoint", np.asarray(self.photo, bool).any(axis=0))

    @property
    def time_s(self) -> float:
        """The sortie's duration: its slowest drone's flight time."""
        return float(self.flight_time_s.max())


def land_time_s(height_m: np.ndarray, descent_rate_m_s: float, land_speed_m_s: float) -> np.ndarray:
    """NAV_LAND duration from ``height_m``: fast down to 10 m, then at the landing speed."""
    h = np.maximum(np.asarray(height_m, dtype=np.float64), 0.0)
    return np.maximum(h - LAND_ALT_LOW_M, 0.0) / descent_rate_m_s + np.minimum(h, LAND_ALT_LOW_M) / land_speed_m_s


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
    transit: TransitRouter | None = None,
    leader_m: np.ndarray | None = None,
    gimbal_yaw_deg: np.ndarray | None = None,
    photo: np.ndarray | None = None,
    aim_distance_m: float | None = None,
) -> SortiePath:
    """Assemble one sortie over the viewpoints ``start:stop``.

    Parameters
    ----------
    inspect_m : (n_uav, n, 3) float
        Every drone's inspection waypoints in visiting order.
    yaw_rad : (n_uav, n) float (or (n,): the same for all)
        Each drone's vehicle heading at each point.
    pitch_deg : (n_uav, n) float (or (n,))
        Its gimbal pitch (already clamped to the gimbal's range).
    gimbal_yaw_deg : (n_uav, n) float or None
        Its gimbal yaw (clockwise from the nose); None: 0.
    photo : (n_uav, n) bool or None
        Whether it takes a photo at each point (only viewpoints can have one); None: at
        every viewpoint.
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
        over it (see :func:`mission.paths.transit.transit_layers`).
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
    aim_distance_m : float or None
        The camera's working distance d, where the ROI points lie
        (:func:`mission.paths.settle.roi_points`); None: the default camera's.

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
        raise MissionError("a sortie needs at least one viewpoint")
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
    pts_in, routed_in, bad_in = transit_legs(first, lead_first, launch, takeoff, inbound=True, **legs_kw)
    pts_out, routed_out, bad_out = transit_legs(last, lead_last, launch, takeoff, inbound=False, **legs_kw)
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

    n_all = np.asarray(inspect_m).shape[1]

    def per_drone(a, default) -> np.ndarray:
        a = np.full(n_all, default) if a is None else np.asarray(a)
        return np.broadcast_to(a, (n_uav, n_all))[:, start:stop] if a.ndim == 1 else a[:, start:stop]

    yaw_v = per_drone(yaw_rad, 0.0).astype(np.float64)
    pitch_v = per_drone(pitch_deg, 0.0).astype(np.float64)
    gyaw_v = per_drone(gimbal_yaw_deg, 0.0).astype(np.float64)
    photo_v = per_drone(photo, True).astype(bool)
    yaw = np.empty((n_uav, m))
    pitch = np.zeros((n_uav, m))
    gyaw = np.zeros((n_uav, m))
    order_pos = np.full(m, -1, dtype=np.int64)
    photo = np.zeros((n_uav, m), dtype=bool)
    ins_part = slice(n_before, n_before + k)
    yaw[:, :n_before] = yaw_v[:, :1]
    yaw[:, ins_part] = yaw_v
    yaw[:, n_before + k :] = yaw_v[:, -1:]
    pitch[:, ins_part] = pitch_v
    gyaw[:, ins_part] = gyaw_v
    order_pos[ins_part] = vp
    seq_index = np.full(m, -1, dtype=np.int64)
    seq_index[ins_part] = np.arange(start, stop)
    viewpoint = np.zeros(m, dtype=bool)
    viewpoint[ins_part] = vp >= 0
    photo[:, ins_part] = photo_v & (vp >= 0)[None, :]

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
    aim = aim_plan(pts, yaw, pitch, photo, kinds, timing, profile,
                   distance_m=DEFAULT_AIM_DISTANCE_M if aim_distance_m is None else aim_distance_m,
                   gimbal_yaw_deg=gyaw)
    # the hold every drone makes at a waypoint (the formation leaves together): at every
    # viewpoint (photo or not: the formation stays in step) the slowest camera's settle
    # time plus hold_s, in whole seconds. The settle is counted from the arrival, as if
    # no drone waited there (a sync wait also lets a camera settle: this is the upper
    # bound, since the waits depend on these holds through the clock)
    common_hold = np.where(viewpoint, np.ceil(aim.settle_s.max(axis=0) + profile.hold_s - 1e-9), 0.0)
    # stop before a leg that some drone flies (nearly) vertically: a waypoint passed
    # without a hold is left at the acceptance radius, still moving, sooner the faster
    # the drone came, and no speed command can make that up on a climb
    horiz_share = timing.horiz_m / np.maximum(np.hypot(timing.horiz_m, timing.dz_m), 1e-9)
    settle = np.zeros(m, dtype=bool)
    settle[2:-2] = (horiz_share[:, 2:-1] < MIN_HORIZONTAL_SHARE).any(axis=0) & ~viewpoint[2:-2]
    common_hold = np.where(settle, SETTLE_HOLD_S, common_hold)
    depart = common_departures(leg_t, common_hold)
    free = ~viewpoint & np.array([k not in ("launch", "takeoff", "land") for k in kinds])

    def clock(arrival: np.ndarray, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray, Schedule]:
        # wait for the slowest drone on every leg but the landing (whole seconds:
        # ArduPilot stores NAV_WAYPOINT's hold time as an integer)
        ready = depart[None, :-2] + shift[:, :-2] + arrival[:, :-1]
        wait = np.rint(depart[None, 1:-1] + shift[:, 1:-1] - common_hold[None, 1:-1] - ready)
        hold = np.zeros((n_uav, m))
        hold[:, 1:-1] = np.maximum(wait, 0.0)
        hold[:, 1] = 0.0  # NAV_TAKEOFF has no hold time
        waits = hold.copy()
        hold += common_hold[None, :]
        return hold, waits, fleet_schedule(leg_t, arrival, hold, common_hold, shift_s=shift)

    base_sep = check_separation(pts, min_separation_m=params.min_separation_m,
                                schedule=clock(timing.arrival_s, np.zeros((n_uav, m)))[2])["min_separation_m"]
    floor = min(params.min_separation_m, base_sep if base_sep is not None else params.min_separation_m)

    def keeps_separation(arrival: np.ndarray, shift: np.ndarray) -> bool:
        sep = check_separation(pts, min_separation_m=params.min_separation_m,
                               schedule=clock(arrival, shift)[2])["min_separation_m"]
        return sep is None or sep >= floor

    # a wait right after a leg no speed can shorten (a climb) is flown as a slower
    # neighbouring leg where one can be slowed: no rounded hold before a photo
    timing, shift = absorb_waits(pts, timing, depart, common_hold, free, min_speed_m_s=profile.min_speed_m_s,
                                 accel_m_s2=profile.accel_m_s2, climb_rate_m_s=profile.climb_rate_m_s,
                                 descent_rate_m_s=profile.descent_rate_m_s, accept=keeps_separation)
    arrival = timing.arrival_s
    hold, waits, schedule = clock(arrival, shift)
    clear = hold_clearance(pts)
    hold, waits, schedule, moved = place_waits(pts, hold, waits, schedule, clear,
                                               min_separation_m=params.min_separation_m, kinds=tuple(kinds))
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
        gimbal_yaw_deg=gyaw,
        viewpoint=viewpoint,
        timing=timing,
        hold_s=hold,
        wait_s=waits,
        flight_time_s=flight,
        distance_m=dist,
        routed_in=routed_in,
        routed_out=routed_out,
        unroutable=tuple(w for w, bad in (("in", bad_in), ("out", bad_out)) if bad),
        schedule=schedule,
        hold_clearance_m=clear,
        waits_moved=tuple(moved),
        aim=aim,
    )


def place_waits(
    points_m: np.ndarray,
    hold_s: np.ndarray,
    wait_s: np.ndarray,
    schedule: Schedule,
    hold_clearance_m: np.ndarray,
    *,
    min_separation_m: float,
    kinds: tuple[str, ...],
) -> tuple[np.ndarray, np.ndarray, Schedule, list[dict]]:
    """Move the sync waits off the waypoints where a waiting drone would stand in
    another's path.

    A drone that is early on a leg waits on arrival (:mod:`mission.paths.sync`). Where
    that waypoint is not hold-safe for it (``hold_clearance_m`` below
    ``min_separation_m``: another drone's nearby legs pass closer,
    :func:`mission.paths.separation.hold_clearance`) the wait is moved to the latest
    earlier waypoint that is hold-safe and can hold (not the take-off: NAV_TAKEOFF has
    no hold time): the drone then leaves that waypoint the wait later and arrives on
    time. A move is kept only if the separation on the new clock
    (:func:`mission.paths.separation.check_separation`) stays at least the required one
    (or, if the plan already missed it, no smaller). Waits stay whole seconds.

    Parameters
    ----------
    points_m : (n_uav, m, 3) float
    hold_s, wait_s : (n_uav, m) float
        Each drone's hold at each waypoint and the part of it that is a sync wait.
    schedule : Schedule
    hold_clearance_m : (n_uav, m) float
    min_separation_m : float
    kinds : (m,) str

    Returns
    -------
    hold_s, wait_s, schedule, moved : the new holds, waits and clock, and one dict per
        move (drone, from_waypoint, to_waypoint, wait_s).
    """
    hold = np.array(hold_s, dtype=np.float64)
    wait = np.array(wait_s, dtype=np.float64)
    sch = schedule
    n, m = hold.shape
    moved: list[dict] = []
    safe = np.asarray(hold_clearance_m) >= min_separation_m
    todo = [(i, w) for w in range(2, m - 1) for i in range(n) if wait[i, w] > 0 and not safe[i, w]]
    if not todo:
        return hold, wait, sch, moved
    base = check_separation(points_m, min_separation_m=min_separation_m, schedule=sch)["min_separation_m"]
    floor = min(min_separation_m, base if base is not None else min_separation_m)
    for i, w in todo:
        to = next((v for v in range(w - 1, 1, -1) if safe[i, v] and kinds[v] not in ("takeoff", "land")), None)
        if to is None:
            continue
        W = wait[i, w]
        depart, arrive = sch.depart_s.copy(), sch.arrive_s.copy()
        depart[i, to:w] += W
        arrive[i, to + 1:w + 1] += W
        trial = Schedule(depart, arrive)
        sep = check_separation(points_m, min_separation_m=min_separation_m, schedule=trial)["min_separation_m"]
        if sep is None or sep < floor:
            continue
        sch = trial
        hold[i, to] += W
        wait[i, to] += W
        hold[i, w] -= W
        wait[i, w] -= W
        moved.append({"drone": i + 1, "from_waypoint": int(w), "to_waypoint": int(to), "wait_s": float(W),
                      "from_kind": kinds[w], "to_kind": kinds[to]})
    if moved:
        log.info("sync waits: %d moved to hold-safe waypoints (%s)", len(moved),
                 ", ".join(f"uav{d['drone']} {d['wait_s']:g} s wp {d['from_waypoint']}->{d['to_waypoint']}"
                           for d in moved))
    return hold, wait, sch, moved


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
    gimbal_yaw_deg: np.ndarray | None = None,
    photo: np.ndarray | None = None,
    aim_distance_m: float | None = None,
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
    kw = dict(seq_vp=vp_all, leader_m=leader_m, gimbal_yaw_deg=gimbal_yaw_deg, photo=photo, aim_distance_m=aim_distance_m)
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


__all__ = ["LAND_ALT_LOW_M", "SortiePath", "build_sortie", "land_time_s", "place_waits", "split_sorties"]

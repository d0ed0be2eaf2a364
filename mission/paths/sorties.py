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
from mission.paths.settle import AimPlan, aim_plan
from mission.paths.sync import LegTiming, sync_from_profile
from mission.paths.transit import TransitRouter, formup_leader, transit_legs
from planner.formation import Camera

log = logging.getLogger(__name__)

#: Working distance of the ROI points when the caller gives none (the default camera's d).
DEFAULT_AIM_DISTANCE_M = Camera().distance_m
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
    yaw_rad : (n_uav, m) float, each drone's vehicle heading (planning frame, CCW from +x).
    gimbal_pitch_deg : (n_uav, m) float, its commanded gimbal pitch (0 = forward on transit).
    photo : (n_uav, m) bool, it takes a photo there (a drone whose footprint holds no
        structure at a viewpoint flies its slot and holds, without a photo).
    gimbal_yaw_deg : (n_uav, m) float, its gimbal yaw relative to the nose, clockwise
        positive (0 without a gimbal yaw axis), or None: 0 everywhere.
    viewpoint : (m,) bool, the waypoint is a viewpoint (every drone holds there, photo or
        not, so the formation stays in step), or None: where any drone takes a photo.
    timing : LegTiming of the m - 1 legs (leg j ends at waypoint j + 1).
    hold_s : (n_uav, m) float, whole seconds to hover on arrival (sync + photo hold: the
        slowest drone's settle time plus ``VehicleProfile.hold_s``, :mod:`mission.paths.settle`).
    wait_s : (n_uav, m) float, the part of ``hold_s`` that waits for the slowest drone.
    flight_time_s : (n_uav,) float; distance_m : (n_uav,) float (3D path length).
    routed_in, routed_out : the approach / return was flown in formation around the
        structure (see the module docstring).
    unroutable : 'in' and/or 'out' when the direct legs are blocked and no clear route
        reaches the viewpoint itself (a pocket): the formation then flies a route to the
        roadmap node next to it (:meth:`TransitRouter.route_near`) or the direct legs,
        whichever stays farther from the structure; the clearance check reports the rest.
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
    hold = np.zeros((n_uav, m))
    # wait for the slowest drone on every leg but the landing (whole seconds: ArduPilot
    # stores NAV_WAYPOINT's hold time as an integer)
    wait = np.rint(leg_t[None, :-1] - arrival[:, :-1])
    hold[:, 1:-1] = np.maximum(wait, 0.0)
    hold[:, 1] = 0.0  # NAV_TAKEOFF has no hold time
    waits = hold.copy()
    aim = aim_plan(pts, yaw, pitch, photo, kinds, timing, profile,
                   distance_m=DEFAULT_AIM_DISTANCE_M if aim_distance_m is None else aim_distance_m,
                   gimbal_yaw_deg=gyaw)
    # each drone's hold timer starts on its own arrival and its sync wait is part of it,
    # so a drone needs max(0, settle - wait) more; the formation leaves together, so every
    # drone holds, at every viewpoint (photo or not: the formation stays in step), the
    # largest of these, plus hold_s, in whole seconds
    extra = np.maximum(aim.settle_s - waits, 0.0).max(axis=0)
    hold[:, viewpoint] += np.ceil(extra[viewpoint] + profile.hold_s - 1e-9)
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
        aim=aim,
    )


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


__all__ = ["LAND_ALT_LOW_M", "SortiePath", "build_sortie", "land_time_s", "split_sorties"]

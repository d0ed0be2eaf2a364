"""The planned clock of a sortie: when every drone leaves and reaches every waypoint,
where it is in between, and how far along its own path a flown position is.

Schedule (:func:`fleet_schedule`). Times are seconds after the *mission start*: every
drone at its take-off altitude above its launch point (``fly-mission`` takes all of
them off and starts the missions together). The formation leaves waypoint w together
at ``depart_s[w]`` ("same index, same moment"):

    depart_s[1] = 0 (the take-off waypoint), and for w >= 2
    depart_s[w] = depart_s[w - 1] + leg_time_s[w - 1] + photo_hold_s[w]

(leg w - 1 -> w is given the slowest drone's time, :mod:`mission.paths.sync`; the
photo hold is the same for every drone). A drone's *target arrival* at w is its
departure less its own hold in the mission (``hold_s``: the sync wait, in whole seconds
as ArduPilot stores it, plus the photo hold), so that when the autopilot's hold runs
out the drone leaves on the fleet's time: ``arrive_s[i, w] = depart_s[i, w] -
hold_s[i, w]``. The rounding of the waits moves a target arrival by up to 0.5 s from
the drone's own leg time, which the in-flight fleet clock absorbs
(:mod:`mission.flight.fleet_clock`). The landing leg is not synchronised: each drone
reaches the ground after its own NAV_LAND time. The launch point (index 0) is left
``leg_time_s[0]`` before the start (the take-off climb).

A wait flown as a slower leg (:func:`mission.paths.sync.absorb_waits`) or moved to an
earlier waypoint (:func:`mission.paths.sorties.place_waits`) makes that drone leave a
waypoint without a photo at its own time: ``depart_s`` is per drone, ``(n_uav, m)``.

Motion model between the times (:func:`positions_at`): straight along the leg at
constant speed from the departure to the target arrival, standing still from the
arrival to the departure: the same piecewise-linear model as the exact separation
check (:func:`mission.paths.checks.check_separation`).

Progress along a leg (:func:`leg_time_fraction`): for the fleet clock, the share of
the leg's planned time at which a drone that is a share ``f`` of the leg's length along
it should be there: the rest-to-rest trapezoidal speed profile along the leg's 3D line
of the timing model (:mod:`mission.paths.sync`). :func:`along_path_m` projects flown positions onto a drone's
planned polyline, keeping to the order of the legs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission.errors import MissionError
from mission.paths.sync import HORIZ_EPS_M, line_speed_limits, trapezoid_time_s


@dataclass(frozen=True)
class Schedule:
    """Planned times of one sortie, seconds after the mission start.

    depart_s : (n_uav, m) float, when each drone leaves each waypoint.
    arrive_s : (n_uav, m) float, when it reaches it (``<= depart_s``).
    """

    depart_s: np.ndarray
    arrive_s: np.ndarray

    @property
    def duration_s(self) -> float:
        """The last drone's touchdown."""
        return float(self.arrive_s[:, -1].max())


def common_departures(leg_time_s: np.ndarray, photo_hold_s: np.ndarray) -> np.ndarray:
    """(m,) float: when the formation leaves each waypoint (module docstring); the
    launch ``leg_time_s[0]`` before the start, the landing point at the last drone's
    touchdown on the slowest landing."""
    leg_t = np.asarray(leg_time_s, dtype=np.float64)
    ph = np.asarray(photo_hold_s, dtype=np.float64)
    m = len(leg_t) + 1
    d = np.zeros(m)
    if m < 2:
        return d
    d[0] = -leg_t[0]
    for w in range(2, m - 1):
        d[w] = d[w - 1] + leg_t[w - 1] + ph[w]
    if m > 2:
        d[-1] = d[-2] + leg_t[-1]
    return d


def fleet_schedule(leg_time_s: np.ndarray, arrival_s: np.ndarray, hold_s: np.ndarray,
                   photo_hold_s: np.ndarray, *, shift_s: np.ndarray | None = None) -> Schedule:
    """The common schedule of a sortie (module docstring).

    Parameters
    ----------
    leg_time_s : (m-1,) float
        Time every drone is given per leg (leg j ends at waypoint j + 1; the last is the
        landing).
    arrival_s : (n_uav, m-1) float
        Each drone's own time for each leg (the landing leg's is its NAV_LAND time).
    hold_s : (n_uav, m) float
        Each drone's hold at each waypoint, as in its mission.
    photo_hold_s : (m,) float
        The part of the hold every drone has (the photo hold).
    shift_s : (n_uav, m) float or None
        When a drone leaves a waypoint less the formation's departure (a wait flown as
        a slower leg, :func:`mission.paths.sync.absorb_waits`).

    Returns
    -------
    Schedule
    """
    leg_t = np.asarray(leg_time_s, dtype=np.float64)
    arr = np.asarray(arrival_s, dtype=np.float64)
    hold = np.asarray(hold_s, dtype=np.float64)
    ph = np.asarray(photo_hold_s, dtype=np.float64)
    n, m = hold.shape
    if leg_t.shape != (m - 1,) or arr.shape != (n, m - 1) or ph.shape != (m,):
        raise MissionError(f"schedule: leg_time_s {leg_t.shape}, arrival_s {arr.shape}, photo_hold_s {ph.shape} "
                           f"do not fit hold_s {hold.shape}")
    if m < 2:
        z = np.zeros((n, m))
        return Schedule(z, z.copy())
    depart = np.broadcast_to(common_departures(leg_t, ph), (n, m)).copy()
    if shift_s is not None:
        depart[:, 2:-1] += np.asarray(shift_s, dtype=np.float64)[:, 2:-1]
    arrive = depart - hold
    arrive[:, 0] = depart[:, 0]
    arrive[:, 1] = depart[:, 1] = 0.0
    if m > 2:
        arrive[:, -1] = depart[:, -2] + arr[:, -1]
    depart[:, -1] = arrive[:, -1]
    return Schedule(depart, arrive)


def positions_at(points_m: np.ndarray, schedule: Schedule, t_s: np.ndarray) -> np.ndarray:
    """Every drone's planned position at the times ``t_s`` ((k,) float): (n_uav, k, 3).

    ``points_m`` : (n_uav, m, 3) float. Before the launch's departure a drone is on its
    launch point, after its last arrival on the ground (module docstring's motion model).
    """
    p = np.asarray(points_m, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    n = p.shape[0]
    out = np.empty((n, len(t), 3))
    for i in range(n):
        times, pts = knots(p[i], schedule.depart_s[i], schedule.arrive_s[i])
        for c in range(3):
            out[i, :, c] = np.interp(t, times, pts[:, c])
    return out


def knots(points_m: np.ndarray, depart_s: np.ndarray, arrive_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One drone's piecewise-linear trajectory: times (2m,) and positions (2m, 3), each
    waypoint at its arrival and at its departure (non-decreasing times)."""
    p = np.asarray(points_m, dtype=np.float64)
    times = np.column_stack([arrive_s, depart_s]).reshape(-1)
    pts = np.repeat(p, 2, axis=0)
    return np.maximum.accumulate(times), pts


def leg_time_fraction(frac: np.ndarray, horiz_m: np.ndarray, dz_m: np.ndarray, speed_m_s: np.ndarray, *,
                      accel_m_s2: float, climb_rate_m_s: float, descent_rate_m_s: float) -> np.ndarray:
    """Share of a rest-to-rest leg's flying time at which the drone is a share ``frac``
    of the leg's length along it (arrays, broadcast; module docstring): the trapezoid
    along the leg's 3D line at the line speed of :func:`mission.paths.sync.line_speed_limits`
    for the commanded horizontal ``speed_m_s``."""
    f = np.clip(np.asarray(frac, dtype=np.float64), 0.0, 1.0)
    L = np.hypot(np.asarray(horiz_m, dtype=np.float64), np.asarray(dz_m, dtype=np.float64))
    v, _, _ = line_speed_limits(horiz_m, dz_m, speed_m_s, 0.0, climb_rate_m_s, descent_rate_m_s)
    v = np.maximum(v, 1e-6)
    a = float(accel_m_s2)
    t_total = trapezoid_time_s(L, v, a)
    s = f * L
    full = L >= v * v / a
    d_acc = np.where(full, v * v / (2 * a), L / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_cruise = v / a + (s - d_acc) / v
        t_s = np.where(s <= d_acc, np.sqrt(2 * s / a),
                       np.where(s >= L - d_acc, t_total - np.sqrt(2 * np.maximum(L - s, 0.0) / a), t_cruise))
        share = np.where(t_total > 0, t_s / t_total, f)
    return np.where(L > HORIZ_EPS_M, np.clip(share, 0.0, 1.0), f)


def along_path_m(points_m: np.ndarray, poly_m: np.ndarray, *, window: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Where flown positions are along a planned polyline, following its order.

    Parameters
    ----------
    points_m : (k, 3) float
        Positions in flight order.
    poly_m : (n, 3) float
        The planned polyline (n >= 2).
    window : int
        A position is projected only onto the legs from the previous position's leg to
        ``window`` legs beyond it (so a path that comes back near itself is not jumped
        along), and never before the previous position's leg.

    Returns
    -------
    along_m : (k,) float, arc length of each projection from the polyline's start.
    off_m : (k,) float, distance of each position from its projection.
    """
    q = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    poly = np.asarray(poly_m, dtype=np.float64).reshape(-1, 3)
    if len(poly) < 2:
        raise MissionError(f"along_path_m: the polyline needs 2 points, got {len(poly)}")
    a, b = poly[:-1], poly[1:]
    ab = b - a
    seg_len = np.linalg.norm(ab, axis=1)
    start = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    L2 = np.maximum(seg_len ** 2, 1e-12)
    along = np.zeros(len(q))
    off = np.zeros(len(q))
    leg = 0
    for k, x in enumerate(q):
        hi = min(len(a), leg + window + 1)
        u = np.clip(((x - a[leg:hi]) * ab[leg:hi]).sum(1) / L2[leg:hi], 0.0, 1.0)
        d = np.linalg.norm(x - (a[leg:hi] + u[:, None] * ab[leg:hi]), axis=1)
        j = int(np.argmin(d))
        leg += j
        along[k] = start[leg] + u[j] * seg_len[leg]
        off[k] = d[j]
    return along, off


__all__ = ["Schedule", "along_path_m", "common_departures", "fleet_schedule", "knots", "leg_time_fraction", "positions_at"]

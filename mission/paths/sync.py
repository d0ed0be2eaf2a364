"""Per-leg speeds that keep the formation together: all drones arrive at once.

For every leg j (waypoint j -> j + 1, the same leg index for every drone) each drone
has a shortest time at the cruise speed. The slowest of them sets the leg time T_j
(so nobody flies faster than ``cruise_speed_m_s <= max_speed_m_s``), and every other
drone gets the horizontal speed that makes it take exactly T_j.

Timing model (the way ArduCopter's AC_WPNav and the simulator fly a leg): the drone
flies the straight 3D line from rest to rest, accelerating at ``accel_m_s2`` up to the
line speed ``v3``, the largest speed whose horizontal component is within the
commanded horizontal speed and whose vertical component is within the climb or descent
rate (AC_WPNav limits the track speed by WPNAV_SPEED, WPNAV_SPEED_UP and _DN projected
onto the track; :mod:`sim.pointmass` does the same). The time is the trapezoid
``L / v3 + v3 / a`` on the line's length L when ``L >= v3**2 / a``, else the triangular
``2 sqrt(L / a)``. For a leg time T the line speed solving ``L / v3 + v3 / a = T`` is
the smaller root of ``v3**2 - a T v3 + a L = 0``, and the commanded horizontal speed
is its horizontal component. Where the vertical rate bounds the line speed, no
horizontal speed makes the drone faster; speeds below ``min_speed_m_s`` are raised to
it: either way that drone arrives early, which is the reported arrival spread (the
export turns it into extra hold time at the waypoint, in whole seconds as ArduPilot
stores it). A leg with no horizontal part is flown at the climb or descent rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission.errors import MissionError

#: Horizontal legs shorter than this are treated as vertical only.
HORIZ_EPS_M = 1e-3


def trapezoid_time_s(dist_m: np.ndarray, speed_m_s: np.ndarray, accel_m_s2: float) -> np.ndarray:
    """Time to fly ``dist_m`` from rest to rest with top speed ``speed_m_s`` (arrays, broadcast)."""
    d = np.asarray(dist_m, dtype=np.float64)
    v = np.asarray(speed_m_s, dtype=np.float64)
    a = float(accel_m_s2)
    with np.errstate(divide="ignore", invalid="ignore"):
        full = d / v + v / a
        tri = 2.0 * np.sqrt(np.maximum(d, 0.0) / a)
        t = np.where(d >= v * v / a, full, tri)
    return np.where(d <= 0.0, 0.0, t)


def speed_for_time(dist_m: np.ndarray, time_s: np.ndarray, accel_m_s2: float) -> np.ndarray:
    """Top speed that makes a rest-to-rest leg of ``dist_m`` last ``time_s`` (smaller root)."""
    d = np.asarray(dist_m, dtype=np.float64)
    t = np.asarray(time_s, dtype=np.float64)
    a = float(accel_m_s2)
    disc = np.maximum((a * t) ** 2 - 4.0 * a * d, 0.0)
    # numerically stable smaller root: 2 a d / (a t + sqrt(disc))
    with np.errstate(divide="ignore", invalid="ignore"):
        v = 2.0 * a * d / (a * t + np.sqrt(disc))
    return np.where(d <= 0.0, 0.0, v)


def trapezoid_fraction(tau: np.ndarray, ramp: np.ndarray) -> np.ndarray:
    """Fraction of a rest-to-rest leg flown at the fraction ``tau`` of its time.

    ``ramp`` is the fraction of the leg's time spent accelerating (the same braking at
    the end; 0 = constant speed, 0.5 = the triangular profile); the speed is constant in
    between. ``tau``, ``ramp`` : arrays, broadcast; ``tau`` in [0, 1] -> fraction in [0, 1].
    """
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    r = np.clip(np.asarray(ramp, dtype=np.float64), 0.0, 0.5)
    u = 1.0 / (1.0 - r)  # top speed, in leg lengths per leg time
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(r > 0, 0.5 * u * t * t / r, u * t)
        down = np.where(r > 0, 1.0 - 0.5 * u * (1.0 - t) ** 2 / r, u * t)
    mid = 0.5 * u * r + u * (t - r)
    return np.clip(np.where(t < r, up, np.where(t > 1.0 - r, down, mid)), 0.0, 1.0)


def vertical_time_s(dz_m: np.ndarray, climb_rate_m_s: float, descent_rate_m_s: float) -> np.ndarray:
    """Time the vertical part of a leg needs at the climb/descent rate limits."""
    dz = np.asarray(dz_m, dtype=np.float64)
    return np.where(dz >= 0.0, dz / climb_rate_m_s, -dz / descent_rate_m_s)


def line_speed_limits(horiz_m: np.ndarray, dz_m: np.ndarray, speed_m_s, min_speed_m_s, climb_rate_m_s: float,
                      descent_rate_m_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The speed along a leg's 3D line (arrays, broadcast): its largest value with the
    horizontal component at most ``speed_m_s`` and the vertical one within the climb or
    descent rate, its value at the horizontal ``min_speed_m_s`` (inf for a vertical
    leg: no horizontal speed slows it), and the horizontal share ``uh`` of the line
    (module docstring)."""
    h = np.asarray(horiz_m, dtype=np.float64)
    z = np.asarray(dz_m, dtype=np.float64)
    length = np.hypot(h, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        uh = np.where(length > 0, h / length, 0.0)
        uz = np.where(length > 0, np.abs(z) / length, 0.0)
        rate = np.where(z >= 0.0, climb_rate_m_s, descent_rate_m_s)
        v_vert = np.where(uz > 1e-9, rate / uz, np.inf)
        v_horiz = np.where(uh > 1e-9, np.asarray(speed_m_s, dtype=np.float64) / uh, np.inf)
        v_floor = np.where(uh > 1e-9, np.asarray(min_speed_m_s, dtype=np.float64) / uh, np.inf)
    return np.minimum(v_horiz, v_vert), v_floor, uh


def leg_time_s(horiz_m: np.ndarray, dz_m: np.ndarray, speed_m_s: np.ndarray, *, accel_m_s2: float,
               climb_rate_m_s: float, descent_rate_m_s: float) -> np.ndarray:
    """Rest-to-rest time of legs flown at the horizontal speed ``speed_m_s`` (arrays,
    broadcast; the module docstring's model)."""
    v3, _, _ = line_speed_limits(horiz_m, dz_m, speed_m_s, 0.0, climb_rate_m_s, descent_rate_m_s)
    return trapezoid_time_s(np.hypot(horiz_m, dz_m), v3, accel_m_s2)


@dataclass(frozen=True)
class LegTiming:
    """Synchronised timing of m - 1 legs of n_uav drones.

    leg_time_s : (m-1,) float, the time every drone is given for each leg.
    speed_m_s : (n_uav, m-1) float, commanded horizontal speed (cruise speed on
        vertical-only legs, where it does not matter).
    arrival_s : (n_uav, m-1) float, predicted time each drone needs for the leg.
    spread_s : (m-1,) float, max - min of ``arrival_s`` per leg (0 = all together).
    unsynced_spread_s : (m-1,) float, the spread if every drone flew at cruise speed.
    horiz_m, dz_m : (n_uav, m-1) float, the legs' horizontal length and height change.
    """

    leg_time_s: np.ndarray
    speed_m_s: np.ndarray
    arrival_s: np.ndarray
    spread_s: np.ndarray
    unsynced_spread_s: np.ndarray
    horiz_m: np.ndarray
    dz_m: np.ndarray


def sync_legs(
    points_m: np.ndarray,
    *,
    cruise_speed_m_s: float,
    max_speed_m_s: float,
    min_speed_m_s: float,
    accel_m_s2: float,
    climb_rate_m_s: float,
    descent_rate_m_s: float,
) -> LegTiming:
    """Give every drone the per-leg speed that makes the formation arrive together.

    Parameters
    ----------
    points_m : (n_uav, m, 3) float
        Each drone's path; the same index is the same formation waypoint.
    cruise_speed_m_s, max_speed_m_s, min_speed_m_s : float
        The slowest drone flies at cruise; no speed is above max or below min.
    accel_m_s2, climb_rate_m_s, descent_rate_m_s : float
        Timing model (module docstring).

    Returns
    -------
    LegTiming
    """
    p = np.asarray(points_m, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise MissionError(f"points_m must be (n_uav, m, 3), got shape {p.shape}")
    v_top = min(float(cruise_speed_m_s), float(max_speed_m_s))
    a = float(accel_m_s2)
    d = np.diff(p, axis=1)
    horiz = np.hypot(d[..., 0], d[..., 1])
    horiz = np.where(horiz < HORIZ_EPS_M, 0.0, horiz)
    dz = d[..., 2]
    length = np.hypot(horiz, dz)
    v3_top, v3_floor, uh = line_speed_limits(horiz, dz, v_top, float(min_speed_m_s), climb_rate_m_s,
                                             descent_rate_m_s)
    t_min = trapezoid_time_s(length, v3_top, a)
    leg_t = t_min.max(axis=0) if p.shape[0] else np.zeros(d.shape[1])
    v3 = speed_for_time(length, np.broadcast_to(leg_t, length.shape), a)
    v3 = np.clip(v3, np.minimum(v3_floor, v3_top), v3_top)
    # the horizontal component of the line speed; where the climb or descent rate bounds
    # the line a faster horizontal command changes nothing, and the cruise speed leaves
    # the position controller room to correct across the line (a 0.2 m/s horizontal
    # limit on a near-vertical leg would also cap the cross-track correction)
    v3_vert, _, _ = line_speed_limits(horiz, dz, np.inf, 0.0, climb_rate_m_s, descent_rate_m_s)
    vertical_bound = v3 >= v3_vert * (1.0 - 1e-9)
    with np.errstate(invalid="ignore"):  # a zero-length leg: inf * 0, not used
        speed = np.where((horiz > 0.0) & ~vertical_bound, np.maximum(v3 * uh, float(min_speed_m_s)), v_top)
    arrival = trapezoid_time_s(length, v3, a)
    spread = arrival.max(axis=0) - arrival.min(axis=0) if p.shape[0] else np.zeros(d.shape[1])
    unsynced = t_min.max(axis=0) - t_min.min(axis=0) if p.shape[0] else np.zeros(d.shape[1])
    return LegTiming(
        leg_time_s=leg_t,
        speed_m_s=speed,
        arrival_s=arrival,
        spread_s=spread,
        unsynced_spread_s=unsynced,
        horiz_m=horiz,
        dz_m=dz,
    )


#: Waits shorter than this are left to the hold (s).
WAIT_EPS_S = 0.05
#: A leg with a smaller horizontal share of its length cannot be slowed.
MIN_HORIZONTAL_SHARE = 0.1


def absorb_waits(
    points_m: np.ndarray,
    timing: LegTiming,
    depart_s: np.ndarray,
    hold_s: np.ndarray,
    free: np.ndarray,
    *,
    min_speed_m_s: float,
    accel_m_s2: float,
    climb_rate_m_s: float,
    descent_rate_m_s: float,
    accept=None,
) -> tuple[LegTiming, np.ndarray]:
    """Fly slower instead of waiting where a leg the climb rate bounds ends early.

    A drone that is early at waypoint w waits there (a hold, in whole seconds for
    ArduPilot: up to half a second off, on a leg no speed command can correct, right
    before a viewpoint's photo). Where a neighbouring leg can be slowed it takes the
    wait instead, to the second: *forward*, when w is free (no photo, not take-off or
    landing) the drone leaves w on arrival and flies leg w -> w + 1 slower to arrive on
    time; else *backward*, when w - 1 is free it flies leg w - 2 -> w - 1 slower, leaves
    w - 1 on arrival and gets to w on time. A leg is slowed at most to the
    horizontal ``min_speed_m_s`` (what is left stays a wait), only if its horizontal
    share is at least :data:`MIN_HORIZONTAL_SHARE` of its length, and not where every
    drone flies the same vector (a rigid formation: a routed approach or return, rows of
    drones on one line, whose separation is the formation's only while all keep the
    same speed). ``accept(arrival_s, shift_s)``, if given, may refuse each change (the
    exporter checks the separation on the new clock).

    Parameters
    ----------
    points_m : (n_uav, m, 3) float
    timing : LegTiming of the m - 1 legs (the last, the landing, is left alone).
    depart_s, hold_s : (m,) float
        The formation's common departure from each waypoint and the hold every drone
        makes there (photo, settle; :mod:`mission.paths.timeline`): a drone must be at w
        by ``depart_s[w] - hold_s[w]`` (plus its own departure shift at a free one).
    free : (m,) bool
        Waypoints a drone may leave at its own time (no photo).
    min_speed_m_s, accel_m_s2, climb_rate_m_s, descent_rate_m_s : the timing model.

    Returns
    -------
    timing : the legs' new times and speeds.
    shift_s : (n_uav, m) float, when each drone leaves each waypoint less the common
        departure (negative: earlier).
    """
    p = np.asarray(points_m, dtype=np.float64)
    n, m = p.shape[:2]
    arr = timing.arrival_s.copy()
    speed = timing.speed_m_s.copy()
    horiz, dz = timing.horiz_m, timing.dz_m
    length = np.hypot(horiz, dz)
    a = float(accel_m_s2)
    _, v_floor, uh = line_speed_limits(horiz, dz, np.inf, min_speed_m_s, climb_rate_m_s, descent_rate_m_s)
    d = np.diff(p, axis=1)
    rigid = (np.abs(d - d[:1]) < 1e-6).all(axis=(0, 2)) if n > 1 else np.zeros(m - 1, dtype=bool)
    slowable = (uh >= MIN_HORIZONTAL_SHARE) & np.isfinite(v_floor) & ~rigid[None, :]
    t_slowest = np.where(slowable, trapezoid_time_s(length, np.where(slowable, v_floor, 1.0), a), 0.0)
    depart = np.asarray(depart_s, dtype=np.float64)
    hold = np.asarray(hold_s, dtype=np.float64)
    due_s = depart - hold
    shift = np.zeros((n, m))

    def set_leg(i: int, leg: int, t_s: float, at: int, shift_s: float) -> bool:
        """Slow drone i's leg to ``t_s`` and shift its departure from ``at``; False
        (nothing changed) when ``accept`` refuses."""
        old = arr[i, leg], speed[i, leg], shift[i, at]
        arr[i, leg] = t_s
        v3 = float(speed_for_time(length[i, leg], t_s, a))
        speed[i, leg] = max(v3 * uh[i, leg], float(min_speed_m_s))
        shift[i, at] = shift_s
        if accept is None or accept(arr, shift):
            return True
        arr[i, leg], speed[i, leg], shift[i, at] = old
        return False

    for i in range(n):
        for w in range(2, m - 1):
            ready = depart[w - 1] + shift[i, w - 1] + arr[i, w - 1]
            if due_s[w] - ready <= WAIT_EPS_S:
                continue
            if free[w - 1] and w - 2 >= 1 and shift[i, w - 1] == 0 and slowable[i, w - 2]:
                start = depart[w - 2] + shift[i, w - 2]
                leave = due_s[w] - arr[i, w - 1]  # leave w - 1 then, get to w on time
                t_new = min(leave - hold[w - 1] - start, t_slowest[i, w - 2])
                if t_new > arr[i, w - 2] + WAIT_EPS_S and set_leg(
                        i, w - 2, t_new, w - 1, start + t_new + hold[w - 1] - depart[w - 1]):
                    continue
            if free[w] and w < m - 2 and slowable[i, w]:  # m - 2: the landing leg
                leave = ready + hold[w]
                t_new = min(due_s[w + 1] - leave, t_slowest[i, w])
                if t_new > arr[i, w] + WAIT_EPS_S:
                    set_leg(i, w, t_new, w, leave - depart[w])
    out = LegTiming(leg_time_s=timing.leg_time_s, speed_m_s=speed, arrival_s=arr,
                    spread_s=timing.spread_s, unsynced_spread_s=timing.unsynced_spread_s,
                    horiz_m=horiz, dz_m=dz)
    return out, shift


def sync_from_profile(points_m: np.ndarray, profile) -> LegTiming:
    """:func:`sync_legs` with the speeds and rates of a :class:`VehicleProfile`."""
    return sync_legs(
        points_m,
        cruise_speed_m_s=profile.cruise_speed_m_s,
        max_speed_m_s=profile.max_speed_m_s,
        min_speed_m_s=profile.min_speed_m_s,
        accel_m_s2=profile.accel_m_s2,
        climb_rate_m_s=profile.climb_rate_m_s,
        descent_rate_m_s=profile.descent_rate_m_s,
    )


__all__ = [
    "HORIZ_EPS_M",
    "MIN_HORIZONTAL_SHARE",
    "WAIT_EPS_S",
    "absorb_waits",
    "LegTiming",
    "leg_time_s",
    "line_speed_limits",
    "speed_for_time",
    "sync_from_profile",
    "sync_legs",
    "trapezoid_fraction",
    "trapezoid_time_s",
    "vertical_time_s",
]

"""Per-leg speeds that keep the formation together: all drones arrive at once.

For every leg j (waypoint j -> j + 1, the same leg index for every drone) each drone
has a shortest time at the cruise speed. The slowest of them sets the leg time T_j
(so nobody flies faster than ``cruise_speed_m_s <= max_speed_m_s``), and every other
drone gets the horizontal speed that makes it take exactly T_j.

Timing model (ArduCopter's waypoint controller, simplified): the drone starts and
ends each leg at rest, accelerates at ``accel_m_s2`` up to the commanded horizontal
speed v (trapezoidal profile, time ``L / v + v / a`` when ``L >= v**2 / a``, else the
triangular ``2 sqrt(L / a)``), and vertical motion is limited by the climb and
descent rates. For a leg time T the speed solving ``L / v + v / a = T`` is the
smaller root of ``v**2 - a T v + a L = 0``. Speeds below ``min_speed_m_s`` are raised
to it: that drone arrives early, which is the reported arrival spread (the export
turns it into extra hold time at the waypoint, in whole seconds as ArduPilot stores it).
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
    d = np.diff(p, axis=1)
    horiz = np.hypot(d[..., 0], d[..., 1])
    horiz = np.where(horiz < HORIZ_EPS_M, 0.0, horiz)
    dz = d[..., 2]
    t_vert = vertical_time_s(dz, climb_rate_m_s, descent_rate_m_s)
    t_min = np.maximum(trapezoid_time_s(horiz, v_top, accel_m_s2), t_vert)
    leg_t = t_min.max(axis=0) if p.shape[0] else np.zeros(d.shape[1])
    speed = speed_for_time(horiz, np.broadcast_to(leg_t, horiz.shape), accel_m_s2)
    speed = np.where(horiz > 0.0, np.clip(speed, min_speed_m_s, v_top), v_top)
    arrival = np.maximum(trapezoid_time_s(horiz, speed, accel_m_s2), t_vert)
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
    "LegTiming",
    "speed_for_time",
    "sync_from_profile",
    "sync_legs",
    "trapezoid_fraction",
    "trapezoid_time_s",
    "vertical_time_s",
]

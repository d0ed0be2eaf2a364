"""Frames of the flight: geodetic positions to the plan's ENU frame, distances between
positions, and the vehicle attitude as Foxglove draws it."""

from __future__ import annotations

import math

import pymap3d


def horizontal_distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Distance in metres between two positions seen from above (degrees in)."""
    e, n, _ = pymap3d.geodetic2enu(lat2, lon2, 0.0, lat1, lon1, 0.0)
    return float(math.hypot(e, n))


def geodetic_to_enu(lat_deg: float, lon_deg: float, alt_amsl_m: float,
                    origin: tuple[float, float, float]) -> tuple[float, float, float]:
    """East, north, up in metres around ``origin`` (lat_deg, lon_deg, alt_amsl_m)."""
    e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_amsl_m, *origin)
    return float(e), float(n), float(u)


def _mul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


_R = math.sqrt(0.5)
#: ENU <- NED and FRD <- FLU, as (w, x, y, z).
_Q_ENU_NED = (0.0, _R, _R, 0.0)
_Q_FRD_FLU = (0.0, 1.0, 0.0, 0.0)


def enu_quat_from_ned(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Body(FRD)->NED quaternion to body(FLU)->ENU (Foxglove's convention), (w, x, y, z);
    a non-finite attitude gives the identity."""
    if not all(math.isfinite(v) for v in (w, x, y, z)):
        return (1.0, 0.0, 0.0, 0.0)
    # q_enu_flu = q_enu_ned * q_ned_frd * q_frd_flu
    return _mul(_mul(_Q_ENU_NED, (w, x, y, z)), _Q_FRD_FLU)

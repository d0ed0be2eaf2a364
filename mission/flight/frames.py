"""Frames of the flight: geodetic positions to the plan's ENU frame and distances between
positions (attitudes: :mod:`mission.telemetry.attitude`)."""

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

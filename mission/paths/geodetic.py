"""Planning frame (metres, z up) <-> WGS-84 latitude, longitude and altitude.

The planning frame is the frame of ``model.ply``. It is placed on Earth by a
:class:`mission.config.origin.GeoOrigin` (the scenario's ``origin:``, re-exported here):

* its origin ``(0, 0, 0)`` is at ``lat_deg``, ``lon_deg`` and ``alt_amsl_m``;
* its ``+z`` axis points up (local vertical of the ellipsoid at the origin);
* its ``+y`` axis points along the compass bearing ``heading_deg`` (clockwise from
  true north), so ``+x`` points along ``heading_deg + 90`` (right-handed, z up).
  ``heading_deg = 0`` makes the planning frame exactly ENU (x east, y north).

The conversion is ``model -> ENU`` (a rotation about z) followed by pymap3d's
``enu2geodetic`` (WGS-84); the inverse uses ``geodetic2enu``. pymap3d works with
ellipsoidal heights: we feed it the AMSL altitude of the origin as if it were the
ellipsoidal height. Over the few hundred metres of an inspection the geoid
undulation is constant to millimetres, so every altitude we derive *relative* to a
launch point is exact, and absolute altitudes are AMSL like the origin's.
"""

from __future__ import annotations

import numpy as np
import pymap3d

from mission.config.origin import GeoOrigin


def model_to_enu(points_m: np.ndarray, origin: GeoOrigin) -> np.ndarray:
    """Rotate planning-frame points into East-North-Up around the origin.

    Parameters
    ----------
    points_m : (..., 3) float
        Points in the planning frame, metres.
    origin : GeoOrigin

    Returns
    -------
    (..., 3) float
        East, north, up in metres.
    """
    p = np.asarray(points_m, dtype=np.float64)
    h = np.radians(origin.heading_deg)
    c, s = np.cos(h), np.sin(h)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    east = x * c + y * s
    north = -x * s + y * c
    return np.stack([east, north, z], axis=-1)


def enu_to_model(enu_m: np.ndarray, origin: GeoOrigin) -> np.ndarray:
    """Inverse of :func:`model_to_enu`. ``enu_m`` : (..., 3) float -> (..., 3) float."""
    q = np.asarray(enu_m, dtype=np.float64)
    h = np.radians(origin.heading_deg)
    c, s = np.cos(h), np.sin(h)
    e, n, u = q[..., 0], q[..., 1], q[..., 2]
    x = e * c - n * s
    y = e * s + n * c
    return np.stack([x, y, u], axis=-1)


def model_to_geodetic(points_m: np.ndarray, origin: GeoOrigin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Planning-frame points to WGS-84.

    Parameters
    ----------
    points_m : (..., 3) float
        Points in the planning frame, metres.
    origin : GeoOrigin

    Returns
    -------
    lat_deg, lon_deg, alt_amsl_m : (...,) float each
    """
    enu = model_to_enu(points_m, origin)
    lat, lon, alt = pymap3d.enu2geodetic(
        enu[..., 0], enu[..., 1], enu[..., 2], origin.lat_deg, origin.lon_deg, origin.alt_amsl_m
    )
    return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64), np.asarray(alt, dtype=np.float64)


def geodetic_to_model(lat_deg, lon_deg, alt_amsl_m, origin: GeoOrigin) -> np.ndarray:
    """WGS-84 positions to the planning frame.

    Parameters
    ----------
    lat_deg, lon_deg, alt_amsl_m : (...,) float each
    origin : GeoOrigin

    Returns
    -------
    (..., 3) float
        Planning-frame points, metres.
    """
    e, n, u = pymap3d.geodetic2enu(
        np.asarray(lat_deg, dtype=np.float64),
        np.asarray(lon_deg, dtype=np.float64),
        np.asarray(alt_amsl_m, dtype=np.float64),
        origin.lat_deg,
        origin.lon_deg,
        origin.alt_amsl_m,
    )
    return enu_to_model(np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1), origin)


def model_yaw_to_bearing_deg(yaw_rad, origin: GeoOrigin) -> np.ndarray:
    """A horizontal direction in the planning frame to a compass bearing.

    Parameters
    ----------
    yaw_rad : (...,) float
        Direction angle in the planning frame, counter-clockwise from +x (radians).
    origin : GeoOrigin

    Returns
    -------
    (...,) float
        Compass bearing in degrees, clockwise from true north, in [0, 360).
        (Meridian convergence over the mission area is neglected: < 0.01 deg per km
        at mid latitudes.)
    """
    b = origin.heading_deg + 90.0 - np.degrees(np.asarray(yaw_rad, dtype=np.float64))
    return np.mod(b, 360.0)


def bearing_deg_to_model_yaw(bearing_deg, origin: GeoOrigin) -> np.ndarray:
    """Inverse of :func:`model_yaw_to_bearing_deg` (radians, in (-pi, pi])."""
    yaw = np.radians(origin.heading_deg + 90.0 - np.asarray(bearing_deg, dtype=np.float64))
    return np.arctan2(np.sin(yaw), np.cos(yaw))


__all__ = [
    "GeoOrigin",
    "bearing_deg_to_model_yaw",
    "enu_to_model",
    "geodetic_to_model",
    "model_to_enu",
    "model_to_geodetic",
    "model_yaw_to_bearing_deg",
]

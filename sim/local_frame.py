"""Where things are: the vehicle's local ENU frame, home, mission item positions, attitudes.

The simulator flies in an east-north-up frame (metres) whose origin is the vehicle's
power-up position (``_origin``, fixed); ``home`` moves (it is set where the vehicle
arms, or by DO_SET_HOME). The ground is flat at home's altitude: terrain-relative items
are flown as relative to home. Geodetic conversions are pymap3d's.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from sim.mission_item import AMSL_FRAMES, FRAME_GLOBAL, TERRAIN_FRAMES, MissionItem


def q_from_euler(roll_deg: float, pitch_deg: float, yaw_deg: float) -> list[float]:
    """Attitude quaternion [w, x, y, z] of roll, pitch, yaw (degrees, ZYX order)."""
    r, p, y = (math.radians(a) / 2 for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


class LocalFrameMixin:
    """Position conversions of :class:`sim.vehicle.SimVehicle`.

    Reads the vehicle's ``_origin``, ``home``, ``pm`` (the point mass) and
    ``_gps_offset``; caches home's ENU position in ``_home_enu_cache``.
    """

    def _geodetic(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        lat0, lon0, alt0 = self._origin
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, lat0, lon0, alt0)
        return float(lat), float(lon), alt0 + u

    def _enu(self, lat: float, lon: float) -> tuple[float, float]:
        lat0, lon0, alt0 = self._origin
        e, n, _ = pymap3d.geodetic2enu(lat, lon, alt0, lat0, lon0, alt0)
        return float(e), float(n)

    def _home_up(self) -> float:
        return self.home[2] - self._origin[2]

    def item_up_m(self, it) -> float:
        """Altitude above the ENU origin of a mission item."""
        if it.frame in AMSL_FRAMES:
            return it.z - self._origin[2]
        if it.frame in TERRAIN_FRAMES:  # flat ground at home
            return it.z + self._home_up()
        return it.z + self._home_up()

    def item_enu(self, it) -> tuple[float, float, float]:
        e, n = self._enu(it.x / 1e7, it.y / 1e7)
        return e, n, self.item_up_m(it)

    def here_enu(self, alt: float | None = None) -> tuple[float, float, float]:
        return self.pm.e_m, self.pm.n_m, self.pm.u_m if alt is None else alt

    def home_enu(self) -> tuple[float, float, float]:
        key = self.home
        if self._home_enu_cache is None or self._home_enu_cache[0] != key:
            e, n = self._enu(key[0], key[1])
            self._home_enu_cache = (key, (e, n, self._home_up()))
        return self._home_enu_cache[1]

    def distance_to(self, target) -> float:
        return math.dist((self.pm.e_m, self.pm.n_m, self.pm.u_m), target)

    def _home_item(self) -> MissionItem:
        """ArduPilot's mission item 0: home (frame MAV_FRAME_GLOBAL, z AMSL metres)."""
        return MissionItem(seq=0, frame=FRAME_GLOBAL, command=16, current=0, autocontinue=1,
                           x=int(round(self.home[0] * 1e7)), y=int(round(self.home[1] * 1e7)),
                           z=float(np.float32(self.home[2])))

    def _gps_enu(self) -> tuple[float, float, float]:
        o = self._gps_offset
        return self.pm.e_m + o[0], self.pm.n_m + o[1], self.pm.u_m + o[2]

"""Failsafes: GCS link loss, low and empty battery, geofence, PX4's mission-start fence check.

All enabled by default (real defaults are often off):
- GCS link loss: no ground-station HEARTBEAT for ``link_loss_timeout_wall_s`` wall
  seconds while flying, after a first one was seen -> RTL (once per loss);
- low battery: below ``low_battery_percent`` while flying -> RTL (once until re-armed
  or the battery is reset); empty -> LAND where it is;
- geofence: the maximum altitude above home (ArduPilot FENCE_ALT_MAX, PX4
  GF_MAX_VER_DIST), the largest horizontal distance from home (FENCE_RADIUS,
  GF_MAX_HOR_DIST) and the uploaded inclusion polygons and circles (the fence list,
  MAV_MISSION_TYPE_FENCE, items 5001 and 5003; the vehicle must be inside all of them).
  ArduPilot checks the types FENCE_TYPE enables (bit 1 altitude, 2 circle, 4 polygon)
  when FENCE_ENABLE is set, only in flight: a new breach sends "<Max Alt|Circle|Polygon>
  fence breached" (MAV_SEVERITY_NOTICE; ``AC_Fence::print_fence_message`` from
  ``Copter::fence_check``, 4.x) and, with FENCE_ACTION != 0, RTL; the vehicle overshoots
  by its braking distance, v^2 / 2a. ArduPilot does not check a mission against the
  fence (a mission that leaves it flies until the breach). PX4 refuses to start a
  mission with a waypoint outside the fence: "Geofence violation for waypoint N" (1-based,
  MAV_SEVERITY_CRITICAL; ``FeasibilityChecker::checkGeofence``,
  ``navigator/MissionFeasibility/FeasibilityChecker.cpp``, 1.14+), and in flight a breach
  with GF_ACTION != 0 -> RTL ("Geofence violation", the commander's geofence check event);
- auto-disarm: armed on the ground without a take-off for ``auto_disarm_wall_s``.
Link loss and auto-disarm run on the wall clock (every tick), battery and fence every
simulation step.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_item import MISSION_TYPE_FENCE

M = mavlink
#: FENCE_TYPE bits (AC_Fence: AC_FENCE_TYPE_ALT_MAX, _CIRCLE, _POLYGON) and their names
FENCE_ALT_MAX, FENCE_CIRCLE, FENCE_POLYGON = 1, 2, 4
FENCE_NAMES = {FENCE_ALT_MAX: "Max Alt", FENCE_CIRCLE: "Circle", FENCE_POLYGON: "Polygon"}
FENCE_POLYGON_VERTEX_INCLUSION = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION  # 5001
FENCE_CIRCLE_INCLUSION = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION  # 5003


def _inside_polygon(x: float, y: float, poly: list[tuple[float, float]]) -> bool:
    inside = False
    j = len(poly) - 1
    for i, (xi, yi) in enumerate(poly):
        xj, yj = poly[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


def fence_names(breaches: int) -> str:
    """ArduPilot's names of the breached fences (``AC_Fence::get_fence_names``)."""
    names = [FENCE_NAMES[b] for b in (FENCE_ALT_MAX, FENCE_CIRCLE, FENCE_POLYGON) if breaches & b]
    text = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return text + (" fences" if len(names) > 1 else " fence")


class FailsafesMixin:
    """Failsafes of :class:`sim.vehicle.SimVehicle`.

    Owns the latches ``_failsafe_batt_latched``, ``_fence_breached`` and
    ``_linkloss_latched``; reads ``settings``, ``battery``, ``pm``, ``_last_gcs_hb`` and
    the fence list of ``store``; switches modes with ``set_mode(..., reason="failsafe")``.
    """

    def _fence_zones(self) -> tuple[list[list[tuple[float, float]]], list[tuple[float, float, float]]]:
        """The uploaded inclusion polygons (ENU vertices) and circles (e, n, radius)."""
        items = self.store.lists[MISSION_TYPE_FENCE]
        key = tuple((it.command, it.x, it.y, it.param1) for it in items)
        cache = getattr(self, "_fence_cache", None)
        if cache is not None and cache[0] == key:
            return cache[1]
        polys, circles, cur = [], [], []
        for it in items:
            if it.command == FENCE_POLYGON_VERTEX_INCLUSION:
                cur.append(self._enu(it.x / 1e7, it.y / 1e7))
                if len(cur) >= max(3, int(it.param1)):
                    polys.append(cur)
                    cur = []
            elif it.command == FENCE_CIRCLE_INCLUSION:
                e, n = self._enu(it.x / 1e7, it.y / 1e7)
                circles.append((e, n, float(it.param1)))
        self._fence_cache = (key, (polys, circles))
        return polys, circles

    def _fence_breaches(self, e: float, n: float, up_m: float) -> int:
        """The fences (FENCE_TYPE bits) a point ``up_m`` above home breaches."""
        s = self.settings
        apm = self.personality.name == "ardupilot"
        types = s.fence_type if apm else FENCE_ALT_MAX | FENCE_CIRCLE | FENCE_POLYGON
        hx, hy, _ = self.home_enu()
        out = 0
        if types & FENCE_ALT_MAX and up_m > s.fence_alt_max_m:
            out |= FENCE_ALT_MAX
        if types & FENCE_CIRCLE and math.hypot(e - hx, n - hy) > s.fence_radius_m:
            out |= FENCE_CIRCLE
        if types & FENCE_POLYGON:
            polys, circles = self._fence_zones()
            if any(not _inside_polygon(e, n, p) for p in polys) or \
                    any(math.hypot(e - ce, n - cn) > r for ce, cn, r in circles):
                out |= FENCE_POLYGON
        return out

    def _mission_breach(self) -> str | None:
        """PX4's mission feasibility check against the fence (None: feasible; ArduPilot
        never refuses a mission for its fence)."""
        s = self.settings
        if not s.fence_enabled or self.personality.name == "ardupilot":
            return None
        _, _, hu = self.home_enu()
        for seq, e, n, up in self.executor.nav_points():
            if self._fence_breaches(e, n, up - hu):
                return f"Geofence violation for waypoint {seq + 1}"
        return None

    def _failsafes(self, now: float) -> None:
        s = self.settings
        flying = self.armed and not self.pm.landed
        if self.armed and self.pm.landed and self._guide.get("kind") in ("idle", "hold") \
                and not self._wants_up():
            if self._armed_idle_since is None:
                self._armed_idle_since = now
            elif s.auto_disarm_wall_s > 0 and now - self._armed_idle_since > s.auto_disarm_wall_s:
                self.armed = False
                self._statustext("Auto-disarmed: no takeoff")
        else:
            self._armed_idle_since = None
        if not flying:
            return
        if (s.gcs_failsafe and self._last_gcs_hb is not None and not self._linkloss_latched
                and now - self._last_gcs_hb > s.link_loss_timeout_wall_s
                and self.mode not in ("RTL", "LAND")):
            self._linkloss_latched = True
            self._statustext("Failsafe: GCS link lost, RTL")
            self.set_mode("RTL", reason="failsafe")

    def _sim_failsafes(self) -> None:
        """Battery and geofence, checked every simulation step."""
        s = self.settings
        if not (self.armed and not self.pm.landed):
            return
        if (s.battery_failsafe and not self._failsafe_batt_latched
                and self.battery.percent < s.low_battery_percent
                and self.mode not in ("RTL", "LAND")):
            self._failsafe_batt_latched = True
            self._statustext("Failsafe: battery low, RTL")
            self.set_mode("RTL", reason="failsafe")
        if self.battery.percent <= 0.0 and self.mode != "LAND":
            self._statustext("Battery empty: LAND", M.MAV_SEVERITY_CRITICAL)
            self.set_mode("LAND", reason="failsafe")
        if s.fence_enabled:
            breaches = self._fence_breaches(self.pm.e_m, self.pm.n_m, self.pm.u_m - self.home_enu()[2])
            if breaches and not self._fence_breached:
                if self.personality.name == "ardupilot":
                    self._statustext(f"{fence_names(breaches)} breached", M.MAV_SEVERITY_NOTICE)
                else:
                    self._statustext("Geofence violation", M.MAV_SEVERITY_CRITICAL)
                if s.fence_action and self.mode not in ("RTL", "LAND"):
                    self.set_mode("RTL", reason="failsafe")
            self._fence_breached = bool(breaches)

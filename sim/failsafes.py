"""Failsafes: GCS link loss, low and empty battery, geofence, mission-start fence check.

All enabled by default (real defaults are often off):
- GCS link loss: no ground-station HEARTBEAT for ``link_loss_timeout_wall_s`` wall
  seconds while flying, after a first one was seen -> RTL (once per loss);
- low battery: below ``low_battery_percent`` while flying -> RTL (once until re-armed
  or the battery is reset); empty -> LAND where it is;
- geofence (max altitude above home, max horizontal distance from home): a breach in
  flight -> RTL (the vehicle overshoots by its braking distance, v^2 / 2a); a mission
  start that would leave the fence is refused (``_mission_breach``, the simulator's
  choice: ArduPilot's fence does not check missions);
- auto-disarm: armed on the ground without a take-off for ``auto_disarm_wall_s``.
Link loss and auto-disarm run on the wall clock (every tick), battery and fence every
simulation step.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink


class FailsafesMixin:
    """Failsafes of :class:`sim.vehicle.SimVehicle`.

    Owns the latches ``_failsafe_batt_latched``, ``_fence_breached`` and
    ``_linkloss_latched``; reads ``settings``, ``battery``, ``pm``, ``_last_gcs_hb``;
    switches modes with ``set_mode(..., reason="failsafe")``.
    """

    def _mission_breach(self) -> str | None:
        s = self.settings
        if not s.fence_enabled:
            return None
        hx, hy, hu = self.home_enu()
        for seq, dist, up in self.executor.nav_positions():
            if up - hu > s.fence_alt_max_m:
                return f"Mission item {seq} above fence altitude {s.fence_alt_max_m:g} m"
            if dist > s.fence_radius_m:
                return f"Mission item {seq} outside fence radius {s.fence_radius_m:g} m"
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
        if s.fence_enabled and s.fence_action:
            hx, hy, hu = self.home_enu()
            out = (self.pm.u_m - hu > s.fence_alt_max_m
                   or math.hypot(self.pm.e_m - hx, self.pm.n_m - hy) > s.fence_radius_m)
            if out and not self._fence_breached and self.mode not in ("RTL", "LAND"):
                self._statustext("Fence breached, RTL")
                self.set_mode("RTL", reason="failsafe")
            self._fence_breached = out


"""Flight modes and arming, as the autopilot would switch them.

The modes are the simulator's internal names (STABILIZE, POSCTL, GUIDED, LOITER, AUTO,
RTL, LAND, TAKEOFF); ``sim.personality`` numbers them per autopilot and says which
ones allow arming. A switch to AUTO is refused without a mission, (ArduPilot, on the
ground and armed) without a TAKEOFF as first navigation item, and (PX4) when the
mission would leave the geofence (``sim.failsafes``); GUIDED exists only on ArduPilot; TAKEOFF
needs the vehicle armed. Arming is refused in a non-armable mode and below the
low-battery level (unless forced); it sets home where the vehicle stands. Disarming is
refused in flight (unless forced).
"""

from __future__ import annotations

import logging
import time

from sim.executor import ACTIVE
from sim.results import ACCEPTED, DENIED, FAILED

log = logging.getLogger("sim.vehicle")


class ModesMixin:
    """Mode switching and arming of :class:`sim.vehicle.SimVehicle`.

    Owns ``mode`` and ``armed`` (with ``_armed_idle_since`` and the failsafe latches it
    resets on arming); sets guidance targets, ``home`` and ``_next_send`` triggers;
    starts or resumes the ``executor``.
    """

    def set_mode(self, mode: str, *, reason: str = "gcs") -> int:
        """Switch flight mode like the autopilot would; return a MAV_RESULT."""
        if mode == self.mode and mode != "AUTO":
            return ACCEPTED
        if mode == "AUTO":
            if not self.executor.has_mission:
                self._statustext("Mode change to AUTO failed: no mission")
                return DENIED
            if self.armed and self.pm.landed and self.personality.name == "ardupilot":
                first = next((it for it in self.executor.items[1:] if it.command in
                              range(16, 100)), None)
                if first is None or first.command != 22:
                    self._statustext("Auto: Missing Takeoff Cmd")
                    return DENIED
            breach = self._mission_breach()
            if breach and reason == "gcs":
                self._statustext(breach, 2)  # MAV_SEVERITY_CRITICAL, as PX4's mavlink_log_critical
                return DENIED
            if self.mode == "AUTO" and self.executor.state(True) == ACTIVE:
                return ACCEPTED
            self.mode = "AUTO"
            if self.armed:
                self.executor.start_or_resume()
            self._after_mode_change()
            return ACCEPTED
        if mode == "GUIDED":
            if self.personality.name != "ardupilot":
                return DENIED
            self.mode = mode
            self.guide_hold() if not self.pm.landed else None
            self._after_mode_change()
            return ACCEPTED
        if mode in ("LOITER", "POSCTL", "STABILIZE"):
            self.mode = mode
            if not self.pm.landed:
                self.guide_hold()
            self._after_mode_change()
            return ACCEPTED
        if mode == "RTL":
            self.mode = mode
            if self.armed and not self.pm.landed:
                self.guide_rtl()
            self._after_mode_change()
            return ACCEPTED
        if mode == "LAND":
            self.mode = mode
            if self.armed and not self.pm.landed:
                self.guide_land()
            self._after_mode_change()
            return ACCEPTED
        if mode == "TAKEOFF":
            if not self.armed:
                return DENIED
            self.mode = mode
            self.guide_takeoff(self.settings.takeoff_alt_m)
            self._after_mode_change()
            return ACCEPTED
        return DENIED

    def _after_mode_change(self) -> None:
        self._next_send["mission_now"] = 0.0
        self._next_send["hb_now"] = 0.0
        if self.mode != "AUTO":
            self._capture = None if self.mode in ("RTL", "LAND") else self._capture
        log.debug("vehicle %d mode %s", self.sysid, self.mode_name)

    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        if not force:
            if self.mode in self.personality.not_armable:
                self._statustext(f"Arm: Mode not armable ({self.mode_name})")
                return FAILED
            if self.battery.percent <= self.settings.low_battery_percent:
                self._statustext("Arm: Battery below failsafe level")
                return FAILED
        self.armed = True
        self._armed_idle_since = time.monotonic()
        self._failsafe_batt_latched = False
        self._linkloss_latched = False
        # home is where we arm
        lat, lon, _ = self._geodetic(self.pm.e_m, self.pm.n_m, 0.0)
        self.home = (lat, lon, self._origin[2] + self.pm.u_m)
        self._next_send["home"] = 0.0
        if self.mode == "AUTO":
            self.executor.start_or_resume()
        self._statustext("Arming motors")
        return ACCEPTED

    def disarm(self, force: bool = False) -> int:
        if not self.armed:
            return ACCEPTED
        if not self.pm.landed and not force:
            self._statustext("Disarm: vehicle is flying")
            return FAILED
        self.armed = False
        self._guide = {"kind": "idle"}
        self._capture = None
        return ACCEPTED

    def _decode_set_mode(self, base_mode: int, custom_mode: int) -> str | None:
        if self.personality.name == "ardupilot":
            return self.personality.decode_mode(base_mode, custom_mode, 0)
        return self.personality.decode_mode(base_mode, (custom_mode >> 16) & 0xFF,
                                            (custom_mode >> 24) & 0xFF)

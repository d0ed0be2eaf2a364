"""Where the vehicle flies: the guidance targets, the yaw modes and one simulation step.

Modes, commands and the mission executor say what to do by setting a guidance target
(``guide_goto``, ``guide_takeoff``, ``guide_land``, ``guide_rtl``, ``guide_hold``) and a
yaw mode. Yaw modes (ArduCopter's ``AutoYaw`` modes, ``autoyaw.cpp``; they steer goto and
hold targets in any mode):

- ``next_wp`` (WP_YAW_BEHAVIOR 1-3, the default 2): face the target while more than 2 m away;
- ``hold`` (WP_YAW_BEHAVIOR 0): keep the heading;
- ``fixed``: CONDITION_YAW's heading (``set_fixed_yaw``), turned at ATC_SLEW_YAW, or at the
  item's rate capped at it where the version honours the rate (``AutoYaw::set_fixed_yaw``);
- ``angle``: DO_MOUNT_CONTROL's heading on a mount without pan control (3.6+,
  ``AutoYaw::set_yaw_angle_rate``), at ATC_SLEW_YAW;
- ``roi``: every step the bearing from the vehicle to the region of interest, at
  ATC_SLEW_YAW (``AutoYaw::roi_yaw``; ``set_roi``). A waypoint start (``guide_goto(...,
  wp_start=True)``, ArduPilot) keeps ``roi``, keeps ``fixed`` when WP_YAW_BEHAVIOR = 0
  on 4.x, and resets every other mode to WP_YAW_BEHAVIOR's default (3.x
  ``Copter::auto_wp_start``, master ``ModeAuto::wp_start``).

The AUTO yaw modes steer ArduCopter in AUTO and GUIDED only (the modes that run
``auto_yaw``); LOITER / BRAKE hold the heading. While a region of interest is set the
mount points at it (GPS-point mode: pitch, and yaw when it has a yaw axis, every step, at
its slew rate; ``AP_Mount_Backend::calc_angle_to_location``); leaving AUTO returns the
mount to its default mode, which holds its angles (``ModeAuto::exit``,
``camera_mount.set_mode_to_default``). Every
``sim_dt_s`` of simulated time ``_step`` runs the mission (in AUTO), turns the target
into a point-mass step (speed, climb, descent, acceleration and yaw-rate limits, wind),
steps the gimbal and the battery, touches down (LAND/RTL: disarm), ends a PX4
take-off (AUTO.TAKEOFF -> AUTO.LOITER), checks the per-step failsafes and runs an
interval capture.

RTL climbs to RTL altitude above home (or keeps a higher altitude), flies home at that
altitude, then lands; LAND descends at the descent rate above 10 m and at the land
speed below.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.pointmass import heading_to_deg

M = mavlink


class GuidanceMixin:
    """Guidance of :class:`sim.vehicle.SimVehicle`.

    Owns ``_guide`` (the current target: a dict with ``kind`` idle, goto, hold,
    takeoff, land or rtl), ``_yaw_mode``, ``_yaw_fixed``, ``_yaw_rate_override``,
    ``_yaw_angle`` and the region of interest ``_roi_enu`` with the mount's mode
    ``_mount_mode`` ('default', 'mavlink' or 'gps'); reads ``settings``, ``config``,
    ``mode``, ``armed``, ``crashed``, ``_speed_m_s`` and steps ``pm``, ``gimbal``,
    ``battery`` and ``executor``.
    """

    _roi_enu: tuple[float, float, float] | None = None
    _mount_mode: str = "default"
    _yaw_angle: float | None = None
    _heading_target: float | None = None
    _mode_seen: str = ""

    def _default_yaw_mode(self) -> str:
        """WP_YAW_BEHAVIOR's yaw mode (``AutoYaw::default_mode``; 3 look-ahead flies as next_wp)."""
        return "next_wp" if self.settings.wp_yaw_behavior else "hold"

    def guide_goto(self, target, *, yaw_deg: float | None = None, wp_start: bool = False) -> None:
        self._guide = {"kind": "goto", "target": tuple(target), "yaw": yaw_deg}
        if wp_start and self.personality.name == "ardupilot":
            keep = self._yaw_mode == "roi" or (
                self._yaw_mode == "fixed" and self.settings.wp_yaw_behavior == 0
                and self.personality.wp_start_keeps_fixed_yaw)
            if not keep:
                self._yaw_mode = self._default_yaw_mode()

    def set_roi(self, target_enu: tuple[float, float, float] | None) -> None:
        """Set (an ENU point) or clear (None) the region of interest, as ArduCopter's
        ``AutoYaw::set_roi``: the vehicle yaws to it when its mount cannot pan (or it has
        no mount), the mount points at it; clearing returns the yaw to WP_YAW_BEHAVIOR's
        default and a GPS-pointing mount to its default mode (holding its angles)."""
        if target_enu is None:
            self._roi_enu = None
            self._yaw_mode = self._default_yaw_mode()
            if self._mount_mode == "gps":
                self._mount_mode = "default"
            return
        self._roi_enu = tuple(float(v) for v in target_enu)
        if not (self.config.mount and self.gimbal.has_pan):
            self._yaw_mode = "roi"
        if self.config.mount:
            self._mount_mode = "gps"

    def clear_roi_on_auto(self) -> None:
        """Entering AUTO: an ROI left from a previous run stops steering the yaw (ROI ->
        HOLD, ``ModeAuto::init``)."""
        if self._yaw_mode == "roi":
            self._yaw_mode = "hold"

    def set_angle_yaw(self, yaw_deg: float) -> None:
        """DO_MOUNT_CONTROL's heading on a mount that cannot pan (``set_yaw_angle_rate``)."""
        self._yaw_mode = "angle"
        self._yaw_angle = yaw_deg % 360.0

    def yaw_target_deg(self) -> float:
        """The heading the vehicle is being turned to (its heading when nothing steers it)."""
        return self._heading_target if self._heading_target is not None else self.pm.heading_deg

    def guide_takeoff(self, alt_m: float) -> None:
        self._guide = {"kind": "takeoff", "target": (self.pm.e_m, self.pm.n_m,
                                                     self._home_up() + alt_m)}

    def guide_land(self, target=None) -> None:
        self._guide = {"kind": "land", "xy": target[:2] if target else None}

    def guide_rtl(self) -> None:
        self._guide = {"kind": "rtl", "phase": "climb"}

    def guide_hold(self) -> None:
        self._guide = {"kind": "hold", "target": self.here_enu()}

    def set_fixed_yaw(self, yaw_deg: float, *, rate_deg_s: float | None = None,
                      keep: bool = False) -> None:
        """CONDITION_YAW: turn to ``yaw_deg`` at ``rate_deg_s`` capped at ATC_SLEW_YAW
        (ignored on 3.x, which turns at ATC_SLEW_YAW); ``keep`` re-asserts the mode only."""
        self._yaw_mode = "fixed"
        self._yaw_fixed = yaw_deg % 360.0
        if not keep:
            honoured = rate_deg_s is not None and rate_deg_s > 0 and self.personality.condition_yaw_rate
            self._yaw_rate_override = min(rate_deg_s, self.settings.yaw_rate_deg_s) if honoured else None

    def _roi_bearing_deg(self) -> float | None:
        """Bearing from the vehicle to the ROI (None when it is straight above or below)."""
        de, dn = self._roi_enu[0] - self.pm.e_m, self._roi_enu[1] - self.pm.n_m
        if math.hypot(de, dn) < 1e-3:
            return None
        return heading_to_deg(de, dn)

    def _point_mount_at_roi(self) -> None:
        """GPS-point mode: the mount's pitch (and earth-frame yaw) toward the ROI."""
        de, dn = self._roi_enu[0] - self.pm.e_m, self._roi_enu[1] - self.pm.n_m
        du = self._roi_enu[2] - self.pm.u_m
        pitch = math.degrees(math.atan2(du, math.hypot(de, dn)))
        bearing = self._roi_bearing_deg()
        self.gimbal.command(pitch, self.pm.heading_deg if bearing is None else bearing, yaw_lock=True)

    def _step(self, dt: float) -> None:
        s = self.settings
        airborne = self.armed and not self.crashed and (not self.pm.landed or self._wants_up())
        if self.mode == "AUTO" and (self.armed or self.executor.nav_loaded):
            self.executor.update()
        target, speed, climb, descent = None, self._speed_m_s, s.climb_rate_m_s, s.descent_rate_m_s
        g = self._guide
        kind = g.get("kind")
        heading_target = None
        if kind in ("goto", "hold", "takeoff"):
            target = g["target"]
            if kind == "goto":
                if g.get("yaw") is not None:
                    heading_target = g["yaw"]
                elif self._yaw_mode == "next_wp":
                    de, dn = target[0] - self.pm.e_m, target[1] - self.pm.n_m
                    if math.hypot(de, dn) > 2.0:
                        heading_target = heading_to_deg(de, dn)
        elif kind == "land":
            xy = g.get("xy") or (self.pm.e_m, self.pm.n_m)
            target = (xy[0], xy[1], -10.0)
            if math.hypot(xy[0] - self.pm.e_m, xy[1] - self.pm.n_m) > 1.0:
                target = (xy[0], xy[1], self.pm.u_m)  # reposition first
            high = self.pm.u_m - self._home_up() > 10.0
            descent = s.descent_rate_m_s if high else s.land_speed_m_s
        elif kind == "rtl":
            hx, hy, hu = self.home_enu()
            rtl_u = hu + s.rtl_alt_m
            if g["phase"] == "climb":
                target = (self.pm.e_m, self.pm.n_m, max(rtl_u, self.pm.u_m))
                near = math.hypot(hx - self.pm.e_m, hy - self.pm.n_m) < 2.0
                if self.pm.u_m >= rtl_u - 0.3 or near:
                    g["phase"] = "return"
                    g["alt"] = max(rtl_u, self.pm.u_m) if self.pm.u_m > rtl_u else rtl_u
            if g["phase"] == "return":
                target = (hx, hy, g.get("alt", rtl_u))
                de, dn = hx - self.pm.e_m, hy - self.pm.n_m
                if math.hypot(de, dn) > 2.0:
                    heading_target = heading_to_deg(de, dn)
                if math.hypot(de, dn) < 0.5:
                    g["phase"] = "land"
            if g["phase"] == "land":
                target = (hx, hy, -10.0)
                descent = s.descent_rate_m_s if self.pm.u_m - hu > 10.0 else s.land_speed_m_s
        yaw_rate = s.yaw_rate_deg_s
        if self.personality.name == "ardupilot":
            if self._mode_seen == "AUTO" and self.mode != "AUTO" and self._mount_mode != "default":
                self._mount_mode = "default"  # leaving AUTO: the mount to its default mode (ModeAuto::exit)
            self._mode_seen = self.mode
        auto_yaw = self.mode in ("AUTO", "GUIDED") or self.personality.name != "ardupilot"
        if kind in ("goto", "hold") and g.get("yaw") is None and auto_yaw:
            if self._yaw_mode == "fixed" and self._yaw_fixed is not None:
                heading_target = self._yaw_fixed
                yaw_rate = self._yaw_rate_override or s.yaw_rate_deg_s
            elif self._yaw_mode == "angle" and self._yaw_angle is not None:
                heading_target = self._yaw_angle
            elif self._yaw_mode == "roi" and self._roi_enu is not None:
                heading_target = self._roi_bearing_deg()
        self._heading_target = heading_target
        if kind == "takeoff":
            speed = 0.0
        wind = self.wind.step(dt) if airborne else (0.0, 0.0)
        airspeed = self.pm.step(
            dt, target, speed_m_s=speed, climb_m_s=climb, descent_m_s=descent,
            accel_m_s2=s.accel_m_s2, max_speed_m_s=s.max_speed_m_s,
            wind_en_m_s=wind,
            heading_target_deg=heading_target, yaw_rate_deg_s=yaw_rate, airborne=airborne)
        if self._mount_mode == "gps" and self._roi_enu is not None:
            self._point_mount_at_roi()
        self.gimbal.step(dt, self.pm.heading_deg)
        self.battery.step(dt, airborne=airborne, armed=self.armed, airspeed_m_s=airspeed)
        # touchdown
        if self.armed and kind in ("land", "rtl") and self.pm.u_m <= 0.02 + max(0.0, 0.0):
            if kind == "land" or g.get("phase") == "land":
                self.pm.u_m = 0.0
                self.pm.vu_m_s = 0.0
                self.armed = False
                self._guide = {"kind": "idle"}
                self._statustext("Landed, disarmed")
        # takeoff done (PX4 AUTO.TAKEOFF -> AUTO.LOITER)
        if kind == "takeoff" and self.mode == "TAKEOFF" and self.pm.u_m >= g["target"][2] - 0.3:
            self.mode = "LOITER"
            self.guide_hold()
            self._after_mode_change()
        self._sim_failsafes()
        self._capture_step()

    def _wants_up(self) -> bool:
        g = self._guide
        kind = g.get("kind")
        return kind in ("takeoff", "goto", "hold") and g["target"][2] > self.pm.u_m + 0.05

    def _landed_state(self) -> int:
        if not self.armed or self.pm.landed and not self._wants_up():
            return M.MAV_LANDED_STATE_ON_GROUND
        kind = self._guide.get("kind")
        if kind == "land" or (kind == "rtl" and self._guide.get("phase") == "land"):
            return M.MAV_LANDED_STATE_LANDING
        if kind == "takeoff":
            return M.MAV_LANDED_STATE_TAKEOFF
        return M.MAV_LANDED_STATE_IN_AIR

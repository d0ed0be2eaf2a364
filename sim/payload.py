"""The payload and speed DO commands: speed changes, gimbal pointing, ROI, photos.

The same code runs a DO item of the mission (``sim.executor``) and a COMMAND_LONG /
COMMAND_INT (``sim.commands``): DO_CHANGE_SPEED, DO_MOUNT_CONTROL, DO_SET_ROI (and on
ArduCopter 4.x DO_SET_ROI_LOCATION / DO_SET_ROI_NONE), DO_GIMBAL_MANAGER_PITCHYAW (PX4:
yaw lock flag in p5), DO_DIGICAM_CONTROL (a photo when p5 "shoot" is set),
IMAGE_START_CAPTURE (one photo, or one every p2 simulated seconds, p3 of them or until
IMAGE_STOP_CAPTURE) and IMAGE_STOP_CAPTURE. Other DO commands (servo, relay...) are
accepted and ignored. Every photo is recorded by the camera (``SimVehicle.photos``: the
true position, heading and gimbal angles at the shutter) and announced with
CAMERA_IMAGE_CAPTURED.

ArduCopter (the personality's version, :mod:`sim.personality`):

- DO_SET_ROI / DO_SET_ROI_LOCATION: a location (mission item: x/y degE7 and z in its
  frame; COMMAND_LONG: p5/p6 degrees, p7 metres above home; COMMAND_INT: its frame) sets
  the region of interest (``sim.guidance.set_roi``: ``AutoYaw::set_roi``); the zero
  location (lat, lon and alt all 0), and DO_SET_ROI_NONE, clears it. 3.x knows only
  DO_SET_ROI (``Copter::start_command``); the others are skipped there.
- DO_MOUNT_CONTROL: the mount to MAVLink targeting at pitch p1, yaw p3 (body frame); on a
  mount without a yaw axis 3.6-4.5 also turn the vehicle to p3 as a heading, master by
  p3 from its yaw target, 3.x not at all (``ModeAuto::do_mount_control`` /
  ``Copter::do_mount_control``); ignored without a mount (PR 16864).

PX4: ROI commands are accepted and ignored (the PX4 dialect aims by heading).
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.camera import Photo
from sim.executor import (
    DO_CHANGE_SPEED,
    DO_DIGICAM_CONTROL,
    DO_GIMBAL_MANAGER_PITCHYAW,
    DO_MOUNT_CONTROL,
    DO_SET_ROI,
    DO_SET_ROI_LOCATION,
    DO_SET_ROI_NONE,
    IMAGE_START_CAPTURE,
    IMAGE_STOP_CAPTURE,
)
from sim.mission_item import AMSL_FRAMES
from sim.results import ACCEPTED, UNSUPPORTED

#: The ROI commands of MAVLink (which of them a vehicle knows: ``Personality.roi_commands``).
ROI_COMMANDS = (DO_SET_ROI, DO_SET_ROI_LOCATION, DO_SET_ROI_NONE)

M = mavlink


class PayloadMixin:
    """DO commands of :class:`sim.vehicle.SimVehicle`.

    Owns ``_capture`` (the running interval capture, or None) and ``_photo_index``;
    sets ``_speed_m_s``; commands ``gimbal``; records into ``camera``.
    """

    def do_command(self, cmd: int, p, *, seq: int = -1, frame: int = 0, int_coords: bool = False) -> int:
        """Execute a DO command (mission item or command); return a MAV_RESULT.

        ``p`` : (p1, p2, p3, p4, x, y, z); ``int_coords``: x/y are degE7 (mission items,
        COMMAND_INT), else degrees (COMMAND_LONG); ``frame`` : the MAV_FRAME of z.
        """
        p1, p2, p3 = p[0], p[1], p[2]
        if cmd == DO_CHANGE_SPEED:
            if p2 > 0:
                self._speed_m_s = min(float(p2), self.settings.max_speed_m_s)
            return ACCEPTED
        if cmd in ROI_COMMANDS:
            return self._roi_command(cmd, p, frame=frame, int_coords=int_coords)
        if cmd == DO_MOUNT_CONTROL:
            return self._mount_control(p1, p3)
        if cmd == DO_GIMBAL_MANAGER_PITCHYAW:
            pitch = p1 if math.isfinite(p1) else self.gimbal.target_pitch_deg
            yaw = p2 if math.isfinite(p2) else self.gimbal.target_yaw_deg
            flags = int(p[4]) if len(p) > 4 and math.isfinite(p[4]) else 0
            self.gimbal.command(pitch, yaw, yaw_lock=bool(flags & M.GIMBAL_MANAGER_FLAGS_YAW_LOCK))
            return ACCEPTED
        if cmd == DO_DIGICAM_CONTROL:
            shot = p[4] if len(p) > 4 else 0
            if shot:
                self.take_photo(seq)
            return ACCEPTED
        if cmd == IMAGE_START_CAPTURE:
            interval, total = float(p2), int(round(p3))
            if total == 1 or interval <= 0:
                self.take_photo(seq)
                self._capture = None
            else:
                self.take_photo(seq)
                self._capture = {"interval": interval, "left": (total - 1) if total > 0 else -1,
                                 "next": self.sim_time_s + interval, "seq": seq}
            return ACCEPTED
        if cmd == IMAGE_STOP_CAPTURE:
            self._capture = None
            return ACCEPTED
        return ACCEPTED  # ROI, servo, relay...: accepted and ignored in a mission

    def _roi_command(self, cmd: int, p, *, frame: int, int_coords: bool) -> int:
        if self.personality.name != "ardupilot":
            return ACCEPTED  # PX4: accepted, ignored
        if cmd not in self.personality.roi_commands:
            return UNSUPPORTED  # a mission item the version skips
        lat = p[4] / 1e7 if int_coords else p[4]
        lon = p[5] / 1e7 if int_coords else p[5]
        alt = p[6]
        if cmd == DO_SET_ROI_NONE or (lat == 0 and lon == 0 and alt == 0):
            self.set_roi(None)
            return ACCEPTED
        e, n = self._enu(lat, lon)
        up = alt - self._origin[2] if frame in AMSL_FRAMES else alt + self._home_up()
        self.set_roi((e, n, up))
        return ACCEPTED

    def _mount_control(self, pitch_deg: float, yaw_deg: float) -> int:
        if not self.config.mount:
            return ACCEPTED  # no mount: ignored
        self._mount_mode = "mavlink"
        self.gimbal.command(pitch_deg, yaw_deg, yaw_lock=False)
        how = self.personality.mount_control_yaw if not self.gimbal.has_pan else None
        if how == "absolute":
            self.set_angle_yaw(yaw_deg)
        elif how == "offset":
            self.set_angle_yaw(self.yaw_target_deg() + yaw_deg)
        return ACCEPTED

    def take_photo(self, seq: int = -1) -> Photo:
        e, n, u = self._gps_enu()
        lat, lon, alt = self._geodetic(e, n, u)
        ph = Photo(time_s=self.sim_time_s, lat=lat, lon=lon, alt=alt,
                   rel_alt=u - self._home_up(), gimbal_pitch_deg=self.gimbal.pitch_deg,
                   gimbal_yaw_deg=self.gimbal.yaw_deg, heading_deg=self.pm.heading_deg,
                   index=self._photo_index, seq=seq)
        self._photo_index += 1
        self.camera.record(ph)
        q = ph.camera_q_wxyz  # the camera's earth-frame attitude (sim.camera)
        self._send(self._mav.camera_image_captured_encode(
            self._boot_ms(), int(time.time() * 1e6), 0, int(round(lat * 1e7)),
            int(round(lon * 1e7)), int(round(alt * 1000)), int(round(ph.rel_alt * 1000)), q,
            ph.index, 1, b""))
        return ph

    def _capture_step(self) -> None:
        """Take the interval capture's next photo when it is due (every simulation step)."""
        cap = self._capture
        if cap is not None and self.sim_time_s >= cap["next"]:
            self.take_photo(cap["seq"])
            cap["next"] += cap["interval"]
            if cap["left"] > 0:
                cap["left"] -= 1
                if cap["left"] == 0:
                    self._capture = None

"""The payload and speed DO commands: speed changes, gimbal pointing, photos.

The same code runs a DO item of the mission (``sim.executor``) and a COMMAND_LONG /
COMMAND_INT (``sim.commands``): DO_CHANGE_SPEED, DO_MOUNT_CONTROL (ArduPilot: pitch,
roll, yaw in the body frame), DO_GIMBAL_MANAGER_PITCHYAW (PX4: yaw lock flag in p5),
DO_DIGICAM_CONTROL (a photo when p5 "shoot" is set), IMAGE_START_CAPTURE (one photo,
or one every p2 simulated seconds, p3 of them or until IMAGE_STOP_CAPTURE) and
IMAGE_STOP_CAPTURE. Other DO commands (ROI, servo, relay...) are accepted and ignored.
Every photo is recorded by the camera (``SimVehicle.photos``) and announced with
CAMERA_IMAGE_CAPTURED.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.camera import Photo
from sim.executor import (DO_CHANGE_SPEED, DO_DIGICAM_CONTROL, DO_GIMBAL_MANAGER_PITCHYAW,
                          DO_MOUNT_CONTROL, IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE)
from sim.results import ACCEPTED

M = mavlink


class PayloadMixin:
    """DO commands of :class:`sim.vehicle.SimVehicle`.

    Owns ``_capture`` (the running interval capture, or None) and ``_photo_index``;
    sets ``_speed_m_s``; commands ``gimbal``; records into ``camera``.
    """

    def do_command(self, cmd: int, p, *, seq: int = -1) -> int:
        """Execute a DO command (mission item or command); return a MAV_RESULT."""
        p1, p2, p3, p4 = p[0], p[1], p[2], p[3]
        if cmd == DO_CHANGE_SPEED:
            if p2 > 0:
                self._speed_m_s = min(float(p2), self.settings.max_speed_m_s)
            return ACCEPTED
        if cmd == DO_MOUNT_CONTROL:
            # ArduPilot: p1 pitch, p2 roll, p3 yaw (body frame); p7 (mount mode) ignored
            self.gimbal.command(p1, p3, yaw_lock=False)
            return ACCEPTED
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

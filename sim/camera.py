"""The camera: records every photo the vehicle takes.

A photo is taken instantly (no exposure or storage delay) and reported with
CAMERA_IMAGE_CAPTURED; the vehicle keeps the full list in ``SimVehicle.photos``.

CAMERA_IMAGE_CAPTURED.q is the camera's attitude in the earth frame: the rotation from
the camera body frame (x along the optical axis, y right, z down) to NED, w x y z
(common.xml: "Quaternion of camera orientation (w, x, y, z order, zero-rotation is
1, 0, 0, 0)", i.e. a level camera looking north). PX4 fills it so
(src/modules/camera_feedback/CameraFeedback.cpp, ``CameraFeedback::Run``: the
gimbal's attitude, its yaw rotated by the vehicle's heading unless the gimbal reports
an earth-frame yaw lock; the vehicle's attitude without a gimbal), and ArduPilot
builds the same earth-frame quaternion for its camera's field of view
(libraries/AP_Camera/AP_Camera_Backend.cpp, ``send_camera_fov_status``: the AHRS yaw
times the mount's attitude). The simulated gimbal holds roll level and its pitch in
the earth frame, so the camera's attitude is roll 0, pitch = gimbal pitch, yaw =
vehicle heading + gimbal yaw (:attr:`Photo.camera_q_wxyz`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from sim.local_frame import q_from_euler


@dataclass(frozen=True)
class Photo:
    """One photo: simulated time, where the vehicle was, and where the camera looked.

    ``alt`` is AMSL metres, ``rel_alt`` metres above home; ``gimbal_yaw_deg`` is relative
    to the vehicle's nose (body frame), ``heading_deg`` the vehicle's compass heading,
    so the camera's compass bearing is ``heading_deg + gimbal_yaw_deg``.
    ``seq`` is the mission item that triggered it (-1 for a command outside a mission).
    """

    time_s: float
    lat: float
    lon: float
    alt: float
    rel_alt: float
    gimbal_pitch_deg: float
    gimbal_yaw_deg: float
    heading_deg: float
    index: int = 0
    seq: int = -1

    @property
    def bearing_deg(self) -> float:
        """Compass bearing of the optical axis, [0, 360)."""
        return (self.heading_deg + self.gimbal_yaw_deg) % 360.0

    @property
    def camera_q_wxyz(self) -> list[float]:
        """The camera's earth-frame attitude as CAMERA_IMAGE_CAPTURED.q carries it
        (camera FRD -> NED, w x y z; see the module docstring)."""
        return q_from_euler(0.0, self.gimbal_pitch_deg, self.heading_deg + self.gimbal_yaw_deg)


class Camera:
    """Thread-safe photo log."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._photos: list[Photo] = []

    def record(self, photo: Photo) -> None:
        with self._lock:
            self._photos.append(photo)

    @property
    def count(self) -> int:
        with self._lock:
            return len(self._photos)

    def photos(self) -> list[Photo]:
        with self._lock:
            return list(self._photos)

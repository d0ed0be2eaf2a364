"""The camera: records every photo the vehicle takes.

A photo is taken instantly (no exposure or storage delay) and reported with
CAMERA_IMAGE_CAPTURED; the vehicle keeps the full list in ``SimVehicle.photos``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass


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

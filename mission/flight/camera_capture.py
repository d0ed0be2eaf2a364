"""A photo as the camera reports it: CAMERA_IMAGE_CAPTURED decoded (:func:`photo_from_capture`).

The message carries where the photo was taken (lat, lon in degE7, alt AMSL and
relative in mm), the autopilot's ``time_boot_ms`` and ``q``, the camera's attitude in
the earth frame (camera FRD -> NED, w x y z; zero rotation a level camera looking
north; the conventions are in :mod:`mission.telemetry.attitude` and, for how PX4 and
ArduPilot fill it, :mod:`sim.camera`). From ``q`` the photo gets the camera's heading
(the optical axis' compass bearing), pitch and roll.

The gimbal angles relative to the vehicle (``gimbal_pitch_deg``, ``gimbal_yaw_deg``,
what the plan's mission items command) are derived: the pitch is the camera's (the
gimbal holds it in the earth frame); the yaw is the camera's heading less the
vehicle's heading at the shot, when the attitude samples around the shot (on the
autopilot's clock) show the vehicle was not turning
(:meth:`mission.flight.attitude_feed.AttitudeFeed.steady_heading_at`). Without ``q``,
looking within 5 deg of straight down (where the optical axis has no bearing), or
with the vehicle turning or its heading unknown at the shot, they are the gimbal's last
reported status (GIMBAL_DEVICE_ATTITUDE_STATUS / MOUNT_STATUS: body-frame angles, but
sent too slowly to follow a gimbal that moves at a high time warp). The camera's own
attitude (``camera_*``) never depends on these choices.

A capture arrives before the attitude sample that follows the shot (the autopilot
sends both, in that order, at the end of its cycle), so :class:`PendingCaptures` holds
each one until an attitude sample at or after the shot's time has come (the heading is
then interpolated, not taken from the sample before, up to one attitude interval
earlier while the vehicle may be turning), for at most ``CAPTURE_WAIT_S`` of wall time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mission.flight.attitude_feed import AttitudeFeed
from mission.telemetry.attitude import camera_attitude_deg, valid_quat, wrap180

#: Looking at least this steeply up or down, the gimbal yaw comes from its status.
STEEP_PITCH_DEG = 85.0
#: Wall seconds a capture waits for the attitude sample after the shot.
CAPTURE_WAIT_S = 0.5


@dataclass(frozen=True)
class Photo:
    """A photo the camera reported (CAMERA_IMAGE_CAPTURED).

    camera_q_ned : the camera's earth-frame attitude (camera FRD -> NED, w x y z), or
        None when the message carried none.
    camera_heading_deg, camera_pitch_deg, camera_roll_deg : from it (NaN without it).
    vehicle_time_s : the autopilot's ``time_boot_ms`` of the shot, in seconds (None: 0
        or missing).
    gimbal_pitch_deg, gimbal_yaw_deg : relative to the vehicle (see the module doc).
    """

    index: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    rel_alt_m: float
    success: bool
    gimbal_pitch_deg: float
    gimbal_yaw_deg: float
    camera_q_ned: tuple[float, float, float, float] | None = None
    camera_heading_deg: float = math.nan
    camera_pitch_deg: float = math.nan
    camera_roll_deg: float = math.nan
    vehicle_time_s: float | None = None


def photo_from_capture(f: dict[str, Any], *, feed: AttitudeFeed, gimbal_pitch_deg: float,
                       gimbal_yaw_deg: float, default_index: int) -> Photo:
    """The photo of a decoded CAMERA_IMAGE_CAPTURED (``f``: its fields by name).

    ``feed`` gives the vehicle's heading at the shot; ``gimbal_pitch_deg`` and
    ``gimbal_yaw_deg`` are the gimbal's last reported status (the fall-back)."""
    q = f.get("q")
    cam_q = None
    heading = pitch = roll = math.nan
    t_ms = f.get("time_boot_ms")
    vehicle_time_s = float(t_ms) / 1e3 if t_ms else None
    gp, gy = gimbal_pitch_deg, gimbal_yaw_deg
    if q is not None and valid_quat(q):
        n = math.sqrt(sum(float(c) ** 2 for c in q))
        cam_q = tuple(float(c) / n for c in q)
        heading, pitch, roll = (float(a) for a in camera_attitude_deg(cam_q))
        gp = pitch
        if abs(pitch) < STEEP_PITCH_DEG:
            nose = feed.steady_heading_at(vehicle_time_s)
            if nose is not None:
                gy = float(wrap180(heading - nose))
    return Photo(
        index=int(f.get("image_index", default_index)),
        lat_deg=float(f.get("lat", 0)) / 1e7,
        lon_deg=float(f.get("lon", 0)) / 1e7,
        alt_amsl_m=float(f.get("alt", 0)) / 1e3,
        rel_alt_m=float(f.get("relative_alt", 0)) / 1e3,
        success=int(f.get("capture_result", 1)) == 1,
        gimbal_pitch_deg=gp,
        gimbal_yaw_deg=gy,
        camera_q_ned=cam_q,
        camera_heading_deg=heading,
        camera_pitch_deg=pitch,
        camera_roll_deg=roll,
        vehicle_time_s=vehicle_time_s,
    )


class PendingCaptures:
    """Decoded CAMERA_IMAGE_CAPTURED fields waiting for the attitude after the shot (see
    the module docstring); released in arrival order."""

    def __init__(self, *, wait_s: float = CAPTURE_WAIT_S) -> None:
        self.wait_s = float(wait_s)
        self._items: list[tuple[dict[str, Any], float]] = []

    def __len__(self) -> int:
        return len(self._items)

    def add(self, fields: dict[str, Any], now_s: float) -> None:
        self._items.append((fields, now_s))

    def due(self, feed: AttitudeFeed, now_s: float, *, flush: bool = False) -> list[dict[str, Any]]:
        """The captures that can be decoded now: the feed has a sample at or after the
        shot, or has no timed samples to wait for, or the capture waited ``wait_s``
        (``flush``: all of them)."""
        last = feed.last_vehicle_time_s
        untimed = feed.latest is None or feed.latest.vehicle_time_s is None
        out: list[dict[str, Any]] = []
        while self._items:
            fields, t = self._items[0]
            shot_ms = fields.get("time_boot_ms")
            ready = (flush or untimed or not shot_ms or last is None or last >= float(shot_ms) / 1e3
                     or now_s - t >= self.wait_s)
            if not ready:
                break
            out.append(fields)
            self._items.pop(0)
        return out

"""A photo as the autopilot reports it: CAMERA_IMAGE_CAPTURED (:func:`photo_from_capture`)
or CAMERA_FEEDBACK (:func:`photo_from_feedback`) decoded into one :class:`Photo`.

Which autopilot sends which (the firmware sources are in :mod:`sim.personality`): PX4
sends CAMERA_IMAGE_CAPTURED (its camera_feedback module and the mavlink stream of the
same name); ArduPilot sends CAMERA_FEEDBACK, every generation (3.x
``AP_Camera::send_feedback``, 4.x ``AP_Camera_Backend::send_camera_feedback``), and
CAMERA_IMAGE_CAPTURED only from a separate MAVLink camera component. A 3DR Solo reports
its photos with CAMERA_FEEDBACK alone. :attr:`Photo.source` says which message a photo
came from (``camera_image_captured`` | ``camera_feedback``).

CAMERA_IMAGE_CAPTURED carries where the photo was taken (lat, lon in degE7, alt AMSL and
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

CAMERA_FEEDBACK carries the position (lat/lng degE7, alt_msl and alt_rel in metres),
the image index (img_idx, from 1 on ArduPilot), the **vehicle's** roll, pitch and yaw
from the AHRS at the shot (degrees; yaw in [0, 360) on 3.x, (-180, 180] on 4.x) and
time_usec, the GPS time of the shot in microseconds since the Unix epoch
(``gps.time_epoch_usec()``), not the boot clock. The camera's earth-frame attitude is
built from it: heading = the vehicle's yaw (from the message) + the gimbal's yaw
relative to the nose, pitch = the gimbal's pitch, roll 0 (the gimbal holds roll and
pitch in the earth frame, as the Solo's gimbal and ArduPilot's stabilised mounts do;
for the Solo's pitch-only gimbal the gimbal yaw is 0 and the camera's bearing is the
vehicle's heading). The gimbal's angles at the shot are those of the latest gimbal
status at or before the shot (:meth:`GimbalHistory.at`; the nearest after it when none
came in the second before): by the autopilot's clock when both have it
(GIMBAL_DEVICE_ATTITUDE_STATUS.time_boot_ms; the shot's boot time from time_usec and
SYSTEM_TIME, :class:`BootClock`), else by arrival (MOUNT_STATUS, ArduCopter 3.x, has no
timestamp). Without any gimbal status the camera is taken as fixed to the body, the
vehicle's attitude as the message gives it. ``vehicle_time_s`` is the shot's boot time
(None before the first SYSTEM_TIME).

Why the status before the shot, not the nearest: a photo is taken at the end of a hold
at its waypoint, with the gimbal settled, and the mission's next items (the next ROI or
DO_MOUNT_CONTROL) start moving it at once, so a status after the shot shows the gimbal
already on its way to the next camera. Measured on the default scenario at time warp
20 (56 photos, statuses 0.4 flight seconds apart): the nearest status was up to 2.9 deg
off the simulator's gimbal at the shot, interpolating between the two up to 2.2 deg, the
latest before it (this rule) 0.02 deg.

A capture arrives before the attitude sample that follows the shot (the autopilot
sends both, in that order, at the end of its cycle), so :class:`PendingCaptures` holds
each one until an attitude sample at or after the shot's time has come (the heading is
then interpolated, not taken from the sample before, up to one attitude interval
earlier while the vehicle may be turning), for at most ``CAPTURE_WAIT_S`` of wall time;
a feedback likewise waits for the gimbal status after the shot
(:mod:`mission.flight.photo_feed`).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from mission.flight.attitude_feed import AttitudeFeed
from mission.telemetry.attitude import (
    camera_attitude_deg,
    euler_deg_from_quat,
    quat_from_euler_deg,
    valid_quat,
    wrap180,
)

#: Looking at least this steeply up or down, the gimbal yaw comes from its status.
STEEP_PITCH_DEG = 85.0
#: Wall seconds a capture waits for the attitude sample after the shot.
CAPTURE_WAIT_S = 0.5
#: The messages a photo record can come from (:attr:`Photo.source`).
PHOTO_SOURCES = ("camera_image_captured", "camera_feedback")
#: Gimbal status samples kept for :meth:`GimbalHistory.at`.
GIMBAL_HISTORY = 64


@dataclass(frozen=True)
class Photo:
    """A photo the autopilot reported (CAMERA_IMAGE_CAPTURED or CAMERA_FEEDBACK).

    camera_q_ned : the camera's earth-frame attitude (camera FRD -> NED, w x y z), or
        None when the message carried none (CAMERA_IMAGE_CAPTURED without q).
    camera_heading_deg, camera_pitch_deg, camera_roll_deg : from it (NaN without it).
    vehicle_time_s : the autopilot's ``time_boot_ms`` of the shot, in seconds (None: 0
        or missing).
    gimbal_pitch_deg, gimbal_yaw_deg : relative to the vehicle (see the module doc).
    source : the message, one of :data:`PHOTO_SOURCES`.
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
    source: str = "camera_image_captured"

    def __post_init__(self) -> None:
        if self.source not in PHOTO_SOURCES:
            raise ValueError(f"source must be one of {', '.join(PHOTO_SOURCES)}, got {self.source!r}")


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


@dataclass(frozen=True)
class GimbalSample:
    """One gimbal status: angles relative to the vehicle (deg; yaw relative to the
    nose), the autopilot's time of it (None: MOUNT_STATUS has none) and its arrival
    (``time.monotonic()``)."""

    pitch_deg: float
    yaw_deg: float
    vehicle_time_s: float | None
    received_s: float


class GimbalHistory:
    """The last gimbal statuses, to find the gimbal at a shot (module docstring)."""

    def __init__(self, *, size: int = GIMBAL_HISTORY) -> None:
        self._samples: deque[GimbalSample] = deque(maxlen=int(size))

    def __len__(self) -> int:
        return len(self._samples)

    def add(self, sample: GimbalSample) -> None:
        if (self._samples and sample.vehicle_time_s is not None
                and sample.vehicle_time_s < (self._samples[-1].vehicle_time_s or 0.0)):
            self._samples.clear()  # the autopilot rebooted: its clock restarted
        self._samples.append(sample)

    def has_after(self, vehicle_time_s: float | None, received_s: float) -> bool:
        """Whether a status at or after the shot has come (by the autopilot's clock when
        the shot and the latest status both have it, else by arrival)."""
        if not self._samples:
            return False
        last = self._samples[-1]
        if vehicle_time_s is not None and last.vehicle_time_s is not None:
            return last.vehicle_time_s >= vehicle_time_s
        return last.received_s > received_s

    def at(self, vehicle_time_s: float | None, received_s: float, *, max_gap_s: float = 1.0) -> GimbalSample | None:
        """The gimbal at the shot: the latest status at or before it, if within
        ``max_gap_s`` (flight seconds) of it, else the nearest status (module
        docstring); by the autopilot's clock when the shot and the statuses have it,
        else by arrival (no gap limit). None without any status."""
        timed = [g for g in self._samples if g.vehicle_time_s is not None]
        if vehicle_time_s is not None and timed:
            key, t, pool = (lambda g: g.vehicle_time_s), vehicle_time_s, timed
        elif self._samples:
            key, t, pool, max_gap_s = (lambda g: g.received_s), received_s, list(self._samples), math.inf
        else:
            return None
        i = bisect.bisect_right([key(g) for g in pool], t)
        if i > 0 and t - key(pool[i - 1]) <= max_gap_s:
            return pool[i - 1]
        near = [pool[j] for j in (i - 1, i) if 0 <= j < len(pool)]
        return min(near, key=lambda g: abs(key(g) - t))


class BootClock:
    """The autopilot's boot clock against its GPS/UTC clock, from SYSTEM_TIME
    (time_unix_usec, time_boot_ms): turns CAMERA_FEEDBACK.time_usec into boot seconds."""

    def __init__(self) -> None:
        self.offset_us: int | None = None

    def update(self, fields: dict[str, Any]) -> None:
        """Take a decoded SYSTEM_TIME; one without UTC (time_unix_usec 0: no GPS time
        yet) is ignored."""
        unix_us, boot_ms = int(fields.get("time_unix_usec", 0) or 0), fields.get("time_boot_ms")
        if unix_us > 0 and boot_ms is not None:
            self.offset_us = unix_us - int(boot_ms) * 1000

    def boot_s(self, utc_us: int | None) -> float | None:
        """Boot seconds of a UTC time in microseconds (None: unknown)."""
        if self.offset_us is None or not utc_us:
            return None
        t = (int(utc_us) - self.offset_us) / 1e6
        return t if t >= 0 else None


def photo_from_feedback(f: dict[str, Any], *, gimbal: GimbalSample | None,
                        vehicle_time_s: float | None, default_index: int) -> Photo:
    """The photo of a decoded CAMERA_FEEDBACK (``f``: its fields by name).

    ``gimbal`` : the gimbal at the shot (:meth:`GimbalHistory.at`; None: no gimbal,
    the camera is fixed to the body); ``vehicle_time_s`` : the shot's boot time (:class:`BootClock`).
    The camera's attitude: heading = vehicle yaw + gimbal yaw, pitch = gimbal pitch,
    roll 0 (module docstring)."""
    yaw = float(f.get("yaw", math.nan))
    if gimbal is not None:
        gp, gy, roll = float(gimbal.pitch_deg), float(wrap180(gimbal.yaw_deg)), 0.0
        pitch = gp
    else:  # a camera fixed to the body looks where the vehicle does
        gp, gy = math.nan, math.nan
        roll, pitch = float(f.get("roll", 0.0)), float(f.get("pitch", 0.0))
    cam_q = None
    heading = cam_pitch = cam_roll = math.nan
    if math.isfinite(yaw) and math.isfinite(pitch):
        q = quat_from_euler_deg(roll, pitch, yaw + (gy if math.isfinite(gy) else 0.0))
        cam_q = tuple(float(c) for c in q)
        heading, cam_pitch, cam_roll = (float(a) for a in camera_attitude_deg(cam_q))
    return Photo(
        index=int(f.get("img_idx", default_index)),
        lat_deg=float(f.get("lat", 0)) / 1e7,
        lon_deg=float(f.get("lng", 0)) / 1e7,
        alt_amsl_m=float(f.get("alt_msl", 0.0)),
        rel_alt_m=float(f.get("alt_rel", 0.0)),
        success=True,  # ArduPilot reports only the pictures it triggered
        gimbal_pitch_deg=gp,
        gimbal_yaw_deg=gy,
        camera_q_ned=cam_q,
        camera_heading_deg=heading,
        camera_pitch_deg=cam_pitch,
        camera_roll_deg=cam_roll,
        vehicle_time_s=vehicle_time_s,
        source="camera_feedback",
    )


def gimbal_from_status(f: dict[str, Any], *, vehicle_yaw_deg: float) -> tuple[float, float, float, float | None] | None:
    """(roll, pitch, yaw relative to the nose, autopilot time in s or None) of a decoded
    GIMBAL_DEVICE_ATTITUDE_STATUS or MOUNT_STATUS (``message_name`` says which); None if
    it carries no attitude.

    GIMBAL_DEVICE_ATTITUDE_STATUS: ``q`` with yaw in the vehicle frame, or relative to
    north with GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME (2048), or YAW_LOCK (16) without
    YAW_IN_VEHICLE_FRAME (1024): made vehicle-relative with ``vehicle_yaw_deg``;
    ``time_boot_ms``. MOUNT_STATUS: pointing_a pitch, pointing_b roll, pointing_c yaw
    (body frame), centidegrees, no timestamp."""
    if f.get("message_name") == "MOUNT_STATUS":
        if "pointing_a" not in f:
            return None
        return (float(f.get("pointing_b", 0)) / 100, float(f["pointing_a"]) / 100,
                float(wrap180(float(f.get("pointing_c", 0)) / 100)), None)
    q = f.get("q")
    if not q or len(q) != 4 or any(v is None or not math.isfinite(float(v)) for v in q):
        return None
    roll, pitch, yaw = (float(a) for a in euler_deg_from_quat([float(v) for v in q]))
    flags = int(f.get("flags", 0))
    if (flags & 2048 or (flags & 16 and not flags & 1024)) and math.isfinite(vehicle_yaw_deg):
        yaw = yaw - vehicle_yaw_deg
    t_ms = f.get("time_boot_ms")
    return roll, pitch, float(wrap180(yaw)), float(t_ms) / 1e3 if t_ms else None

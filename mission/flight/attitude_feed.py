"""The vehicle's attitude from whatever the autopilot sends (:class:`AttitudeFeed`).

Autopilots differ in what they stream: PX4 sends ATTITUDE_QUATERNION and ATTITUDE by
default; ArduPilot sends ATTITUDE (its SRn_EXTRA1 group) and ATTITUDE_QUATERNION only
when asked by SET_MESSAGE_INTERVAL (see :mod:`sim.telemetry` for the firmware
sources). MAVSDK turns ATTITUDE_QUATERNION into its attitude-quaternion stream,
ATTITUDE into attitude-euler, and GLOBAL_POSITION_INT.hdg into heading
(``TelemetryImpl::process_attitude_quaternion`` / ``process_attitude`` /
``process_global_position_int``, MAVSDK 3.x / 4.x). :class:`mission.flight.vehicles.Vehicle`
subscribes to all three and offers every sample here.

Choice of source: the best source that has spoken within ``stale_s`` (wall seconds)
wins: ``quaternion`` (full attitude, the autopilot's own), then ``euler`` (the same
attitude as roll, pitch, yaw), then ``heading`` (the yaw only, roll and pitch taken as
level; a vehicle that streams neither attitude message). A sample of a worse source is
ignored while a better one is fresh, so the log never interleaves two sources. The
vehicle listens to a worse source only while no better one is fresh
(:meth:`AttitudeFeed.best_fresh`): each MAVSDK subscription costs a Python callback
per message, and the quaternion alone is the whole attitude.

Each accepted sample keeps the autopilot's own timestamp (``vehicle_time_s``: its
``time_boot_ms``, simulated time in the simulator; None for heading, which MAVSDK gives
without one), so that a camera capture stamped by the same clock finds the vehicle's
heading at the shot (:meth:`AttitudeFeed.steady_heading_at`).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

from mission.telemetry.attitude import compass_deg, valid_quat, wrap180

#: Attitude sources, best first.
SOURCES = ("quaternion", "euler", "heading")
#: A source silent this long (wall seconds) no longer outranks a worse one.
STALE_S = 1.0
#: Samples kept for :meth:`AttitudeFeed.heading_at`.
HISTORY = 256
#: Two samples around an instant within this many degrees: the vehicle was not turning.
STEADY_DEG = 1.0


@dataclass(frozen=True)
class Attitude:
    """One attitude sample.

    quat_ned : (w, x, y, z), body FRD -> NED (MAVLink's convention).
    roll_deg, pitch_deg : degrees (pitch nose up positive).
    heading_deg : compass heading of the nose, [0, 360).
    source : one of :data:`SOURCES`.
    vehicle_time_s : the autopilot's timestamp of the sample (None: not given).
    received_s : ``time.monotonic()`` when it arrived.
    """

    quat_ned: tuple[float, float, float, float]
    roll_deg: float
    pitch_deg: float
    heading_deg: float
    source: str
    vehicle_time_s: float | None
    received_s: float

    @classmethod
    def from_quaternion(cls, w: float, x: float, y: float, z: float, *, timestamp_us: int,
                        received_s: float) -> Attitude | None:
        """From MAVSDK's Quaternion (ATTITUDE_QUATERNION); None if it is not a rotation."""
        if not valid_quat((w, x, y, z)):
            return None
        n = math.sqrt(w * w + x * x + y * y + z * z)
        q = (w / n, x / n, y / n, z / n)
        roll, pitch, yaw = _euler_deg(*q)
        return cls(q, roll, pitch, compass_deg(yaw), "quaternion", _time_s(timestamp_us), received_s)

    @classmethod
    def from_euler(cls, roll_deg: float, pitch_deg: float, yaw_deg: float, *, timestamp_us: int,
                   received_s: float) -> Attitude | None:
        """From MAVSDK's EulerAngle (ATTITUDE); None if an angle is missing."""
        if not all(math.isfinite(a) for a in (roll_deg, pitch_deg, yaw_deg)):
            return None
        q = _quat(roll_deg, pitch_deg, yaw_deg)
        return cls(q, float(roll_deg), float(pitch_deg), compass_deg(yaw_deg), "euler",
                   _time_s(timestamp_us), received_s)

    @classmethod
    def from_heading(cls, heading_deg: float, *, received_s: float) -> Attitude | None:
        """From MAVSDK's Heading (GLOBAL_POSITION_INT.hdg): level, turned to the heading."""
        if not math.isfinite(heading_deg):
            return None
        q = _quat(0.0, 0.0, heading_deg)
        return cls(q, 0.0, 0.0, compass_deg(heading_deg), "heading", None, received_s)


def _euler_deg(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (deg, ZYX) of a unit body -> NED quaternion: the scalar form of
    :func:`mission.telemetry.attitude.euler_deg_from_quat` (one sample per message)."""
    roll = math.degrees(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))))
    yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return roll, pitch, yaw


def _quat(roll_deg: float, pitch_deg: float, yaw_deg: float) -> tuple[float, float, float, float]:
    """The scalar form of :func:`mission.telemetry.attitude.quat_from_euler_deg`."""
    r, p, y = (math.radians(a) / 2 for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _time_s(timestamp_us: int) -> float | None:
    return float(timestamp_us) / 1e6 if timestamp_us else None


class AttitudeFeed:
    """The vehicle's latest attitude and a short history (see the module docstring)."""

    def __init__(self, *, stale_s: float = STALE_S, history: int = HISTORY) -> None:
        self.stale_s = float(stale_s)
        self.latest: Attitude | None = None
        self._last_seen: dict[str, float] = {}
        self._history: deque[Attitude] = deque(maxlen=int(history))

    def wants(self, source: str, now_s: float) -> bool:
        """Whether a sample of ``source`` arriving at ``now_s`` (monotonic) would be
        taken: no better source spoke within ``stale_s``. Records that ``source`` spoke
        (so a caller may skip decoding a sample that would be ignored)."""
        self._last_seen[source] = now_s
        for better in SOURCES[:SOURCES.index(source)]:
            seen = self._last_seen.get(better)
            if seen is not None and now_s - seen <= self.stale_s:
                return False
        return True

    def best_fresh(self, now_s: float) -> str | None:
        """The best source that spoke within ``stale_s`` of ``now_s`` (None: none)."""
        for source in SOURCES:
            seen = self._last_seen.get(source)
            if seen is not None and now_s - seen <= self.stale_s:
                return source
        return None

    def offer(self, sample: Attitude | None) -> bool:
        """Take ``sample`` unless a better source spoke within ``stale_s``; True if taken."""
        if sample is None or not self.wants(sample.source, sample.received_s):
            return False
        self.latest = sample
        if sample.vehicle_time_s is not None:
            if self._history and sample.vehicle_time_s < (self._history[-1].vehicle_time_s or 0.0):
                self._history.clear()  # the autopilot rebooted: its clock restarted
            self._history.append(sample)
        return True

    @property
    def last_vehicle_time_s(self) -> float | None:
        """The autopilot's time of the latest sample that had one (None: none yet)."""
        return self._history[-1].vehicle_time_s if self._history else None

    def steady_heading_at(self, vehicle_time_s: float | None, *, tol_deg: float = STEADY_DEG,
                          max_gap_s: float = 2.0) -> float | None:
        """The heading (deg) at the autopilot's time ``vehicle_time_s`` if the vehicle
        was not turning then: a sample at or before it and one at or after it, each within
        ``max_gap_s``, whose headings differ by at most ``tol_deg``. None otherwise (the
        samples around a shot can be a second or more apart on a loaded link, and a turn
        between them makes any heading at the shot a guess)."""
        if vehicle_time_s is None or not self._history:
            return None
        times = [a.vehicle_time_s for a in self._history]
        i = bisect.bisect_left(times, vehicle_time_s)
        after = self._history[i] if i < len(times) else None
        if after is not None and after.vehicle_time_s == vehicle_time_s:
            return after.heading_deg
        before = self._history[i - 1] if i > 0 else None
        if before is None or after is None:
            return None
        if after.vehicle_time_s - vehicle_time_s > max_gap_s or vehicle_time_s - before.vehicle_time_s > max_gap_s:
            return None
        if abs(float(wrap180(after.heading_deg - before.heading_deg))) > tol_deg:
            return None
        return self.heading_at(vehicle_time_s, max_gap_s=max_gap_s)

    def heading_at(self, vehicle_time_s: float | None, *, max_gap_s: float = 2.0) -> float | None:
        """The heading (deg) at the autopilot's time ``vehicle_time_s``: interpolated
        between the samples around it, or the nearest sample within ``max_gap_s`` of it;
        the latest heading when the time is unknown. None without a usable sample."""
        if vehicle_time_s is None or not self._history:
            return None if self.latest is None else self.latest.heading_deg
        times = [a.vehicle_time_s for a in self._history]
        i = bisect.bisect_left(times, vehicle_time_s)
        before = self._history[i - 1] if i > 0 else None
        after = self._history[i] if i < len(times) else None
        if before is not None and after is not None:
            span = after.vehicle_time_s - before.vehicle_time_s
            f = 0.0 if span <= 0 else (vehicle_time_s - before.vehicle_time_s) / span
            turn = float(wrap180(after.heading_deg - before.heading_deg))
            return compass_deg(before.heading_deg + f * turn)
        near = before if before is not None else after
        if abs(near.vehicle_time_s - vehicle_time_s) <= max_gap_s:
            return near.heading_deg
        return None

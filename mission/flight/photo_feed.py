"""One vehicle's photos from whatever the autopilot reports (:class:`PhotoFeed`).

:class:`mission.flight.vehicles.Vehicle` hands every CAMERA_IMAGE_CAPTURED,
CAMERA_FEEDBACK, SYSTEM_TIME and gimbal status (GIMBAL_DEVICE_ATTITUDE_STATUS,
MOUNT_STATUS) here, and :meth:`PhotoFeed.release` turns the reports that are ready into
:class:`mission.flight.camera_capture.Photo` records (the decoding, and which autopilot
sends what, are in :mod:`mission.flight.camera_capture`).

Waiting. A CAMERA_IMAGE_CAPTURED waits for the attitude sample at or after the shot
(:class:`mission.flight.camera_capture.PendingCaptures`, at most ``CAPTURE_WAIT_S``
wall seconds). A CAMERA_FEEDBACK waits for the gimbal status at or after the shot, so
that a shot with no status in the second before it gets the nearest one after it, for at most
``FEEDBACK_WAIT_S`` wall seconds (ArduPilot streams the gimbal status in SRn_EXTRA3,
typically 1-4 Hz; the simulator at 2 Hz of wall time; fly-mission asks for
``mission.flight.preflight.GIMBAL_RATE_FLIGHT_HZ`` of flight time), and not at all on a
vehicle that has never sent a gimbal status.

Duplicates. A vehicle with a MAVLink camera component behind ArduPilot can send both
messages for one photo (the autopilot's CAMERA_FEEDBACK and the camera's
CAMERA_IMAGE_CAPTURED), and a message can arrive twice. A photo is dropped when one of
the last ``DUPLICATE_LOOKBACK`` records is the same shot: the same source and image
index, or another source with a shot time (the autopilot's clock) within
``SAME_SHOT_S``, or, when either lacks that time, an arrival within ``SAME_SHOT_WALL_S``
of wall time. The two sources number their images differently (ArduPilot's img_idx
counts from 1; a camera's image_index from 0 per common.xml), so the index alone does
not match across sources. The first record of a shot is kept.
"""

from __future__ import annotations

import math
from typing import Any

from mission.flight.attitude_feed import AttitudeFeed
from mission.flight.camera_capture import (
    BootClock,
    GimbalHistory,
    GimbalSample,
    PendingCaptures,
    Photo,
    photo_from_capture,
    photo_from_feedback,
)

#: Wall seconds a CAMERA_FEEDBACK waits for the gimbal status after the shot.
FEEDBACK_WAIT_S = 1.0
#: Records compared with a new one for a duplicate.
DUPLICATE_LOOKBACK = 8
#: Two reports of other sources this close on the autopilot's clock are one shot.
SAME_SHOT_S = 0.05
#: ... or, without that clock, arriving this close in wall time.
SAME_SHOT_WALL_S = 0.1
#: The arrival time stored with a pending CAMERA_IMAGE_CAPTURED's fields.
ARRIVAL_KEY = "_received_s"


class PhotoFeed:
    """The photos of one vehicle (module docstring); ``photos`` is the record list."""

    def __init__(self, *, feedback_wait_s: float = FEEDBACK_WAIT_S) -> None:
        self.feedback_wait_s = float(feedback_wait_s)
        self.photos: list[Photo] = []
        self.gimbal = GimbalHistory()
        self.clock = BootClock()
        self._captures = PendingCaptures()
        self._feedback: list[tuple[dict[str, Any], float]] = []
        self._received: list[float] = []  # arrival of each record of ``photos``

    def pending(self) -> int:
        return len(self._captures) + len(self._feedback)

    # -- reports --------------------------------------------------------------------
    def on_captured(self, fields: dict[str, Any], now_s: float) -> None:
        """A decoded CAMERA_IMAGE_CAPTURED that arrived at ``now_s`` (monotonic)."""
        self._captures.add({**fields, ARRIVAL_KEY: now_s}, now_s)

    def on_feedback(self, fields: dict[str, Any], now_s: float) -> None:
        """A decoded CAMERA_FEEDBACK that arrived at ``now_s`` (monotonic)."""
        self._feedback.append((fields, now_s))

    def on_system_time(self, fields: dict[str, Any]) -> None:
        self.clock.update(fields)

    def on_gimbal(self, pitch_deg: float, yaw_deg: float, *, vehicle_time_s: float | None,
                  now_s: float) -> None:
        """A gimbal status (angles relative to the vehicle)."""
        if math.isfinite(pitch_deg) and math.isfinite(yaw_deg):
            self.gimbal.add(GimbalSample(float(pitch_deg), float(yaw_deg), vehicle_time_s, now_s))

    # -- records ----------------------------------------------------------------------
    def release(self, feed: AttitudeFeed, now_s: float, *, gimbal_pitch_deg: float, gimbal_yaw_deg: float,
                flush: bool = False) -> list[Photo]:
        """Decode the reports that are ready (``flush``: all of them); return the new
        records (also appended to ``photos``), duplicates dropped. ``gimbal_*`` are the
        gimbal's last status (the fall-back of :func:`photo_from_capture`)."""
        out: list[Photo] = []
        for f in self._captures.due(feed, now_s, flush=flush):
            photo = photo_from_capture(f, feed=feed, gimbal_pitch_deg=gimbal_pitch_deg,
                                       gimbal_yaw_deg=gimbal_yaw_deg, default_index=len(self.photos))
            self._keep(photo, f.get(ARRIVAL_KEY, now_s), out)
        while self._feedback:
            fields, received = self._feedback[0]
            shot_s = self.clock.boot_s(fields.get("time_usec"))
            ready = (flush or not len(self.gimbal) or self.gimbal.has_after(shot_s, received)
                     or now_s - received >= self.feedback_wait_s)
            if not ready:
                break
            self._feedback.pop(0)
            photo = photo_from_feedback(fields, gimbal=self.gimbal.at(shot_s, received),
                                        vehicle_time_s=shot_s, default_index=len(self.photos) + 1)
            self._keep(photo, received, out)
        return out

    def _keep(self, photo: Photo, received_s: float, out: list[Photo]) -> None:
        if self.is_duplicate(photo, received_s):
            return
        self.photos.append(photo)
        self._received.append(received_s)
        out.append(photo)

    def is_duplicate(self, photo: Photo, received_s: float) -> bool:
        """Whether ``photo`` (arrived at ``received_s``) is a shot already recorded."""
        recent = zip(self.photos[-DUPLICATE_LOOKBACK:], self._received[-DUPLICATE_LOOKBACK:])
        for p, seen in recent:
            if p.source == photo.source:
                if p.index == photo.index:
                    return True
                continue
            if p.vehicle_time_s is not None and photo.vehicle_time_s is not None:
                if abs(p.vehicle_time_s - photo.vehicle_time_s) <= SAME_SHOT_S:
                    return True
            elif abs(seen - received_s) <= SAME_SHOT_WALL_S:
                return True
        return False

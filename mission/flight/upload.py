"""The verified upload of one sortie to one vehicle (:func:`upload_verified`).

After every upload, successful or not (under packet loss MAVSDK can report a timeout
although the vehicle received every item), the mission is downloaded back (up to
``download_attempts`` tries: a download is driven by MAVSDK's retries and can time out
on a lossy link) and compared item by item
(:func:`mission.flight.mission_diff.compare_missions`); the upload is repeated only when the
vehicle's copy differs or cannot be read at all, up to ``upload_attempts`` times.
"""

from __future__ import annotations

import logging
from typing import Callable

from mission.errors import UploadError
from mission.flight.drone_run import DroneRun
from mission.flight.fleet_mission import Sortie
from mission.flight.mission_diff import compare_missions
from mission.flight.params import FlightParams

log = logging.getLogger(__name__)


async def upload_verified(run: DroneRun, sortie: Sortie, params: FlightParams, *, ignore_home: bool,
                          event: Callable[[str, str], None]) -> int:
    """Upload ``sortie`` to ``run``'s vehicle and verify it; returns the uploads used.

    ``ignore_home``: the vehicle replaces seq 0 with its own home (ArduPilot), so its
    position is not compared. ``event(level, message)`` tells the user of the success.
    Raises :class:`UploadError` naming the drone and the last problem.
    """
    v = run.vehicle
    items = list(sortie.items)
    last: Exception | None = None
    for attempt in range(1, params.upload_attempts + 1):
        try:
            await v.upload_mission(items)
        except UploadError as e:
            last = e
            log.info("%s: upload attempt %d: %s; checking what the vehicle has", run.name, attempt, e)
        for k in range(1, params.download_attempts + 1):
            try:
                got = await v.download_mission()
            except UploadError as e:
                last = e
                log.info("%s: download %d after upload attempt %d: %s", run.name, k, attempt, e)
                continue
            diffs = compare_missions(items, got, ignore_home=ignore_home)
            if not diffs:
                event("INFO", f"{run.name}: sortie {sortie.index} uploaded and verified "
                              f"({len(items)} items, upload {attempt}, download {k})")
                return attempt
            last = UploadError(f"{run.name}: the vehicle's mission differs: {'; '.join(diffs[:3])}")
            log.info("%s", last)
            break
    raise UploadError(f"{run.name}: sortie {sortie.index} could not be uploaded and verified "
                      f"in {params.upload_attempts} attempts: {last}")

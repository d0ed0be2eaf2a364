"""One drone during a fleet flight (:class:`DroneRun`): its sortie, its status, how far
it got, why it stopped; and :func:`command_all`, one command to several drones at once.

Status of a run: ``idle`` (before the launch), ``flying``, ``behind`` (the others hold
for it), ``paused`` (held for another drone or the operator), ``stopped`` (link lost,
failsafe, landed mid-mission), ``returning`` (sortie flown, on its way down),
``landed``, ``lost`` (flew its sortie, link lost on the way home), ``aborted``, and
``done`` (no sortie of this number).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from mission.errors import MissionError
from mission.flight.fleet_mission import DroneMission, Sortie
from mission.flight.frames import geodetic_to_enu
from mission.flight.reaim import reaim
from mission.flight.vehicles import Vehicle

log = logging.getLogger(__name__)

#: The statuses of a drone that is on its sortie (not yet flown, not stopped).
ACTIVE = ("flying", "behind", "paused")
#: Commands :func:`command_all` sends.
COMMANDS = ("hold", "resume", "return", "land")
#: Telemetry younger than this (wall s) shows a link although MAVSDK reports none.
LINK_ALIVE_S = 2.0


@dataclass
class DroneRun:
    """Book-keeping of one drone during the flight.

    origin : (lat_deg, lon_deg, alt_amsl_m) of the ENU frame of ``wp_enu``.
    wp_enu : (n, 3) float, the sortie's waypoints in that frame.
    """

    mission: DroneMission
    vehicle: Vehicle
    origin: tuple[float, float, float]
    sortie: Sortie | None = None
    status: str = "idle"
    wp_enu: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    last_gimbal_log: float = 0.0
    stop_reason: str = ""

    @property
    def name(self) -> str:
        return f"uav{self.mission.drone_id}"

    def set_sortie(self, sortie: Sortie | None) -> None:
        """Fly ``sortie`` next (None: this drone has none of that number)."""
        self.sortie = sortie
        if sortie is not None and sortie.waypoints:
            alt0 = self.mission.launch[2]
            self.wp_enu = np.array([geodetic_to_enu(w.lat_deg, w.lon_deg, alt0 + w.rel_alt_m, self.origin)
                                    for w in sortie.waypoints])
        else:
            self.wp_enu = np.zeros((0, 3))

    def waypoint_index(self) -> int:
        """How many planned waypoints of the sortie the drone has passed (0..n)."""
        if self.sortie is None:
            return 0
        st = self.vehicle.state
        cur = st.mission_current
        if cur < 0:
            return 0
        seqs = [w.plan_seq for w in self.sortie.waypoints]
        if st.mission_total and cur >= st.mission_total:
            return len(seqs)
        return sum(1 for s in seqs if s < cur)

    def distance_to_go_m(self) -> float:
        """Distance along the rest of the sortie's waypoints (NaN without a position)."""
        if self.sortie is None or len(self.wp_enu) == 0:
            return math.nan
        st = self.vehicle.state
        if not math.isfinite(st.lat_deg):
            return math.nan
        k = self.waypoint_index()
        if k >= len(self.wp_enu):
            return 0.0
        here = np.array(geodetic_to_enu(st.lat_deg, st.lon_deg, st.alt_amsl_m, self.origin))
        rest = self.wp_enu[k:]
        return float(np.linalg.norm(rest[0] - here) + np.linalg.norm(np.diff(rest, axis=0), axis=1).sum())

    def finished(self) -> bool:
        """The autopilot is past the sortie's last item and every waypoint is passed."""
        st = self.vehicle.state
        if self.sortie is None:
            return True
        n = len(self.sortie.items)
        return st.mission_total > 0 and (st.mission_current >= n - 1 or st.mission_current >= st.mission_total) and (
            self.waypoint_index() >= len(self.sortie.waypoints)
        )

    def stopped_reason(self, link_timeout_s: float) -> str:
        """Why the drone no longer flies its sortie ('' while it does)."""
        st = self.vehicle.state
        # telemetry, not MAVSDK's connected flag: on a lossy link (10 % both ways) MAVSDK
        # misses three heartbeats in a row every few minutes and reports the link down
        # while positions keep coming
        if time.monotonic() - st.last_seen > link_timeout_s:
            return "link lost"
        if self.status in ACTIVE and st.flight_mode in ("RETURN_TO_LAUNCH", "LAND") and not self.finished():
            return f"failsafe ({st.flight_mode})"
        # on the sortie's last item (its NAV_LAND) landing and disarming is the end, even
        # when the progress message saying so was lost on the way
        last = self.sortie is not None and st.mission_current >= len(self.sortie.items) - 1
        if (self.status in ("flying", "behind") and st.in_air is False and st.armed is False and not self.finished()
                and not last):
            return "landed or disarmed mid-mission"
        return ""


async def command_all(what: str, runs: Sequence[DroneRun], warn: Callable[[str], None]) -> None:
    """Send one of :data:`COMMANDS` to several drones concurrently (hold: pause the
    mission when in MISSION mode). A drone without a link is skipped (its own failsafe
    decides); a failure is passed to ``warn``, not raised."""
    async def one(r: DroneRun) -> None:
        v = r.vehicle
        try:
            if what == "hold":
                if v.state.flight_mode == "MISSION":
                    await v.pause_mission()
                else:
                    await v.hold()
            elif what == "resume":
                await v.start_mission()
                await reaim(r, warn)  # ArduCopter dropped the waypoint's ROI / heading (mission.flight.reaim)
            elif what == "return":
                await v.return_to_launch()
            elif what == "land":
                await v.land()
        except MissionError as e:
            warn(f"{r.name}: {what} failed: {e}")

    # a link is judged by its telemetry, not MAVSDK's connected flag (on a lossy link the
    # flag drops after three lost heartbeats while positions keep coming)
    now = time.monotonic()
    linked = [r for r in runs if r.vehicle.state.connected or now - r.vehicle.state.last_seen < LINK_ALIVE_S]
    for r in runs:
        if r not in linked:
            log.info("%s: no link, %s not sent (its own failsafe decides)", r.name, what)
    await asyncio.gather(*(one(r) for r in linked))

"""The flight's MCAP log as it is flown (:class:`FlightRecorder`): the plan attached at
the start, every telemetry update of every drone, the fleet's events.

Times come from a :class:`mission.flight.clock.FlightClock`, so durations in the log
are flight durations also under the simulator's time warp. Gimbal attitude is logged
at most every 0.1 s of wall time per drone (MAVSDK reports it far more often).

The plan's 3D scene (OUT/plan.mcap, :mod:`mission.telemetry.plan_log`) is written at the
start, re-stamped to the flight's start, so a replay in Foxglove shows plan and drones
together. Every message also goes to the ``sinks`` (a live view,
:mod:`mission.telemetry.sinks`).

Attitude: every sample the vehicle takes (:mod:`mission.flight.attitude_feed`: the
autopilot's ATTITUDE_QUATERNION, else ATTITUDE, else its heading) goes to
``/uavN/attitude`` with its source and the autopilot's timestamp, and every
``/uavN/pose`` carries the latest one, body FLU -> ENU around the plan's origin
(:func:`mission.telemetry.attitude.enu_from_ned`); before the first sample the pose's
orientation is the identity. A photo carries the camera's earth-frame attitude of its
CAMERA_IMAGE_CAPTURED (:mod:`mission.flight.camera_capture`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any, Sequence

from mission.errors import MissionError
from mission.flight.clock import FlightClock
from mission.flight.drone_run import DroneRun
from mission.flight.fleet_mission import FleetMission
from mission.flight.attitude_feed import Attitude
from mission.flight.camera_capture import Photo
from mission.flight.frames import geodetic_to_enu
from mission.formats.scene import restamp
from mission.telemetry.attitude import enu_from_ned
from mission.telemetry.plan_log import PLAN_LOG_NAME, read_plan_scene, write_scene
from mission.telemetry.sinks import MessageSink
from mission.telemetry.writer import FlightLogWriter

log = logging.getLogger(__name__)

#: A model.ply larger than this is not attached (replay can still read OUT's).
MAX_MODEL_ATTACHMENT_BYTES = 20 * 2**20
#: Wall seconds between two logged gimbal attitudes of one drone.
GIMBAL_LOG_INTERVAL_S = 0.1


class FlightRecorder:
    """Write one fleet flight to ``path`` (MCAP, :mod:`mission.telemetry.writer`).

    The log opens in the constructor (a :class:`mission.errors.LogError` if it cannot)
    with the mission's attachments, a ``flight`` metadata record and the plan's scene;
    :meth:`close` finishes it. ``sinks`` also receive every message.
    """

    def __init__(self, path: Path, mission: FleetMission, clock: FlightClock, *,
                 sinks: Sequence[MessageSink] = ()) -> None:
        self.clock = clock
        self._origin = mission.origin[:3]
        self.writer = FlightLogWriter(path, sinks=sinks)
        t = clock.now_ns()
        self._write_scene(mission.out_dir / PLAN_LOG_NAME, t)
        for p in mission.attachments:
            try:
                self.writer.attach_file(p, t_ns=t)
            except MissionError as e:
                log.warning("%s", e)
        model = mission.out_dir / "model.ply"
        if model.is_file() and model.stat().st_size <= MAX_MODEL_ATTACHMENT_BYTES:
            self.writer.attach_file(model, t_ns=t)
        self.writer.metadata("flight", {
            "autopilot": mission.autopilot,
            "origin": json.dumps(mission.origin),
            "drones": ",".join(str(d.drone_id) for d in mission.drones),
            "time_scale": f"{clock.time_scale:g}",
            "out_dir": str(mission.out_dir),
        })

    def _write_scene(self, plan_log: Path, t_ns: int) -> None:
        if not plan_log.is_file():
            log.warning("%s: missing (planned before plan-mission wrote it): the log has no scene", plan_log)
            return
        try:
            write_scene(self.writer, restamp(read_plan_scene(plan_log), t_ns))
        except MissionError as e:
            log.warning("%s (the log has no scene)", e)

    def event(self, level: str, message: str) -> None:
        """A fleet event on ``/events``."""
        self.writer.event(self.clock.now_ns(), level, message)

    def telemetry(self, run: DroneRun, kind: str, payload: Any) -> None:
        """Log one telemetry update of ``run``'s vehicle (a :data:`mission.flight.vehicles.Listener`
        kind); kinds without a log stream are ignored."""
        w = self.writer
        t = self.clock.now_ns()
        st = run.vehicle.state
        d = run.vehicle.drone_id
        if kind == "position":
            if math.isfinite(st.lat_deg) and math.isfinite(st.lon_deg) and math.isfinite(st.alt_amsl_m):
                w.location(d, t, st.lat_deg, st.lon_deg, st.alt_amsl_m)
                q = (1.0, 0.0, 0.0, 0.0) if st.attitude_source == "none" else tuple(enu_from_ned(st.quat_wxyz))
                w.pose(d, t, geodetic_to_enu(st.lat_deg, st.lon_deg, st.alt_amsl_m, self._origin), q)
        elif kind == "attitude":
            a: Attitude = payload
            w.attitude(d, t, roll_deg=a.roll_deg, pitch_deg=a.pitch_deg, heading_deg=a.heading_deg,
                       source=a.source, vehicle_time_s=a.vehicle_time_s)
        elif kind == "battery":
            w.battery(d, t, st.battery_v, st.battery_percent)
        elif kind == "flight_mode":
            w.flight_mode(d, t, st.flight_mode)
        elif kind in ("armed", "in_air"):
            w.armed(d, t, st.armed, st.in_air)
        elif kind == "progress":
            w.mission_progress(d, t, run.sortie.index if run.sortie else 1, st.mission_current, st.mission_total)
        elif kind == "gimbal":
            now = time.monotonic()
            if now - run.last_gimbal_log >= GIMBAL_LOG_INTERVAL_S:
                run.last_gimbal_log = now
                w.gimbal(d, t, st.gimbal_pitch_deg, st.gimbal_yaw_deg, st.gimbal_roll_deg)
        elif kind == "photo":
            p: Photo = payload
            w.photo(d, t, index=p.index, lat_deg=p.lat_deg, lon_deg=p.lon_deg, alt_amsl_m=p.alt_amsl_m,
                    relative_alt_m=p.rel_alt_m, gimbal_pitch_deg=p.gimbal_pitch_deg,
                    gimbal_yaw_deg=p.gimbal_yaw_deg, success=p.success, camera_q_ned=p.camera_q_ned,
                    camera_heading_deg=p.camera_heading_deg, camera_pitch_deg=p.camera_pitch_deg,
                    camera_roll_deg=p.camera_roll_deg, vehicle_time_s=p.vehicle_time_s)

    def close(self) -> None:
        self.writer.close()

"""Fly the exported missions on a fleet: pre-flight checks, verified uploads, a
synchronised start, keeping the fleet together, sorties, a live view and the MCAP log.

The flow of :meth:`FleetFlight.run`:

1. connect every vehicle (one :class:`mission.flight.vehicles.Vehicle` each, concurrently);
2. open the flight log and attach the plan (``.plan`` files, ``missions.json``, the
   scenario); from then on every telemetry update is logged;
3. pre-flight checks per vehicle (:func:`preflight_problems`): connected, GPS 3D fix
   and global position, valid home, battery above ``min_battery_percent``, home within
   ``max_home_offset_m`` of the planned launch point. A failing vehicle is named; nothing
   takes off unless all pass or ``force``;
4. per sortie: upload every drone's items concurrently, download them back and compare
   item by item (:func:`mission.flight.vehicles.compare_missions`); on a failed or timed-out
   upload, download first (under packet loss an upload can time out although the vehicle
   has the whole mission) and only re-upload when the vehicle's copy differs;
5. arm all, take off all, wait until all are at take-off altitude, start all;
6. watch: a drone that stops (link lost, failsafe RTL/LAND, mission mode left) or falls
   ``lag_waypoints`` waypoints behind the most advanced drone makes the others pause
   (HOLD) and the user is told (logging warning, live view, ``/events`` in the log). A
   drone that was only behind and caught up resumes the fleet. A drone that stopped
   asks the operator (:attr:`FlightParams.on_stop` without one): hold, return or land.
   Ctrl-C (:meth:`FleetFlight.interrupt`) pauses and asks the same; a second Ctrl-C
   returns all home;
7. when a sortie is flown (mission finished, landed, disarmed) the next sortie is
   uploaded and flown after a battery swap (``battery_swap`` callback; in the simulator
   a reset of the battery).

Time base of the log: a :class:`FlightClock` that runs ``time_scale`` times the wall
clock (``time_scale`` = the simulator's speedup, 1 for real drones), so durations in the
log are flight durations.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Awaitable, Callable, Sequence

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.errors import CheckError, FlightError, MissionError, PlanFileError, UploadError
from mission.formats.plan_items import FRAME_GLOBAL, Plan, PlanItem
from mission.telemetry.writer import FlightLogWriter
from mission.flight.vehicles import Photo, Vehicle, compare_missions, configure_executor
from planner.validation import check_choice, check_number

log = logging.getLogger(__name__)

MAV_CMD_NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
MAV_CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND
MAV_CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
#: NAV commands that carry a position (waypoint, loiters, land, take-off, spline waypoint).
NAV_COMMANDS_WITH_POSITION = (
    mavlink.MAV_CMD_NAV_WAYPOINT,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM,
    mavlink.MAV_CMD_NAV_LOITER_TURNS,
    mavlink.MAV_CMD_NAV_LOITER_TIME,
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_NAV_TAKEOFF,
    mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT,
)
PHOTO_COMMANDS = (mavlink.MAV_CMD_DO_DIGICAM_CONTROL, mavlink.MAV_CMD_IMAGE_START_CAPTURE)
DECISIONS = ("hold", "return", "land", "resume")


# ---------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class FlightParams:
    """Settings of one fleet flight.

    min_battery_percent : pre-flight battery threshold.
    max_home_offset_m : largest horizontal distance between a vehicle's home and its
        planned launch point.
    gps_min_fix : smallest GPS fix type accepted (3: 3D fix).
    check_timeout_s : wall seconds to wait for the checks to pass before failing them.
    upload_attempts : uploads tried per vehicle and sortie.
    download_attempts : verifying downloads tried after each upload.
    lag_waypoints : a drone this many waypoints behind the most advanced one pauses the
        fleet (the formation flies waypoint k together).
    link_timeout_s : wall seconds without telemetry after which a vehicle counts as lost
        (MAVSDK's own heartbeat timeout is about 3 s).
    takeoff_timeout_s, sortie_timeout_s, land_timeout_s : wall-clock limits.
    time_scale : log clock rate over the wall clock (the simulator's speedup).
    on_stop : what to do, without an operator, when a drone stopped: 'hold' waits
        ``decision_timeout_s`` then returns; 'return' all return home; 'land' all land.
    decision_timeout_s : wall seconds the operator has to answer before ``on_stop``.
    force : take off although pre-flight checks failed.
    live_interval_s : wall seconds between live-view refreshes.
    """

    min_battery_percent: float = 60.0
    max_home_offset_m: float = 10.0
    gps_min_fix: int = 3
    check_timeout_s: float = 20.0
    upload_attempts: int = 4
    download_attempts: int = 3
    lag_waypoints: int = 2
    link_timeout_s: float = 3.0
    takeoff_timeout_s: float = 60.0
    sortie_timeout_s: float = 3600.0
    land_timeout_s: float = 300.0
    time_scale: float = 1.0
    on_stop: str = "return"
    decision_timeout_s: float = 30.0
    force: bool = False
    live_interval_s: float = 0.5

    def __post_init__(self) -> None:
        check_number("min_battery_percent", self.min_battery_percent, lo=0, hi=100)
        check_number("max_home_offset_m", self.max_home_offset_m, lo=0, lo_open=True)
        check_number("gps_min_fix", self.gps_min_fix, lo=0, hi=6)
        check_number("check_timeout_s", self.check_timeout_s, lo=0)
        check_number("upload_attempts", self.upload_attempts, lo=1, hi=100)
        check_number("download_attempts", self.download_attempts, lo=1, hi=100)
        check_number("lag_waypoints", self.lag_waypoints, lo=1)
        check_number("link_timeout_s", self.link_timeout_s, lo=0, lo_open=True)
        check_number("takeoff_timeout_s", self.takeoff_timeout_s, lo=0, lo_open=True)
        check_number("sortie_timeout_s", self.sortie_timeout_s, lo=0, lo_open=True)
        check_number("land_timeout_s", self.land_timeout_s, lo=0, lo_open=True)
        check_number("time_scale", self.time_scale, lo=0, lo_open=True, hi=10000)
        check_choice("on_stop", self.on_stop, ("hold", "return", "land"))
        check_number("decision_timeout_s", self.decision_timeout_s, lo=0)
        check_number("live_interval_s", self.live_interval_s, lo=0, lo_open=True)


# ---------------------------------------------------------------------------------
# The exported missions
# ---------------------------------------------------------------------------------
def _read_plan_json(path: Path) -> Plan:
    """Read a QGroundControl ``.plan`` into a :class:`Plan` (private fallback used only
    when ``mission.formats.plan_file`` is missing): simple items, home kept apart as in the file."""
    try:
        doc = json.loads(Path(path).read_text())
        mission = doc["mission"]
        fw = int(mission.get("firmwareType", 3))
        home = mission.get("plannedHomePosition")
        items: list[PlanItem] = []
        for it in mission["items"]:
            if it.get("type") != "SimpleItem":
                raise PlanFileError(f"{path}: complex item {it.get('complexItemType')!r} is not supported")
            p = [math.nan if v is None else float(v) for v in it["params"]]
            glob = int(it["frame"]) in (0, 3, 5, 6, 10, 11)

            def coord(v: float) -> int:
                if not math.isfinite(v):
                    return 0
                return round(v * 1e7) if glob else int(v)

            items.append(PlanItem(
                seq=len(items), frame=int(it["frame"]), command=int(it["command"]), current=0,
                autocontinue=1 if it.get("autoContinue", True) else 0,
                param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                x=coord(p[4]), y=coord(p[5]), z=p[6] if math.isfinite(p[6]) else 0.0,
            ))
        return Plan(items=tuple(items), home=tuple(home) if home else None, firmware_type=fw,
                    cruise_speed_m_s=mission.get("cruiseSpeed"), hover_speed_m_s=mission.get("hoverSpeed"))
    except PlanFileError:
        raise
    except (OSError, ValueError, KeyError, TypeError, IndexError) as e:
        raise PlanFileError(f"{path}: not a readable QGroundControl plan: {e}") from e


def read_plan(path: Path) -> Plan:
    """Read a ``.plan`` file with :func:`mission.formats.plan_file.read_plan` (private fallback
    if that module is missing)."""
    try:
        from mission.formats.plan_file import read_plan as reader
    except ImportError:
        return _read_plan_json(path)
    return reader(path)


def upload_items(plan: Plan, autopilot: str) -> tuple[PlanItem, ...]:
    """The items as the autopilot numbers them: ArduPilot gets home at seq 0
    (:func:`mission.formats.plan_file.items_for_upload`, as QGroundControl uploads)."""
    try:
        from mission.formats.plan_file import items_for_upload
    except ImportError:
        items = list(plan.items)
        if autopilot == "ardupilot" and plan.home is not None:
            lat, lon, alt = plan.home
            items.insert(0, PlanItem(seq=0, frame=FRAME_GLOBAL, command=16,
                                     x=round(lat * 1e7), y=round(lon * 1e7), z=float(alt)))
        return tuple(replace(it, seq=k) for k, it in enumerate(items))
    return tuple(items_for_upload(plan, autopilot))


@dataclass(frozen=True)
class Waypoint:
    """A planned waypoint as missions.json lists it (the fields Colony flies by);
    ``plan_seq`` here is the uploaded MAVLink seq (ArduPilot: the file's index + 1)."""

    lat_deg: float
    lon_deg: float
    rel_alt_m: float
    plan_seq: int
    photo: bool = False
    gimbal_pitch_deg: float = math.nan
    gimbal_yaw_deg: float = math.nan
    heading_deg: float = math.nan


@dataclass(frozen=True)
class Sortie:
    """One sortie of one drone: its plan, the items to upload, the planned waypoints."""

    index: int
    plan_path: Path
    plan: Plan
    waypoints: tuple[Waypoint, ...]
    items: tuple[PlanItem, ...] = ()


@dataclass(frozen=True)
class DroneMission:
    drone_id: int
    launch: tuple[float, float, float]  # lat, lon, alt AMSL
    sorties: tuple[Sortie, ...]


@dataclass(frozen=True)
class FleetMission:
    """What ``plan-mission`` exported into OUT, ready to fly."""

    out_dir: Path
    autopilot: str
    origin: tuple[float, float, float, float]  # lat, lon, alt AMSL, heading
    drones: tuple[DroneMission, ...]
    attachments: tuple[Path, ...]


def _waypoints_from_items(items: Sequence[PlanItem]) -> tuple[Waypoint, ...]:
    wps = []
    for it in items:
        if it.command == MAV_CMD_NAV_WAYPOINT and it.frame != FRAME_GLOBAL:
            wps.append(Waypoint(it.x / 1e7, it.y / 1e7, float(it.z), it.seq))
    return tuple(wps)


def load_fleet_mission(out_dir: Path) -> FleetMission:
    """Read OUT/missions.json and the ``.plan`` files it names (or, without missions.json,
    every ``uavN.plan`` in OUT). Raises :class:`PlanFileError` naming the file."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise PlanFileError(f"{out_dir}: no such folder (the OUT folder of plan-mission)")
    mj = out_dir / "missions.json"
    attachments: list[Path] = []
    drones: list[DroneMission] = []
    if mj.is_file():
        try:
            doc = json.loads(mj.read_text())
            o = doc.get("origin", {})
            origin = (float(o["lat_deg"]), float(o["lon_deg"]), float(o["alt_amsl_m"]), float(o.get("heading_deg", 0.0)))
            autopilot = str(doc.get("autopilot", "ardupilot"))
            # missions.json's plan_seq indexes the .plan items (home excluded); ArduPilot
            # numbers the uploaded items from home at seq 0
            seq_offset = 1 if autopilot == "ardupilot" else 0
            for d in doc["drones"]:
                la = d["launch"]
                sorties = []
                for s in d["sorties"]:
                    p = out_dir / s["plan_file"]
                    plan = read_plan(p)
                    items = upload_items(plan, autopilot)
                    wps = tuple(
                        Waypoint(
                            float(w["lat_deg"]), float(w["lon_deg"]), float(w["rel_alt_m"]),
                            int(w["plan_seq"]) + seq_offset if "plan_seq" in w else -1,
                            bool(w.get("photo", False)), float(w.get("gimbal_pitch_deg", math.nan)),
                            float(w.get("gimbal_yaw_deg", math.nan)), float(w.get("heading_deg", math.nan)),
                        )
                        for w in s.get("waypoints", [])
                    ) or _waypoints_from_items(items)
                    sorties.append(Sortie(int(s.get("index", len(sorties) + 1)), p, plan, wps, items))
                    attachments.append(p)
                drones.append(DroneMission(int(d["id"]), (float(la["lat_deg"]), float(la["lon_deg"]), float(la["alt_amsl_m"])), tuple(sorties)))
        except PlanFileError:
            raise
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise PlanFileError(f"{mj}: not a readable missions.json: {e}") from e
        attachments.insert(0, mj)
    else:
        plans = sorted(out_dir.glob("uav[0-9]*.plan"))
        plans = [p for p in plans if p.stem[3:].isdigit()]
        if not plans:
            raise PlanFileError(f"{out_dir}: no missions.json and no uavN.plan files")
        autopilot = "ardupilot"
        origin = None
        for p in plans:
            plan = read_plan(p)
            if plan.home is None:
                raise PlanFileError(f"{p}: mission.plannedHomePosition is missing")
            autopilot = "ardupilot" if plan.firmware_type == 3 else "px4"
            origin = origin or (plan.home[0], plan.home[1], plan.home[2], 0.0)
            items = upload_items(plan, autopilot)
            drones.append(DroneMission(int(p.stem[3:]), tuple(plan.home),
                                       (Sortie(1, p, plan, _waypoints_from_items(items), items),)))
            attachments.append(p)
    for extra in ("scenario.yaml", "report.json"):
        if (out_dir / extra).is_file():
            attachments.append(out_dir / extra)
    drones.sort(key=lambda d: d.drone_id)
    if not drones:
        raise PlanFileError(f"{mj}: no drones")
    return FleetMission(out_dir, autopilot, origin, tuple(drones), tuple(attachments))


# ---------------------------------------------------------------------------------
# Clock, geometry
# ---------------------------------------------------------------------------------
class FlightClock:
    """Nanoseconds since the Unix epoch, running ``time_scale`` times the wall clock."""

    def __init__(self, time_scale: float = 1.0) -> None:
        self.time_scale = float(time_scale)
        self._t0_ns = time.time_ns()
        self._m0 = time.monotonic()

    def now_ns(self) -> int:
        return self._t0_ns + int((time.monotonic() - self._m0) * self.time_scale * 1e9)


def horizontal_distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    e, n, _ = pymap3d.geodetic2enu(lat2, lon2, 0.0, lat1, lon1, 0.0)
    return float(math.hypot(e, n))


def _enu_quat_from_ned(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Body(FRD)->NED quaternion to body(FLU)->ENU (Foxglove's convention), (w, x, y, z)."""
    if not all(math.isfinite(v) for v in (w, x, y, z)):
        return (1.0, 0.0, 0.0, 0.0)
    # q_enu_flu = q_enu_ned * q_ned_frd * q_frd_flu
    r = math.sqrt(0.5)

    def mul(a, b):
        aw, ax, ay, az = a
        bw, bx, by, bz = b
        return (aw * bw - ax * bx - ay * by - az * bz,
                aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw)

    q_enu_ned = (0.0, r, r, 0.0)
    q_frd_flu = (0.0, 1.0, 0.0, 0.0)
    return mul(mul(q_enu_ned, (w, x, y, z)), q_frd_flu)


# ---------------------------------------------------------------------------------
# Live view
# ---------------------------------------------------------------------------------
class LiveView:
    """One line per drone: sortie, waypoint, distance to go, battery, state; redrawn in
    place on a terminal, printed every few seconds otherwise. Writes to ``stream``
    (stderr by default, so stdout keeps the summary)."""

    def __init__(self, stream: Any = None, *, interval_s: float = 0.5) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = interval_s if self.tty else max(interval_s, 5.0)
        self._last = 0.0
        self._lines = 0
        self.notices: list[str] = []

    def tell(self, message: str) -> None:
        """A warning for the user: kept under the drone lines on a terminal (the last
        three), printed at once otherwise."""
        self.notices = (self.notices + [message])[-3:]
        if not self.tty:
            try:
                self.stream.write(f"! {message}\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
        else:
            self._last = 0.0  # redraw at the next refresh

    def render(self, lines: Sequence[str], *, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.interval_s:
            return
        self._last = now
        text = list(lines) + ([f"! {n}" for n in self.notices] if self.tty else [])
        try:
            if self.tty and self._lines:
                self.stream.write(f"\x1b[{self._lines}F\x1b[J")
            self.stream.write("\n".join(text) + "\n")
            self.stream.flush()
        except (OSError, ValueError):
            return
        self._lines = len(text) if self.tty else 0


# ---------------------------------------------------------------------------------
# The flight
# ---------------------------------------------------------------------------------
@dataclass
class DroneRun:
    """Book-keeping of one drone during the flight."""

    mission: DroneMission
    vehicle: Vehicle
    sortie: Sortie | None = None
    status: str = "idle"  # idle, flying, paused, behind, stopped, done, landed
    wp_enu: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    last_gimbal_log: float = 0.0
    stop_reason: str = ""

    @property
    def name(self) -> str:
        return f"uav{self.mission.drone_id}"


class FleetFlight:
    """One fleet flight; see the module docstring for the flow.

    Parameters
    ----------
    mission : FleetMission
    urls : sequence of str
        One connection URL per drone, in drone-id order.
    params : FlightParams
    log_path : path or None
        Where to write the MCAP flight log (None: no log).
    battery_swap : callable(drone_id) or None
        Called between sorties with the landed drone's id (may be a coroutine).
    ask : async callable(question, choices) -> str, or None
        Asks the operator; None: :attr:`FlightParams.on_stop` decides.
    live : LiveView or None
    """

    def __init__(
        self,
        mission: FleetMission,
        urls: Sequence[str],
        *,
        params: FlightParams = FlightParams(),
        log_path: Path | None = None,
        battery_swap: Callable[[int], Any] | None = None,
        ask: Callable[[str, Sequence[str]], Awaitable[str]] | None = None,
        live: LiveView | None = None,
        expect_sysids: bool = False,
    ) -> None:
        if len(urls) != len(mission.drones):
            raise CheckError(f"{len(mission.drones)} drones planned but {len(urls)} connection URLs given")
        self.mission = mission
        self.params = params
        self.clock = FlightClock(params.time_scale)
        self.log_path = log_path
        self.battery_swap = battery_swap
        self.ask = ask
        self.live = live
        self.runs = [
            DroneRun(d, Vehicle(u, drone_id=d.drone_id, expected_sysid=d.drone_id if expect_sysids else None))
            for d, u in zip(mission.drones, urls)
        ]
        self.writer: FlightLogWriter | None = None
        self.events: list[tuple[str, str]] = []
        self.paused_by: set[str] = set()
        self._interrupts = 0
        self._interrupt_event = asyncio.Event()
        self.outcome = "not flown"
        lat, lon, alt, _ = mission.origin
        self._origin = (lat, lon, alt)

    # -- events and logging ---------------------------------------------------------
    def event(self, level: str, message: str) -> None:
        """Tell the user (logging, live view) and the log (``/events``)."""
        self.events.append((level, message))
        log.log(getattr(logging, level.upper(), logging.INFO), "%s", message)
        if self.live is not None and level.upper() in ("WARNING", "ERROR"):
            self.live.tell(message)
        if self.writer is not None:
            self.writer.event(self.clock.now_ns(), level, message)

    def _enu(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt, *self._origin)
        return float(e), float(n), float(u)

    def _on_telemetry(self, v: Vehicle, kind: str, payload: Any) -> None:
        w = self.writer
        if w is None:
            return
        t = self.clock.now_ns()
        st = v.state
        d = v.drone_id
        if kind == "position":
            if math.isfinite(st.lat_deg) and math.isfinite(st.lon_deg) and math.isfinite(st.alt_amsl_m):
                w.location(d, t, st.lat_deg, st.lon_deg, st.alt_amsl_m)
                w.pose(d, t, self._enu(st.lat_deg, st.lon_deg, st.alt_amsl_m), _enu_quat_from_ned(*st.quat_wxyz))
        elif kind == "battery":
            w.battery(d, t, st.battery_v, st.battery_percent)
        elif kind == "flight_mode":
            w.flight_mode(d, t, st.flight_mode)
        elif kind in ("armed", "in_air"):
            w.armed(d, t, st.armed, st.in_air)
        elif kind == "progress":
            run = self.runs[[r.vehicle for r in self.runs].index(v)]
            w.mission_progress(d, t, run.sortie.index if run.sortie else 1, st.mission_current, st.mission_total)
        elif kind == "gimbal":
            run = next(r for r in self.runs if r.vehicle is v)
            now = time.monotonic()
            if now - run.last_gimbal_log >= 0.1:
                run.last_gimbal_log = now
                w.gimbal(d, t, st.gimbal_pitch_deg, st.gimbal_yaw_deg, st.gimbal_roll_deg)
        elif kind == "photo":
            p: Photo = payload
            w.photo(d, t, index=p.index, lat_deg=p.lat_deg, lon_deg=p.lon_deg, alt_amsl_m=p.alt_amsl_m,
                    relative_alt_m=p.rel_alt_m, gimbal_pitch_deg=p.gimbal_pitch_deg,
                    gimbal_yaw_deg=p.gimbal_yaw_deg, success=p.success)
        elif kind == "connected":
            self.event("INFO" if payload else "WARNING", f"{v.name}: link {'up' if payload else 'lost'}")

    # -- progress -------------------------------------------------------------------
    def waypoint_index(self, run: DroneRun) -> int:
        """How many planned waypoints of the sortie the drone has passed (0..n)."""
        if run.sortie is None:
            return 0
        cur = run.vehicle.state.mission_current
        if cur < 0:
            return 0
        seqs = [w.plan_seq for w in run.sortie.waypoints]
        if run.vehicle.state.mission_total and cur >= run.vehicle.state.mission_total:
            return len(seqs)
        return sum(1 for s in seqs if s < cur)

    def distance_to_go_m(self, run: DroneRun) -> float:
        if run.sortie is None or len(run.wp_enu) == 0:
            return math.nan
        st = run.vehicle.state
        if not math.isfinite(st.lat_deg):
            return math.nan
        k = self.waypoint_index(run)
        if k >= len(run.wp_enu):
            return 0.0
        here = np.array(self._enu(st.lat_deg, st.lon_deg, st.alt_amsl_m))
        rest = run.wp_enu[k:]
        return float(np.linalg.norm(rest[0] - here) + np.linalg.norm(np.diff(rest, axis=0), axis=1).sum())

    def live_lines(self) -> list[str]:
        lines = []
        for r in self.runs:
            st = r.vehicle.state
            n = len(r.sortie.waypoints) if r.sortie else 0
            togo = self.distance_to_go_m(r)
            batt = f"{st.battery_percent:3.0f}%" if math.isfinite(st.battery_percent) else "  ?%"
            sortie = f"s{r.sortie.index}" if r.sortie else "--"
            lines.append(
                f"{r.name:5s} {sortie:3s} wp {self.waypoint_index(r):3d}/{n:<3d} "
                f"to go {togo:7.1f} m  batt {batt}  {st.flight_mode:16s} "
                f"{'armed' if st.armed else 'disarmed':8s} {'air' if st.in_air else 'ground':6s} {r.status}"
            )
        return lines

    def _refresh(self, force: bool = False) -> None:
        if self.live is not None:
            self.live.render(self.live_lines(), force=force)

    # -- phases ---------------------------------------------------------------------
    async def connect_all(self, *, timeout_s: float = 30.0) -> None:
        results = await asyncio.gather(*(r.vehicle.connect(timeout_s=timeout_s) for r in self.runs), return_exceptions=True)
        bad = [(r, e) for r, e in zip(self.runs, results) if isinstance(e, BaseException)]
        if bad:
            raise CheckError("; ".join(f"{r.name}: {e}" for r, e in bad))
        for r in self.runs:
            r.vehicle.add_listener(self._on_telemetry)
        # 10 Hz of flight time (at most 50 Hz of wall time): the log and replay see every
        # turn also under a time warp
        rate = min(50.0, 10.0 * self.params.time_scale)

        async def ask_rate(r: DroneRun) -> None:
            try:
                await r.vehicle.set_position_rate(rate)
            except FlightError as e:
                log.info("%s: %s (keeping its default position rate)", r.name, e)

        await asyncio.gather(*(ask_rate(r) for r in self.runs))

    def preflight_problems(self, run: DroneRun) -> list[str]:
        """The pre-flight checks of one vehicle: what fails (empty: ready)."""
        p = self.params
        st = run.vehicle.state
        probs = []
        if not st.connected:
            probs.append("not connected")
        if st.gps_fix < p.gps_min_fix or not math.isfinite(st.lat_deg):
            probs.append(f"no GPS fix (fix type {st.gps_fix}, need {p.gps_min_fix})")
        if not math.isfinite(st.home_lat_deg):
            probs.append("no home position")
        if not math.isfinite(st.battery_percent):
            probs.append("no battery reading")
        elif st.battery_percent < p.min_battery_percent:
            probs.append(f"battery {st.battery_percent:.0f}% below {p.min_battery_percent:.0f}%")
        if math.isfinite(st.home_lat_deg):
            lat, lon, _ = run.mission.launch
            off = horizontal_distance_m(lat, lon, st.home_lat_deg, st.home_lon_deg)
            if off > p.max_home_offset_m:
                probs.append(f"home is {off:.1f} m from the planned launch point (max {p.max_home_offset_m:g} m)")
        if st.armed or st.in_air:
            probs.append("already armed or in the air")
        return probs

    async def preflight(self) -> None:
        """Wait up to ``check_timeout_s`` for every vehicle to pass; CheckError naming
        the failing ones (unless ``force``)."""
        deadline = time.monotonic() + self.params.check_timeout_s
        while True:
            problems = {r.name: self.preflight_problems(r) for r in self.runs}
            failing = {k: v for k, v in problems.items() if v}
            if not failing or time.monotonic() > deadline:
                break
            self._refresh()
            await asyncio.sleep(0.1)
        for r in self.runs:
            if not problems[r.name]:
                self.event("INFO", f"{r.name}: pre-flight checks passed")
        if failing:
            msg = "pre-flight checks failed: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in failing.items())
            if self.params.force:
                self.event("WARNING", msg + " (--force: flying anyway)")
            else:
                self.event("ERROR", msg + "; nothing took off")
                raise CheckError(msg)

    async def upload_verified(self, run: DroneRun, sortie: Sortie) -> int:
        """Upload one sortie and verify it by downloading it back; returns the uploads used.

        After every upload, successful or not (under packet loss MAVSDK can report a
        timeout although the vehicle received every item), the mission is downloaded (up
        to ``download_attempts`` tries: a download is driven by MAVSDK's retries and can
        time out on a lossy link) and compared item by item; the upload is repeated only
        when the vehicle's copy differs or cannot be read at all.
        """
        v = run.vehicle
        items = list(sortie.items)
        ignore_home = self.mission.autopilot == "ardupilot"
        last: Exception | None = None
        for attempt in range(1, self.params.upload_attempts + 1):
            try:
                await v.upload_mission(items)
            except UploadError as e:
                last = e
                log.info("%s: upload attempt %d: %s; checking what the vehicle has", run.name, attempt, e)
            for k in range(1, self.params.download_attempts + 1):
                try:
                    got = await v.download_mission()
                except UploadError as e:
                    last = e
                    log.info("%s: download %d after upload attempt %d: %s", run.name, k, attempt, e)
                    continue
                diffs = compare_missions(items, got, ignore_home=ignore_home)
                if not diffs:
                    self.event("INFO", f"{run.name}: sortie {sortie.index} uploaded and verified "
                                       f"({len(items)} items, upload {attempt}, download {k})")
                    return attempt
                last = UploadError(f"{run.name}: the vehicle's mission differs: {'; '.join(diffs[:3])}")
                log.info("%s", last)
                break
        raise UploadError(f"{run.name}: sortie {sortie.index} could not be uploaded and verified "
                          f"in {self.params.upload_attempts} attempts: {last}")

    def _set_sortie(self, run: DroneRun, sortie: Sortie | None) -> None:
        run.sortie = sortie
        if sortie is not None and sortie.waypoints:
            la, lo, al = run.mission.launch
            run.wp_enu = np.array([self._enu(w.lat_deg, w.lon_deg, al + w.rel_alt_m) for w in sortie.waypoints])
        else:
            run.wp_enu = np.zeros((0, 3))

    def _takeoff_alt_m(self, sortie: Sortie) -> float:
        for it in sortie.items:
            if it.command == MAV_CMD_NAV_TAKEOFF and it.z > 0:
                return float(it.z)
        if sortie.waypoints:
            return max(2.5, float(sortie.waypoints[0].rel_alt_m))
        return 10.0

    async def _launch(self, run: DroneRun, alt_m: float) -> None:
        v = run.vehicle
        await v.arm()
        try:
            await v.set_takeoff_altitude(alt_m)
        except FlightError as e:
            log.info("%s: %s (taking off to the vehicle's default altitude)", run.name, e)
        await v.takeoff()

    async def fly_sortie(self, k: int) -> None:
        """Upload, verify, launch, fly and land sortie ``k`` of every drone that has one."""
        runs = [r for r in self.runs if len(r.mission.sorties) >= k]
        for r in self.runs:
            self._set_sortie(r, r.mission.sorties[k - 1] if r in runs else None)
            r.status = "idle" if r in runs else "done"
        self.event("INFO", f"sortie {k}: uploading to {', '.join(r.name for r in runs)}")
        res = await asyncio.gather(*(self.upload_verified(r, r.sortie) for r in runs), return_exceptions=True)
        bad = [(r, e) for r, e in zip(runs, res) if isinstance(e, BaseException)]
        if bad:
            for r, e in bad:
                self.event("ERROR", str(e))
            raise UploadError("; ".join(str(e) for _, e in bad) + "; nothing took off")
        # arm, take off, start: all together
        alts = {r.name: self._takeoff_alt_m(r.sortie) for r in runs}
        res = await asyncio.gather(*(self._launch(r, alts[r.name]) for r in runs), return_exceptions=True)
        bad = [(r, e) for r, e in zip(runs, res) if isinstance(e, BaseException)]
        if bad:
            msg = "; ".join(f"{r.name}: {e}" for r, e in bad)
            self.event("ERROR", f"take-off failed: {msg}; landing all")
            await self._all("land", runs)
            raise FlightError(f"take-off failed: {msg}")
        self.event("INFO", f"sortie {k}: taking off")
        deadline = time.monotonic() + self.params.takeoff_timeout_s
        while not all(r.vehicle.state.rel_alt_m >= 0.9 * alts[r.name] - 0.3 for r in runs):
            if time.monotonic() > deadline:
                late = [r.name for r in runs if not r.vehicle.state.rel_alt_m >= 0.9 * alts[r.name] - 0.3]
                self.event("ERROR", f"take-off too slow: {', '.join(late)}; landing all")
                await self._all("land", runs)
                raise FlightError(f"take-off timed out: {', '.join(late)}")
            self._refresh()
            await asyncio.sleep(0.05)
        res = await asyncio.gather(*(r.vehicle.start_mission() for r in runs), return_exceptions=True)
        bad = [(r, e) for r, e in zip(runs, res) if isinstance(e, BaseException)]
        if bad:
            msg = "; ".join(f"{r.name}: {e}" for r, e in bad)
            self.event("ERROR", f"mission start failed: {msg}; all return home")
            await self._all("return", runs)
            raise FlightError(f"mission start failed: {msg}")
        for r in runs:
            r.status = "flying"
        self.event("INFO", f"sortie {k}: mission started on {len(runs)} drones")
        await self._watch(runs, k)

    async def _all(self, what: str, runs: Sequence[DroneRun]) -> None:
        """Send one command to several drones concurrently; failures are reported, not raised."""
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
                elif what == "return":
                    await v.return_to_launch()
                elif what == "land":
                    await v.land()
            except MissionError as e:
                self.event("WARNING", f"{r.name}: {what} failed: {e}")
        for r in runs:
            if not r.vehicle.state.connected:
                log.info("%s: no link, %s not sent (its own failsafe decides)", r.name, what)
        await asyncio.gather(*(one(r) for r in runs if r.vehicle.state.connected))

    def _stopped_reason(self, run: DroneRun) -> str:
        st = run.vehicle.state
        if not st.connected or time.monotonic() - st.last_seen > self.params.link_timeout_s:
            return "link lost"
        if run.status in ("flying", "behind", "paused") and st.flight_mode in ("RETURN_TO_LAUNCH", "LAND") and not self._finished(run):
            return f"failsafe ({st.flight_mode})"
        if run.status in ("flying", "behind") and st.in_air is False and st.armed is False and not self._finished(run):
            return "landed or disarmed mid-mission"
        return ""

    def _finished(self, run: DroneRun) -> bool:
        st = run.vehicle.state
        if run.sortie is None:
            return True
        n = len(run.sortie.items)
        return st.mission_total > 0 and (st.mission_current >= n - 1 or st.mission_current >= st.mission_total) and (
            self.waypoint_index(run) >= len(run.sortie.waypoints)
        )

    async def _decide(self, question: str) -> str:
        """Ask the operator, or apply ``on_stop`` without one ('hold' waits
        ``decision_timeout_s`` first). A Ctrl-C while waiting means the second Ctrl-C:
        return all home."""
        self._interrupt_event.clear()
        if self.ask is None and self.params.on_stop != "hold":
            return self.params.on_stop
        intr = asyncio.ensure_future(self._interrupt_event.wait())
        ask = asyncio.ensure_future(self.ask(question, DECISIONS)) if self.ask is not None else None
        tasks = [t for t in (intr, ask) if t is not None]
        try:
            done, _ = await asyncio.wait(tasks, timeout=self.params.decision_timeout_s or None,
                                         return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                if not t.done():
                    t.cancel()
        if intr in done:
            self._interrupt_event.clear()
            self._interrupts = max(self._interrupts, 2)
            self.event("WARNING", "second Ctrl-C: returning all home")
            return "return"
        if ask is not None and ask in done and ask.exception() is None:
            ans = str(ask.result()).strip().lower()
            if ans in DECISIONS:
                return ans
            self.event("WARNING", f"unknown answer {ans!r}")
        elif ask is not None:
            self.event("WARNING", f"no answer within {self.params.decision_timeout_s:g} s")
        return "return" if self.params.on_stop == "hold" else self.params.on_stop

    def interrupt(self) -> None:
        """Ctrl-C: the first pauses the fleet and asks; the second returns all home."""
        self._interrupts += 1
        self._interrupt_event.set()

    async def _handle_decision(self, runs: Sequence[DroneRun], decision: str, why: str) -> bool:
        """Apply hold/return/land/resume; True if the sortie goes on."""
        if decision == "resume":
            ok = [r for r in runs if not self._stopped_reason(r)]
            if len(ok) == len(runs):
                self.event("INFO", f"resuming the mission ({why})")
                await self._all("resume", [r for r in runs if not self._finished(r)])
                for r in runs:
                    r.status = "flying"
                self.paused_by.clear()
                self._interrupts = 0
                return True
            decision = "return"
        if decision == "hold":
            self.event("WARNING", f"fleet holding ({why}); Ctrl-C again returns all home")
            return True
        self.event("WARNING", f"{'returning all home' if decision == 'return' else 'landing all'} ({why})")
        await self._all(decision, runs)
        for r in runs:
            r.status = "aborted"
        self.outcome = f"aborted: {why}"
        return False

    async def _watch(self, runs: Sequence[DroneRun], k: int) -> None:
        """Keep the fleet together until every drone flew its sortie and landed."""
        p = self.params
        deadline = time.monotonic() + p.sortie_timeout_s
        behind_since: dict[str, float] = {}
        aborted = False
        holding = False
        while True:
            self._refresh()
            if time.monotonic() > deadline:
                self.event("ERROR", f"sortie {k} took longer than {p.sortie_timeout_s:g} s; all return home")
                await self._all("return", runs)
                aborted = True
                self.outcome = "aborted: sortie timeout"
                break
            # Ctrl-C
            if self._interrupt_event.is_set():
                self._interrupt_event.clear()
                if self._interrupts >= 2:
                    await self._handle_decision(runs, "return", "second Ctrl-C")
                    aborted = True
                    break
                self.event("WARNING", "Ctrl-C: pausing the fleet")
                await self._all("hold", [r for r in runs if r.status in ("flying", "behind")])
                for r in runs:
                    if r.status in ("flying", "behind"):
                        r.status = "paused"
                decision = await self._decide("Fleet paused. hold, return, land or resume?")
                why = "second Ctrl-C" if self._interrupts >= 2 else "operator"
                if not await self._handle_decision(runs, decision, why):
                    aborted = True
                    break
                holding = decision == "hold"
                continue
            if holding:
                await asyncio.sleep(0.05)
                continue
            # stopped drones
            stopped = [(r, self._stopped_reason(r)) for r in runs if r.status in ("flying", "behind", "paused")]
            stopped = [(r, why) for r, why in stopped if why]
            if stopped:
                for r, why in stopped:
                    r.status = "stopped"
                    r.stop_reason = why
                others = [r for r in runs if r.status in ("flying", "behind", "paused")]
                names = ", ".join(f"{r.name} ({why})" for r, why in stopped)
                self.event("WARNING", f"{names} stopped; pausing {', '.join(o.name for o in others) or 'nobody'}")
                await self._all("hold", [o for o in others if o.status != "paused"])
                for o in others:
                    o.status = "paused"
                decision = await self._decide(f"{names} stopped; the others hold. hold, return, land?")
                if decision == "resume":
                    decision = "return"
                if not await self._handle_decision(runs, decision, f"{names} stopped"):
                    aborted = True
                    break
                holding = True
                continue
            # falling behind
            active = [r for r in runs if r.status in ("flying", "behind", "paused")]
            if active:
                idx = {r.name: self.waypoint_index(r) for r in active}
                lead = max(idx.values())
                now = time.monotonic()
                laggards = [r for r in active if lead - idx[r.name] >= p.lag_waypoints]
                for r in active:
                    if r in laggards:
                        behind_since.setdefault(r.name, now)
                    else:
                        behind_since.pop(r.name, None)
                if laggards and not self.paused_by:
                    names = ", ".join(f"{r.name} (wp {idx[r.name]}, lead {lead})" for r in laggards)
                    self.event("WARNING", f"{names} fell behind; the others hold until it catches up")
                    ahead = [r for r in active if r not in laggards and r.status == "flying"]
                    await self._all("hold", ahead)
                    for r in ahead:
                        r.status = "paused"
                    for r in laggards:
                        r.status = "behind"
                    self.paused_by = {r.name for r in laggards}
                elif self.paused_by and not laggards:
                    paused = [r for r in active if r.status == "paused" and not self._finished(r)]
                    self.event("INFO", f"{', '.join(sorted(self.paused_by))} caught up; resuming")
                    await self._all("resume", paused)
                    for r in active:
                        r.status = "flying"
                    self.paused_by.clear()
            # finished drones: make sure they come home
            for r in runs:
                if r.status == "flying" and self._finished(r):
                    r.status = "returning"
                    if r.vehicle.state.in_air and r.vehicle.state.flight_mode not in ("RETURN_TO_LAUNCH", "LAND"):
                        last = r.sortie.items[-1].command if r.sortie.items else 0
                        if last not in (MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_LAND):
                            try:
                                await r.vehicle.return_to_launch()
                            except FlightError as e:
                                self.event("WARNING", f"{r.name}: {e}")
                    self.event("INFO", f"{r.name}: sortie {k} flown")
                if r.status == "returning" and not r.vehicle.state.in_air:
                    r.status = "landed"
                    self.event("INFO", f"{r.name}: landed")
                elif r.status == "returning" and self._stopped_reason(r) == "link lost":
                    r.status = "lost"
                    self.event("WARNING", f"{r.name}: link lost on its way home (it flew its sortie; "
                                          "its own failsafe brings it home)")
            if all(r.status in ("landed", "lost") for r in runs):
                break
            await asyncio.sleep(0.05)
        if aborted:
            await self._wait_landed(runs)
            raise FlightError(self.outcome)
        await self._wait_landed(runs)

    async def _wait_landed(self, runs: Sequence[DroneRun]) -> None:
        """Wait for the connected drones to be on the ground and disarmed (disarm them
        after a few seconds on the ground if the autopilot does not)."""
        deadline = time.monotonic() + self.params.land_timeout_s
        ground_since: dict[str, float] = {}
        while time.monotonic() < deadline:
            self._refresh()
            pending = []
            for r in runs:
                st = r.vehicle.state
                if not st.connected:
                    continue
                if st.in_air:
                    pending.append(r)
                    ground_since.pop(r.name, None)
                    continue
                if st.armed:
                    t0 = ground_since.setdefault(r.name, time.monotonic())
                    if time.monotonic() - t0 > 2.0:
                        try:
                            await r.vehicle.disarm()
                        except FlightError as e:
                            log.info("%s", e)
                        ground_since[r.name] = time.monotonic()
                    pending.append(r)
            if not pending:
                return
            await asyncio.sleep(0.1)
        self.event("WARNING", "not every drone landed and disarmed in time: " + ", ".join(r.name for r in runs if r.vehicle.state.in_air or r.vehicle.state.armed))

    async def _swap_batteries(self, k: int) -> None:
        if self.battery_swap is None:
            return
        for r in self.runs:
            if len(r.mission.sorties) > k:
                res = self.battery_swap(r.mission.drone_id)
                if asyncio.iscoroutine(res):
                    await res
                self.event("INFO", f"{r.name}: battery swapped before sortie {k + 1}")

    def _open_log(self) -> None:
        if self.log_path is None:
            return
        self.writer = FlightLogWriter(self.log_path)
        t = self.clock.now_ns()
        for p in self.mission.attachments:
            try:
                self.writer.attach_file(p, t_ns=t)
            except MissionError as e:
                log.warning("%s", e)
        model = self.mission.out_dir / "model.ply"
        if model.is_file() and model.stat().st_size <= 20 * 2**20:
            self.writer.attach_file(model, t_ns=t)
        self.writer.metadata("flight", {
            "autopilot": self.mission.autopilot,
            "origin": json.dumps(self.mission.origin),
            "drones": ",".join(str(d.drone_id) for d in self.mission.drones),
            "time_scale": f"{self.params.time_scale:g}",
            "out_dir": str(self.mission.out_dir),
        })

    async def run(self) -> None:
        """The whole flight (see the module docstring). Raises CheckError, UploadError
        or FlightError on a stop; the log is closed in every case."""
        configure_executor(len(self.runs))
        try:
            self._open_log()
            self.event("INFO", f"connecting to {len(self.runs)} vehicles")
            await self.connect_all()
            await self.preflight()
            n = max(len(d.sorties) for d in self.mission.drones)
            for k in range(1, n + 1):
                if k > 1:
                    await self._swap_batteries(k - 1)
                    await self.preflight()  # the fresh batteries, nothing left armed
                await self.fly_sortie(k)
            self.outcome = "completed"
            self.event("INFO", f"all {n} sortie(s) flown")
        finally:
            self._refresh(force=True)
            for r in self.runs:
                await r.vehicle.close()
            if self.writer is not None:
                self.writer.close()

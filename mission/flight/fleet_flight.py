"""Fly the exported missions on a fleet (:class:`FleetFlight`): the orchestrator of the
phases, each in its own module.

The flow of :meth:`FleetFlight.run`:

1. open the flight log (:class:`mission.flight.recorder.FlightRecorder`: the plan
   attached, then every telemetry update and every event);
2. connect every vehicle (one :class:`mission.flight.vehicles.Vehicle` each,
   concurrently) and run the pre-flight checks (:mod:`mission.flight.preflight`); a
   failing vehicle is named and nothing takes off unless all pass or ``force``;
3. per sortie: upload every drone's items concurrently and verify them
   (:mod:`mission.flight.upload`); arm all, take off all, wait until all are at take-off
   altitude, start all;
4. keep the fleet together until every drone flew the sortie and landed
   (:class:`mission.flight.watch.SortieWatch`; Ctrl-C and the operator's answers:
   :class:`mission.flight.operator.Operator`);
5. before the next sortie, swap the batteries (``battery_swap``; in the simulator a
   reset of the battery, :mod:`mission.flight.landing`) and check again.

Time base of the log: a :class:`mission.flight.clock.FlightClock` running
``time_scale`` times the wall clock (the simulator's speedup, 1 for real drones).

Phases and stops (:meth:`FleetFlight.interrupt`, called for Ctrl-C and SIGTERM). Each
phase is announced as an event ``phase: <name>`` (:data:`PHASES`). In a ground phase
(``connect``, ``preflight``, ``upload``, ``battery swap``) a stop ends the sequence at
once: every vehicle is inhibited (:meth:`mission.flight.vehicles.Vehicle.inhibit`: no arm,
take-off, mission start or upload is sent any more, whoever asks), the phase's waiting
is cancelled (uploads in progress are cancelled in MAVSDK), and
:class:`mission.errors.Interrupted` is raised: nothing armed. In ``arming`` and
``take-off`` the vehicles are inhibited as well; the commands already sent complete; then
every vehicle armed on the ground is disarmed, and the airborne ones follow the in-flight
rules of :class:`mission.flight.operator.Operator`: they hold and the operator decides
(hold, return or land; resume is not offered, the take-off was cut); a second Ctrl-C, or
SIGTERM, returns them home. Once the missions started (``mission``) Ctrl-C is the
operator's (:class:`mission.flight.watch.SortieWatch`) and SIGTERM returns all home.
A fleet whose missions are not synchronised (``FleetMission.synchronised`` False, the
``.plan`` files flown as they are) flies without the hold-for-the-laggard rule.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from pathlib import Path
from typing import Any, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.errors import CheckError, FlightError, Interrupted, UploadError
from mission.flight.clock import FlightClock
from mission.flight.drone_run import DroneRun, command_all
from mission.flight.fleet_mission import FleetMission, Sortie
from mission.flight.formation_keeper import LAG_LIMIT_S, FormationKeeper
from mission.flight.landing import BatterySwap, swap_batteries, wait_landed
from mission.flight.live_view import LiveView, live_lines
from mission.flight.operator import Ask, Operator
from mission.flight.params import FlightParams
from mission.flight.preflight import (
    ask_position_rate,
    connect_all,
    preflight_all,
    preflight_problems,
)
from mission.flight.recorder import FlightRecorder
from mission.flight.upload import upload_verified
from mission.flight.vehicles import Vehicle, configure_executor
from mission.flight.watch import SortieWatch
from mission.telemetry.sinks import MessageSink

log = logging.getLogger(__name__)

MAV_CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
#: A vehicle's STATUSTEXT severity (MAVSDK StatusTextType) -> the event level it is shown at:
#: NOTICE and worse explain refusals and failsafes ("Max Alt fence breached" is a NOTICE).
STATUS_LEVELS = {"DEBUG": "DEBUG", "INFO": "INFO", "NOTICE": "WARNING", "WARNING": "WARNING", "ERROR": "ERROR",
                 "CRITICAL": "ERROR", "ALERT": "ERROR", "EMERGENCY": "ERROR"}
#: Take-off altitude without a NAV_TAKEOFF item: the first waypoint's, at least this.
MIN_TAKEOFF_ALT_M = 2.5
#: Take-off altitude of a sortie with neither a NAV_TAKEOFF item nor waypoints.
DEFAULT_TAKEOFF_ALT_M = 10.0
#: Take-off commands tried per vehicle (a refused one is retried on a lossy link).
TAKEOFF_ATTEMPTS = 3
#: The phases of a flight, in order (announced as ``phase: <name>`` events).
PHASES = ("connect", "preflight", "upload", "arming", "take-off", "mission", "battery swap", "abort")
#: Phases in which no drone is armed: a stop ends the sequence at once.
GROUND_PHASES = ("start", "connect", "preflight", "upload", "battery swap")
#: Phases in which Ctrl-C is the operator's (in-flight rules).
FLIGHT_PHASES = ("mission", "abort")
#: Wall seconds for the vehicles to disarm after a stop during arming or take-off.
DISARM_TIMEOUT_S = 15.0


def takeoff_alt_m(sortie: Sortie) -> float:
    """The altitude (above home) the drone takes off to before its mission starts."""
    for it in sortie.items:
        if it.command == MAV_CMD_NAV_TAKEOFF and it.z > 0:
            return float(it.z)
    if sortie.waypoints:
        return max(MIN_TAKEOFF_ALT_M, float(sortie.waypoints[0].rel_alt_m))
    return DEFAULT_TAKEOFF_ALT_M


async def _climbing(v: Vehicle, alt0_m: float, *, wait_s: float = 2.0) -> bool:
    """Whether the vehicle is in the air or has climbed half a metre above ``alt0_m``
    within ``wait_s`` wall seconds."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        st = v.state
        if st.in_air or (math.isfinite(alt0_m) and st.rel_alt_m > alt0_m + 0.5):
            return True
        await asyncio.sleep(0.05)
    return False


def _reached_takeoff_alt(run: DroneRun, alt_m: float) -> bool:
    return run.vehicle.state.rel_alt_m >= 0.9 * alt_m - 0.3


#: Tries of a mission start whose answer did not come (a lossy link).
START_TRIES = 3
#: After a start reported failed, how long (wall s) the flight mode is watched for the
#: vehicle having started (its status comes at 2 Hz of wall time, a lost one later).
START_SETTLE_WALL_S = 1.2


async def _start_mission(r: DroneRun) -> None:
    """Start ``r``'s mission; on a lossy link the vehicle may have started and only the
    answer was lost (its flight mode says so), or the command itself was lost (tried
    again, up to :data:`START_TRIES` times). Raises the last FlightError."""
    for attempt in range(START_TRIES):
        try:
            await r.vehicle.start_mission()
            return
        except FlightError as e:
            try:
                await r.vehicle.wait_for(lambda st: st.flight_mode == "MISSION", timeout_s=START_SETTLE_WALL_S,
                                         what="MISSION")
                log.info("%s (but the vehicle started its mission)", e)
                return
            except FlightError:
                if attempt + 1 == START_TRIES or r.vehicle.inhibited:
                    raise e from None
                log.info("%s; trying again", e)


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
    expect_sysids : each vehicle must have its drone id as MAVLink system id (the
        simulated fleet numbers them so).
    sinks : sequence of MessageSink
        Receive every message of the flight log too (``fly-mission --foxglove``).
    """

    def __init__(
        self,
        mission: FleetMission,
        urls: Sequence[str],
        *,
        params: FlightParams = FlightParams(),
        log_path: Path | None = None,
        battery_swap: BatterySwap | None = None,
        ask: Ask | None = None,
        live: LiveView | None = None,
        expect_sysids: bool = False,
        sinks: Sequence[MessageSink] = (),
    ) -> None:
        if len(urls) != len(mission.drones):
            raise CheckError(f"{len(mission.drones)} drones planned but {len(urls)} connection URLs given")
        self.mission = mission
        self.params = params
        self.clock = FlightClock(params.time_scale)
        self.log_path = log_path
        self.battery_swap = battery_swap
        self.live = live
        self.sinks = tuple(sinks)
        origin = mission.origin[:3]
        self.runs = [
            DroneRun(d, Vehicle(u, drone_id=d.drone_id, expected_sysid=d.drone_id if expect_sysids else None), origin)
            for d, u in zip(mission.drones, urls)
        ]
        self.recorder: FlightRecorder | None = None
        self.events: list[tuple[str, str]] = []
        self.operator = Operator(ask, on_stop=params.on_stop, decision_timeout_s=params.decision_timeout_s,
                                 warn=self._warn)
        self.outcome = "not flown"
        self.phase = "start"
        #: why the sequence was stopped before take-off ('' while it was not)
        self.stop_reason = ""
        self.stop_signal = ""
        self._stop = asyncio.Event()

    # -- telling the user and the log ------------------------------------------------
    def event(self, level: str, message: str) -> None:
        """Tell the user (logging, live view) and the log (``/events``)."""
        self.events.append((level, message))
        log.log(getattr(logging, level.upper(), logging.INFO), "%s", message)
        if self.live is not None and level.upper() in ("WARNING", "ERROR"):
            self.live.tell(message)
        if self.recorder is not None:
            self.recorder.event(level, message)

    def _warn(self, message: str) -> None:
        self.event("WARNING", message)

    def _refresh(self, force: bool = False) -> None:
        if self.live is not None:
            self.live.render(live_lines(self.runs), force=force)

    def _listen(self, run: DroneRun) -> None:
        def on_telemetry(v: Vehicle, kind: str, payload: Any) -> None:
            if kind == "status":  # every STATUSTEXT: the log's /events, the live view, the terminal
                severity = getattr(getattr(payload, "type", None), "name", "INFO")
                self.event(STATUS_LEVELS.get(severity, "INFO"), f"{v.name}: {getattr(payload, 'text', payload)}")
                return
            if self.recorder is None:
                return
            if kind == "connected":
                self.event("INFO" if payload else "WARNING", f"{v.name}: link {'up' if payload else 'lost'}")
            else:
                self.recorder.telemetry(run, kind, payload)

        run.vehicle.add_listener(on_telemetry)

    def interrupt(self, signal_name: str = "SIGINT") -> None:
        """Ctrl-C (SIGINT) or SIGTERM; see the module docstring for what each phase does."""
        what = "Ctrl-C" if signal_name == "SIGINT" else signal_name
        if self.phase in FLIGHT_PHASES:
            if signal_name == "SIGINT":
                self.operator.interrupt()
            else:
                self.event("WARNING", f"{what} in flight: returning all home")
                self.operator.terminate()
            return
        if self.stop_reason:
            self.event("WARNING", f"{what}: already stopping ({self.stop_reason})")
            return
        self.stop_reason = f"{what} during {self.phase}"
        self.stop_signal = signal_name
        for r in self.runs:
            r.vehicle.inhibit(self.stop_reason)
        self.event("WARNING", f"{what} during {self.phase}: stopping the sequence, nothing more arms")
        self._stop.set()

    def _set_phase(self, name: str) -> None:
        self.phase = name
        self.event("INFO", f"phase: {name}")

    def _interrupted(self, detail: str) -> Interrupted:
        self.outcome = f"interrupted: {self.stop_reason}"
        return Interrupted(f"{self.stop_reason}: {detail}", signal_name=self.stop_signal or "SIGINT")

    async def _ground(self, coro: Any, *, on_stop: Any = None) -> Any:
        """Run one step of a ground phase; a stop cancels it (``on_stop()`` first, e.g.
        cancelling uploads) and raises :class:`Interrupted`."""
        if self._stop.is_set():
            coro.close()
            raise self._interrupted("nothing armed")
        task = asyncio.ensure_future(coro)
        stop = asyncio.ensure_future(self._stop.wait())
        try:
            done, _ = await asyncio.wait({task, stop}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            stop.cancel()
        if task in done:
            return task.result()
        if on_stop is not None:
            await on_stop()
        task.cancel()
        with contextlib.suppress(BaseException):
            await task
        raise self._interrupted("nothing armed")

    # -- phases ----------------------------------------------------------------------
    async def connect_all(self, *, timeout_s: float = 30.0) -> None:
        """Connect every vehicle, log its telemetry, ask for the logging position rate."""
        await connect_all(self.runs, timeout_s=timeout_s)
        for r in self.runs:
            self._listen(r)
        await ask_position_rate(self.runs, time_scale=self.params.time_scale)

    def preflight_problems(self, run: DroneRun) -> list[str]:
        """The pre-flight checks of one vehicle: what fails (empty: ready)."""
        return preflight_problems(run, self.params)

    async def preflight(self) -> None:
        """Wait for every vehicle to pass the checks, its fence to fit the plan; CheckError
        naming the failing ones (:func:`mission.flight.preflight.preflight_all`)."""
        await preflight_all(self.runs, self.params, autopilot=self.mission.autopilot,
                            yaw_rate_deg_s=self.mission.vehicle.yaw_rate_deg_s, event=self.event,
                            refresh=self._refresh)

    async def upload_verified(self, run: DroneRun, sortie: Sortie) -> int:
        """Upload one sortie and verify it by downloading it back; returns the uploads used."""
        return await upload_verified(run, sortie, self.params, ignore_home=self.mission.autopilot == "ardupilot",
                                     event=self.event)

    async def _launch(self, run: DroneRun, alt_m: float) -> None:
        v = run.vehicle
        await v.arm()
        try:
            await v.set_takeoff_altitude(alt_m)
        except FlightError as e:
            log.info("%s: %s (taking off to the vehicle's default altitude)", run.name, e)
        # On a lossy link the NAV_TAKEOFF's ack can be lost: MAVSDK sends it again, and
        # the vehicle, climbing by then, refuses the second one (ArduCopter:
        # Mode::do_user_takeoff fails unless landed, so the command answers FAILED). A
        # refused take-off is a success when the vehicle is climbing; else it is tried
        # again while the vehicle is armed on the ground.
        for attempt in range(1, TAKEOFF_ATTEMPTS + 1):
            alt0 = v.state.rel_alt_m
            try:
                await v.takeoff()
                return
            except FlightError as e:
                if await _climbing(v, alt0):
                    log.info("%s: %s, but it is taking off", run.name, e)
                    return
                if attempt == TAKEOFF_ATTEMPTS or not v.state.armed:
                    raise
                log.info("%s: %s (take-off attempt %d of %d)", run.name, e, attempt, TAKEOFF_ATTEMPTS)

    async def _safe_on_ground(self, runs: Sequence[DroneRun]) -> list[DroneRun]:
        """After a stop during arming or take-off: disarm every vehicle armed on the
        ground (the commands already sent complete first); returns the airborne ones."""
        await asyncio.sleep(0.5)  # the state after the last commands reaches telemetry
        deadline = time.monotonic() + DISARM_TIMEOUT_S
        while True:
            airborne = [r for r in runs if r.vehicle.state.in_air]
            armed = [r for r in runs if r.vehicle.state.armed and not r.vehicle.state.in_air
                     and r.vehicle.state.connected]
            if not armed or time.monotonic() > deadline:
                break
            for r in armed:
                try:
                    await r.vehicle.disarm()
                    self.event("INFO", f"{r.name}: disarmed on the ground")
                except FlightError as e:
                    log.info("%s", e)
            await asyncio.sleep(0.3)
        for r in armed:
            self.event("ERROR", f"{r.name}: still armed on the ground after the stop")
        return airborne

    async def _abort_take_off(self, runs: Sequence[DroneRun], launch: asyncio.Future) -> None:
        """A stop during arming or take-off (see the module docstring)."""
        with contextlib.suppress(BaseException):
            await launch  # every step not yet sent is refused at once (inhibited)
        airborne = await self._safe_on_ground(runs)
        if not airborne:
            raise self._interrupted("no drone took off; any armed drone was disarmed")
        self.phase = "abort"
        names = ", ".join(r.name for r in airborne)
        self.event("WARNING", f"{names} airborne after the stop: holding")
        await command_all("hold", airborne, self._warn)
        if self.stop_signal == "SIGTERM":
            decision = "return"
        else:
            decision = await self.operator.decide(f"{names} airborne, the take-off was stopped. hold, return or land?")
        if decision == "hold":
            self.event("WARNING", f"{names} holding; Ctrl-C returns them home")
            while not self.operator.take_interrupt():
                self._refresh()
                await asyncio.sleep(0.05)
            decision = "return"
        if decision not in ("return", "land"):
            decision = "return"
        self.event("WARNING", f"{'returning' if decision == 'return' else 'landing'} {names} ({self.stop_reason})")
        await command_all(decision, airborne, self._warn)
        for r in runs:
            r.status = "aborted"
        await wait_landed(airborne, timeout_s=self.params.land_timeout_s, event=self.event, refresh=self._refresh)
        self.outcome = f"aborted: {self.stop_reason}"
        raise FlightError(f"aborted: {self.stop_reason} ({names} had taken off and came down)")

    async def _take_off(self, runs: Sequence[DroneRun], k: int) -> None:
        """Arm and take off all together, wait for all at take-off altitude, start all."""
        if self._stop.is_set():
            raise self._interrupted("nothing armed")
        alts = {r.name: takeoff_alt_m(r.sortie) for r in runs}
        self._set_phase("arming")
        launch = asyncio.ensure_future(asyncio.gather(*(self._launch(r, alts[r.name]) for r in runs),
                                                      return_exceptions=True))
        stop = asyncio.ensure_future(self._stop.wait())
        await asyncio.wait({launch, stop}, return_when=asyncio.FIRST_COMPLETED)
        stop.cancel()
        if self._stop.is_set():
            await self._abort_take_off(runs, launch)
        res = launch.result()
        bad = [(r, e) for r, e in zip(runs, res) if isinstance(e, BaseException)]
        if bad:
            msg = "; ".join(f"{r.name}: {e}" for r, e in bad)
            self.event("ERROR", f"take-off failed: {msg}; landing all")
            await command_all("land", runs, self._warn)
            raise FlightError(f"take-off failed: {msg}")
        self._set_phase("take-off")
        self.event("INFO", f"sortie {k}: taking off")
        deadline = time.monotonic() + self.params.takeoff_timeout_s
        while not all(_reached_takeoff_alt(r, alts[r.name]) for r in runs):
            if self._stop.is_set():
                await self._abort_take_off(runs, asyncio.sleep(0))
            if time.monotonic() > deadline:
                late = [r.name for r in runs if not _reached_takeoff_alt(r, alts[r.name])]
                self.event("ERROR", f"take-off too slow: {', '.join(late)}; landing all")
                await command_all("land", runs, self._warn)
                raise FlightError(f"take-off timed out: {', '.join(late)}")
            self._refresh()
            await asyncio.sleep(0.05)
        res = await asyncio.gather(*(_start_mission(r) for r in runs), return_exceptions=True)
        if self._stop.is_set():
            await self._abort_take_off(runs, asyncio.sleep(0))
        bad = [(r, e) for r, e in zip(runs, res) if isinstance(e, BaseException)]
        if bad:
            msg = "; ".join(f"{r.name}: {e}" for r, e in bad)
            self.event("ERROR", f"mission start failed: {msg}; all return home")
            await command_all("return", runs, self._warn)
            raise FlightError(f"mission start failed: {msg}")

    async def _cancel_uploads(self) -> None:
        await asyncio.gather(*(r.vehicle.cancel_upload() for r in self.runs))

    async def fly_sortie(self, k: int) -> None:
        """Upload, verify, launch, fly and land sortie ``k`` of every drone that has one."""
        runs = [r for r in self.runs if len(r.mission.sorties) >= k]
        for r in self.runs:
            r.set_sortie(r.mission.sorties[k - 1] if r in runs else None)
            r.status = "idle" if r in runs else "done"
        self._set_phase("upload")
        self.event("INFO", f"sortie {k}: uploading to {', '.join(r.name for r in runs)}")
        res = await self._ground(
            asyncio.gather(*(self.upload_verified(r, r.sortie) for r in runs), return_exceptions=True),
            on_stop=self._cancel_uploads)
        bad = [(r, e) for r, e in zip(runs, res) if isinstance(e, BaseException)]
        if bad:
            for r, e in bad:
                self.event("ERROR", str(e))
            raise UploadError("; ".join(str(e) for _, e in bad) + "; nothing took off")
        await self._take_off(runs, k)
        for r in runs:
            r.status = "flying"
        self._set_phase("mission")
        self.event("INFO", f"sortie {k}: mission started on {len(runs)} drones")
        keeper = None
        if self.params.formation_clock and self.mission.synchronised:
            t0_ns = self.clock.now_ns()
            keeper = FormationKeeper(runs, self.mission.vehicle, now_s=lambda: (self.clock.now_ns() - t0_ns) / 1e9,
                                     lag_limit_s=max(LAG_LIMIT_S, self.mission.tolerated_skew_s or 0.0),
                                     time_scale=self.params.time_scale)
            if not keeper.enabled:
                self.event("INFO", f"sortie {k}: the plan has no clock (missions.json arrive_s/depart_s); "
                                   "flying the synchronised speeds open-loop")
                keeper = None
        params = self.params if self.mission.synchronised else dataclasses.replace(self.params, lag_waypoints=10**9)
        watch = SortieWatch(runs, k, params, self.operator, event=self.event, refresh=self._refresh,
                            keeper=keeper)
        try:
            await watch.run()
        except FlightError:
            self.outcome = watch.outcome
            raise
        self.phase = "landed"

    async def run(self) -> None:
        """The whole flight (see the module docstring). Raises CheckError, UploadError,
        FlightError or Interrupted on a stop; the log is closed in every case."""
        configure_executor(len(self.runs))
        try:
            if self.stop_reason:
                raise self._interrupted("nothing sent to any vehicle")
            if self.log_path is not None:
                self.recorder = FlightRecorder(self.log_path, self.mission, self.clock, sinks=self.sinks)
            if not self.mission.synchronised:
                self.event("WARNING", "flying the .plan files as they are, without fleet sync")
            self._set_phase("connect")
            self.event("INFO", f"connecting to {len(self.runs)} vehicles")
            await self._ground(self.connect_all())
            self._set_phase("preflight")
            await self._ground(self.preflight())
            n = max(len(d.sorties) for d in self.mission.drones)
            for k in range(1, n + 1):
                if k > 1:
                    self._set_phase("battery swap")
                    await self._ground(swap_batteries(self.runs, k - 1, self.battery_swap, event=self.event))
                    self._set_phase("preflight")
                    await self._ground(self.preflight())  # the fresh batteries, nothing left armed
                await self.fly_sortie(k)
            self.outcome = "completed"
            self.event("INFO", f"all {n} sortie(s) flown")
        finally:
            self._refresh(force=True)
            for r in self.runs:
                await r.vehicle.close()
            if self.recorder is not None:
                self.recorder.close()

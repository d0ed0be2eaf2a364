"""Keeping the formation on the plan's clock in flight (:class:`FormationKeeper`): each
drone's progress from its telemetry, the fleet clock (:mod:`mission.flight.fleet_clock`)
and the speed commands it asks for.

Progress (:class:`DroneProgress`). The drone flies to the waypoint after the last one
its autopilot passed (mission progress, :meth:`mission.flight.drone_run.DroneRun.waypoint_index`).
Its latest position is projected onto that leg (previous waypoint -> next) and the
share ``f`` of the leg's length becomes a planned time between the previous
waypoint's departure and this one's arrival (:func:`mission.paths.timeline.leg_time_fraction`:
the rest-to-rest speed profile of the plan). Within ``ARRIVE_RADIUS_M`` of the
waypoint it stands in its hold: its progress is the planned arrival plus the flight time
since it got there, at most the planned departure. On a leg the horizontal speed
controls, with the drone's velocity known (GLOBAL_POSITION_INT's vx, vy, vz), the
progress is the lesser of that and the kinematic one (:meth:`DroneProgress._eta_progress`:
the planned arrival less the clock's rate times the drone's ETA at the clock's pace), and
the drone's distance and speed along the leg go to the clock
(:class:`mission.flight.fleet_clock.Eta`), which tells it the speed that arrives with
the clock. Left out of the clock: a drone
before its first leg, on its landing leg (not synchronised), or whose position is older
than ``STALE_WALL_S`` (a lossy or lost link: it flies on at its last speed, and a lost
link stops the fleet in :mod:`mission.flight.watch`).

Speed commands. A ratio from the clock becomes ``ratio x`` the plan's speed for the leg
(missions.json ``speed_m_s``), within the vehicle's ``min_speed_m_s`` and
``max_speed_m_s`` (missions.json ``vehicle``), sent with
:meth:`mission.flight.vehicles.Vehicle.set_speed` (MAV_CMD_DO_CHANGE_SPEED as a
COMMAND_LONG). What the autopilots do with it, and why the ratio is re-sent after each
waypoint: ArduCopter (ArduPilot master, ``ArduCopter/GCS_MAVLink_Copter.cpp``
``handle_MAV_CMD_DO_CHANGE_SPEED`` -> ``Mode::set_speed_NE_ms`` -> ``AC_WPNav::set_speed_NE_ms``)
changes the speed of the leg being flown at once (``update_track_with_speed_accel_limits``)
and keeps it for later legs, but the mission's own DO_CHANGE_SPEED item before the next
waypoint (``ModeAuto::do_change_speed``, run by AP_Mission when the waypoint completes)
sets the planned speed again; PX4 (``navigator_main.cpp``, VEHICLE_CMD_DO_CHANGE_SPEED ->
``Navigator::set_cruising_speed``, applied to the current setpoint by
``MissionBase::cruising_speed_sp_update``) does the same, and its mission items issue
the same vehicle command (``MissionBlock::issue_command``). So the ratio is applied on
top of the plan's leg speed and re-sent after each waypoint; one command at a time per
vehicle (a second one waits for the first: mavsdk 4.1 crosses the acks of two commands
in flight to one vehicle), a newer ratio replacing one not yet sent.

Holding a drone that runs ahead. Speed commands cannot hold back a drone that is
early on a leg no speed changes (a climb) or that stands at a viewpoint ahead of the
others, whose own hold runs out too soon. Such a drone is made to wait, but only where
the plan says waiting is safe (``hold_safe``: no other drone's nearby legs pass within
the separation, :func:`mission.paths.separation.hold_clearance`): standing in its hold
at a hold-safe waypoint, when the clock would let it go more than ``HOLD_LEAD_S`` after
its own hold ends and later than a whole hold from now (resuming restarts the hold, see
below), its mission is paused (it stays on the waypoint), and it is resumed
when the clock is within its hold time (plus the commands' measured latency) of its
planned departure; and only while the commands come back quickly (``HOLD_MAX_LATENCY_S``
of flight: on a lossy link a held drone would stay held for a lost answer's retry).
Resuming restarts the waypoint's navigation command with its hold
(ArduCopter: ``AP_Mission::resume`` restarts the current nav command, ``ModeAuto::wp_start``
restarts the hold timer in ``verify_nav_wp``; PX4 re-activates the current item), so it
leaves on the clock; a photo after the waypoint (a DO item run when the waypoint
completes) is taken once, aimed again after the resume (:mod:`mission.flight.reaim`).
A drone anywhere else is never stopped for the clock. On a
lossy link a pause or resume can be done by the vehicle and still be reported failed
(the answer was lost): the vehicle's flight mode decides, and a drone the watch flies
that stands in HOLD for ``STRAY_HOLD_WALL_S`` is resumed.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from mission.config.vehicle_profile import VehicleProfile
from mission.errors import FlightError
from mission.flight.drone_run import DroneRun
from mission.flight.fleet_clock import MIN_RATE, ClockParams, DroneInput, Eta, FleetClock, remaining_time_s
from mission.flight.frames import geodetic_to_enu
from mission.flight.reaim import reaim
from mission.paths.sync import HORIZ_EPS_M, line_speed_limits
from mission.paths.timeline import leg_time_fraction

log = logging.getLogger(__name__)

#: A drone this close to its next waypoint stands in its hold there (m): the radius
#: within which a waypoint with a hold counts as reached (the simulator's, sim/executor.py).
ARRIVE_RADIUS_M = 0.5

#: A position older than this (wall s) leaves the drone out of the clock.
STALE_WALL_S = 0.5
#: Wall seconds between two updates of the clock.
PERIOD_WALL_S = 0.02
#: A leg with a smaller horizontal share of its length is left to the climb rate.
MIN_HORIZONTAL_SHARE = 0.1
#: A drone in its hold is paused when the clock lets it go this much later than its
#: own hold ends (flight s).
HOLD_LEAD_S = 0.5
#: The clock holds a drone only while commands come back within this (flight s, the
#: smoothed round trip): on a lossy link at a high time warp one lost answer costs
#: MAVSDK's retry, 0.5 s of wall time, 10 s of flight at 20x, and a hold would last it.
HOLD_MAX_LATENCY_S = 1.0
#: The statuses of a drone the clock takes in (a drone the watch holds waits on
#: purpose: neither the slowest nor behind).
MOVING = ("flying", "behind")
#: A drone the watch flies that stands in HOLD this long (wall s) is resumed.
STRAY_HOLD_WALL_S = 1.0
#: After a pause or resume reported failed, how long (wall s) the flight mode is watched
#: for the vehicle having done it (its status comes at 2 Hz of wall time, a lost one
#: half a second later).
MODE_SETTLE_WALL_S = 1.2
#: A drone this far (planned s) behind the clock makes the watch hold the others
#: (:mod:`mission.flight.watch`), unless the plan tolerates more skew.
LAG_LIMIT_S = 3.0


@dataclass(frozen=True)
class LegPlan:
    """One drone's sortie as the clock sees it; arrays have one row per waypoint.

    enu : (n, 3) float, the waypoints (ENU of the flight's origin).
    speed_m_s : (n,) float, the plan's speed of the leg into each waypoint.
    arrive_s, depart_s : (n,) float, the planned clock.
    horiz_m, dz_m : (n,) float, the leg into each waypoint (0 for the first).
    controllable : (n,) bool, the horizontal speed changes the leg's time (not a
        vertical leg, not the landing).
    landing : (n,) bool; hold_safe : (n,) bool; hold_s : (n,) float, the mission's holds.
    line_cap_m_s : (n,) float, the line speed the climb or descent rate allows on the leg
        into each waypoint (inf on a level leg; no horizontal speed lifts it).
    """

    enu: np.ndarray
    speed_m_s: np.ndarray
    arrive_s: np.ndarray
    depart_s: np.ndarray
    horiz_m: np.ndarray
    dz_m: np.ndarray
    controllable: np.ndarray
    landing: np.ndarray
    hold_safe: np.ndarray
    hold_s: np.ndarray
    line_cap_m_s: np.ndarray


def leg_plan(run: DroneRun, profile: VehicleProfile) -> LegPlan | None:
    """The clock's view of ``run``'s sortie; None when the plan has no clock (a
    missions.json written before it) or no waypoints."""
    s = run.sortie
    if s is None or not s.waypoints or len(run.wp_enu) != len(s.waypoints):
        return None
    wps = s.waypoints
    arrive = np.array([w.arrive_s for w in wps])
    depart = np.array([w.depart_s for w in wps])
    speed = np.array([w.speed_m_s for w in wps])
    if not (np.isfinite(arrive).all() and np.isfinite(depart).all()):
        return None
    enu = np.asarray(run.wp_enu, dtype=np.float64)
    d = np.diff(enu, axis=0, prepend=enu[:1])
    horiz = np.hypot(d[:, 0], d[:, 1])
    dz = d[:, 2]
    v = np.where(np.isfinite(speed) & (speed > 0), speed, profile.cruise_speed_m_s)
    landing = np.array([w.kind == "land" for w in wps])
    # the horizontal speed sets the leg's time unless the leg is (nearly) vertical; on
    # a leg the climb rate bounds, a faster command does nothing, a slower one does
    length = np.hypot(horiz, dz)
    controllable = (horiz > HORIZ_EPS_M) & (horiz >= MIN_HORIZONTAL_SHARE * length) & ~landing
    controllable[0] = False
    return LegPlan(enu, v, arrive, depart, horiz, dz, controllable, landing,
                   np.array([bool(w.hold_safe) for w in wps]), np.array([float(w.hold_s) for w in wps]),
                   line_speed_limits(horiz, dz, np.inf, 0.0, profile.climb_rate_m_s, profile.descent_rate_m_s)[0])


@dataclass
class DroneProgress:
    """Where one drone is on the plan's clock (module docstring)."""

    plan: LegPlan
    profile: VehicleProfile
    leg: int = -1
    arrived_at_s: float | None = None
    last_pos_wall_s: float = -math.inf
    last_pos_s: float = math.nan
    pos_enu: np.ndarray | None = None
    vel_enu: np.ndarray | None = None
    eta: Eta | None = None

    def _geometric_leg(self, leg: int) -> int:
        """``leg + 1`` when the position has left leg ``leg`` for the next one (it is
        past the waypoint, off it by more than :data:`ARRIVE_RADIUS_M`, and nearer the
        next leg): the mission's progress message saying so may have been lost (on a
        lossy link the next one comes a second of wall time later, 20 s of flight at a
        20x time warp); the last one already inferred is kept."""
        p, x = self.plan, self.pos_enu
        if self.leg > leg and self.leg < len(p.enu):
            leg = self.leg
        if leg + 1 >= len(p.enu) or p.landing[leg + 1]:
            return leg
        b, c = p.enu[leg], p.enu[leg + 1]
        if float(np.linalg.norm(x - b)) <= ARRIVE_RADIUS_M:
            return leg
        a = p.enu[leg - 1]

        def seg(u, v) -> tuple[float, float]:
            d = v - u
            den = float(d @ d)
            f = float(np.clip((x - u) @ d / den, 0.0, 1.0)) if den > 1e-9 else 0.0
            return float(np.linalg.norm(x - (u + f * d))), f

        d_now, f_now = seg(a, b)
        d_next, f_next = seg(b, c)
        return leg + 1 if f_now >= 1.0 and f_next > 0.0 and d_next + 0.5 < d_now else leg

    def update(self, leg: int, now_s: float, *, rate: float = 1.0,
               clock_rate: float = 1.0) -> tuple[float, bool, bool, bool]:
        """(progress_s, moving on a controllable leg, takes part in the clock, holding);
        :attr:`eta` is the drone's kinematics on a controllable leg (None elsewhere, or
        before its velocity is known).

        On a leg the position is ``now_s - last_pos_s`` old (telemetry arrives every
        0.4-0.6 s of flight at a 20-30x time warp): the progress is carried forward by
        that age times ``rate``, the drone's speed ratio (with its velocity known, the
        distance left shrinks by the velocity times the age). With the velocity
        known, the progress on a controllable leg is the waypoint's planned arrival less
        ``clock_rate`` times the drone's ETA at the speed it flies (:meth:`_eta_progress`)."""
        p = self.plan
        n = len(p.enu)
        if self.pos_enu is not None and 0 < leg < n - 1:
            leg = max(leg, self._geometric_leg(leg))
        if leg != self.leg:
            self.leg, self.arrived_at_s = leg, None
        self.eta = None
        if leg <= 0 or self.pos_enu is None:
            return 0.0, False, leg <= 0 and self.pos_enu is not None, False
        if leg >= n:
            return float(p.depart_s[-1]), False, False, False
        if p.landing[leg]:
            return float(p.depart_s[leg - 1]), False, False, False
        a, b = p.enu[leg - 1], p.enu[leg]
        x = self.pos_enu
        if self.arrived_at_s is None and float(np.linalg.norm(x - b)) <= ARRIVE_RADIUS_M:
            # the fix that showed it there, not this update (up to a period later)
            self.arrived_at_s = min(now_s, self.last_pos_s) if math.isfinite(self.last_pos_s) else now_s
        if self.arrived_at_s is not None:
            prog = min(float(p.depart_s[leg]), float(p.arrive_s[leg]) + (now_s - self.arrived_at_s))
            return prog, False, True, True
        ab = b - a
        den = float(ab @ ab)
        f = float(np.clip((x - a) @ ab / den, 0.0, 1.0)) if den > 1e-9 else 1.0
        g = float(leg_time_fraction(f, p.horiz_m[leg], p.dz_m[leg], p.speed_m_s[leg],
                                    accel_m_s2=self.profile.accel_m_s2, climb_rate_m_s=self.profile.climb_rate_m_s,
                                    descent_rate_m_s=self.profile.descent_rate_m_s))
        t0, t1 = float(p.depart_s[leg - 1]), float(p.arrive_s[leg])
        age = max(0.0, now_s - self.last_pos_s) if math.isfinite(self.last_pos_s) else 0.0
        prog = min(t1, t0 + g * (t1 - t0) + age * rate) if g < 1.0 else t1
        if p.controllable[leg] and self.vel_enu is not None and den > 1e-9:
            # the lesser of the two: along the plan's profile, the share of the leg flown
            # (it keeps the formation's shape along the leg: a drone slower than the clock
            # asks is as far behind as it stands); by kinematics, the ETA (it sees the
            # end of a leg flown at another speed than the plan's)
            prog = min(prog, self._eta_progress(leg, f, ab / math.sqrt(den), now_s, clock_rate))
        return prog, bool(p.controllable[leg]), True, False


    def _eta_progress(self, leg: int, f: float, unit: np.ndarray, now_s: float, clock_rate: float) -> float:
        """Progress on controllable leg ``leg`` from the drone's kinematics, which do not
        depend on the speed it was told: the waypoint's planned arrival less
        ``clock_rate`` times the time the rest of the leg takes from the drone's speed
        along it now (the velocity's component; the distance left shrinks by it times
        the position's age) at the plan's line speed times ``clock_rate`` (the speed
        the clock asks of a drone on time; the drone's own where it flies faster),
        braking onto the point at the vehicle's
        acceleration (:func:`mission.flight.fleet_clock.remaining_time_s`). For a drone
        on the plan at rate 1 this is the plan's own profile; at another rate the
        braking is not stretched, as no autopilot stretches it; a drone slower than the
        clock asks (a headwind, its own limit) is taken to speed up, and the clock,
        which follows the slowest, slows until it is not. Sets :attr:`eta`."""
        p, prof = self.plan, self.profile
        length = float(math.hypot(p.horiz_m[leg], p.dz_m[leg]))
        u = max(0.0, float(self.vel_enu @ unit))
        age = max(0.0, now_s - self.last_pos_s) if math.isfinite(self.last_pos_s) else 0.0
        d = max(0.0, (1.0 - f) * length - u * age)
        cap = float(p.line_cap_m_s[leg])
        rho = max(clock_rate, MIN_RATE)
        t0, t1 = float(p.depart_s[leg - 1]), float(p.arrive_s[leg])
        self.eta = Eta(d, u, float(p.horiz_m[leg]) / length, float(p.speed_m_s[leg]), cap, t1, prof.accel_m_s2)
        # at the clock's pace, or faster where the drone flies faster (catching up)
        v_fly = min(max(self.eta.line_speed_m_s(rho), u), cap)
        return float(np.clip(t1 - rho * remaining_time_s(d, u, v_fly, prof.accel_m_s2), t0, t1))


@dataclass
class KeeperStats:
    """What the keeper did in one sortie: speed commands sent (and failed) and holds
    made per drone, the largest progress spread and lag seen (planned s)."""

    commands: dict[str, int] = field(default_factory=dict)
    failed: dict[str, int] = field(default_factory=dict)
    holds: dict[str, int] = field(default_factory=dict)
    max_spread_s: float = 0.0
    max_lag_s: float = 0.0


class FormationKeeper:
    """The fleet clock of one sortie, fed from telemetry, sending speed commands.

    ``runs`` : the sortie's drones; ``profile`` : the vehicle envelope; ``now_s()`` :
    flight seconds since the mission start; ``lag_limit_s`` : how far behind a drone may
    fall before the watch holds the others (:meth:`laggards`); ``hold_ahead`` : hold a
    drone that runs ahead at hold-safe waypoints; ``active(run)`` : whether the clock
    takes the drone in (by default :data:`MOVING`: not held by the watch, not stopped);
    ``time_scale`` : flight seconds per wall second (the simulator's speedup), to time a
    resume between two updates.
    """

    def __init__(self, runs: Sequence[DroneRun], profile: VehicleProfile, *, now_s: Callable[[], float],
                 params: ClockParams | None = None, lag_limit_s: float = LAG_LIMIT_S, hold_ahead: bool = True,
                 active: Callable[[DroneRun], bool] = lambda r: r.status in MOVING, time_scale: float = 1.0) -> None:
        self.profile = profile
        self.time_scale = max(float(time_scale), 1e-3)
        self.lag_limit_s = float(lag_limit_s)
        self.hold_ahead = hold_ahead
        self.now_s = now_s
        self.active = active
        self.clock = FleetClock(params or ClockParams())
        self.stats = KeeperStats()
        self.drones: dict[str, tuple[DroneRun, DroneProgress]] = {}
        self.inputs: dict[str, DroneInput] = {}
        #: each drone's progress at its last fresh position (planned s)
        self.last_progress: dict[str, float] = {}
        self.holding: set[str] = set()
        self._pending: dict[str, float] = {}
        self._sending: set[str] = set()
        self._tasks: set[asyncio.Task] = set()
        self._closed = False
        #: drones the clock holds: name -> 'pausing' | 'held' | 'resuming'
        self.clock_holds: dict[str, str] = {}
        self._hold_leg: dict[str, int] = {}
        #: the latest command round trip (flight s), to resume a held drone early
        self.latency_s = 0.0
        self._stray_since: dict[str, float] = {}
        self._unsticking: set[str] = set()
        for r in runs:
            lp = leg_plan(r, profile)
            if lp is None:
                continue
            prog = DroneProgress(lp, profile)
            self.drones[r.name] = (r, prog)
            r.vehicle.add_listener(self._listener(r, prog))

    @property
    def enabled(self) -> bool:
        """The plan has a clock for every drone of the sortie."""
        return bool(self.drones)

    def _listener(self, run: DroneRun, prog: DroneProgress) -> Callable[[Any, str, Any], None]:
        def on_telemetry(v: Any, kind: str, payload: Any) -> None:
            if self._closed:  # a keeper of an earlier sortie
                return
            st = v.state
            if kind == "velocity":
                n, e, d = payload
                if math.isfinite(n) and math.isfinite(e) and math.isfinite(d):
                    prog.vel_enu = np.array([e, n, -d])
            if kind == "position" and math.isfinite(st.lat_deg):
                prog.pos_enu = np.array(geodetic_to_enu(st.lat_deg, st.lon_deg, st.alt_amsl_m, run.origin))
                prog.last_pos_wall_s = time.monotonic()
                prog.last_pos_s = self.now_s()
        return on_telemetry

    def progress_s(self, run: DroneRun) -> float | None:
        """The drone's last progress (planned s), None if it takes no part."""
        d = self.inputs.get(run.name)
        return None if d is None else d.progress_s

    def laggards(self, runs: Sequence[DroneRun]) -> list[DroneRun]:
        """The drones of ``runs`` more than :attr:`lag_limit_s` of planned time behind the
        clock. The clock follows the slowest drone, so only a drone that could not keep
        up with one that cannot wait (:mod:`mission.flight.fleet_clock`) is that far
        behind; a drone waiting on purpose (held by the clock or the watch) is ahead. A
        drone whose telemetry stopped (left out of the clock) counts with its last known
        progress: the clock runs on without it, so it falls behind, and the others hold
        for it as they do for a drone that cannot keep up."""
        tau = self.clock.tau_s
        return [r for r in runs if (p := self.last_progress.get(r.name)) is not None and r.name not in self.clock_holds
                and tau - p > self.lag_limit_s]

    def at_safe_hold(self, run: DroneRun) -> bool:
        """The drone stands in its hold at a waypoint the plan marks hold-safe for it."""
        entry = self.drones.get(run.name)
        if entry is None:
            return False
        _, prog = entry
        return run.name in self.holding and 0 < prog.leg < len(prog.plan.enu) and bool(prog.plan.hold_safe[prog.leg])

    def adopt_hold(self, run: DroneRun) -> bool:
        """Take over a drone the watch paused at a hold-safe waypoint (its laggard caught
        up): the clock resumes it so that its restarted hold ends when the clock lets it
        go (:meth:`_hold_ahead`), instead of at once (a resume restarts the waypoint's
        whole hold: at a viewpoint with an 8 s settle hold, 8 s late). False when it
        does not stand there (the watch resumes it)."""
        entry = self.drones.get(run.name)
        if entry is None or not self.hold_ahead:
            return False
        _, prog = entry
        w = prog.leg
        # standing on the waypoint since before the pause (the clock leaves a paused
        # drone out, its arrival is kept while its leg does not change)
        if not (0 < w < len(prog.plan.enu) and prog.plan.hold_safe[w] and prog.arrived_at_s is not None
                and w == run.waypoint_index() and not prog.plan.landing[w]):
            return False
        self.clock_holds[run.name] = "held"
        self._hold_leg[run.name] = prog.leg
        return True

    def step(self) -> dict[str, float]:
        """One update: progress of every drone, the clock, the commands due (sent in the
        background). Returns the ratios asked now."""
        now = self.now_s()
        wall = time.monotonic()
        inputs: dict[str, DroneInput] = {}
        self.holding.clear()
        for name, (r, prog) in self.drones.items():
            if r.sortie is None or not self.active(r):
                continue
            progress, moving, part, holding = prog.update(r.waypoint_index(), now, rate=self.clock.sent_ratio(name),
                                                          clock_rate=self.clock.map_rate)
            if holding:
                self.holding.add(name)
            if not part:
                self.last_progress.pop(name, None)
                continue
            if wall - prog.last_pos_wall_s > STALE_WALL_S:
                # left out of the clock; its last progress stays known (laggards)
                self.last_progress.setdefault(name, progress)
                continue
            self.last_progress[name] = progress
            w = prog.leg
            committed = (0 < w < len(prog.plan.enu)) and (
                (holding and not (prog.plan.hold_safe[w] and name not in self._hold_leg_done(name, w)))
                or (not holding and not prog.plan.controllable[w]))
            inputs[name] = DroneInput(progress, moving and r.status in ("flying", "behind"), prog.leg,
                                      bool(committed and r.status == "flying"), prog.eta)
        self.inputs = inputs
        due = self.clock.update(now, inputs)
        if len(inputs) >= 2:
            self.stats.max_spread_s = max(self.stats.max_spread_s, self.clock.spread_s(inputs))
        for d in inputs.values():
            self.stats.max_lag_s = max(self.stats.max_lag_s, self.clock.lag_s(d.progress_s))
        for name, ratio in due.items():
            self._pending[name] = ratio
            if name not in self._sending:
                self._start_send(name)
        if self.hold_ahead:
            self._hold_ahead(now)
        self._unstick(wall)
        return due

    def _unstick(self, wall: float) -> None:
        """A drone the watch flies (status ``flying`` or ``behind``, not held by the
        clock) that stands in HOLD for :data:`STRAY_HOLD_WALL_S`: a pause whose failure
        was reported though the vehicle did it, or a resume lost on a lossy link. Resume
        it."""
        for name, (r, _) in self.drones.items():
            if r.status not in MOVING or name in self.clock_holds or r.vehicle.state.flight_mode != "HOLD":
                self._stray_since.pop(name, None)
                continue
            since = self._stray_since.setdefault(name, wall)
            if wall - since > STRAY_HOLD_WALL_S and name not in self._unsticking:
                self._unsticking.add(name)
                log.info("%s: in HOLD while it should fly its mission; resuming it", name)

                async def go(r: DroneRun = r, name: str = name) -> None:
                    try:
                        await self._resume(r)
                    except FlightError as e:
                        log.info("%s", e)
                    finally:
                        self._unsticking.discard(name)
                        self._stray_since.pop(name, None)

                t = asyncio.get_running_loop().create_task(go(), name=f"{name}-unstick")
                self._tasks.add(t)
                t.add_done_callback(self._tasks.discard)

    def _hold_ahead(self, now: float) -> None:
        """Pause a drone in its hold at a hold-safe waypoint when it is ahead of the
        clock, resume it in time to leave on the clock (module docstring)."""
        tau = self.clock.tau_s
        for name, (r, prog) in self.drones.items():
            state, w = self.clock_holds.get(name), prog.leg
            if state is not None and self._hold_leg.get(name) != w:
                self.clock_holds.pop(name, None)  # it left the waypoint
                state = None
            p = prog.plan
            if not (0 < w < len(p.enu)) or p.landing[w] or r.status != "flying":
                continue
            wait_clock = float(p.depart_s[w]) - tau  # planned s until the clock lets it go
            if (state is None and name in self.holding and p.hold_safe[w] and prog.arrived_at_s is not None
                    and self._hold_leg.get(name) != w  # once per waypoint: a resume restarts the hold
                    and self.latency_s < HOLD_MAX_LATENCY_S):
                remaining = max(0.0, float(p.hold_s[w]) - (now - prog.arrived_at_s))
                # a resume restarts the whole hold: worth it only when the clock lets the
                # drone go later than a whole hold (and the commands) from now
                if wait_clock - remaining > HOLD_LEAD_S and wait_clock > float(p.hold_s[w]) + self.latency_s + HOLD_LEAD_S:
                    self._hold_leg[name] = w
                    self._run(name, "pausing", r.vehicle.pause_mission, "held", None)
            elif state == "held":
                # resume so that the restarted hold ends when the clock lets it go: the
                # command takes effect about half its round trip after it is sent; in
                # flight seconds at the clock's rate; timed to the moment rather than
                # to the next update (a period is 0.4-0.6 s of flight at 20-30x)
                go_in_s = (wait_clock - float(p.hold_s[w])) / max(self.clock.rate, MIN_RATE) - 0.5 * self.latency_s
                if go_in_s <= 1.5 * PERIOD_WALL_S * self.time_scale:
                    delay_wall = max(0.0, go_in_s) / self.time_scale
                    self._run(name, "resuming", lambda r=r: self._resume(r), None, "held", delay_wall_s=delay_wall)

    async def _resume(self, r: DroneRun) -> None:
        """Resume ``r``'s mission, then aim its camera again in the background
        (:func:`mission.flight.reaim.reaim`: ArduCopter's resume clears the waypoint's ROI
        and heading; the commands queue behind the vehicle's one-at-a-time lock)."""
        await r.vehicle.start_mission()
        t = asyncio.get_running_loop().create_task(reaim(r, log.info), name=f"{r.name}-reaim")
        self._tasks.add(t)
        t.add_done_callback(self._tasks.discard)

    def _hold_leg_done(self, name: str, w: int) -> set[str]:
        """{name} when the drone was already held (and resumed) at waypoint w: it will
        not be held there again, so it cannot wait."""
        return {name} if self._hold_leg.get(name) == w and name not in self.clock_holds else set()

    def _run(self, name: str, state: str, call: Callable[[], Any], done: str | None, failed: str | None, *,
             delay_wall_s: float = 0.0) -> None:
        self.clock_holds[name] = state

        async def go() -> None:
            if delay_wall_s > 0:
                await asyncio.sleep(delay_wall_s)
            t0 = self.now_s()
            try:
                await call()
            except FlightError as e:
                # on a lossy link the vehicle may have done it and only the answer was
                # lost: its flight mode says, once its next status came in
                want = "HOLD" if state == "pausing" else "MISSION"
                v = self.drones[name][0].vehicle
                try:
                    await v.wait_for(lambda st: st.flight_mode == want, timeout_s=MODE_SETTLE_WALL_S, what=want)
                    did = True
                except FlightError:
                    did = False
                if did:
                    log.info("%s (but the vehicle did it: %s)", e, want)
                else:
                    log.info("%s", e)
                    self._set_hold(name, state, failed)
                    return
            self._latency(self.now_s() - t0)
            if state == "pausing":
                self.stats.holds[name] = self.stats.holds.get(name, 0) + 1
            self._set_hold(name, state, done)

        t = asyncio.get_running_loop().create_task(go(), name=f"{name}-{state}")
        self._tasks.add(t)
        t.add_done_callback(self._tasks.discard)

    def _latency(self, round_trip_s: float) -> None:
        """Smooth the commands' round trip (flight s): a slow one counts at once, a fast
        one brings the estimate down over a few commands."""
        r = max(0.0, round_trip_s)
        self.latency_s = r if r > self.latency_s else 0.7 * self.latency_s + 0.3 * r

    def _set_hold(self, name: str, was: str, new: str | None) -> None:
        if self.clock_holds.get(name) != was:
            return  # the drone left meanwhile
        if new is None:
            self.clock_holds.pop(name, None)
        else:
            self.clock_holds[name] = new

    def _start_send(self, name: str) -> None:
        self._sending.add(name)
        t = asyncio.get_running_loop().create_task(self._send(name), name=f"{name}-speed")
        self._tasks.add(t)
        t.add_done_callback(self._tasks.discard)

    async def _send(self, name: str) -> None:
        run, prog = self.drones[name]
        try:
            while name in self._pending:
                ratio = self._pending.pop(name)
                leg = prog.leg
                if not (0 < leg < len(prog.plan.enu)):
                    continue
                p = self.profile
                speed = min(p.max_speed_m_s, max(p.min_speed_m_s, float(prog.plan.speed_m_s[leg]) * ratio))
                t0 = self.now_s()
                try:
                    await run.vehicle.set_speed(speed)
                except FlightError as e:
                    self._latency(self.now_s() - t0)
                    self.stats.failed[name] = self.stats.failed.get(name, 0) + 1
                    log.debug("%s", e)
                    continue
                self._latency(self.now_s() - t0)
                if prog.leg == leg:
                    self.clock.sent(name, ratio, self.now_s())
                self.stats.commands[name] = self.stats.commands.get(name, 0) + 1
                log.debug("%s: leg %d speed %.2f m/s (ratio %.2f, lag %.2f s)", name, leg, speed, ratio,
                          self.clock.lag_s(self.inputs[name].progress_s) if name in self.inputs else math.nan)
        finally:
            self._sending.discard(name)

    async def run(self) -> None:
        """Update every :data:`PERIOD_WALL_S` until cancelled; then wait for the
        commands in flight."""
        try:
            while True:
                self.step()
                await asyncio.sleep(PERIOD_WALL_S)
        finally:
            self._closed = True
            for t in list(self._tasks):
                t.cancel()
            for t in list(self._tasks):
                try:
                    await t
                except (asyncio.CancelledError, Exception):  # noqa: BLE001 - teardown
                    pass

    def summary(self) -> str:
        """One line for the log: commands per drone, largest spread and lag."""
        s = self.stats
        cmds = ", ".join(f"{n} {s.commands.get(n, 0)}" + (f" ({s.failed[n]} failed)" if s.failed.get(n) else "")
                         for n in self.drones)
        holds = ", ".join(f"{n} {s.holds.get(n, 0)}" for n in self.drones)
        return (f"fleet clock: speed commands {cmds}; holds at hold-safe waypoints {holds}; largest progress "
                f"spread {s.max_spread_s:.2f} s, largest lag behind the clock {s.max_lag_s:.2f} s")


__all__ = ["ARRIVE_RADIUS_M", "DroneProgress", "FormationKeeper", "KeeperStats", "LegPlan", "leg_plan"]

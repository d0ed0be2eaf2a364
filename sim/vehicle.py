"""One simulated vehicle: MAVLink 2 over UDP, point-mass flight, battery, gimbal, camera.

The vehicle runs in its own background thread. Every ``tick_wall_s`` (20 ms) of wall
time it reads the ground station's packets, advances the simulation by fixed steps of
``sim_dt_s`` (50 ms) until simulated time has caught up with ``wall elapsed x
speedup`` (at most 400 steps per tick: an overloaded host makes simulated time slip
behind, it never makes steps longer), and sends the telemetry that is due.

Clocks. Telemetry timestamps (``time_boot_ms``, ``time_usec``) are simulated time.
Everything the ground station's software times in wall-clock seconds is kept in wall
time: HEARTBEAT at 1 Hz, telemetry streams (position/attitude at 10 Hz, or
``speedup`` Hz beyond speedup 10, at most 50 Hz; 2 Hz status; 1 Hz battery and
MISSION_CURRENT, plus MISSION_CURRENT on every change; SET_MESSAGE_INTERVAL rates are
taken as wall-clock rates, at most 50 Hz), mission-protocol
retries, the link-loss failsafe timeout and the auto-disarm delay. With a speedup of
20 the vehicle flies 20 simulated seconds per wall second but still heartbeats once a
wall second, so MAVSDK keeps the link.

Components: everything (autopilot, gimbal manager, camera) is sent from component 1,
the way ArduPilot does it; there is no separate camera or gimbal component, so
MAVSDK's Camera and Gimbal plugins do not discover one (use telemetry, the mission
and ``SimVehicle.photos``).

Commands: every COMMAND_LONG / COMMAND_INT addressed to component 0 or 1 gets a
COMMAND_ACK (UNSUPPORTED for commands the simulator does not know). A retransmission
(``confirmation`` > 0) of a command answered in the last 3 s is answered with the
cached result and not executed again (so a lost ACK does not turn a takeoff into a
"denied: already flying").

The vehicle's parts, one module each, as mixins of :class:`SimVehicle` over its one
state (set up in ``SimVehicle.__init__``): ``sim.local_frame`` (positions),
``sim.guidance`` (targets and the simulation step), ``sim.payload`` (DO commands,
photos), ``sim.modes`` (modes, arming), ``sim.failsafes``, ``sim.dispatch`` (received
messages), ``sim.commands`` (COMMAND_LONG / COMMAND_INT) and ``sim.telemetry`` (what
it sends); the mission protocol is ``sim.mission_store``, the mission's semantics
``sim.executor``.

Differences from real autopilots (see also sim.executor, sim.personality,
sim.pointmass, sim.battery):
- no pre-arm checks besides mode, battery and crash; GPS always 3D fix (12 sats);
- home is set at arming, where the vehicle stands; the ground is flat at home's
  altitude; no terrain following, no obstacle avoidance, no collisions between
  vehicles;
- failsafes are enabled by default (real defaults are often off): GCS heartbeat lost
  for ``link_loss_timeout_wall_s`` (5 s wall) while flying -> RTL; battery below
  ``low_battery_percent`` (20 %) while flying -> RTL (once); geofence (max altitude
  above home, max horizontal distance from home, uploaded inclusion polygons; see
  ``sim.failsafes``): PX4 refuses a mission start that would leave it (MAV_RESULT_DENIED,
  with its STATUSTEXT), ArduPilot flies it; a breach in flight -> RTL (the vehicle
  overshoots by its braking distance, v^2 / 2a, about 5 m at 5 m/s); an empty
  battery -> LAND where it is;
- RTL climbs to RTL altitude (15 m ArduCopter, 60 m PX4 by default), flies home,
  descends and lands, then disarms; LAND descends at the descent rate above 10 m and
  at the land speed below, and disarms on touchdown;
- a crash (``crash()``) silences the vehicle for good: no telemetry, no answers.
"""

from __future__ import annotations

import logging
import select
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.battery import Battery
from sim.camera import Camera, Photo
from sim.commands import CommandsMixin
from sim.config import VehicleConfig
from sim.dispatch import DispatchMixin
from sim.errors import ConfigError
from sim.executor import MissionExecutor
from sim.failsafes import FailsafesMixin
from sim.gimbal import Gimbal
from sim.guidance import GuidanceMixin
from sim.link import Link
from sim.local_frame import LocalFrameMixin
from sim.mission_item import MISSION_TYPE_MISSION, MissionItem
from sim.mission_store import MissionStore
from sim.modes import ModesMixin
from sim.payload import PayloadMixin
from sim.personality import Settings, make_personality
from sim.pointmass import PointMass, Wind
from sim.telemetry import TelemetryMixin
from sim.truth import TruthTrack

log = logging.getLogger(__name__)

M = mavlink
MAX_STEPS_PER_TICK = 400


class SimVehicle(DispatchMixin, CommandsMixin, ModesMixin, FailsafesMixin, GuidanceMixin,
                 PayloadMixin, TelemetryMixin, LocalFrameMixin):
    """A simulated multicopter that speaks MAVLink 2 to one ground station over UDP.

    Parameters
    ----------
    sysid : int
        MAVLink system id (1..250); every vehicle of a fleet needs its own.
    home : (lat_deg, lon_deg, alt_amsl_m)
        Where it stands at power-up (home until it arms).
    gcs_port : int
        UDP port the ground station listens on (the vehicle sends there).
    gcs_host : str
        Address of the ground station (default loopback).
    bind : str
        Local address the vehicle's socket binds to (default loopback only).
    config : VehicleConfig
        Limits, battery, failsafes, speedup.
    rng : numpy.random.Generator
        Source of all randomness (packet loss, GPS noise).
    """

    def __init__(self, sysid: int, *, home: tuple[float, float, float], gcs_port: int,
                 gcs_host: str = "127.0.0.1", bind: str = "127.0.0.1",
                 config: VehicleConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.sysid = int(sysid)
        self.port = int(gcs_port)
        self.config = cfg = config or VehicleConfig()
        self._rng = rng if rng is not None else np.random.default_rng(self.sysid)
        self.personality = make_personality(cfg.autopilot, ardupilot_version=cfg.ardupilot_version)
        self._lock = threading.RLock()
        self.home = (float(home[0]), float(home[1]), float(home[2]))
        self._origin = self.home  # the ENU frame's origin (fixed)
        self._home_enu_cache = None
        self.pm = PointMass()
        # its own generator (one draw now, before any thread runs): the gusts must not
        # depend on when packets were lost
        self.wind = Wind(cfg.wind_n_m_s, cfg.wind_e_m_s, gust_sigma_m_s=cfg.gust_sigma_m_s,
                         gust_tau_s=cfg.gust_tau_s, rng=np.random.default_rng(self._rng.integers(2**63)))
        self.battery = Battery(cfg.capacity_mah, cfg.cells, cfg.hover_current_a,
                               cfg.current_per_speed_a)
        self.battery.set_percent(cfg.battery_start_percent)
        self.gimbal = Gimbal(cfg.gimbal_pitch_min_deg, cfg.gimbal_pitch_max_deg,
                             cfg.gimbal_yaw_min_deg, cfg.gimbal_yaw_max_deg, cfg.gimbal_rate_deg_s)
        self.camera = Camera()
        self.truth = TruthTrack()  # true position and attitude per tick (sim.truth)
        apm = self.personality.name == "ardupilot"
        self.settings = Settings(
            cruise_speed_m_s=cfg.cruise_speed_m_s, max_speed_m_s=cfg.max_speed_m_s,
            climb_rate_m_s=cfg.climb_rate_m_s, descent_rate_m_s=cfg.descent_rate_m_s,
            land_speed_m_s=cfg.land_speed_m_s, accel_m_s2=cfg.accel_m_s2,
            yaw_rate_deg_s=cfg.yaw_rate_deg_s, acceptance_radius_m=cfg.acceptance_radius_m,
            takeoff_alt_m=cfg.takeoff_alt_m,
            rtl_alt_m=cfg.rtl_alt_m if cfg.rtl_alt_m is not None else (15.0 if apm else 60.0),
            fence_enabled=int(cfg.fence_enabled), fence_type=self.personality.default_fence_type,
            fence_alt_max_m=cfg.fence_alt_max_m,
            fence_radius_m=cfg.fence_radius_m, fence_action=1 if apm else 3,
            gcs_failsafe=0 if cfg.link_loss_action == "none" else (1 if apm else 2),
            link_loss_timeout_wall_s=cfg.link_loss_timeout_wall_s,
            low_battery_percent=cfg.low_battery_percent, battery_failsafe=2 if apm else 3,
            wp_yaw_behavior=2, yaw_error_deg=12.0,
            auto_disarm_wall_s=cfg.auto_disarm_wall_s or 0.0,
            capacity_mah=cfg.capacity_mah, sysid=self.sysid)
        self._param_names = list(self.personality.params)
        # MAVLink
        self._mav = M.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        self._parser = M.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        self._parser.robust_parsing = True
        self._link = Link((gcs_host, self.port), bind_host=bind, rng=self._rng)
        self.store = MissionStore(self._mav, self._send,
                                  home_item=self._home_item if apm else None,
                                  on_change=self._on_list_changed,
                                  retry_wall_s=cfg.mission_retry_wall_s,
                                  max_retries=cfg.mission_max_retries)
        self.executor = MissionExecutor(self, ardupilot=apm)
        # flight state
        self.mode = self.personality.boot_mode
        self.armed = False
        self.crashed = False
        self.sim_time_s = 0.0
        self._guide: dict = {"kind": "idle"}
        self._speed_m_s = cfg.cruise_speed_m_s
        self._yaw_mode = "next_wp"
        self._yaw_fixed: float | None = None
        self._yaw_rate_override: float | None = None
        self._capture: dict | None = None
        self._photo_index = 0
        self._failsafe_batt_latched = False
        self._fence_breached = False
        self._linkloss_latched = False
        self._last_gcs_hb: float | None = None
        self._armed_idle_since: float | None = None
        self._cmd_cache: dict[int, tuple[int, float]] = {}
        # position and attitude speed up with the time warp (up to 50 Hz wall) so that a
        # fast simulation still gives a usable track: 10 Hz up to speedup 10, 50 Hz at 50
        pos_hz = min(50.0, max(cfg.position_rate_hz,
                               cfg.position_rate_hz * cfg.speedup / 10.0))
        self._rates = {"pos": pos_hz, "status": cfg.status_rate_hz, "batt": 1.0,
                       "home": 0.5, "mission": 1.0}
        self._msg_rates: dict[int, float] = {}
        self._next_send: dict[str, float] = {}
        self._gps_offset = (0.0, 0.0, 0.0)
        self.statustexts: list[str] = []
        self.received_commands: list[int] = []
        self.unknown_params: set[str] = set()
        self.rx_counts: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0_wall = 0.0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "SimVehicle":
        self._t0_wall = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"sim-vehicle-{self.sysid}",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._link.close()

    # ------------------------------------------------------------------ public view
    @property
    def mode_name(self) -> str:
        with self._lock:
            return self.personality.mode_name(self.mode)

    @property
    def photos(self) -> list[Photo]:
        return self.camera.photos()

    @property
    def battery_percent(self) -> float:
        with self._lock:
            return self.battery.percent

    @property
    def position(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, rel_alt_m), true position (no GPS noise)."""
        with self._lock:
            lat, lon, _ = self._geodetic(self.pm.e_m, self.pm.n_m, self.pm.u_m)
            return lat, lon, self.pm.u_m - (self.home[2] - self._origin[2])

    @property
    def heading_deg(self) -> float:
        return self.pm.heading_deg

    @property
    def landed(self) -> bool:
        with self._lock:
            return self.pm.landed

    @property
    def mission_items(self) -> list[MissionItem]:
        """The mission the vehicle holds, as uploaded (ArduPilot: item 0 as uploaded)."""
        with self._lock:
            return list(self.store.lists[MISSION_TYPE_MISSION])

    @property
    def mission_state(self) -> int:
        with self._lock:
            return self.executor.state(self.mode == "AUTO")

    @property
    def mission_current(self) -> int:
        with self._lock:
            return self.executor.current

    @property
    def gcs_heartbeat_seen(self) -> bool:
        """True once a ground-station HEARTBEAT arrived (the link-loss failsafe needs one)."""
        return self._last_gcs_hb is not None

    @property
    def link_stats(self) -> dict:
        lk = self._link
        return {"sent": lk.sent, "received": lk.received, "dropped_up": lk.dropped_up,
                "dropped_down": lk.dropped_down}

    # ------------------------------------------------------------------ faults
    def set_drop(self, up: float | None = None, down: float | None = None) -> None:
        """Packet-loss probability per direction (up: GCS->vehicle, down: vehicle->GCS)."""
        for name, p in (("up", up), ("down", down)):
            if p is not None and not 0.0 <= p <= 1.0:
                raise ConfigError(f"drop {name}", f"must be in [0, 1], got {p}")
        self._link.set_drop(up, down)

    def set_latency(self, latency_s: float) -> None:
        """One-way latency in wall seconds, both directions."""
        self._link.set_latency(latency_s)

    def kill_link(self, duration_s: float) -> None:
        """Drop everything both ways for ``duration_s`` wall seconds."""
        self._link.kill(time.monotonic() + duration_s)

    def crash(self) -> None:
        """The vehicle stops answering and sending, for good (it fell out of the sky)."""
        with self._lock:
            self.crashed = True
            self.armed = False
            log.info("vehicle %d crashed", self.sysid)

    def reset_battery(self, percent: float = 100.0) -> None:
        with self._lock:
            self.battery.set_percent(percent)
            self._failsafe_batt_latched = False

    def set_battery_percent(self, percent: float) -> None:
        self.reset_battery(percent)

    # ------------------------------------------------------------------ mission hooks
    # (called by MissionExecutor and MissionStore)
    def on_mission_complete(self) -> None:
        self._statustext("Mission complete")
        self._next_send["mission_now"] = 0.0
        if self.pm.landed:
            self._guide = {"kind": "idle"}
        elif self._guide.get("kind") not in ("land", "rtl"):
            self.guide_hold()

    def on_current_changed(self) -> None:
        self._next_send["mission_now"] = 0.0

    def send_item_reached(self, seq: int) -> None:
        self._send(self._mav.mission_item_reached_encode(seq))

    def _on_list_changed(self, mission_type: int) -> None:
        if mission_type == MISSION_TYPE_MISSION:
            self.executor.load(list(self.store.lists[MISSION_TYPE_MISSION]))
            if self.mode == "AUTO" and self.armed and not self.pm.landed:
                self.mode = "LOITER"  # a new mission while flying one: hold
                self.guide_hold()
            self._next_send["mission_now"] = 0.0

    # ------------------------------------------------------------------ thread loop
    def _run(self) -> None:
        cfg = self.config
        next_tick = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if self.crashed:
                    self._link.receive(now)  # swallow
                    self._stop.wait(0.05)
                    continue
                wait = max(0.0, next_tick - now)
                try:
                    select.select([self._link], [], [], wait)
                except (OSError, ValueError):
                    break
                now = time.monotonic()
                with self._lock:
                    for data in self._link.receive(now):
                        self._receive(data, now)
                    if now >= next_tick:
                        self._advance(now)
                        self.store.tick(now)
                        self._failsafes(now)
                        self._telemetry(now)
                        next_tick += cfg.tick_wall_s
                        if next_tick < now:
                            next_tick = now + cfg.tick_wall_s
                    self._link.flush(now)
        except Exception:  # keep the failure visible, never kill the process
            log.exception("vehicle %d thread died", self.sysid)

    def _advance(self, now: float) -> None:
        cfg = self.config
        target_sim = (now - self._t0_wall) * cfg.speedup
        steps = 0
        while self.sim_time_s + cfg.sim_dt_s <= target_sim and steps < MAX_STEPS_PER_TICK:
            self._step(cfg.sim_dt_s)
            self.sim_time_s += cfg.sim_dt_s
            steps += 1
        if steps == MAX_STEPS_PER_TICK:  # we fell behind: let simulated time slip
            self._t0_wall = now - self.sim_time_s / cfg.speedup


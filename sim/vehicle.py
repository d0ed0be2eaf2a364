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

Differences from real autopilots (see also sim.executor, sim.personality,
sim.pointmass, sim.battery):
- no pre-arm checks besides mode, battery and crash; GPS always 3D fix (12 sats);
- home is set at arming, where the vehicle stands; the ground is flat at home's
  altitude; no terrain following, no obstacle avoidance, no collisions between
  vehicles;
- failsafes are enabled by default (real defaults are often off): GCS heartbeat lost
  for ``link_loss_timeout_wall_s`` (5 s wall) while flying -> RTL; battery below
  ``low_battery_percent`` (20 %) while flying -> RTL (once); geofence (max altitude
  above home, max horizontal distance from home) -> a mission start that would leave
  it is refused (MAV_RESULT_DENIED, with a STATUSTEXT), a breach in flight -> RTL (the
  vehicle overshoots by its braking distance, v^2 / 2a, about 5 m at 5 m/s); an empty
  battery -> LAND where it is;
- RTL climbs to RTL altitude (15 m ArduCopter, 60 m PX4 by default), flies home,
  descends and lands, then disarms; LAND descends at the descent rate above 10 m and
  at the land speed below, and disarms on touchdown;
- a crash (``crash()``) silences the vehicle for good: no telemetry, no answers.
"""

from __future__ import annotations

import logging
import math
import select
import threading
import time

import numpy as np
import pymap3d

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.battery import Battery
from sim.camera import Camera, Photo
from sim.config import VehicleConfig
from sim.errors import ConfigError
from sim.executor import (ACTIVE, COMPLETE, DO_CHANGE_SPEED, DO_DIGICAM_CONTROL,
                          DO_GIMBAL_MANAGER_PITCHYAW, DO_MOUNT_CONTROL, IMAGE_START_CAPTURE,
                          IMAGE_STOP_CAPTURE, MissionExecutor)
from sim.gimbal import Gimbal
from sim.link import Link
from sim.mission_item import (AMSL_FRAMES, FRAME_GLOBAL, MISSION_TYPE_MISSION, TERRAIN_FRAMES,
                              MissionItem)
from sim.mission_store import MissionStore
from sim.personality import Settings, make_personality
from sim.pointmass import PointMass, heading_to_deg, wrap_deg

log = logging.getLogger(__name__)

M = mavlink
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = (
    M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_RESULT_DENIED,
    M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY
           | M.MAV_SYS_STATUS_PREARM_CHECK)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
MAX_STEPS_PER_TICK = 400
KNOWN_STREAMS = {  # message id -> default wall rate key
    33: "pos", 30: "pos", 74: "status", 24: "status", 1: "status", 245: "status",
    147: "batt", 242: "home", 42: "mission", 285: "status", 158: "status", 32: "status",
}


def _q_from_euler(roll_deg: float, pitch_deg: float, yaw_deg: float) -> list[float]:
    r, p, y = (math.radians(a) / 2 for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


class SimVehicle:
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
        self.personality = make_personality(cfg.autopilot)
        self._lock = threading.RLock()
        self.home = (float(home[0]), float(home[1]), float(home[2]))
        self._origin = self.home  # the ENU frame's origin (fixed)
        self._home_enu_cache = None
        self.pm = PointMass()
        self.battery = Battery(cfg.capacity_mah, cfg.cells, cfg.hover_current_a,
                               cfg.current_per_speed_a)
        self.battery.set_percent(cfg.battery_start_percent)
        self.gimbal = Gimbal(cfg.gimbal_pitch_min_deg, cfg.gimbal_pitch_max_deg,
                             cfg.gimbal_yaw_min_deg, cfg.gimbal_yaw_max_deg, cfg.gimbal_rate_deg_s)
        self.camera = Camera()
        apm = self.personality.name == "ardupilot"
        self.settings = Settings(
            cruise_speed_m_s=cfg.cruise_speed_m_s, max_speed_m_s=cfg.max_speed_m_s,
            climb_rate_m_s=cfg.climb_rate_m_s, descent_rate_m_s=cfg.descent_rate_m_s,
            land_speed_m_s=cfg.land_speed_m_s, accel_m_s2=cfg.accel_m_s2,
            yaw_rate_deg_s=cfg.yaw_rate_deg_s, acceptance_radius_m=cfg.acceptance_radius_m,
            takeoff_alt_m=cfg.takeoff_alt_m,
            rtl_alt_m=cfg.rtl_alt_m if cfg.rtl_alt_m is not None else (15.0 if apm else 60.0),
            fence_enabled=int(cfg.fence_enabled), fence_alt_max_m=cfg.fence_alt_max_m,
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

    # ------------------------------------------------------------------ geodesy
    def _geodetic(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        lat0, lon0, alt0 = self._origin
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, lat0, lon0, alt0)
        return float(lat), float(lon), alt0 + u

    def _enu(self, lat: float, lon: float) -> tuple[float, float]:
        lat0, lon0, alt0 = self._origin
        e, n, _ = pymap3d.geodetic2enu(lat, lon, alt0, lat0, lon0, alt0)
        return float(e), float(n)

    def _home_up(self) -> float:
        return self.home[2] - self._origin[2]

    def item_up_m(self, it) -> float:
        """Altitude above the ENU origin of a mission item."""
        if it.frame in AMSL_FRAMES:
            return it.z - self._origin[2]
        if it.frame in TERRAIN_FRAMES:  # flat ground at home
            return it.z + self._home_up()
        return it.z + self._home_up()

    def item_enu(self, it) -> tuple[float, float, float]:
        e, n = self._enu(it.x / 1e7, it.y / 1e7)
        return e, n, self.item_up_m(it)

    def here_enu(self, alt: float | None = None) -> tuple[float, float, float]:
        return self.pm.e_m, self.pm.n_m, self.pm.u_m if alt is None else alt

    def home_enu(self) -> tuple[float, float, float]:
        key = self.home
        if self._home_enu_cache is None or self._home_enu_cache[0] != key:
            e, n = self._enu(key[0], key[1])
            self._home_enu_cache = (key, (e, n, self._home_up()))
        return self._home_enu_cache[1]

    def distance_to(self, target) -> float:
        return math.dist((self.pm.e_m, self.pm.n_m, self.pm.u_m), target)

    def _home_item(self) -> MissionItem:
        """ArduPilot's mission item 0: home (frame MAV_FRAME_GLOBAL, z AMSL metres)."""
        return MissionItem(seq=0, frame=FRAME_GLOBAL, command=16, current=0, autocontinue=1,
                           x=int(round(self.home[0] * 1e7)), y=int(round(self.home[1] * 1e7)),
                           z=float(np.float32(self.home[2])))

    # ------------------------------------------------------------------ guidance API
    def guide_goto(self, target, *, yaw_deg: float | None = None, wp_start: bool = False) -> None:
        self._guide = {"kind": "goto", "target": tuple(target), "yaw": yaw_deg}
        if wp_start and self.personality.name == "ardupilot":
            if self._yaw_mode == "fixed" and self.settings.wp_yaw_behavior != 0:
                self._yaw_mode = "next_wp"
            elif self._yaw_mode != "fixed":
                self._yaw_mode = "next_wp" if self.settings.wp_yaw_behavior else "hold"

    def guide_takeoff(self, alt_m: float) -> None:
        self._guide = {"kind": "takeoff", "target": (self.pm.e_m, self.pm.n_m,
                                                     self._home_up() + alt_m)}

    def guide_land(self, target=None) -> None:
        self._guide = {"kind": "land", "xy": target[:2] if target else None}

    def guide_rtl(self) -> None:
        self._guide = {"kind": "rtl", "phase": "climb"}

    def guide_hold(self) -> None:
        self._guide = {"kind": "hold", "target": self.here_enu()}

    def set_fixed_yaw(self, yaw_deg: float, *, rate_deg_s: float | None = None,
                      keep: bool = False) -> None:
        self._yaw_mode = "fixed"
        self._yaw_fixed = yaw_deg % 360.0
        if not keep:
            self._yaw_rate_override = rate_deg_s

    # ------------------------------------------------------------------ do commands
    def do_command(self, cmd: int, p, *, seq: int = -1) -> int:
        """Execute a DO command (mission item or command); return a MAV_RESULT."""
        p1, p2, p3, p4 = p[0], p[1], p[2], p[3]
        if cmd == DO_CHANGE_SPEED:
            if p2 > 0:
                self._speed_m_s = min(float(p2), self.settings.max_speed_m_s)
            return ACCEPTED
        if cmd == DO_MOUNT_CONTROL:
            # ArduPilot: p1 pitch, p2 roll, p3 yaw (body frame); p7 (mount mode) ignored
            self.gimbal.command(p1, p3, yaw_lock=False)
            return ACCEPTED
        if cmd == DO_GIMBAL_MANAGER_PITCHYAW:
            pitch = p1 if math.isfinite(p1) else self.gimbal.target_pitch_deg
            yaw = p2 if math.isfinite(p2) else self.gimbal.target_yaw_deg
            flags = int(p[4]) if len(p) > 4 and math.isfinite(p[4]) else 0
            self.gimbal.command(pitch, yaw, yaw_lock=bool(flags & M.GIMBAL_MANAGER_FLAGS_YAW_LOCK))
            return ACCEPTED
        if cmd == DO_DIGICAM_CONTROL:
            shot = p[4] if len(p) > 4 else 0
            if shot:
                self.take_photo(seq)
            return ACCEPTED
        if cmd == IMAGE_START_CAPTURE:
            interval, total = float(p2), int(round(p3))
            if total == 1 or interval <= 0:
                self.take_photo(seq)
                self._capture = None
            else:
                self.take_photo(seq)
                self._capture = {"interval": interval, "left": (total - 1) if total > 0 else -1,
                                 "next": self.sim_time_s + interval, "seq": seq}
            return ACCEPTED
        if cmd == IMAGE_STOP_CAPTURE:
            self._capture = None
            return ACCEPTED
        return ACCEPTED  # ROI, servo, relay...: accepted and ignored in a mission

    def take_photo(self, seq: int = -1) -> Photo:
        e, n, u = self._gps_enu()
        lat, lon, alt = self._geodetic(e, n, u)
        ph = Photo(time_s=self.sim_time_s, lat=lat, lon=lon, alt=alt,
                   rel_alt=u - self._home_up(), gimbal_pitch_deg=self.gimbal.pitch_deg,
                   gimbal_yaw_deg=self.gimbal.yaw_deg, heading_deg=self.pm.heading_deg,
                   index=self._photo_index, seq=seq)
        self._photo_index += 1
        self.camera.record(ph)
        q = _q_from_euler(0.0, ph.gimbal_pitch_deg, ph.heading_deg + ph.gimbal_yaw_deg)
        self._send(self._mav.camera_image_captured_encode(
            self._boot_ms(), int(time.time() * 1e6), 0, int(round(lat * 1e7)),
            int(round(lon * 1e7)), int(round(alt * 1000)), int(round(ph.rel_alt * 1000)), q,
            ph.index, 1, b""))
        return ph

    # ------------------------------------------------------------------ mode logic
    def set_mode(self, mode: str, *, reason: str = "gcs") -> int:
        """Switch flight mode like the autopilot would; return a MAV_RESULT."""
        if mode == self.mode and mode != "AUTO":
            return ACCEPTED
        if mode == "AUTO":
            if not self.executor.has_mission:
                self._statustext("Mode change to AUTO failed: no mission")
                return DENIED
            if self.armed and self.pm.landed and self.personality.name == "ardupilot":
                first = next((it for it in self.executor.items[1:] if it.command in
                              range(16, 100)), None)
                if first is None or first.command != 22:
                    self._statustext("Auto: Missing Takeoff Cmd")
                    return DENIED
            breach = self._mission_breach()
            if breach and reason == "gcs":
                self._statustext(breach)
                return DENIED
            if self.mode == "AUTO" and self.executor.state(True) == ACTIVE:
                return ACCEPTED
            self.mode = "AUTO"
            if self.armed:
                self.executor.start_or_resume()
            self._after_mode_change()
            return ACCEPTED
        if mode == "GUIDED":
            if self.personality.name != "ardupilot":
                return DENIED
            self.mode = mode
            self.guide_hold() if not self.pm.landed else None
            self._after_mode_change()
            return ACCEPTED
        if mode in ("LOITER", "POSCTL", "STABILIZE"):
            self.mode = mode
            if not self.pm.landed:
                self.guide_hold()
            self._after_mode_change()
            return ACCEPTED
        if mode == "RTL":
            self.mode = mode
            if self.armed and not self.pm.landed:
                self.guide_rtl()
            self._after_mode_change()
            return ACCEPTED
        if mode == "LAND":
            self.mode = mode
            if self.armed and not self.pm.landed:
                self.guide_land()
            self._after_mode_change()
            return ACCEPTED
        if mode == "TAKEOFF":
            if not self.armed:
                return DENIED
            self.mode = mode
            self.guide_takeoff(self.settings.takeoff_alt_m)
            self._after_mode_change()
            return ACCEPTED
        return DENIED

    def _after_mode_change(self) -> None:
        self._next_send["mission_now"] = 0.0
        self._next_send["hb_now"] = 0.0
        if self.mode != "AUTO":
            self._capture = None if self.mode in ("RTL", "LAND") else self._capture
        log.debug("vehicle %d mode %s", self.sysid, self.mode_name)

    def _mission_breach(self) -> str | None:
        s = self.settings
        if not s.fence_enabled:
            return None
        hx, hy, hu = self.home_enu()
        for seq, dist, up in self.executor.nav_positions():
            if up - hu > s.fence_alt_max_m:
                return f"Mission item {seq} above fence altitude {s.fence_alt_max_m:g} m"
            if dist > s.fence_radius_m:
                return f"Mission item {seq} outside fence radius {s.fence_radius_m:g} m"
        return None

    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        if not force:
            if self.mode in self.personality.not_armable:
                self._statustext(f"Arm: Mode not armable ({self.mode_name})")
                return FAILED
            if self.battery.percent <= self.settings.low_battery_percent:
                self._statustext("Arm: Battery below failsafe level")
                return FAILED
        self.armed = True
        self._armed_idle_since = time.monotonic()
        self._failsafe_batt_latched = False
        self._linkloss_latched = False
        # home is where we arm
        lat, lon, _ = self._geodetic(self.pm.e_m, self.pm.n_m, 0.0)
        self.home = (lat, lon, self._origin[2] + self.pm.u_m)
        self._next_send["home"] = 0.0
        if self.mode == "AUTO":
            self.executor.start_or_resume()
        self._statustext("Arming motors")
        return ACCEPTED

    def disarm(self, force: bool = False) -> int:
        if not self.armed:
            return ACCEPTED
        if not self.pm.landed and not force:
            self._statustext("Disarm: vehicle is flying")
            return FAILED
        self.armed = False
        self._guide = {"kind": "idle"}
        self._capture = None
        return ACCEPTED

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

    def _step(self, dt: float) -> None:
        s = self.settings
        airborne = self.armed and not self.crashed and (not self.pm.landed or self._wants_up())
        if self.mode == "AUTO" and (self.armed or self.executor.nav_loaded):
            self.executor.update()
        target, speed, climb, descent = None, self._speed_m_s, s.climb_rate_m_s, s.descent_rate_m_s
        g = self._guide
        kind = g.get("kind")
        heading_target = None
        if kind in ("goto", "hold", "takeoff"):
            target = g["target"]
            if kind == "goto":
                if g.get("yaw") is not None:
                    heading_target = g["yaw"]
                elif self._yaw_mode == "next_wp":
                    de, dn = target[0] - self.pm.e_m, target[1] - self.pm.n_m
                    if math.hypot(de, dn) > 2.0:
                        heading_target = heading_to_deg(de, dn)
        elif kind == "land":
            xy = g.get("xy") or (self.pm.e_m, self.pm.n_m)
            target = (xy[0], xy[1], -10.0)
            if math.hypot(xy[0] - self.pm.e_m, xy[1] - self.pm.n_m) > 1.0:
                target = (xy[0], xy[1], self.pm.u_m)  # reposition first
            high = self.pm.u_m - self._home_up() > 10.0
            descent = s.descent_rate_m_s if high else s.land_speed_m_s
        elif kind == "rtl":
            hx, hy, hu = self.home_enu()
            rtl_u = hu + s.rtl_alt_m
            if g["phase"] == "climb":
                target = (self.pm.e_m, self.pm.n_m, max(rtl_u, self.pm.u_m))
                near = math.hypot(hx - self.pm.e_m, hy - self.pm.n_m) < 2.0
                if self.pm.u_m >= rtl_u - 0.3 or near:
                    g["phase"] = "return"
                    g["alt"] = max(rtl_u, self.pm.u_m) if self.pm.u_m > rtl_u else rtl_u
            if g["phase"] == "return":
                target = (hx, hy, g.get("alt", rtl_u))
                de, dn = hx - self.pm.e_m, hy - self.pm.n_m
                if math.hypot(de, dn) > 2.0:
                    heading_target = heading_to_deg(de, dn)
                if math.hypot(de, dn) < 0.5:
                    g["phase"] = "land"
            if g["phase"] == "land":
                target = (hx, hy, -10.0)
                descent = s.descent_rate_m_s if self.pm.u_m - hu > 10.0 else s.land_speed_m_s
        if self._yaw_mode == "fixed" and self._yaw_fixed is not None and kind in ("goto", "hold"):
            if g.get("yaw") is None:
                heading_target = self._yaw_fixed
        yaw_rate = self._yaw_rate_override or s.yaw_rate_deg_s
        if kind == "takeoff":
            speed = 0.0
        wind = (self.config.wind_e_m_s, self.config.wind_n_m_s) if airborne else (0.0, 0.0)
        airspeed = self.pm.step(
            dt, target, speed_m_s=speed, climb_m_s=climb, descent_m_s=descent,
            accel_m_s2=s.accel_m_s2, max_speed_m_s=s.max_speed_m_s,
            wind_en_m_s=wind,
            heading_target_deg=heading_target, yaw_rate_deg_s=yaw_rate, airborne=airborne)
        self.gimbal.step(dt, self.pm.heading_deg)
        self.battery.step(dt, airborne=airborne, armed=self.armed, airspeed_m_s=airspeed)
        # touchdown
        if self.armed and kind in ("land", "rtl") and self.pm.u_m <= 0.02 + max(0.0, 0.0):
            if kind == "land" or g.get("phase") == "land":
                self.pm.u_m = 0.0
                self.pm.vu_m_s = 0.0
                self.armed = False
                self._guide = {"kind": "idle"}
                self._statustext("Landed, disarmed")
        # takeoff done (PX4 AUTO.TAKEOFF -> AUTO.LOITER)
        if kind == "takeoff" and self.mode == "TAKEOFF" and self.pm.u_m >= g["target"][2] - 0.3:
            self.mode = "LOITER"
            self.guide_hold()
            self._after_mode_change()
        self._sim_failsafes()
        # interval capture
        cap = self._capture
        if cap is not None and self.sim_time_s >= cap["next"]:
            self.take_photo(cap["seq"])
            cap["next"] += cap["interval"]
            if cap["left"] > 0:
                cap["left"] -= 1
                if cap["left"] == 0:
                    self._capture = None

    def _wants_up(self) -> bool:
        g = self._guide
        kind = g.get("kind")
        return kind in ("takeoff", "goto", "hold") and g["target"][2] > self.pm.u_m + 0.05

    # ------------------------------------------------------------------ failsafes
    def _failsafes(self, now: float) -> None:
        s = self.settings
        flying = self.armed and not self.pm.landed
        if self.armed and self.pm.landed and self._guide.get("kind") in ("idle", "hold") \
                and not self._wants_up():
            if self._armed_idle_since is None:
                self._armed_idle_since = now
            elif s.auto_disarm_wall_s > 0 and now - self._armed_idle_since > s.auto_disarm_wall_s:
                self.armed = False
                self._statustext("Auto-disarmed: no takeoff")
        else:
            self._armed_idle_since = None
        if not flying:
            return
        if (s.gcs_failsafe and self._last_gcs_hb is not None and not self._linkloss_latched
                and now - self._last_gcs_hb > s.link_loss_timeout_wall_s
                and self.mode not in ("RTL", "LAND")):
            self._linkloss_latched = True
            self._statustext("Failsafe: GCS link lost, RTL")
            self.set_mode("RTL", reason="failsafe")

    def _sim_failsafes(self) -> None:
        """Battery and geofence, checked every simulation step."""
        s = self.settings
        if not (self.armed and not self.pm.landed):
            return
        if (s.battery_failsafe and not self._failsafe_batt_latched
                and self.battery.percent < s.low_battery_percent
                and self.mode not in ("RTL", "LAND")):
            self._failsafe_batt_latched = True
            self._statustext("Failsafe: battery low, RTL")
            self.set_mode("RTL", reason="failsafe")
        if self.battery.percent <= 0.0 and self.mode != "LAND":
            self._statustext("Battery empty: LAND", M.MAV_SEVERITY_CRITICAL)
            self.set_mode("LAND", reason="failsafe")
        if s.fence_enabled and s.fence_action:
            hx, hy, hu = self.home_enu()
            out = (self.pm.u_m - hu > s.fence_alt_max_m
                   or math.hypot(self.pm.e_m - hx, self.pm.n_m - hy) > s.fence_radius_m)
            if out and not self._fence_breached and self.mode not in ("RTL", "LAND"):
                self._statustext("Fence breached, RTL")
                self.set_mode("RTL", reason="failsafe")
            self._fence_breached = out

    # ------------------------------------------------------------------ receive
    def _receive(self, data: bytes, now: float) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except M.MAVError:
            return
        for m in msgs:
            t = m.get_type()
            self.rx_counts[t] = self.rx_counts.get(t, 0) + 1
            if t == "BAD_DATA":
                continue
            ts = getattr(m, "target_system", None)
            if ts not in (None, 0, self.sysid):
                continue
            try:
                self._handle(m, now)
            except Exception:
                log.exception("vehicle %d: error handling %s", self.sysid, m.get_type())

    def _handle(self, m, now: float) -> None:
        t = m.get_type()
        if t == "HEARTBEAT":
            if m.get_srcSystem() != self.sysid:
                self._last_gcs_hb = now
                self._linkloss_latched = self._linkloss_latched and self.mode == "RTL"
            return
        if self.store.handle(m, now):
            return
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            if m.target_component not in (0, 1):
                return
            self._command(m, now)
        elif t == "SET_MODE":
            mode = self._decode_set_mode(m.base_mode, m.custom_mode)
            res = self.set_mode(mode) if mode else DENIED
            self._ack(11, res, m)
        elif t == "MISSION_SET_CURRENT":
            if self.executor.set_current(m.seq):
                self._next_send["mission_now"] = 0.0
        elif t == "PARAM_REQUEST_LIST":
            for i, name in enumerate(self._param_names):
                self._send_param(name, i)
        elif t == "PARAM_REQUEST_READ":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
            if m.param_index >= 0 and m.param_index < len(self._param_names) and not name:
                name = self._param_names[m.param_index]
            if name in self.personality.params:
                self._send_param(name)
            elif m.param_index >= 0 and m.param_index < len(self._param_names) and name == "":
                self._send_param(self._param_names[m.param_index])
            else:
                self.unknown_params.add(name)
                log.debug("vehicle %d: unknown parameter %r requested", self.sysid, name)
        elif t == "PARAM_SET":
            name = m.param_id.rstrip("\x00")
            spec = self.personality.params.get(name)
            if spec is None:
                self.unknown_params.add(name)
                return
            attr, scale, is_int = spec
            value = self.personality.decode_param(m.param_value, m.param_type, is_int) / scale
            if attr != "sysid":
                setattr(self.settings, attr, value)
            self._send_param(name)
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            if self.armed and not self.pm.landed and self.mode in ("GUIDED", "LOITER"):
                e, n = self._enu(m.lat_int / 1e7, m.lon_int / 1e7)
                up = m.alt if m.coordinate_frame in AMSL_FRAMES else m.alt + self._home_up()
                if m.coordinate_frame in AMSL_FRAMES:
                    up = m.alt - self._origin[2]
                self.guide_goto((e, n, up))

    def _decode_set_mode(self, base_mode: int, custom_mode: int) -> str | None:
        if self.personality.name == "ardupilot":
            return self.personality.decode_mode(base_mode, custom_mode, 0)
        return self.personality.decode_mode(base_mode, (custom_mode >> 16) & 0xFF,
                                            (custom_mode >> 24) & 0xFF)

    def _command(self, m, now: float) -> None:
        cmd = m.command
        self.received_commands.append(cmd)
        if getattr(m, "confirmation", 0) and cmd in self._cmd_cache:
            res, when = self._cmd_cache[cmd]
            if now - when < 3.0:
                self._ack(cmd, res, m)
                return
        if m.get_type() == "COMMAND_INT":
            p = (m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)
            frame = m.frame
        else:
            p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
            frame = 0
        res = self._execute(cmd, p, m, frame, now)
        if res is None:
            return
        self._cmd_cache[cmd] = (res, now)
        self._ack(cmd, res, m)

    def _execute(self, cmd: int, p, m, frame: int, now: float) -> int | None:
        apm = self.personality.name == "ardupilot"
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = abs(p[1] - 21196) < 0.5
            return self.arm(force) if p[0] >= 0.5 else self.disarm(force)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            mode = self.personality.decode_mode(p[0], p[1], p[2])
            return self.set_mode(mode) if mode else DENIED
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return FAILED
            alt = p[6] if math.isfinite(p[6]) and p[6] > 0 else self.settings.takeoff_alt_m
            if apm:
                if self.mode != "GUIDED" or not self.pm.landed:
                    return FAILED
                self.guide_takeoff(alt)
                return ACCEPTED
            if not self.pm.landed:
                return FAILED
            self.mode = "TAKEOFF"
            self.guide_takeoff(alt)
            self._after_mode_change()
            return ACCEPTED
        if cmd == M.MAV_CMD_NAV_LAND:
            return self.set_mode("LAND")
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.set_mode("RTL")
        if cmd == M.MAV_CMD_MISSION_START:
            if not self.executor.has_mission:
                return DENIED
            first = int(p[0])
            if first > 0:
                self.executor.set_current(first)
            if self.mode != "AUTO":
                return self.set_mode("AUTO")
            if self.armed and self.executor.state(True) != ACTIVE:
                self.executor.start_or_resume()
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self.executor.set_current(int(p[0]))
            self._next_send["mission_now"] = 0.0
            return ACCEPTED if ok else DENIED
        if cmd == M.MAV_CMD_DO_REPOSITION:
            if not self.armed or self.pm.landed:
                return DENIED
            lat = p[4] / 1e7 if m.get_type() == "COMMAND_INT" else p[4]
            lon = p[5] / 1e7 if m.get_type() == "COMMAND_INT" else p[5]
            e, n = self._enu(lat, lon)
            up = (p[6] - self._origin[2]) if frame in AMSL_FRAMES else p[6] + self._home_up()
            self.mode = "GUIDED" if apm else "LOITER"
            yaw = math.degrees(p[3]) % 360 if math.isfinite(p[3]) else None
            self.guide_goto((e, n, up), yaw_deg=yaw)
            if p[0] > 0:
                self._speed_m_s = min(p[0], self.settings.max_speed_m_s)
            self._after_mode_change()
            return ACCEPTED
        if cmd == M.MAV_CMD_CONDITION_YAW:
            target = (self.pm.heading_deg + (p[0] if p[2] >= 0 else -p[0])) if p[3] else p[0]
            self.set_fixed_yaw(target % 360, rate_deg_s=p[1] if p[1] > 0 else None)
            return ACCEPTED
        if cmd in (DO_CHANGE_SPEED, DO_MOUNT_CONTROL, DO_GIMBAL_MANAGER_PITCHYAW,
                   DO_DIGICAM_CONTROL, IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE):
            return self.do_command(cmd, p)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(p[0]), p[1]
            if msg_id not in KNOWN_STREAMS:
                return UNSUPPORTED if msg_id not in (0, 2) else ACCEPTED
            if interval_us < 0:
                self._msg_rates[msg_id] = 0.0
            elif interval_us == 0:
                self._msg_rates.pop(msg_id, None)
            else:
                self._msg_rates[msg_id] = min(50.0, 1e6 / interval_us)
            return ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            return ACCEPTED if self._send_requested(int(p[0])) else UNSUPPORTED
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_autopilot_version()
            return ACCEPTED
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self._send_home()
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_HOME:
            if p[0] >= 0.5:
                lat, lon, _ = self._geodetic(self.pm.e_m, self.pm.n_m, 0.0)
                self.home = (lat, lon, self._origin[2] + self.pm.u_m)
            else:
                lat = p[4] / 1e7 if m.get_type() == "COMMAND_INT" else p[4]
                lon = p[5] / 1e7 if m.get_type() == "COMMAND_INT" else p[5]
                self.home = (lat, lon, p[6])
            self._send_home()
            return ACCEPTED
        if cmd == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return DENIED if self.armed else ACCEPTED
        return UNSUPPORTED

    # ------------------------------------------------------------------ send
    def _send(self, msg, compid: int = 1) -> None:
        mav = self._mav
        try:
            buf = msg.pack(mav)
        except Exception:
            log.exception("vehicle %d: cannot pack %s", self.sysid, msg.get_type())
            return
        mav.seq = (mav.seq + 1) % 256
        self._link.send(buf, time.monotonic())

    def _ack(self, cmd: int, result: int, m) -> None:
        self._send(self._mav.command_ack_encode(cmd, result, 0, 0, m.get_srcSystem(),
                                                m.get_srcComponent()))

    def _statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.statustexts.append(text)
        log.info("vehicle %d: %s", self.sysid, text)
        self._send(self._mav.statustext_encode(severity, text.encode()[:50]))

    def _send_param(self, name: str, index: int | None = None) -> None:
        attr, scale, is_int = self.personality.params[name]
        value = getattr(self.settings, attr) * scale
        raw, ptype = self.personality.encode_param(value, is_int)
        idx = self._param_names.index(name) if index is None else index
        self._send(self._mav.param_value_encode(name.encode(), raw, ptype,
                                                len(self._param_names), idx))

    def _boot_ms(self) -> int:
        return int(self.sim_time_s * 1000) & 0xFFFFFFFF

    def _gps_enu(self) -> tuple[float, float, float]:
        o = self._gps_offset
        return self.pm.e_m + o[0], self.pm.n_m + o[1], self.pm.u_m + o[2]

    def _due(self, key: str, rate_hz: float, now: float) -> bool:
        if rate_hz <= 0:
            return False
        nxt = self._next_send.get(key, 0.0)
        if now < nxt:
            return False
        self._next_send[key] = max(nxt + 1.0 / rate_hz, now) if nxt else now + 1.0 / rate_hz
        return True

    def _rate(self, msg_id: int) -> float:
        if msg_id in self._msg_rates:
            return self._msg_rates[msg_id]
        return self._rates[KNOWN_STREAMS[msg_id]]

    def _telemetry(self, now: float) -> None:
        if self._next_send.pop("hb_now", None) is not None or self._due("hb", 1.0, now):
            self._send_heartbeat()
        if self.config.gps_noise_m > 0 and self._due("gps_noise", 5.0, now):
            sd = self.config.gps_noise_m
            r = self._rng.normal(0.0, 1.0, 3)
            self._gps_offset = (sd * r[0], sd * r[1], 1.5 * sd * r[2])
        if self._due("gpi", self._rate(33), now):
            self._send_position()
        if self._due("att", self._rate(30), now):
            roll, pitch = self.pm.tilt_deg()
            yaw = math.radians(wrap_deg(self.pm.heading_deg))
            self._send(self._mav.attitude_encode(self._boot_ms(), math.radians(roll),
                                                 math.radians(pitch), yaw, 0.0, 0.0, 0.0))
        if self._due("sys", self._rate(1), now):
            b = self.battery
            self._send(self._mav.sys_status_encode(
                SENSORS, SENSORS, SENSORS, 200, int(b.voltage_v * 1000), int(b.current_a * 100),
                int(b.percent), 0, 0, 0, 0, 0, 0, 0, 0, 0))
        if self._due("ext", self._rate(245), now):
            self._send(self._mav.extended_sys_state_encode(0, self._landed_state()))
        if self._due("gps", self._rate(24), now):
            e, n, u = self._gps_enu()
            lat, lon, alt = self._geodetic(e, n, u)
            cog = int(heading_to_deg(self.pm.ve_m_s, self.pm.vn_m_s) * 100) % 36000
            self._send(self._mav.gps_raw_int_encode(
                int(self.sim_time_s * 1e6), 3, int(round(lat * 1e7)), int(round(lon * 1e7)),
                int(alt * 1000), 80, 120, int(self.pm.ground_speed_m_s() * 100), cog, 12))
        if self._due("vfr", self._rate(74), now):
            self._send(self._mav.vfr_hud_encode(
                self.pm.ground_speed_m_s(), self.pm.ground_speed_m_s(),
                int(self.pm.heading_deg) % 360, 50 if self.armed else 0,
                self._origin[2] + self.pm.u_m, self.pm.vu_m_s))
        if self._due("lpn", self._rate(32), now):
            self._send(self._mav.local_position_ned_encode(
                self._boot_ms(), self.pm.n_m, self.pm.e_m, -self.pm.u_m, self.pm.vn_m_s,
                self.pm.ve_m_s, -self.pm.vu_m_s))
        if self._due("batt", self._rate(147), now):
            self._send_battery()
        if self._due("home", self._rate(242), now):
            self._send_home()
        if self._due("gimbal", self._rate(285), now):
            self._send_gimbal()
        if self._next_send.pop("mission_now", None) is not None \
                or self._due("mis", self._rate(42), now):
            self._send_mission_current()

    def _landed_state(self) -> int:
        if not self.armed or self.pm.landed and not self._wants_up():
            return M.MAV_LANDED_STATE_ON_GROUND
        kind = self._guide.get("kind")
        if kind == "land" or (kind == "rtl" and self._guide.get("phase") == "land"):
            return M.MAV_LANDED_STATE_LANDING
        if kind == "takeoff":
            return M.MAV_LANDED_STATE_TAKEOFF
        return M.MAV_LANDED_STATE_IN_AIR

    def _send_heartbeat(self) -> None:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED \
            | M.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode == "AUTO":
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        self._send(self._mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, self.personality.autopilot,
                                              base, self.personality.custom_mode(self.mode),
                                              status, 3))

    def _send_position(self) -> None:
        e, n, u = self._gps_enu()
        lat, lon, alt = self._geodetic(e, n, u)
        self._send(self._mav.global_position_int_encode(
            self._boot_ms(), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round((u - self._home_up()) * 1000)), int(self.pm.vn_m_s * 100),
            int(self.pm.ve_m_s * 100), int(-self.pm.vu_m_s * 100),
            int(self.pm.heading_deg * 100) % 36000))

    def _send_battery(self) -> None:
        b = self.battery
        cell_mv = int(b.voltage_v / b.cells * 1000)
        volts = [cell_mv] * b.cells + [65535] * (10 - b.cells)
        pct = b.percent
        state = 1 if pct > self.settings.low_battery_percent else (2 if pct > 5 else 3)
        remaining_s = int(b.capacity_mah * b.remaining_fraction * 3.6 / max(b.current_a, 0.1))
        self._send(self._mav.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, volts,
            int(b.current_a * 100), int(b.consumed_mah), -1, int(pct), remaining_s, state,
            [0, 0, 0, 0], 0, 0))

    def _send_home(self) -> None:
        lat, lon, alt = self.home
        he, hn, hu = self.home_enu()
        self._send(self._mav.home_position_encode(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), hn, he, -hu,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.sim_time_s * 1e6)))

    def _send_gimbal(self) -> None:
        gb = self.gimbal
        q = _q_from_euler(0.0, gb.pitch_deg, gb.yaw_deg)  # body-frame (yaw relative)
        flags = M.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | M.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
        self._send(self._mav.gimbal_device_attitude_status_encode(
            0, 0, self._boot_ms(), flags, q, 0.0, 0.0, 0.0, 0,
            math.radians(self.pm.heading_deg), 0.0, 1))
        if self.personality.name == "ardupilot":
            self._send(self._mav.mount_status_encode(
                0, 0, int(gb.pitch_deg * 100), 0, int(gb.yaw_deg * 100),
                M.MAV_MOUNT_MODE_MAVLINK_TARGETING))

    def _send_mission_current(self) -> None:
        ex = self.executor
        state = ex.state(self.mode == "AUTO")
        total = len(ex.items)
        seq = ex.current if ex.items else 0
        if state == COMPLETE:
            seq = max(0, total - 1)
        self._send(self._mav.mission_current_encode(seq, total, state,
                                                    1 if self.mode == "AUTO" else 0))

    def _send_autopilot_version(self) -> None:
        caps = CAPABILITIES | (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                               if self.personality.name == "ardupilot"
                               else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        self._send(self._mav.autopilot_version_encode(
            caps, self.personality.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
            0, 0, 0x5157000000 + self.sysid, [0] * 18))

    def _send_requested(self, msg_id: int) -> bool:
        senders = {
            148: self._send_autopilot_version, 242: self._send_home, 33: self._send_position,
            147: self._send_battery, 42: self._send_mission_current, 0: self._send_heartbeat,
            285: self._send_gimbal,
        }
        fn = senders.get(msg_id)
        if fn is None:
            return False
        fn()
        return True

"""One vehicle over MAVSDK (mavsdk 4.x, ``mavsdk.asyncio``): the only product module
that imports mavsdk.

A :class:`Vehicle` owns one ``Mavsdk`` instance with one connection (so two vehicles can
never merge into one system), keeps the latest telemetry in :class:`VehicleState`, and
sends commands one at a time (an ``asyncio.Lock`` per vehicle: two identical commands
in flight to one vehicle get their acks and timeouts crossed in mavsdk 4.1).

Designed around the mavsdk 4.1 pitfalls seen in trial runs:

* ``Action.arm()`` while the vehicle is in MISSION or RETURN_TO_LAUNCH makes MAVSDK
  switch to HOLD first; when that switch is refused the process aborted
  (``std::future_error``). :meth:`Vehicle.arm` therefore checks the flight mode, asks
  for HOLD itself and waits for the mode to change before it arms, and refuses to arm
  otherwise.
* MAVSDK runs blocking calls in the event loop's default executor (6 threads on 2
  cores): :func:`configure_executor` installs a larger one for a fleet.
* ``udpin://:PORT`` is rejected: :func:`normalize_url` writes ``udpin://0.0.0.0:PORT``.
* MAVSDK prints its log lines to stdout: :func:`route_mavsdk_logging` sends them to the
  ``mavsdk`` Python logger instead.
* Every mavsdk exception is wrapped in :class:`mission.errors.UploadError` (mission
  transfer) or :class:`mission.errors.FlightError` (everything else), ``from`` the
  original.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import logging
import math
import re
import time
from dataclasses import dataclass, fields, replace
from typing import Any, Awaitable, Callable, Sequence

import mavsdk
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mavsdk.exceptions import MavsdkError

from mission.errors import FlightError, UploadError
from mission.formats.plan_items import PlanItem

log = logging.getLogger(__name__)
mavsdk_log = logging.getLogger("mavsdk")

#: Flight modes (MAVSDK names) in which ``arm()`` must not be called (see module doc).
NO_ARM_MODES = ("MISSION", "RETURN_TO_LAUNCH")

_MAVSDK_LEVELS = {0: logging.DEBUG, 1: logging.INFO, 2: logging.WARNING, 3: logging.ERROR}
_routed = False


def route_mavsdk_logging() -> None:
    """Send MAVSDK's own log lines to the ``mavsdk`` Python logger (not stdout). Idempotent."""
    global _routed
    if _routed:
        return

    def _cb(level: Any, message: str, file: str | None, line: int) -> bool:
        mavsdk_log.log(_MAVSDK_LEVELS.get(int(level), logging.INFO), "%s", message)
        return True  # suppress MAVSDK's default printing

    mavsdk.log_subscribe(_cb)
    _routed = True


def configure_executor(n_vehicles: int, *, loop: asyncio.AbstractEventLoop | None = None) -> None:
    """Install a default executor large enough for ``n_vehicles`` vehicles' blocking
    MAVSDK calls (upload, download, commands and progress queries at once)."""
    loop = loop or asyncio.get_running_loop()
    workers = max(8, 6 * int(n_vehicles) + 4)
    loop.set_default_executor(
        concurrent.futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="mavsdk-call")
    )


def normalize_url(url: str) -> str:
    """``udpin://:14540`` -> ``udpin://0.0.0.0:14540`` (mavsdk 4.1 rejects an empty host);
    a bare port ``14540`` means ``udpin://0.0.0.0:14540``."""
    url = url.strip()
    if re.fullmatch(r"\d+", url):
        return f"udpin://0.0.0.0:{url}"
    m = re.fullmatch(r"(udpin|udp|udpout|tcpin|tcpout|tcp)://:(\d+)", url)
    if m:
        scheme = "udpin" if m.group(1) == "udp" else m.group(1)
        return f"{scheme}://0.0.0.0:{m.group(2)}"
    return url


# ---------------------------------------------------------------------------------
# Mission items
# ---------------------------------------------------------------------------------
#: PlanItem's fields with the Python type MAVSDK's ``MissionRaw.MissionItem`` takes for
#: each (the two share MAVLink MISSION_ITEM_INT's names).
_ITEM_FIELDS: tuple[tuple[str, type], ...] = tuple(
    (f.name, int if f.type == "int" else float) for f in fields(PlanItem)
)


def to_mavsdk_item(item: PlanItem) -> MissionItem:
    """A :class:`mission.formats.plan_items.PlanItem` as MAVSDK's ``MissionRaw.MissionItem``."""
    return MissionItem(**{name: kind(getattr(item, name)) for name, kind in _ITEM_FIELDS})


def from_mavsdk_item(item: Any) -> PlanItem:
    """MAVSDK's ``MissionRaw.MissionItem`` as a :class:`mission.formats.plan_items.PlanItem`."""
    return PlanItem(**{name: kind(getattr(item, name)) for name, kind in _ITEM_FIELDS})


# ---------------------------------------------------------------------------------
# State
# ---------------------------------------------------------------------------------
@dataclass
class VehicleState:
    """The latest telemetry of one vehicle (updated in place by the telemetry tasks).

    ``last_seen`` is ``time.monotonic()`` of the last telemetry message of any kind.
    Gimbal angles: pitch negative down, yaw relative to the vehicle's nose.
    """

    connected: bool = False
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_amsl_m: float = math.nan
    rel_alt_m: float = math.nan
    home_lat_deg: float = math.nan
    home_lon_deg: float = math.nan
    home_alt_amsl_m: float = math.nan
    gps_fix: int = 0
    gps_satellites: int = 0
    global_position_ok: bool = False
    home_position_ok: bool = False
    battery_percent: float = math.nan
    battery_v: float = math.nan
    flight_mode: str = "UNKNOWN"
    armed: bool = False
    in_air: bool = False
    mission_current: int = -1
    mission_total: int = 0
    gimbal_pitch_deg: float = math.nan
    gimbal_yaw_deg: float = math.nan
    gimbal_roll_deg: float = math.nan
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    yaw_deg: float = math.nan
    photos: int = 0
    last_seen: float = 0.0
    status_text: str = ""

    def snapshot(self) -> "VehicleState":
        return replace(self)


#: A telemetry listener: ``(vehicle, kind, payload)``; kinds: position, home, battery,
#: flight_mode, armed, in_air, progress, gimbal, attitude, photo, connected, status.
Listener = Callable[["Vehicle", str, Any], None]


@dataclass(frozen=True)
class Photo:
    """A photo the camera reported (CAMERA_IMAGE_CAPTURED)."""

    index: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    rel_alt_m: float
    success: bool
    gimbal_pitch_deg: float
    gimbal_yaw_deg: float


def _quat_to_euler_deg(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (deg) of a body->NED quaternion (ZYX order)."""
    roll = math.degrees(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    s = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    pitch = math.degrees(math.asin(s))
    yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return roll, pitch, yaw


def _wrap180(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


class Vehicle:
    """One vehicle reached over one MAVSDK connection.

    Parameters
    ----------
    url : str
        MAVSDK connection URL (``udpin://0.0.0.0:14540``).
    drone_id : int
        Colony's 1-based id of the drone (``uavN``); by default also its expected
        MAVLink system id.
    expected_sysid : int or None
        Refuse a vehicle that reports another system id (None: accept any).
    command_timeout_s : float
        Upper bound on one MAVSDK call (MAVSDK has its own, shorter, retries inside).
    """

    def __init__(
        self,
        url: str,
        *,
        drone_id: int,
        expected_sysid: int | None = None,
        command_timeout_s: float = 30.0,
    ) -> None:
        self.url = normalize_url(url)
        self.drone_id = int(drone_id)
        self.expected_sysid = expected_sysid
        self.command_timeout_s = command_timeout_s
        self.state = VehicleState()
        self.photos: list[Photo] = []
        self._listeners: list[Listener] = []
        self._lock = asyncio.Lock()
        self._mavsdk: Mavsdk | None = None
        self._system: Any = None
        self._action: ActionAsync | None = None
        self._mission: MissionRawAsync | None = None
        self._telemetry: TelemetryAsync | None = None
        self._direct: MavlinkDirectAsync | None = None
        self._tasks: list[asyncio.Task] = []
        self.sysid: int | None = None

    def __repr__(self) -> str:
        return f"Vehicle(uav{self.drone_id}, {self.url})"

    @property
    def name(self) -> str:
        return f"uav{self.drone_id}"

    def add_listener(self, listener: Listener) -> None:
        self._listeners.append(listener)

    def _emit(self, kind: str, payload: Any = None) -> None:
        self.state.last_seen = time.monotonic()
        for cb in list(self._listeners):
            try:
                cb(self, kind, payload)
            except Exception:  # a listener must never stop telemetry
                log.exception("%s: telemetry listener failed on %s", self.name, kind)

    # -- connection -------------------------------------------------------------
    async def connect(self, *, timeout_s: float = 20.0) -> None:
        """Open the connection and wait for the autopilot; start the telemetry tasks."""
        route_mavsdk_logging()
        try:
            config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            self._mavsdk = Mavsdk(config)
            await self._mavsdk.add_any_connection(self.url)
            system = await self._mavsdk.first_autopilot(timeout_s=timeout_s)
        except MavsdkError as e:
            raise FlightError(f"{self.name}: cannot connect on {self.url}: {e}") from e
        except Exception as e:  # ctypes/OS errors from the native library
            raise FlightError(f"{self.name}: cannot connect on {self.url}: {e}") from e
        if system is None:
            raise FlightError(f"{self.name}: no autopilot answered on {self.url} within {timeout_s:g} s")
        self._system = system
        self.sysid = await system.get_system_id()
        if self.expected_sysid is not None and self.sysid != self.expected_sysid:
            raise FlightError(
                f"{self.name}: the vehicle on {self.url} has system id {self.sysid}, expected {self.expected_sysid}"
            )
        self._action = ActionAsync(system)
        self._mission = MissionRawAsync(system)
        self._telemetry = TelemetryAsync(system)
        self._direct = MavlinkDirectAsync(system)
        self.state.connected = True
        self._start_tasks()
        log.info("%s: connected on %s (system id %s)", self.name, self.url, self.sysid)

    async def close(self) -> None:
        """Cancel the telemetry tasks and destroy the MAVSDK instance."""
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        self._tasks.clear()
        if self._mavsdk is not None:
            try:
                self._mavsdk.destroy()
            except Exception:  # noqa: BLE001 - teardown must not raise
                log.debug("%s: destroy failed", self.name, exc_info=True)
            self._mavsdk = None
        self.state.connected = False

    async def __aenter__(self) -> "Vehicle":
        await self.connect()
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.close()

    # -- telemetry ---------------------------------------------------------------
    def _start_tasks(self) -> None:
        tel, mis, direct, sys_ = self._telemetry, self._mission, self._direct, self._system
        st = self.state
        streams: list[tuple[str, Callable[[], Any], Callable[[Any], None]]] = []

        def on_position(p: Any) -> None:
            st.lat_deg, st.lon_deg = p.latitude_deg, p.longitude_deg
            st.alt_amsl_m, st.rel_alt_m = p.absolute_altitude_m, p.relative_altitude_m
            self._emit("position", p)

        def on_home(h: Any) -> None:
            st.home_lat_deg, st.home_lon_deg, st.home_alt_amsl_m = h.latitude_deg, h.longitude_deg, h.absolute_altitude_m
            self._emit("home", h)

        def on_battery(b: Any) -> None:
            st.battery_percent, st.battery_v = b.remaining_percent, b.voltage_v
            self._emit("battery", b)

        def on_mode(m: Any) -> None:
            name = m.name if isinstance(m, FlightMode) else str(m)
            changed = name != st.flight_mode
            st.flight_mode = name
            if changed:
                self._emit("flight_mode", name)

        def on_armed(a: bool) -> None:
            changed = bool(a) != st.armed
            st.armed = bool(a)
            if changed:
                self._emit("armed", st.armed)

        def on_in_air(a: bool) -> None:
            changed = bool(a) != st.in_air
            st.in_air = bool(a)
            if changed:
                self._emit("in_air", st.in_air)

        def on_gps(g: Any) -> None:
            st.gps_fix, st.gps_satellites = int(g.fix_type), int(g.num_satellites)
            self._emit("gps", g)

        def on_health(h: Any) -> None:
            st.global_position_ok = bool(h.is_global_position_ok)
            st.home_position_ok = bool(h.is_home_position_ok)
            self._emit("health", h)

        def on_attitude(q: Any) -> None:
            st.quat_wxyz = (q.w, q.x, q.y, q.z)
            st.yaw_deg = _quat_to_euler_deg(q.w, q.x, q.y, q.z)[2]
            self._emit("attitude", q)

        def on_progress(p: Any) -> None:
            changed = (p.current, p.total) != (st.mission_current, st.mission_total)
            st.mission_current, st.mission_total = int(p.current), int(p.total)
            if changed:
                self._emit("progress", (st.mission_current, st.mission_total))

        def on_connected(c: bool) -> None:
            st.connected = bool(c)
            self._emit("connected", st.connected)

        def on_status(s: Any) -> None:
            st.status_text = str(getattr(s, "text", ""))
            self._emit("status", s)

        streams += [
            ("position", tel.subscribe_position, on_position),
            ("home", tel.subscribe_home, on_home),
            ("battery", tel.subscribe_battery, on_battery),
            ("flight_mode", tel.subscribe_flight_mode, on_mode),
            ("armed", tel.subscribe_armed, on_armed),
            ("in_air", tel.subscribe_in_air, on_in_air),
            ("gps", tel.subscribe_gps_info, on_gps),
            ("health", tel.subscribe_health, on_health),
            ("attitude", tel.subscribe_attitude_quaternion, on_attitude),
            ("status", tel.subscribe_status_text, on_status),
            ("progress", mis.subscribe_mission_progress, on_progress),
            ("connected", sys_.is_connected_state, on_connected),
            ("photo", lambda: direct.subscribe_message("CAMERA_IMAGE_CAPTURED"), self._on_image),
            ("gimbal", lambda: direct.subscribe_message("GIMBAL_DEVICE_ATTITUDE_STATUS"), self._on_gimbal_device),
            ("mount", lambda: direct.subscribe_message("MOUNT_STATUS"), self._on_mount_status),
        ]
        for name, sub, handler in streams:
            self._tasks.append(asyncio.create_task(self._pump(name, sub, handler), name=f"{self.name}-{name}"))

    async def _pump(self, name: str, subscribe: Callable[[], Any], handler: Callable[[Any], None]) -> None:
        try:
            async for item in subscribe():
                handler(item)
        except asyncio.CancelledError:
            raise
        except Exception:  # noqa: BLE001
            log.warning("%s: telemetry stream %s stopped", self.name, name, exc_info=True)

    @staticmethod
    def _fields(msg: Any) -> dict[str, Any]:
        try:
            return json.loads(msg.fields_json)
        except (ValueError, AttributeError):
            return {}

    def _on_image(self, msg: Any) -> None:
        f = self._fields(msg)
        if not f:
            return
        st = self.state
        # The camera's attitude at the shot: CAMERA_IMAGE_CAPTURED.q (earth frame, NED);
        # the gimbal status stream is too slow for it at a high time warp. Its yaw is the
        # camera's bearing: relative to the nose it is bearing - vehicle heading; looking
        # (nearly) straight down the yaw is undefined and the gimbal status gives it.
        pitch, yaw = st.gimbal_pitch_deg, st.gimbal_yaw_deg
        q = f.get("q")
        if q and len(q) == 4 and all(v is not None and math.isfinite(float(v)) for v in q) and any(q):
            _, qp, qy = _quat_to_euler_deg(*(float(v) for v in q))
            pitch = qp
            if abs(qp) < 85.0 and math.isfinite(st.yaw_deg):
                yaw = _wrap180(qy - st.yaw_deg)
        photo = Photo(
            index=int(f.get("image_index", len(self.photos))),
            lat_deg=float(f.get("lat", 0)) / 1e7,
            lon_deg=float(f.get("lon", 0)) / 1e7,
            alt_amsl_m=float(f.get("alt", 0)) / 1e3,
            rel_alt_m=float(f.get("relative_alt", 0)) / 1e3,
            success=int(f.get("capture_result", 1)) == 1,
            gimbal_pitch_deg=pitch,
            gimbal_yaw_deg=yaw,
        )
        if any(p.index == photo.index for p in self.photos[-8:]):
            return  # a repeated message
        self.photos.append(photo)
        st.photos = len(self.photos)
        self._emit("photo", photo)

    def _on_gimbal_device(self, msg: Any) -> None:
        f = self._fields(msg)
        q = f.get("q")
        if not q or len(q) != 4 or any(v is None or not math.isfinite(float(v)) for v in q):
            return
        roll, pitch, yaw = _quat_to_euler_deg(*(float(v) for v in q))
        flags = int(f.get("flags", 0))
        # GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME (2048) or YAW_LOCK (16) without
        # YAW_IN_VEHICLE_FRAME (1024): yaw is relative to north; make it vehicle-relative.
        if (flags & 2048 or (flags & 16 and not flags & 1024)) and math.isfinite(self.state.yaw_deg):
            yaw = yaw - self.state.yaw_deg
        self._set_gimbal(roll, pitch, _wrap180(yaw))

    def _on_mount_status(self, msg: Any) -> None:
        f = self._fields(msg)
        if "pointing_a" not in f:
            return
        # MOUNT_STATUS: pointing_a pitch, pointing_b roll, pointing_c yaw, in centidegrees.
        self._set_gimbal(float(f.get("pointing_b", 0)) / 100, float(f["pointing_a"]) / 100, _wrap180(float(f.get("pointing_c", 0)) / 100))

    def _set_gimbal(self, roll: float, pitch: float, yaw: float) -> None:
        st = self.state
        st.gimbal_roll_deg, st.gimbal_pitch_deg, st.gimbal_yaw_deg = roll, pitch, yaw
        self._emit("gimbal", (roll, pitch, yaw))

    async def wait_for(self, predicate: Callable[[VehicleState], bool], *, timeout_s: float, what: str) -> None:
        """Wait until ``predicate(state)`` holds; FlightError naming ``what`` on timeout."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self.state):
            if time.monotonic() > deadline:
                raise FlightError(f"{self.name}: timed out after {timeout_s:g} s waiting for {what}")
            await asyncio.sleep(0.02)

    # -- commands ------------------------------------------------------------------
    async def _call(self, what: str, fn: Callable[[], Awaitable[Any]], error: type = FlightError, *, timeout_s: float | None = None) -> Any:
        if self._action is None:
            raise error(f"{self.name}: not connected")
        async with self._lock:
            try:
                return await asyncio.wait_for(fn(), timeout_s or self.command_timeout_s)
            except asyncio.TimeoutError as e:
                raise error(f"{self.name}: {what} got no answer within {timeout_s or self.command_timeout_s:g} s") from e
            except MavsdkError as e:
                raise error(f"{self.name}: {what} failed: {e}") from e
            except (RuntimeError, ValueError, OSError) as e:
                raise error(f"{self.name}: {what} failed: {e}") from e

    async def upload_mission(self, items: Sequence[PlanItem], *, timeout_s: float = 60.0) -> None:
        """Upload the raw mission items (MissionRaw)."""
        raw = [to_mavsdk_item(i) for i in items]
        await self._call("mission upload", lambda: self._mission.upload_mission(raw), UploadError, timeout_s=timeout_s)

    async def download_mission(self, *, timeout_s: float = 60.0) -> list[PlanItem]:
        """Download the mission on the vehicle (MissionRaw)."""
        raw = await self._call("mission download", self._mission.download_mission, UploadError, timeout_s=timeout_s)
        return [from_mavsdk_item(i) for i in raw]

    async def clear_mission(self) -> None:
        await self._call("mission clear", self._mission.clear_mission, UploadError)

    async def start_mission(self) -> None:
        await self._call("mission start", self._mission.start_mission)

    async def pause_mission(self) -> None:
        """Pause the mission: the vehicle holds position (HOLD / ArduCopter BRAKE or LOITER)."""
        await self._call("mission pause", self._mission.pause_mission)

    async def set_current_item(self, seq: int) -> None:
        await self._call("set current mission item", lambda: self._mission.set_current_mission_item(int(seq)))

    async def mission_finished(self) -> bool:
        return bool(await self._call("mission finished query", self._mission.is_mission_finished))

    async def hold(self) -> None:
        await self._call("hold", self._action.hold)

    async def return_to_launch(self) -> None:
        await self._call("return to launch", self._action.return_to_launch)

    async def land(self) -> None:
        await self._call("land", self._action.land)

    async def disarm(self) -> None:
        await self._call("disarm", self._action.disarm)

    async def set_speed(self, speed_m_s: float, *, timeout_s: float = 5.0) -> None:
        """Fly the current leg at ``speed_m_s`` (horizontal, over the ground):
        MAV_CMD_DO_CHANGE_SPEED as a command (MAVSDK ``Action.set_current_speed``: speed
        type 1, throttle -1). ArduCopter (``handle_MAV_CMD_DO_CHANGE_SPEED``) and PX4
        (Navigator, ``cruising_speed_sp_update``) apply it to the leg being flown; the
        mission's next DO_CHANGE_SPEED item replaces it. A short timeout: the caller
        sends a newer speed rather than wait for a stale one."""
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise FlightError(f"{self.name}: speed must be a positive number, got {speed_m_s!r}")
        await self._call("set speed", lambda: self._action.set_current_speed(float(speed_m_s)), timeout_s=timeout_s)

    async def set_position_rate(self, rate_hz: float) -> None:
        """Ask for GLOBAL_POSITION_INT at ``rate_hz`` (SET_MESSAGE_INTERVAL)."""
        await self._call("set position rate", lambda: self._telemetry.set_rate_position(float(rate_hz)))

    async def set_takeoff_altitude(self, alt_m: float) -> None:
        await self._call("set takeoff altitude", lambda: self._action.set_takeoff_altitude(float(alt_m)))

    async def takeoff(self) -> None:
        await self._call("takeoff", self._action.takeoff)

    async def arm(self, *, mode_timeout_s: float = 10.0) -> None:
        """Arm, never while in MISSION or RETURN_TO_LAUNCH (mavsdk 4.1 pitfall).

        In one of those modes the vehicle is first asked to HOLD and the mode change is
        awaited in telemetry; if it does not come, FlightError (and no arm call).
        """
        if self.state.flight_mode in NO_ARM_MODES:
            log.info("%s: in %s, switching to HOLD before arming", self.name, self.state.flight_mode)
            await self.hold()
            await self.wait_for(
                lambda s: s.flight_mode not in NO_ARM_MODES,
                timeout_s=mode_timeout_s,
                what=f"leaving {self.state.flight_mode} before arming",
            )
        if self.state.flight_mode in NO_ARM_MODES:  # re-check after the wait
            raise FlightError(f"{self.name}: refusing to arm in {self.state.flight_mode}")
        await self._call("arm", self._action.arm)

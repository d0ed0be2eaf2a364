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
* MAVSDK's attitude-quaternion stream fires only on ATTITUDE_QUATERNION, which
  ArduPilot sends only when asked: the vehicle subscribes to the quaternion, the Euler
  attitude (ATTITUDE) and the heading (GLOBAL_POSITION_INT) and keeps the best source
  that speaks (:mod:`mission.flight.attitude_feed`); :meth:`Vehicle.set_attitude_rate`
  asks for the attitude messages.
* Every mavsdk exception is wrapped in :class:`mission.errors.UploadError` (mission
  transfer) or :class:`mission.errors.FlightError` (everything else), ``from`` the
  original.

A stop before take-off (Ctrl-C, SIGTERM) calls :meth:`Vehicle.inhibit`: from then on the
vehicle refuses, without asking MAVSDK, every command that could make it fly
(:data:`INHIBITED_COMMANDS`: arm, take-off, mission start, resume, uploads), whatever
module asks (an upload retry loop, a take-off already under way). A command already sent
is not cancelled (MAVSDK runs it in a thread and two identical commands to one vehicle
cross their acks): it completes, and the caller then sees the vehicle's state.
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
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkMessage
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mavsdk.exceptions import MavsdkError

from mission.errors import FlightError, UploadError
from mission.flight.attitude_feed import SOURCES, Attitude, AttitudeFeed
from mission.flight.camera_capture import Photo, gimbal_from_status
from mission.flight.photo_feed import PhotoFeed
from mission.formats.plan_items import PlanItem

log = logging.getLogger(__name__)
mavsdk_log = logging.getLogger("mavsdk")

#: STATUSTEXTs kept per vehicle (:attr:`Vehicle.status_texts`).
STATUS_TEXTS_KEPT = 50
#: Flight modes (MAVSDK names) in which ``arm()`` must not be called (see module doc).
NO_ARM_MODES = ("MISSION", "RETURN_TO_LAUNCH")
#: The raw messages of the photo feed (MavlinkDirect): photo reports (PX4:
#: CAMERA_IMAGE_CAPTURED; ArduPilot: CAMERA_FEEDBACK), SYSTEM_TIME (the GPS clock of
#: CAMERA_FEEDBACK) and the gimbal status (ArduPilot 4.3+ and PX4:
#: GIMBAL_DEVICE_ATTITUDE_STATUS; ArduPilot 3.x: MOUNT_STATUS).
CAMERA_MESSAGES = ("CAMERA_IMAGE_CAPTURED", "CAMERA_FEEDBACK", "SYSTEM_TIME", "GIMBAL_DEVICE_ATTITUDE_STATUS",
                   "MOUNT_STATUS")
#: Commands an inhibited vehicle refuses (:meth:`Vehicle.inhibit`).
INHIBITED_COMMANDS = frozenset({"arm", "takeoff", "mission start", "mission upload", "set current mission item"})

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
    Gimbal angles: pitch negative down, yaw relative to the vehicle's nose. Attitude
    (:mod:`mission.flight.attitude_feed`): ``quat_wxyz`` body FRD -> NED, ``roll_deg``,
    ``pitch_deg``, ``yaw_deg`` (the compass heading, [0, 360)), from ``attitude_source``
    (``quaternion``, ``euler``, ``heading`` or ``none``) at the autopilot's time
    ``attitude_time_s``.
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
    roll_deg: float = math.nan
    pitch_deg: float = math.nan
    yaw_deg: float = math.nan
    attitude_source: str = "none"
    attitude_time_s: float | None = None
    photos: int = 0
    #: ground velocity (north, east, down, m/s): GLOBAL_POSITION_INT's vx, vy, vz, read
    #: raw, so that it is of the same message (the same instant) as the position
    vel_ned_m_s: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    last_seen: float = 0.0
    status_text: str = ""

    def snapshot(self) -> "VehicleState":
        return replace(self)


#: A telemetry listener: ``(vehicle, kind, payload)``; kinds: position, home, battery,
#: flight_mode, armed, in_air, progress, gimbal, attitude (an
#: :class:`mission.flight.attitude_feed.Attitude`), photo (a
#: :class:`mission.flight.camera_capture.Photo`), connected, status.
Listener = Callable[["Vehicle", str, Any], None]


def _settle(task: asyncio.Future) -> None:
    """Retrieve the outcome of a command task nobody awaits any more (no asyncio warning)."""
    if not task.cancelled():
        task.exception()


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
        self.attitude = AttitudeFeed()
        self._photo_feed = PhotoFeed()
        #: the photo records, in order (:mod:`mission.flight.photo_feed`)
        self.photos: list[Photo] = self._photo_feed.photos
        self._listeners: list[Listener] = []
        self._lock = asyncio.Lock()
        self._mavsdk: Mavsdk | None = None
        self._system: Any = None
        self._action: ActionAsync | None = None
        self._mission: MissionRawAsync | None = None
        self._telemetry: TelemetryAsync | None = None
        self._direct: MavlinkDirectAsync | None = None
        self._param: ParamAsync | None = None
        #: every STATUSTEXT received: (time.monotonic(), severity name, text), oldest first
        self.status_texts: list[tuple[float, str, str]] = []
        self._tasks: list[asyncio.Task] = []
        self._fallbacks: dict[str, tuple[str, Callable[[], Any], Callable[[Any], None]]] = {}
        self._fallback_tasks: dict[str, asyncio.Task] = {}
        self.sysid: int | None = None
        self.inhibited = ""
        self._inflight: set[asyncio.Future] = set()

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
        self._param = ParamAsync(system)
        self.state.connected = True
        self._start_tasks()
        log.info("%s: connected on %s (system id %s)", self.name, self.url, self.sysid)

    async def close(self, *, inflight_timeout_s: float = 10.0) -> None:
        """Wait (up to ``inflight_timeout_s``) for commands still running in MAVSDK's
        threads, release the photos still waiting for their attitude, cancel the
        telemetry tasks and destroy the MAVSDK instance."""
        pending = [t for t in self._inflight if not t.done()]
        if pending:
            await asyncio.wait(pending, timeout=inflight_timeout_s)
        self._release_photos(flush=True)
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
            self._release_photos()
            self._tend_attitude_streams()

        def on_global_position(msg: Any) -> None:
            f = self._fields(msg)
            try:
                st.vel_ned_m_s = (float(f["vx"]) / 100.0, float(f["vy"]) / 100.0, float(f["vz"]) / 100.0)
            except (KeyError, TypeError, ValueError):
                return
            self._emit("velocity", st.vel_ned_m_s)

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

        def on_quaternion(q: Any) -> None:
            self._on_attitude(Attitude.from_quaternion(q.w, q.x, q.y, q.z, timestamp_us=int(q.timestamp_us),
                                                       received_s=time.monotonic()))

        def on_euler(e: Any) -> None:
            now = time.monotonic()
            if self.attitude.wants("euler", now):  # not while the quaternion flows
                self._on_attitude(Attitude.from_euler(e.roll_deg, e.pitch_deg, e.yaw_deg,
                                                      timestamp_us=int(e.timestamp_us), received_s=now))

        def on_heading(h: Any) -> None:
            now = time.monotonic()
            if self.attitude.wants("heading", now):
                self._on_attitude(Attitude.from_heading(h.heading_deg, received_s=now))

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
            kind = getattr(s, "type", None)
            self.status_texts.append((time.monotonic(), getattr(kind, "name", str(kind)), st.status_text))
            del self.status_texts[:-STATUS_TEXTS_KEPT]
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
            ("attitude", tel.subscribe_attitude_quaternion, on_quaternion),
            ("status", tel.subscribe_status_text, on_status),
            ("progress", mis.subscribe_mission_progress, on_progress),
            ("connected", sys_.is_connected_state, on_connected),
        ]
        streams += [(name, lambda name=name: direct.subscribe_message(name), self._on_camera_message)
                    for name in CAMERA_MESSAGES]
        streams.append(("GLOBAL_POSITION_INT", lambda: direct.subscribe_message("GLOBAL_POSITION_INT"),
                        on_global_position))
        for name, sub, handler in streams:
            self._tasks.append(asyncio.create_task(self._pump(name, sub, handler), name=f"{self.name}-{name}"))
        # the worse attitude sources: listened to while no better one speaks
        self._fallbacks = {"euler": ("attitude_euler", tel.subscribe_attitude_euler, on_euler),
                           "heading": ("heading", tel.subscribe_heading, on_heading)}
        self._tend_attitude_streams()

    def _tend_attitude_streams(self) -> None:
        """Subscribe to ATTITUDE (Euler) and to the heading only while no better attitude
        source is fresh (:meth:`AttitudeFeed.best_fresh`); unsubscribe when one is."""
        best = self.attitude.best_fresh(time.monotonic())
        for source, (name, sub, handler) in self._fallbacks.items():
            needed = best is None or SOURCES.index(source) <= SOURCES.index(best)
            task = self._fallback_tasks.get(source)
            running = task is not None and not task.done()
            if needed and not running:
                task = asyncio.create_task(self._pump(name, sub, handler), name=f"{self.name}-{name}")
                self._fallback_tasks[source] = task
                self._tasks = [t for t in self._tasks if not t.done()] + [task]
            elif running and not needed:
                task.cancel()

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

    def _on_attitude(self, sample: Attitude | None) -> None:
        """One attitude sample of any source (:class:`AttitudeFeed` decides)."""
        if not self.attitude.offer(sample):
            return
        st = self.state
        st.quat_wxyz = sample.quat_ned
        st.roll_deg, st.pitch_deg, st.yaw_deg = sample.roll_deg, sample.pitch_deg, sample.heading_deg
        st.attitude_source, st.attitude_time_s = sample.source, sample.vehicle_time_s
        self._emit("attitude", sample)
        self._release_photos()
        if sample.source != SOURCES[-1]:
            self._tend_attitude_streams()

    def _on_camera_message(self, msg: Any) -> None:
        """A photo report, SYSTEM_TIME or gimbal status (:data:`CAMERA_MESSAGES`) for the
        photo feed (:mod:`mission.flight.photo_feed`); a gimbal status also updates the state."""
        f, st, now = self._fields(msg), self.state, time.monotonic()
        name = f.get("message_name")
        if name in ("GIMBAL_DEVICE_ATTITUDE_STATUS", "MOUNT_STATUS"):
            if (g := gimbal_from_status(f, vehicle_yaw_deg=st.yaw_deg)) is None:
                return
            st.gimbal_roll_deg, st.gimbal_pitch_deg, st.gimbal_yaw_deg, vehicle_time_s = g
            self._photo_feed.on_gimbal(g[1], g[2], vehicle_time_s=vehicle_time_s, now_s=now)
            self._emit("gimbal", g[:3])
        elif name == "CAMERA_IMAGE_CAPTURED":
            self._photo_feed.on_captured(f, now)
        elif name == "CAMERA_FEEDBACK":
            self._photo_feed.on_feedback(f, now)
        elif name == "SYSTEM_TIME":
            self._photo_feed.on_system_time(f)
            return
        self._release_photos()

    def _release_photos(self, *, flush: bool = False) -> None:
        """Decode and emit the photo reports that are ready (:class:`PhotoFeed`)."""
        if not self._photo_feed.pending():
            return
        st = self.state
        for photo in self._photo_feed.release(self.attitude, time.monotonic(), gimbal_pitch_deg=st.gimbal_pitch_deg,
                                              gimbal_yaw_deg=st.gimbal_yaw_deg, flush=flush):
            st.photos = len(self.photos)
            self._emit("photo", photo)

    async def wait_for(self, predicate: Callable[[VehicleState], bool], *, timeout_s: float, what: str) -> None:
        """Wait until ``predicate(state)`` holds; FlightError naming ``what`` on timeout."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self.state):
            if time.monotonic() > deadline:
                raise FlightError(f"{self.name}: timed out after {timeout_s:g} s waiting for {what}")
            await asyncio.sleep(0.02)

    # -- commands ------------------------------------------------------------------
    def inhibit(self, reason: str) -> None:
        """Refuse every command of :data:`INHIBITED_COMMANDS` from now on (a stop before
        take-off); disarm, hold, land and return stay allowed."""
        self.inhibited = reason or "stopped"

    async def cancel_upload(self) -> None:
        """Ask MAVSDK to give up a mission upload in progress (no-op when none is)."""
        if self._mission is None:
            return
        try:
            await asyncio.wait_for(self._mission.cancel_mission_upload(), 5.0)
        except (asyncio.TimeoutError, MavsdkError, RuntimeError, ValueError, OSError) as e:
            log.info("%s: cancelling the upload: %s", self.name, e)

    async def _call(self, what: str, fn: Callable[[], Awaitable[Any]], error: type = FlightError, *, timeout_s: float | None = None) -> Any:
        if self._action is None:
            raise error(f"{self.name}: not connected")
        if self.inhibited and what in INHIBITED_COMMANDS:
            raise error(f"{self.name}: {what} refused: {self.inhibited}")
        await self._lock.acquire()
        release = True
        try:
            if self.inhibited and what in INHIBITED_COMMANDS:  # stopped while waiting for the lock
                raise error(f"{self.name}: {what} refused: {self.inhibited}")
            task = asyncio.ensure_future(fn())
            self._inflight.add(task)
            task.add_done_callback(_settle)
            task.add_done_callback(self._inflight.discard)
            try:
                return await asyncio.wait_for(asyncio.shield(task), timeout_s or self.command_timeout_s)
            except asyncio.CancelledError:
                # the caller stopped waiting (a stop before take-off): the command goes on in
                # MAVSDK's thread, and the vehicle takes no other until it is answered
                if not task.done():
                    release = False
                    task.add_done_callback(lambda _t: self._lock.release())
                raise
            except asyncio.TimeoutError as e:
                raise error(f"{self.name}: {what} got no answer within {timeout_s or self.command_timeout_s:g} s") from e
            except MavsdkError as e:
                raise error(f"{self.name}: {what} failed: {e}") from e
            except (RuntimeError, ValueError, OSError) as e:
                raise error(f"{self.name}: {what} failed: {e}") from e
        finally:
            if release:
                self._lock.release()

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

    async def set_attitude_rate(self, rate_hz: float) -> None:
        """Ask for ATTITUDE_QUATERNION and ATTITUDE at ``rate_hz`` (SET_MESSAGE_INTERVAL;
        ArduPilot sends the quaternion only when asked; MAVSDK's convention: 0 restores
        the autopilot's default rates, a negative rate stops both). A refusal is a
        FlightError; whatever the vehicle still sends (ATTITUDE, else its heading) then
        feeds the attitude."""
        await self._call("set attitude rate", lambda: self._telemetry.set_rate_attitude_euler(float(rate_hz)))
        await self._call("set attitude quaternion rate",
                         lambda: self._telemetry.set_rate_attitude_quaternion(float(rate_hz)))

    async def set_message_rate(self, msg_id: int, rate_hz: float) -> int:
        """SET_MESSAGE_INTERVAL of one message: ``rate_hz`` > 0, 0 the autopilot's default,
        < 0 off (common.xml); returns the MAV_RESULT."""
        interval_us = 1e6 / rate_hz if rate_hz > 0 else (0.0 if rate_hz == 0 else -1.0)
        return await self.send_command_long(511, [float(msg_id), interval_us, 0, 0, 0, 0, 0])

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

    # -- parameters, geofence, status texts -------------------------------------------------
    def status_texts_since(self, t_monotonic: float) -> list[str]:
        """The STATUSTEXTs received since ``t_monotonic`` (``time.monotonic()``), oldest first."""
        return [text for t, _, text in self.status_texts if t >= t_monotonic]

    async def get_param(self, name: str, kind: str, *, timeout_s: float = 10.0) -> float:
        """Read one parameter (MAVSDK Param); ``kind`` 'int' or 'float', its type on the
        vehicle (a parameter of the other type is read as that one)."""
        first, second = (self._param.get_param_int, self._param.get_param_float) if kind == "int" else \
            (self._param.get_param_float, self._param.get_param_int)

        async def read() -> float:
            try:
                return float(await first(name))
            except MavsdkError as e:
                if "WRONG_TYPE" not in str(e):
                    raise
                return float(await second(name))

        return await self._call(f"read parameter {name}", read, timeout_s=timeout_s)

    async def set_param(self, name: str, value: float, kind: str, *, timeout_s: float = 10.0) -> None:
        """Write one parameter (MAVSDK Param), as an integer when ``kind`` is 'int'."""
        if kind == "int":
            await self._call(f"set parameter {name}", lambda: self._param.set_param_int(name, int(round(value))),
                             timeout_s=timeout_s)
        else:
            await self._call(f"set parameter {name}", lambda: self._param.set_param_float(name, float(value)),
                             timeout_s=timeout_s)

    async def upload_geofence(self, items: Sequence[PlanItem], *, timeout_s: float = 30.0) -> None:
        """Upload a geofence (MissionRaw, MAV_MISSION_TYPE_FENCE items)."""
        raw = [to_mavsdk_item(i) for i in items]
        await self._call("geofence upload", lambda: self._mission.upload_geofence(raw), UploadError,
                         timeout_s=timeout_s)

    async def send_command_long(self, command: int, params: Sequence[float], *, timeout_s: float = 10.0) -> int:
        """Send COMMAND_LONG ``command`` with seven ``params`` (MAVSDK MavlinkDirect) and
        return its MAV_RESULT."""
        fields = {"target_system": int(self.sysid or 1), "target_component": 1, "command": int(command),
                  "confirmation": 0}
        fields.update({f"param{k + 1}": float(v) for k, v in enumerate(params)})
        msg = MavlinkMessage(
            message_name="COMMAND_LONG", system_id=0, component_id=0, target_system_id=int(self.sysid or 1),
            target_component_id=1, fields_json=json.dumps(fields))
        ack = await self._call(f"command {command}", lambda: self._direct.send_command(msg), timeout_s=timeout_s)
        return int(self._fields(ack).get("result", -1))

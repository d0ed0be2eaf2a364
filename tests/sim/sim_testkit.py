"""Helpers (not fixtures) for the simulator tests: real MAVSDK against the real
simulator over loopback.

Every test takes its own UDP base port from ``next_base_port`` (two tests never share a
port, and a port still held by another process is skipped). MAVSDK's own log lines are
routed into Python logging (``mavsdk.log_subscribe``) instead of stdout.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
import os
import socket
import time

import mavsdk
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

log = logging.getLogger("tests.sim")
_mavsdk_log = logging.getLogger("mavsdk")
_PORTS = itertools.count(20000 + (os.getpid() % 200) * 100, 10)


def _quiet(level, message, file, line) -> bool:
    _mavsdk_log.log(logging.DEBUG if int(level) <= 1 else logging.WARNING, "%s", message)
    return True  # True: MAVSDK does not print it itself


mavsdk.log_subscribe(_quiet)


def _free(port: int, n: int) -> bool:
    for p in range(port, port + n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("0.0.0.0", p))
        except OSError:
            return False
        finally:
            s.close()
    return True


def next_base_port(n: int = 4) -> int:
    for base in _PORTS:
        if _free(base, n):
            return base
    raise RuntimeError("no free UDP ports")


class Drone:
    """One MAVSDK connection to one vehicle, with the plugins the tests use."""

    def __init__(self, mav, system, url: str) -> None:
        self.mavsdk, self.system, self.url = mav, system, url
        self.action = ActionAsync(system)
        self.mission = MissionRawAsync(system)
        self.telemetry = TelemetryAsync(system)


@contextlib.asynccontextmanager
async def connect(url: str, *, timeout_s: float = 10.0):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(url)
        system = await m.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise AssertionError(f"no autopilot on {url} within {timeout_s} s")
        yield Drone(m, system, url)


def item(seq: int, command: int, *, frame: int = 3, p=(0.0, 0.0, 0.0, 0.0), lat: float = 0.0,
         lon: float = 0.0, z: float = 0.0) -> MissionItem:
    return MissionItem(seq, frame, command, 1 if seq == 0 else 0, 1, float(p[0]), float(p[1]),
                       float(p[2]), float(p[3]), int(round(lat * 1e7)), int(round(lon * 1e7)),
                       float(z), 0)


def offset(home, north_m: float, east_m: float) -> tuple[float, float]:
    lat0, lon0, _ = home
    return (lat0 + north_m / 111_320.0,
            lon0 + east_m / (111_320.0 * math.cos(math.radians(lat0))))


def photo_mission(home, autopilot: str, viewpoints, *, hold_s: float = 1.0, rtl: bool = True):
    """A mission that takes one photo per viewpoint ``(north_m, east_m, alt_m, heading_deg,
    pitch_deg, gimbal_yaw_deg)``, in the item layout that puts the photo on the point:
    ArduPilot: [CONDITION_YAW, DO_MOUNT_CONTROL] before the waypoint (hold p1),
    DO_DIGICAM_CONTROL after it; PX4: DO_GIMBAL_MANAGER_PITCHYAW before the waypoint
    (yaw in p4), IMAGE_START_CAPTURE after it."""
    items = []

    def add(cmd, **kw):
        items.append(item(len(items), cmd, **kw))

    if autopilot == "ardupilot":
        add(16, frame=0, lat=home[0], lon=home[1], z=home[2])  # seq 0: home
    add(22, z=max(vp[2] for vp in viewpoints[:1]))
    for north, east, alt, heading, pitch, gyaw in viewpoints:
        lat, lon = offset(home, north, east)
        if autopilot == "ardupilot":
            add(115, frame=2, p=(heading, 0, 1, 0))
            add(205, frame=2, p=(pitch, 0, gyaw, 0))
            add(16, p=(hold_s, 0, 0, 0), lat=lat, lon=lon, z=alt)
            items.append(MissionItem(len(items), 2, 203, 0, 1, 0, 0, 0, 0, 1, 0, 0.0, 0))
        else:
            add(1000, frame=2, p=(pitch, gyaw, math.nan, math.nan))
            add(16, p=(hold_s, 0, 0, heading), lat=lat, lon=lon, z=alt)
            add(2000, frame=2, p=(0, 0, 1, 0))
    if rtl:
        add(20)
    return items


def long_mission(home, autopilot: str, n: int = 120):
    """``n`` items (waypoints on a 10 m grid at 20 m, with speed changes) for transfers."""
    items = []
    if autopilot == "ardupilot":
        items.append(item(0, 16, frame=0, lat=home[0], lon=home[1], z=home[2]))
    items.append(item(len(items), 22, z=20.0))
    k = 0
    while len(items) < n - 1:
        if k % 10 == 9:
            items.append(item(len(items), 178, frame=2, p=(1, 3.0 + k % 3, -1, 0)))
        else:
            lat, lon = offset(home, 10.0 * (k % 7), 10.0 * (k // 7))
            items.append(item(len(items), 16, p=(0, 1.5, 0, 0), lat=lat, lon=lon,
                              z=20.0 + k % 5))
        k += 1
    items.append(item(len(items), 20))
    return items


def same_item(a, b) -> bool:
    return (a.seq, a.frame, a.command, a.autocontinue, a.x, a.y, a.mission_type) == \
        (b.seq, b.frame, b.command, b.autocontinue, b.x, b.y, b.mission_type) and all(
            (math.isnan(u) and math.isnan(w)) or abs(u - w) <= 1e-4 * max(1.0, abs(u))
            for u, w in ((a.param1, b.param1), (a.param2, b.param2), (a.param3, b.param3),
                         (a.param4, b.param4), (a.z, b.z)))


async def wait_for(predicate, timeout_s: float, what: str, poll_s: float = 0.1):
    loop = asyncio.get_running_loop()
    t_end = loop.time() + timeout_s
    while loop.time() < t_end:
        if predicate():
            return
        await asyncio.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for "
                         f"{what() if callable(what) else what}")


async def wait_connected(drone: Drone, timeout_s: float = 10.0) -> None:
    """Wait until MAVSDK has a position and home (its health says so)."""
    async for h in drone.telemetry.subscribe_health():
        if h.is_global_position_ok and h.is_home_position_ok:
            return


class BareGcs:
    """A bare pymavlink ground station on a UDP port (no MAVSDK): sends messages, collects
    what the vehicle sends. Learns the vehicle's address from its first datagram."""

    def __init__(self, port: int) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.02)
        self.mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.peer = None

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.mav.seq = (self.mav.seq + 1) % 256

    def command(self, command: int, *params: float) -> None:
        """A COMMAND_LONG to system 1, component 1 (params padded to seven with 0)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(1, 1, command, 0, *p))

    def collect(self, seconds: float, types: set[str]) -> list:
        out, t_end = [], time.monotonic() + seconds
        while time.monotonic() < t_end:
            try:
                data, self.peer = self.sock.recvfrom(4096)
            except socket.timeout:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() in types:
                    out.append(m)
        return out

    def close(self) -> None:
        self.sock.close()

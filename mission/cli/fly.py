"""``fly-mission OUT``: fly the missions ``plan-mission`` exported into OUT.

Before connecting to any vehicle, the plan set is checked (:mod:`mission.flight.plan_guard`):
it must match the manifest ``plan-mission`` sealed it with (``--accept-edited`` flies the
``.plan`` files as they are instead, without fleet sync, and says so), and every item to
upload must be within the plan's own limits (altitude, geofence, clearance to the
structure, speeds, non-empty). Ctrl-C or SIGTERM before take-off stops the sequence at
once; nothing that has not armed arms (:mod:`mission.flight.fleet_flight`).

Exit status (one line on stderr for every non-zero status):

===  ===========================================================================
0    flown, every sortie completed
1    the flight was aborted after take-off began, or an upload or take-off failed
2    a user mistake, nothing sent to any vehicle: a bad option, URL or log path, a
     missing, edited, mixed or invalid plan set, a simulator that cannot start
3    no vehicle answered, or the pre-flight checks failed: nothing armed
130  interrupted by Ctrl-C (143: SIGTERM) before take-off: nothing armed (a drone
     armed on the ground was disarmed)
===  ===========================================================================
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import re
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Sequence

from mission.errors import CheckError, Interrupted, LogError, MissionError, PlanFileError, PlanRejected
from mission.flight.fleet_flight import FleetFlight
from mission.flight.fleet_mission import FleetMission
from mission.flight.foxglove_live import DEFAULT_HOST, DEFAULT_PORT, FoxgloveLive, LiveViewParams
from mission.flight.plan_guard import guarded_mission
from mission.flight.landing import BatterySwap
from mission.flight.live_view import LiveView
from mission.flight.params import FlightParams
from mission.flight.simulated import SimulatedFleet
from mission.telemetry import schemas as S
from mission.telemetry.topics import DRONE_STREAMS, EVENTS_TOPIC, drone_topic

log = logging.getLogger("fly-mission")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fly-mission", description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="the OUT folder of plan-mission (missions.json, uavN.plan)")
    ap.add_argument("--connect", action="append", metavar="URL", default=[],
                    help="MAVSDK URL of one vehicle, once per drone in id order "
                         "(default udpin://0.0.0.0:14540+i)")
    ap.add_argument("--sim", action="store_true", help="start the simulator fleet (sim-fleet) and fly it")
    ap.add_argument("--speedup", type=float, default=1.0, help="simulator time warp (with --sim)")
    ap.add_argument("--autopilot", choices=("ardupilot", "px4"), default=None,
                    help="simulator personality (with --sim; default: missions.json's autopilot)")
    ap.add_argument("--base-port", type=int, default=14540,
                    help="first UDP port of the simulator fleet (with --sim; vehicle i uses base+i)")
    ap.add_argument("--drop", type=float, default=0.0, help="simulated packet loss, both ways (with --sim)")
    ap.add_argument("--wind", default=None, metavar="SPEED[@FROM_DEG]",
                    help="simulated wind in m/s from a compass direction (meteorological), with "
                         "per-vehicle gusts (with --sim)")
    ap.add_argument("--gust", type=float, default=None, metavar="SIGMA",
                    help="simulated gusts' standard deviation in m/s (with --sim; default 0.17 x the wind)")
    ap.add_argument("--open-loop", action="store_true",
                    help="fly the synchronised speeds without the fleet clock's speed commands")
    ap.add_argument("--log", type=Path, default=None, metavar="FLIGHT.mcap",
                    help="flight log (default OUT/flight-<time>.mcap)")
    ap.add_argument("--force", action="store_true", help="take off although pre-flight checks failed")
    ap.add_argument("--accept-edited", action="store_true",
                    help="fly the .plan files in OUT as they are, although they differ from the plan set "
                         "plan-mission sealed (no fleet sync; the items are still checked)")
    ap.add_argument("--set-fence", action="store_true",
                    help="raise each vehicle's fence limits (FENCE_ALT_MAX/FENCE_RADIUS, GF_MAX_*) to what the plan "
                         "needs instead of refusing to fly")
    ap.add_argument("--min-battery", type=float, default=FlightParams.min_battery_percent, metavar="PERCENT")
    ap.add_argument("--on-stop", choices=("hold", "return", "land"), default="return",
                    help="without an operator at a terminal: what the fleet does when a drone stops")
    ap.add_argument("--no-live", action="store_true", help="no live view")
    ap.add_argument("--foxglove", type=int, nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
                    help=f"serve the flight live to Foxglove (WebSocket, default port {DEFAULT_PORT}): every "
                         "channel of the flight log plus the plan's 3D scene")
    ap.add_argument("--foxglove-host", default=DEFAULT_HOST, metavar="HOST",
                    help=f"interface the Foxglove server binds (default {DEFAULT_HOST}, this machine only)")
    ap.add_argument("-v", "--verbose", action="count", default=0)
    return ap


async def _ask_terminal(question: str, choices: Sequence[str]) -> str:
    """Ask on the terminal. A daemon thread reads the answer, so an unanswered question
    (the flight went on, a second Ctrl-C) never keeps the process alive."""
    loop = asyncio.get_running_loop()
    fut: asyncio.Future = loop.create_future()

    def read() -> None:
        try:
            ans = input(f"{question} [{'/'.join(choices)}] ")
        except (EOFError, OSError):
            ans = ""
        try:
            loop.call_soon_threadsafe(lambda: fut.done() or fut.set_result(ans))
        except RuntimeError:  # the flight is over and its loop closed
            pass

    threading.Thread(target=read, name="fly-mission-ask", daemon=True).start()
    return (await fut).strip().lower()


async def _fly(flight: FleetFlight) -> None:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, flight.interrupt, sig.name)
        except (NotImplementedError, RuntimeError, ValueError):
            pass
    await flight.run()


def parse_wind(text: str) -> tuple[float, float]:
    """``SPEED[@FROM_DEG]`` -> (speed_m_s, from_deg); MissionError naming the option."""
    speed, _, direction = text.partition("@")
    try:
        v, d = float(speed), float(direction) if direction else 0.0
    except ValueError:
        raise MissionError(f"--wind must be SPEED[@FROM_DEG] (m/s, degrees the wind blows from), "
                           f"got {text!r}") from None
    if not 0.0 <= v <= 30.0:
        raise MissionError(f"--wind: the speed must be in [0, 30] m/s, got {v:g}")
    if not 0.0 <= d < 360.0:
        raise MissionError(f"--wind: the direction must be in [0, 360) degrees, got {d:g}")
    return v, d


#: MAVSDK's connection URL schemes.
URL_SCHEMES = ("udp", "udpin", "udpout", "tcp", "tcpin", "tcpout", "serial", "serial_flowcontrol")


def url_problem(url: str) -> str:
    """Why ``url`` is not a MAVSDK connection URL ('' when it is one)."""
    u = url.strip()
    if re.fullmatch(r"\d+", u):
        port = int(u)
        return "" if 0 < port < 65536 else f"--connect {url}: port must be in [1, 65535]"
    m = re.fullmatch(r"([a-z_]+)://(.*)", u)
    if not m or m.group(1) not in URL_SCHEMES:
        return (f"--connect {url}: not a MAVSDK URL (udpin://0.0.0.0:14540, udpout://HOST:PORT, "
                "tcpout://HOST:PORT, serial:///dev/ttyUSB0:57600, or a port number)")
    scheme, rest = m.groups()
    if scheme.startswith("serial"):
        return "" if re.fullmatch(r"/[^:]+(:\d+)?", rest) else f"--connect {url}: expected serial:///dev/NAME:BAUD"
    hm = re.fullmatch(r"([A-Za-z0-9_.\-]*):(\d+)", rest)
    if not hm or not 0 < int(hm.group(2)) < 65536:
        return f"--connect {url}: expected {scheme}://HOST:PORT with a port in [1, 65535]"
    return ""


def log_problem(path: Path) -> str:
    """Why the flight log cannot be written at ``path`` ('' when it can)."""
    if path.is_dir():
        return f"--log {path}: is a folder (give a file name, FLIGHT.mcap)"
    parent = path.parent
    if not parent.is_dir():
        return f"--log {path}: no such folder {parent}"
    try:
        existed = path.exists()
        with open(path, "ab"):
            pass
        if not existed:
            path.unlink()
    except OSError as e:
        return f"--log {path}: cannot be written: {e.strerror or e}"
    return ""


def _fail(message: str, status: int = 2) -> int:
    print("fly-mission: " + " ".join(str(message).split()), file=sys.stderr)
    return status


def _usage_problem(args: argparse.Namespace, mission: FleetMission) -> str:
    """The one line about options that do not fit the plan ('' when they do)."""
    for url in args.connect:
        problem = url_problem(url)
        if problem:
            return problem
    n = len(mission.drones)
    if args.connect and len(args.connect) != n:
        return f"--connect: {n} drones planned in {args.out}, {len(args.connect)} URLs given"
    if args.connect and args.sim:
        return "--connect and --sim exclude each other"
    if args.sim and args.autopilot and args.autopilot != mission.autopilot:
        return (f"--autopilot {args.autopilot}: {args.out}/missions.json was exported for "
                f"{mission.autopilot} (plan again with vehicle.autopilot: {args.autopilot})")
    return ""


def _start_foxglove(args: argparse.Namespace, mission: FleetMission) -> FoxgloveLive | None:
    """The live Foxglove server of ``--foxglove`` (None without it), every drone's
    streams and the events advertised."""
    if args.foxglove is None:
        return None
    live = FoxgloveLive.start(LiveViewParams(host=args.foxglove_host, port=args.foxglove))
    for d in mission.drones:
        for stream, schema_name in DRONE_STREAMS.items():
            live.advertise(drone_topic(d.drone_id, stream), schema_name)
    live.advertise(EVENTS_TOPIC, S.LOG_NAME)
    print(f"Foxglove live view: {live.url} (Foxglove: Open connection > Foxglove WebSocket)", flush=True)
    return live


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose > 1 else logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    logging.getLogger("mavsdk").setLevel(logging.DEBUG if args.verbose > 1 else logging.WARNING)
    try:
        return _main(args)
    except KeyboardInterrupt:  # before the flight's own handlers (or after them)
        print("fly-mission: interrupted; nothing was sent to any vehicle", file=sys.stderr)
        return 130


def _main(args: argparse.Namespace) -> int:
    if not (args.speedup > 0 and math.isfinite(args.speedup)):
        return _fail(f"--speedup must be > 0, got {args.speedup}")
    try:
        mission, notes = guarded_mission(args.out, accept_edited=args.accept_edited)
        params = FlightParams(min_battery_percent=args.min_battery, force=args.force, set_fence=args.set_fence,
                              time_scale=args.speedup if args.sim else 1.0, on_stop=args.on_stop,
                              formation_clock=not args.open_loop)
        wind = parse_wind(args.wind) if args.wind is not None else None
    except (PlanRejected, PlanFileError, MissionError) as e:
        return _fail(str(e))
    if (wind is not None or args.gust is not None) and not args.sim:
        return _fail("--wind and --gust need --sim (they set the simulated weather)")
    problem = _usage_problem(args, mission)
    if problem:
        return _fail(problem)
    try:
        foxglove = _start_foxglove(args, mission)
    except MissionError as e:
        return _fail(str(e))
    try:
        return _fly_mission(args, mission, params, foxglove, notes, wind)
    finally:
        if foxglove is not None:
            foxglove.close()


def _fly_mission(args: argparse.Namespace, mission: FleetMission, params: FlightParams,
                 foxglove: FoxgloveLive | None, notes: Sequence[str], wind: tuple[float, float] | None) -> int:
    log_path = args.log or (args.out / f"flight-{time.strftime('%Y%m%d-%H%M%S')}.mcap")
    problem = log_problem(log_path)
    if problem:
        return _fail(problem)
    live = None if args.no_live else LiveView(interval_s=params.live_interval_s)
    ask = _ask_terminal if sys.stdin.isatty() else None

    def run(urls: Sequence[str], battery_swap: BatterySwap | None = None) -> int:
        for note in notes:
            print(f"fly-mission: {note}", file=sys.stderr)
        flight = FleetFlight(mission, urls, params=params, log_path=log_path, battery_swap=battery_swap,
                             ask=ask, live=live, expect_sysids=args.sim, sinks=[foxglove] if foxglove else [])
        try:
            asyncio.run(_fly(flight))
        except Interrupted as e:
            return _fail(f"{e}", 143 if e.signal_name == "SIGTERM" else 130)
        except CheckError as e:
            return _fail(str(e), 3)
        except LogError as e:
            return _fail(str(e), 2 if flight.phase in ("start", "connect") else 1)
        except MissionError as e:
            return _fail(str(e), 1)
        except Exception as e:  # a bug: one line; the vehicles' own failsafes take over
            logging.getLogger("fly-mission").debug("internal error", exc_info=True)
            return _fail(f"internal error (a bug): {type(e).__name__}: {e}; the flight stopped", 1)
        finally:
            print(f"flight log: {log_path}")
        print(f"flight {flight.outcome}: {len(mission.drones)} drones, "
              f"{max(len(d.sorties) for d in mission.drones)} sortie(s)")
        return 0

    if not args.sim:
        return run(args.connect or [f"udpin://0.0.0.0:{14540 + i}" for i in range(len(mission.drones))])
    if wind is not None and wind[0] > mission.vehicle.design_wind_m_s:
        print(f"fly-mission: warning: the sorties are budgeted for {mission.vehicle.design_wind_m_s:g} m/s of wind "
              f"(vehicle.design_wind_m_s), the simulated wind is {wind[0]:g} m/s: a sortie may end on the "
              f"battery failsafe", file=sys.stderr)
    try:
        fleet = SimulatedFleet(mission, speedup=args.speedup, base_port=args.base_port, drop=args.drop, seed=0,
                               wind=wind, gust_sigma_m_s=args.gust)
    except MissionError as e:
        return _fail(f"--sim: {e}")
    with fleet:
        return run(fleet.urls, battery_swap=fleet.battery_swap)


if __name__ == "__main__":
    sys.exit(main())

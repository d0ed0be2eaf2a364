"""``fly-mission OUT``: fly the missions ``plan-mission`` exported into OUT.

Exit status: 0 flown; 1 the flight stopped (aborted, upload or take-off failure);
2 a user mistake (missing folder or file, bad option, a simulator that cannot start);
3 pre-flight checks failed (nothing took off).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Sequence

from mission.errors import CheckError, MissionError
from mission.flight.fleet_flight import FleetFlight
from mission.flight.fleet_mission import FleetMission, load_fleet_mission
from mission.flight.landing import BatterySwap
from mission.flight.live_view import LiveView
from mission.flight.params import FlightParams
from mission.flight.simulated import SimulatedFleet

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
    ap.add_argument("--min-battery", type=float, default=FlightParams.min_battery_percent, metavar="PERCENT")
    ap.add_argument("--on-stop", choices=("hold", "return", "land"), default="return",
                    help="without an operator at a terminal: what the fleet does when a drone stops")
    ap.add_argument("--no-live", action="store_true", help="no live view")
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
    try:
        loop.add_signal_handler(signal.SIGINT, flight.interrupt)
    except (NotImplementedError, RuntimeError):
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


def _fail(message: str, status: int = 2) -> int:
    print(f"fly-mission: {message}", file=sys.stderr)
    return status


def _usage_problem(args: argparse.Namespace, mission: FleetMission) -> str:
    """The one line about options that do not fit the plan ('' when they do)."""
    n = len(mission.drones)
    if args.connect and len(args.connect) != n:
        return f"--connect: {n} drones planned in {args.out}, {len(args.connect)} URLs given"
    if args.connect and args.sim:
        return "--connect and --sim exclude each other"
    if args.sim and args.autopilot and args.autopilot != mission.autopilot:
        return (f"--autopilot {args.autopilot}: {args.out}/missions.json was exported for "
                f"{mission.autopilot} (plan again with vehicle.autopilot: {args.autopilot})")
    return ""


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose > 1 else logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    logging.getLogger("mavsdk").setLevel(logging.DEBUG if args.verbose > 1 else logging.WARNING)
    if args.speedup <= 0:
        return _fail(f"--speedup must be > 0, got {args.speedup}")
    try:
        mission = load_fleet_mission(args.out)
        params = FlightParams(min_battery_percent=args.min_battery, force=args.force,
                              time_scale=args.speedup if args.sim else 1.0, on_stop=args.on_stop,
                              formation_clock=not args.open_loop)
        wind = parse_wind(args.wind) if args.wind is not None else None
    except MissionError as e:
        return _fail(str(e))
    if (wind is not None or args.gust is not None) and not args.sim:
        return _fail("--wind and --gust need --sim (they set the simulated weather)")
    problem = _usage_problem(args, mission)
    if problem:
        return _fail(problem)
    log_path = args.log or (args.out / f"flight-{time.strftime('%Y%m%d-%H%M%S')}.mcap")
    live = None if args.no_live else LiveView(interval_s=params.live_interval_s)
    ask = _ask_terminal if sys.stdin.isatty() else None

    def run(urls: Sequence[str], battery_swap: BatterySwap | None = None) -> int:
        flight = FleetFlight(mission, urls, params=params, log_path=log_path, battery_swap=battery_swap,
                             ask=ask, live=live, expect_sysids=args.sim)
        try:
            asyncio.run(_fly(flight))
        except CheckError as e:
            return _fail(str(e), 3)
        except MissionError as e:
            return _fail(str(e), 1)
        finally:
            print(f"flight log: {log_path}")
        print(f"flight {flight.outcome}: {len(mission.drones)} drones, "
              f"{max(len(d.sorties) for d in mission.drones)} sortie(s)")
        return 0

    if not args.sim:
        return run(args.connect or [f"udpin://0.0.0.0:{14540 + i}" for i in range(len(mission.drones))])
    try:
        fleet = SimulatedFleet(mission, speedup=args.speedup, base_port=args.base_port, drop=args.drop, seed=0,
                               wind=wind, gust_sigma_m_s=args.gust)
    except MissionError as e:
        return _fail(f"--sim: {e}")
    with fleet:
        return run(fleet.urls, battery_swap=fleet.battery_swap)


if __name__ == "__main__":
    sys.exit(main())

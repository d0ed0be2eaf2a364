"""``sim-fleet``: run n simulated vehicles until Ctrl-C.

::

    sim-fleet -n 4 [--autopilot ardupilot|px4] [--speedup X] [--home LAT,LON,ALT]
              [--drop P] [--wind SPEED[@FROM_DEG]] [--gust SIGMA]
              [--base-port 14540] [--bind 127.0.0.1] [--gcs-host 127.0.0.1]

``--wind 6@45``: 6 m/s blowing from the north-east (meteorological: the direction it
comes from, degrees clockwise from north; default 0, from the north), with per-vehicle
gusts (:class:`sim.pointmass.Wind`) of ``--gust`` m/s standard deviation (default
0.17 x the speed, the Dryden low-altitude intensity, :func:`sim.config.wind_config`).

Vehicle i has system id i+1 and sends to GCS_HOST:BASE_PORT+i; connect MAVSDK with
``udpin://0.0.0.0:BASE_PORT+i``. Every ``--report-s`` wall seconds it logs where each
vehicle is. SIGINT / SIGTERM stop the vehicles cleanly (exit status 0); a bad argument
exits with status 2 and one line naming it.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading

from sim.errors import SimError
from sim.personality import AUTOPILOTS

log = logging.getLogger("sim-fleet")


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home must be LAT,LON,ALT, got {text!r}") from None
    return lat, lon, alt


def parse_wind(text: str) -> tuple[float, float]:
    """``SPEED[@FROM_DEG]`` -> (speed_m_s, from_deg); argparse's error on anything else."""
    speed, _, direction = text.partition("@")
    try:
        v, d = float(speed), float(direction) if direction else 0.0
    except ValueError:
        raise argparse.ArgumentTypeError(f"--wind must be SPEED[@FROM_DEG], got {text!r}") from None
    return v, d


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sim-fleet", description=__doc__.split("\n\n")[0])
    p.add_argument("-n", type=int, default=4, help="number of vehicles (default 4)")
    p.add_argument("--autopilot", choices=AUTOPILOTS, default="ardupilot")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated s per wall s")
    p.add_argument("--home", type=_home, default=None, help="LAT,LON,ALT_AMSL of vehicle 1")
    p.add_argument("--drop", type=float, default=0.0, help="packet loss both ways, [0, 1]")
    p.add_argument("--wind", type=parse_wind, default=None, metavar="SPEED[@FROM_DEG]",
                   help="steady wind in m/s from a compass direction, with per-vehicle gusts")
    p.add_argument("--gust", type=float, default=None, metavar="SIGMA",
                   help="gust standard deviation in m/s (default 0.17 x the wind speed)")
    p.add_argument("--base-port", type=int, default=14540)
    p.add_argument("--bind", default="127.0.0.1", help="local address to bind (loopback)")
    p.add_argument("--gcs-host", default="127.0.0.1", help="where the ground station listens")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report-s", type=float, default=5.0, help="status log period, wall s")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    from sim.config import VehicleConfig, wind_config
    from sim.fleet import SimFleet

    try:
        config = None
        if args.wind is not None or args.gust is not None:
            speed, direction = args.wind or (0.0, 0.0)
            config = VehicleConfig(**wind_config(speed, direction, gust_sigma_m_s=args.gust))
        fleet = SimFleet(n=args.n, autopilot=args.autopilot, speedup=args.speedup,
                         home=args.home, base_port=args.base_port, bind=args.bind,
                         gcs_host=args.gcs_host, drop=args.drop, seed=args.seed, config=config)
    except SimError as e:  # ConfigError (a bad option), LinkError (a port in use)
        print(f"sim-fleet: error: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum, _frame):
        log.info("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    with fleet:
        for i, v in enumerate(fleet.vehicles):
            log.info("vehicle %d (%s, sysid %d) -> %s:%d   MAVSDK: %s", i, args.autopilot,
                     v.sysid, args.gcs_host, v.port, fleet.connection_url(i))
        while not stop.wait(args.report_s):
            for v in fleet.vehicles:
                lat, lon, rel = v.position
                log.info("sysid %d %-12s %s lat %.7f lon %.7f rel_alt %.1f m battery %.0f%% "
                         "t_sim %.0f s photos %d", v.sysid, v.mode_name,
                         "armed" if v.armed else "disarmed", lat, lon, rel, v.battery_percent,
                         v.sim_time_s, len(v.photos))
    log.info("stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())

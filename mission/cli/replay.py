"""``replay-flight FLIGHT.mcap``: what each drone flew, against the plan.

``--plan OUT`` must be the plan the flight flew: its missions.json must be the one
attached to the log (compared without the manifest, which a re-plan with the same result
changes), else the replay refuses: a different plan's waypoints give nonsense figures.

Exit status: 0 done; 1 an internal error (a bug); 2 a user mistake (missing or
unreadable log, a --plan folder that is missing, unreadable or not the flight's plan, a
bad option).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path
from typing import Sequence

from mission.errors import MissionError, PlanFileError
from mission.formats.manifest import MANIFEST_KEY
from mission.replay.analysis import analyse_flight
from mission.replay.plot import plot_flight
from mission.replay.report import format_report


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="replay-flight", description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path, metavar="FLIGHT.mcap", help="flight log written by fly-mission")
    ap.add_argument("--plan", type=Path, default=None, metavar="OUT",
                    help="plan-mission's OUT folder (default: the plan attached to the log)")
    ap.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                    help="draw flown over planned paths, and the surface imaged vs missed")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON (flown coverage under 'coverage')")
    ap.add_argument("--no-coverage", action="store_true",
                    help="skip the flown coverage (ray casting every photo into the model)")
    ap.add_argument("--reach-tol", type=float, default=3.0, metavar="M",
                    help="a waypoint is reached within this distance (default 3 m)")
    ap.add_argument("-v", "--verbose", action="count", default=0)
    return ap


def error_line(e: MissionError, log: Path, plan: Path | None = None) -> str:
    """The one line for a MissionError: the file it is about, then the reason.

    Errors of the log reader already start with the log's path (``LogError``), those of
    a ``--plan`` folder with the folder or are about its files; others are about the
    log (its attached plan, its messages): each gets its file named once.
    """
    msg = str(e)
    where = plan if plan is not None and isinstance(e, PlanFileError) else log
    if msg.startswith(f"{where}:") or msg.startswith(f"{log}:"):
        return f"replay-flight: {msg}"
    return f"replay-flight: {where}: {msg}"


def plan_mismatch(flog, plan_dir: Path) -> str:
    """Why ``plan_dir`` is not the plan of the flight in ``flog`` ('' when it is, or when
    the log carries no missions.json to compare with)."""
    attached = flog.attachments.get("missions.json")
    if attached is None or not (plan_dir / "missions.json").is_file():
        return ""  # nothing to compare (the replay reads what there is and names its problems)
    try:
        flown = json.loads(attached.decode("utf-8"))
        given = json.loads((plan_dir / "missions.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise PlanFileError(f"{plan_dir / 'missions.json'}: not a plan replay can read: {e}") from e
    if not isinstance(flown, dict) or not isinstance(given, dict):
        return "" if flown == given else "its missions.json differs from the one attached to the log"
    strip = lambda d: {k: v for k, v in d.items() if k != MANIFEST_KEY}  # noqa: E731
    if strip(flown) == strip(given):
        return ""
    def wps(d):
        try:
            return sum(len(s["waypoints"]) for dr in d["drones"] for s in dr["sorties"])
        except (KeyError, TypeError):
            return "?"
    return (f"it is not the plan this flight flew (scenario {given.get('scenario')!r}, {wps(given)} waypoints; "
            f"the log's plan: {flown.get('scenario')!r}, {wps(flown)} waypoints); replay without --plan to use "
            "the plan attached to the log")


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("replay-flight: interrupted", file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not args.log.is_file():
        print(f"replay-flight: {args.log}: no such file", file=sys.stderr)
        return 2
    if args.plan is not None and not args.plan.is_dir():
        print(f"replay-flight: --plan: {args.plan}: no such folder", file=sys.stderr)
        return 2
    if not (math.isfinite(args.reach_tol) and args.reach_tol > 0):
        print(f"replay-flight: --reach-tol must be a finite number > 0, got {args.reach_tol}", file=sys.stderr)
        return 2
    try:
        from mission.telemetry.reader import read_flight_log

        flog = read_flight_log(args.log)
        if args.plan is not None:
            why = plan_mismatch(flog, args.plan)
            if why:
                print(f"replay-flight: --plan {args.plan}: {why}", file=sys.stderr)
                return 2
        report, extra = analyse_flight(flog, plan_dir=args.plan, reach_tol_m=args.reach_tol,
                                       coverage=not args.no_coverage)
        if args.plot is not None:
            plot_flight(extra["tracks"], extra["planned"], args.plot, structure_enu=extra.get("structure_enu"),
                        coverage=extra.get("coverage_plot"))
    except MissionError as e:
        print(error_line(e, args.log, args.plan), file=sys.stderr)
        return 2
    except OSError as e:
        print(f"replay-flight: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug: one line
        logging.getLogger("replay-flight").debug("internal error", exc_info=True)
        print(f"replay-flight: internal error (a bug): {type(e).__name__}: {' '.join(str(e).split())}",
              file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(format_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())

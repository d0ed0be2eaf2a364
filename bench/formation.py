"""Formation benchmark: how closely the four drones fly in step, open-loop vs closed-loop
(the fleet clock, :mod:`mission.flight.fleet_clock`), calm and windy, on the built-in
scenario and the Turtle Tower.

Each case is planned once (``plan-mission``) and flown with ``fly-mission OUT --sim``
(the command an operator runs: the real MAVSDK against the real simulator over UDP
loopback, time-warped), once per mode:

* ``open``: ``--open-loop``, the synchronised speeds of the plan and the watch's holds
  only (a drone two waypoints behind holds the others);
* ``closed``: the fleet clock (speed commands, clock holds at hold-safe waypoints);

each calm and with ``--wind 6@45`` (6 m/s from the north-east, per-vehicle gusts; the
Turtle Tower in wind flies ``scenarios/turtle_tower_windy.yaml``, its sorties budgeted
for that wind, ``vehicle.design_wind_m_s``). The
flight log is replayed (``replay-flight --json``, its ``fleet`` key) for:

* ``skew``: ``max_departure_skew_s``, the largest spread of the drones' departures
  from one viewpoint (from the tracks);
* ``sep``: ``min_separation_m`` over the whole flight, against the plan's required
  separation (``mission.min_separation_m``);
* ``meas``: ``separation_measured_fraction``, the share of the airborne time over which
  separation was measured;
* ``p90``, ``<=1s``: the 90th percentile of the per-viewpoint spreads and the share of
  viewpoints within 1 s (the same departures);
* ``done``: ``yes``, or why the fleet was sent home (e.g. a battery failsafe);
* ``behind``: the watch's "fell behind" warnings (the others held for a laggard);
  the fleet clock's own summary (speed commands, clock holds) is in the ``--json`` rows.

It prints figures side by side, no pass/fail (``--json`` for the rows).

    python bench/formation.py [--cases small_tower,turtle] [--modes open,closed]
                              [--winds calm,6@45] [--speedup 20] [--turtle-speedup 30]
                              [--out /tmp/colony_formation]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import sys
import time
from pathlib import Path

# bench/planner.py (another benchmark) would shadow the planner package: drop this folder
# from the import path.
_here = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _here]

import dataclasses  # noqa: E402

import numpy as np  # noqa: E402

from mission.cli.fly import main as fly_main  # noqa: E402
from mission.cli.plan import main as plan_main  # noqa: E402
from mission.replay.analysis import analyse_flight  # noqa: E402
from mission.replay.formation import last_viewpoints, departures  # noqa: E402
from mission.replay.planned import planned_from_out  # noqa: E402
from mission.replay.tracks import drone_track, unqueued_times  # noqa: E402
from mission.telemetry.reader import read_flight_log  # noqa: E402

log = logging.getLogger("bench.formation")

REPO = _here.parent
CASES = {"small_tower": None, "turtle": REPO / "scenarios" / "turtle_tower.yaml"}
#: the plan flown in wind: its sorties budgeted for the wind (vehicle.design_wind_m_s), as
#: an operator plans a windy day; the built-in scenario's one short sortie fits either way
WINDY_CASES = {"turtle": REPO / "scenarios" / "turtle_tower_windy.yaml"}


def plan(case: str, out_root: Path, *, windy: bool = False) -> Path:
    """Plan ``case`` into ``out_root/case/plan`` (``plan_windy`` from :data:`WINDY_CASES`
    for a windy flight; once: an existing plan is reused)."""
    windy = windy and case in WINDY_CASES
    out = out_root / case / ("plan_windy" if windy else "plan")
    if (out / "missions.json").is_file():
        return out
    scenario = WINDY_CASES[case] if windy else CASES[case]
    argv = ([str(scenario)] if scenario else []) + ["-o", str(out)]
    with contextlib.redirect_stdout(io.StringIO()):
        rc = plan_main(argv)
    if rc != 0:
        raise SystemExit(f"formation bench: plan-mission {' '.join(argv)} exited {rc}")
    return out


def spreads(log_path: Path, out: Path) -> list[float]:
    """The departure spread (s) at every viewpoint every drone left (replay-flight's
    rule, :mod:`mission.replay.formation`), for the distribution behind the maximum."""
    flog = read_flight_log(log_path)
    planned, origin = planned_from_out(out, flog)
    per = {}
    for p in planned:
        tr = drone_track(flog, p.drone_id, origin[:3], launch_up_m=p.launch_enu[2], air_height_m=0.5)
        per[p.drone_id] = departures(dataclasses.replace(tr, t=unqueued_times(tr.t)), p)
    last = last_viewpoints(planned)
    keys = set().union(*(set(v) for v in per.values())) - last
    out_s = []
    for k in sorted(keys):
        vals = [v.get(k) for v in per.values()]
        if all(x is not None for x in vals):
            out_s.append(max(vals) - min(vals))
    return out_s


def fly(out: Path, log_path: Path, *, mode: str, wind: str, speedup: float, base_port: int,
        reuse: bool = False) -> dict:
    """Fly ``out`` once with fly-mission --sim (``reuse``: analyse the log already
    there) and replay it; the row of figures."""
    argv = [str(out), "--sim", "--speedup", f"{speedup:g}", "--no-live", "--log", str(log_path),
            "--base-port", str(base_port)]
    if mode == "open":
        argv.append("--open-loop")
    if wind != "calm":
        argv += ["--wind", wind]
    t0 = time.monotonic()
    if reuse and log_path.is_file():
        rc = 0
    else:
        log_path.unlink(missing_ok=True)
        with contextlib.redirect_stdout(io.StringIO()):
            rc = fly_main(argv)
    wall = time.monotonic() - t0
    row = {"mode": mode, "wind": wind, "speedup": speedup, "exit": rc, "wall_s": round(wall, 1)}
    if not log_path.is_file():
        return row
    rep, _ = analyse_flight(log_path, plan_dir=out, coverage=False)
    fleet = rep.to_dict()["fleet"]
    row.update({k: fleet.get(k) for k in ("max_departure_skew_s", "min_separation_m", "required_separation_m",
                                          "separation_measured_fraction", "viewpoints_measured",
                                          "viewpoints_planned", "airborne_s")})
    sp = spreads(log_path, out)
    row["skew_p50_s"] = round(float(np.percentile(sp, 50)), 2) if sp else None
    row["skew_p90_s"] = round(float(np.percentile(sp, 90)), 2) if sp else None
    row["within_1s"] = round(float(np.mean(np.asarray(sp) <= 1.0)), 3) if sp else None
    row["aborted"] = next((e for e in rep.events if "returning all home" in e), "")
    row["clock"] = [e for e in rep.events if "fleet clock:" in e]
    row["fell_behind"] = sum(1 for e in rep.events if "fell behind" in e)
    return row


def _f(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def table(rows: list[dict]) -> str:
    head = (f"{'case':<12} {'mode':<7} {'wind':<6} {'skew s':>7} {'p90 s':>6} {'<=1s':>5} {'sep m':>6} {'req m':>5} {'meas':>6} "
            f"{'vp':>7} {'air s':>6} {'behind':>6} {'wall s':>6} {'exit':>4} done")
    lines = [head, "-" * len(head)]
    for r in rows:
        vp = f"{r.get('viewpoints_measured', '-')}/{r.get('viewpoints_planned', '-')}"
        lines.append(f"{r['case']:<12} {r['mode']:<7} {r['wind']:<6} {_f(r.get('max_departure_skew_s'), '7.2f')} "
                     f"{_f(r.get('skew_p90_s'), '6.2f')} {_f(r.get('within_1s'), '5.2f')} "
                     f"{_f(r.get('min_separation_m'), '6.2f')} {_f(r.get('required_separation_m'), '5.1f')} "
                     f"{_f(r.get('separation_measured_fraction'), '6.3f')} {vp:>7} "
                     f"{_f(r.get('airborne_s'), '6.0f')} {r.get('fell_behind', '-'):>6} {r['wall_s']:6.1f} {r['exit']:4d} "
                     f"{'yes' if not r.get('aborted') else r['aborted'][:60]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="small_tower,turtle")
    ap.add_argument("--modes", default="open,closed")
    ap.add_argument("--winds", default="calm,6@45")
    ap.add_argument("--speedup", type=float, default=20.0, help="time warp of the built-in scenario")
    ap.add_argument("--turtle-speedup", type=float, default=30.0)
    ap.add_argument("--base-port", type=int, default=15640)
    ap.add_argument("--out", type=Path, default=Path("/tmp/colony_formation"))
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--reuse", action="store_true", help="analyse the flight logs already in --out, fly none")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    rows = []
    for case in args.cases.split(","):
        if case not in CASES:
            ap.error(f"--cases: {case!r} is not one of {', '.join(CASES)}")
        speedup = args.turtle_speedup if case == "turtle" else args.speedup
        for wind in args.winds.split(","):
            out = plan(case, args.out, windy=wind != "calm")
            for mode in args.modes.split(","):
                log_path = args.out / case / f"{mode}_{wind.replace('@', 'from')}.mcap"
                row = {"case": case, **fly(out, log_path, mode=mode, wind=wind, speedup=speedup,
                                           base_port=args.base_port, reuse=args.reuse)}
                rows.append(row)
                print(table([row]).splitlines()[-1], file=sys.stderr, flush=True)
    print(json.dumps(rows, indent=1) if args.json else table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())

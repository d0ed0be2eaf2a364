"""Where the cameras looked: every photo's camera bearing and gimbal pitch against the plan.

Run: ``python bench/aim_heading.py [CASE ...] [--autopilot ardupilot px4] [--aim roi yaw]
[--firmware 4.5 3.5 master] [--speedup 40]``. Cases: ``small`` (the built-in scenario) and
``turtle`` (``scenarios/turtle_tower.yaml``, one solver run); default both.

For each case, autopilot, aim scheme (``vehicle.aim``, ArduPilot only) and simulated
ArduCopter firmware (``sim.VehicleConfig.ardupilot_version``) the case is planned once
(``plan-mission --runs 1``, cached under ``out/bench_aim/``), flown on the built-in
simulator fleet (``fly-mission --sim``'s :class:`mission.flight.simulated.SimulatedFleet`
with :class:`mission.flight.fleet_flight.FleetFlight`, time-warped) and judged from the
simulator's own photo records (``SimVehicle.photos``: the true heading and gimbal angles
at the shutter), matched in order to missions.json's photo waypoints:

- camera bearing error: (vehicle heading + gimbal yaw) - (planned heading + planned
  gimbal yaw), wrapped to [-180, 180);
- gimbal pitch error: true minus planned pitch;
- a *wall* photo is one whose planned gimbal pitch is within 30 deg of the horizon (walls
  are planned at 0; roofs at -90, where the bearing only turns the image).

Printed per run: photos taken / planned, wall photos, wall photos more than 10 deg off
and the largest bearing error, the largest pitch error of any photo, the simulated
flight time (sum of the sorties' planned times) and the wall time of the flight.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from mission.cli.plan import main as plan_main
from mission.flight.fleet_flight import FleetFlight
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.params import FlightParams
from mission.flight.simulated import SimulatedFleet

log = logging.getLogger("bench.aim_heading")

CASES = {"small": None, "turtle": REPO / "scenarios" / "turtle_tower.yaml"}
#: a photo planned within this many degrees of the horizon is a wall photo
WALL_PITCH_DEG = 30.0
#: a wall photo more than this far off in bearing counts as off-aim
OFF_DEG = 10.0


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def scenario_file(case: str, autopilot: str, aim: str | None, folder: Path) -> Path:
    """A scenario YAML for ``case`` with the autopilot (and aim scheme) set, model paths made absolute."""
    src = CASES[case]
    doc = {"name": f"bench_{case}", "model": {"procedural": "small_tower"}} if src is None else \
        yaml.safe_load(src.read_text())
    if src is not None and "path" in doc.get("model", {}):
        doc["model"]["path"] = str((src.parent / doc["model"]["path"]).resolve())
    doc.setdefault("vehicle", {})["autopilot"] = autopilot
    if aim is not None:
        doc["vehicle"]["aim"] = aim
    doc.setdefault("solver", {})["runs"] = 1
    path = folder / f"{case}_{autopilot}_{aim or 'default'}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def plan(case: str, autopilot: str, aim: str | None, root: Path) -> Path:
    out = root / f"{case}_{autopilot}_{aim or 'default'}"
    if (out / "missions.json").is_file():
        return out
    with tempfile.TemporaryDirectory() as tmp:
        rc = plan_main([str(scenario_file(case, autopilot, aim, Path(tmp))), "-o", str(out), "--runs", "1"])
    if rc != 0:
        raise SystemExit(f"plan-mission failed for {case} ({autopilot}, aim {aim}): exit {rc}")
    return out


def photo_errors(doc: dict, photos_per_drone: list) -> dict:
    """Bearing and pitch errors of the simulator's photos against missions.json's photo waypoints."""
    n_planned = n_taken = n_wall = n_off = 0
    max_off = max_pitch = 0.0
    for d, photos in zip(doc["drones"], photos_per_drone):
        planned = [w for s in d["sorties"] for w in s["waypoints"] if w["photo"]]
        n_planned += len(planned)
        n_taken += len(photos)
        for ph, w in zip(photos, planned):
            bearing = _wrap(ph.heading_deg + ph.gimbal_yaw_deg - w["heading_deg"] - w["gimbal_yaw_deg"])
            max_pitch = max(max_pitch, abs(ph.gimbal_pitch_deg - w["gimbal_pitch_deg"]))
            if abs(w["gimbal_pitch_deg"]) <= WALL_PITCH_DEG:
                n_wall += 1
                n_off += abs(bearing) > OFF_DEG
                max_off = max(max_off, abs(bearing))
    return {"planned": n_planned, "taken": n_taken, "wall": n_wall, "off": n_off, "max_off_deg": max_off,
            "max_pitch_err_deg": max_pitch}


def fly(out: Path, *, speedup: float, firmware: str | None, base_port: int,
        extra: dict | None = None) -> tuple[dict, float]:
    mission = load_fleet_mission(out)
    doc = json.loads((out / "missions.json").read_text())
    overrides = dict(extra or {})
    if firmware:
        overrides["ardupilot_version"] = firmware
    t0 = time.monotonic()
    with SimulatedFleet(mission, speedup=speedup, base_port=base_port, seed=0, overrides=overrides or None) as fleet:
        flight = FleetFlight(mission, fleet.urls, params=FlightParams(time_scale=speedup, on_stop="return"),
                             expect_sysids=True, battery_swap=fleet.battery_swap)
        asyncio.run(flight.run())
        photos = [list(v.photos) for v in fleet.vehicles]
    res = photo_errors(doc, photos)
    res["outcome"] = flight.outcome
    res["flight_s"] = max(sum(s["flight_time_s"] for s in d["sorties"]) for d in doc["drones"])
    return res, time.monotonic() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", default=list(CASES), choices=list(CASES))
    ap.add_argument("--autopilot", nargs="+", default=["ardupilot", "px4"], choices=("ardupilot", "px4"))
    ap.add_argument("--aim", nargs="+", default=[None], help="vehicle.aim values to compare (ArduPilot)")
    ap.add_argument("--firmware", nargs="+", default=[None], help="simulated ArduCopter versions")
    ap.add_argument("--speedup", type=float, default=40.0)
    ap.add_argument("--base-port", type=int, default=int(os.environ.get("COLONY_BENCH_PORT", "15600")))
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_aim")
    ap.add_argument("--sim", action="append", default=[], metavar="FIELD=VALUE",
                    help="a sim.VehicleConfig override (repeatable), e.g. fence_alt_max_m=400")
    args = ap.parse_args(argv)
    extra = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.sim)}
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for case in args.cases:
        for autopilot in args.autopilot:
            aims = args.aim if autopilot == "ardupilot" else [None]
            fws = args.firmware if autopilot == "ardupilot" else [None]
            for aim in aims:
                out = plan(case, autopilot, aim, args.out)
                for fw in fws:
                    res, wall = fly(out, speedup=args.speedup, firmware=fw, base_port=args.base_port, extra=extra)
                    rows.append((case, autopilot, aim or "-", fw or "-", res, wall))
                    print(f"{case:7s} {autopilot:9s} aim {aim or '-':4s} fw {fw or '-':6s} {res['outcome']:10s} "
                          f"photos {res['taken']}/{res['planned']}  wall {res['wall']}  off>{OFF_DEG:g} {res['off']} "
                          f"(max {res['max_off_deg']:.2f})  pitch err max {res['max_pitch_err_deg']:.1f}  "
                          f"flight {res['flight_s']:.0f} s  wall {wall:.0f} s", flush=True)
    print("\n| case | autopilot | aim | firmware | photos | wall photos | > 10 deg off (max) | max pitch err | "
          "planned flight s | wall s |\n|---|---|---|---|---|---|---|---|---|---|")
    for case, ap_, aim, fw, r, wall in rows:
        print(f"| {case} | {ap_} | {aim} | {fw} | {r['taken']}/{r['planned']} | {r['wall']} | "
              f"{r['off']} ({r['max_off_deg']:.2f}) | {r['max_pitch_err_deg']:.1f} | {r['flight_s']:.0f} | {wall:.0f} |")
    return 0 if all(math.isfinite(r["max_off_deg"]) for *_, r, _w in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

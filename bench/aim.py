"""Aim benchmark: where every camera looked, flown on simulated fleets of both autopilots.

Cases: the built-in scenario (``small_tower``), the Turtle Tower
(``scenarios/turtle_tower.yaml``, all three sorties at ``--turtle-speedup``) and shapes
generated here, small or curved next to the paper's 48 m x 34 m formation footprint,
written to ``OUT/models/*.ply`` and planned from scenario files pointing at them: a
10 m column (40 m high), a dome (30 m across, 15 m high) and a pitched-roof house
(12 m x 8 m, walls 6 m, ridge 10 m). Each case is planned (``plan-mission``, one
solver run) and flown on four time-warped simulated vehicles (real MAVSDK, the real
simulator), ArduCopter and PX4, logged to MCAP and replayed.

Per case, from the simulator's own photo records (the truth):

* ``photos``: photos taken;
* ``off-aim``: photos whose camera bearing (vehicle heading + gimbal yaw) is more than
  10 deg off the plan's (missions.json: the k-th photo against the k-th photo waypoint),
  of the photos not looking straight down (planned pitch above -85 deg, where a bearing
  is defined);
* ``axis hit``: photos whose optical axis meets the structure within 2 d, and the
  incidence there (median and 90th percentile, 0 = head-on);

and from the flight log (``replay-flight``'s flown coverage: every photo's camera cast
into the model by the plan's coverage rule) next to the plan's estimate (report.json):
``coverage planned`` / ``flown``.

Aim: the paper's parallel cameras vs each camera aimed at its own patch. The switch is
the scenario section ``aim:`` with ``mode: parallel | per_drone`` (issue 13 part B);
the bench flies both when the scenario knows that section, else the plan as it is (the
paper's parallel cameras) and says so.

It prints figures, no pass/fail.

    python bench/aim.py [--cases small_tower,column,dome,house,turtle] [--autopilots ardupilot,px4]
                        [--speedup 20] [--turtle-speedup 40] [--out /tmp/colony_aim]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import json
import logging
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

# bench/planner.py (another benchmark) would shadow the planner package: drop this folder
# from the import path.
_here = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _here]

import numpy as np  # noqa: E402
import trimesh  # noqa: E402
import yaml  # noqa: E402

from mission.cli.plan import main as plan_main  # noqa: E402
from mission.config import scenario as scenario_config  # noqa: E402
from mission.flight.fleet_flight import FleetFlight  # noqa: E402
from mission.flight.fleet_mission import load_fleet_mission  # noqa: E402
from mission.flight.params import FlightParams  # noqa: E402
from mission.flight.simulated import SimulatedFleet  # noqa: E402
from mission.paths.geodetic import GeoOrigin, enu_to_model, geodetic_to_model  # noqa: E402
from mission.replay.analysis import analyse_flight  # noqa: E402
from mission.telemetry.attitude import camera_axes_enu, wrap180  # noqa: E402
from planner.camera_view import axis_hits  # noqa: E402
from planner.raycast import ray_index  # noqa: E402

REPO = _here.parent
log = logging.getLogger("bench.aim")
CASES = ("small_tower", "column", "dome", "house", "turtle")
AUTOPILOTS = ("ardupilot", "px4")
#: A photo's bearing this far off the plan's is off-aim.
OFF_AIM_DEG = 10.0
#: Photos looking at least this steeply down have no bearing (not counted off-aim).
STEEP_DEG = 85.0
#: The optical axis meets the structure within this many d.
AXIS_RANGE_FACTOR = 2.0
#: The scenario section and field of part B's aim switch, and its two values.
AIM_SECTION, AIM_FIELD, AIM_VALUES = "aim", "mode", ("parallel", "per_drone")


# --------------------------------------------------------------------------- shapes
def _revolve(profile: list[tuple[float, float]], sections: int = 48) -> trimesh.Trimesh:
    """A solid of revolution about z of a (radius, z) profile from the axis to the axis."""
    mesh = trimesh.creation.revolve(np.asarray(profile, float), sections=sections)
    mesh.fix_normals()
    return mesh


def column_mesh() -> trimesh.Trimesh:
    """A 10 m wide, 40 m high column (a cylinder of 48 sides)."""
    return _revolve([(0.0, 0.0), (5.0, 0.0), (5.0, 40.0), (0.0, 40.0)])


def dome_mesh() -> trimesh.Trimesh:
    """A hemispherical dome 30 m across on the ground."""
    arc = [(15.0 * math.cos(a), 15.0 * math.sin(a)) for a in np.linspace(0.0, math.pi / 2, 13)]
    return _revolve([(0.0, 0.0)] + arc[:-1] + [(0.0, 15.0)])


def house_mesh() -> trimesh.Trimesh:
    """A 12 m x 8 m house, walls 6 m, a gable roof with its ridge at 10 m along x."""
    gable = [(-4.0, 0.0), (4.0, 0.0), (4.0, 6.0), (0.0, 10.0), (-4.0, 6.0)]  # (y, z)
    verts = [(x, y, z) for x in (-6.0, 6.0) for y, z in gable]
    faces = [(0, 2, 1), (0, 3, 2), (0, 4, 3), (5, 6, 7), (5, 7, 8), (5, 8, 9)]  # the two gables
    for i in range(5):  # walls and roof: quads between the gables
        j = (i + 1) % 5
        faces += [(i, j, 5 + j), (i, 5 + j, 5 + i)]
    mesh = trimesh.Trimesh(np.array(verts), np.array(faces), process=True)
    mesh.fix_normals()
    return mesh


SHAPES = {"column": column_mesh, "dome": dome_mesh, "house": house_mesh}


# --------------------------------------------------------------------------- cases
def aim_switch() -> bool:
    """Whether scenarios know part B's aim switch (``aim: mode: parallel | per_drone``)."""
    cls = scenario_config.SECTIONS.get(AIM_SECTION)
    return cls is not None and AIM_FIELD in getattr(cls, "__dataclass_fields__", {})


def scenario_doc(case: str, autopilot: str, aim: str | None, models: Path) -> dict:
    """The scenario of ``case`` flown by ``autopilot`` with ``aim`` (None: as planned)."""
    if case == "small_tower":
        doc: dict = {"name": "small_tower", "model": {"procedural": "small_tower"}}
    elif case == "turtle":
        doc = yaml.safe_load((REPO / "scenarios" / "turtle_tower.yaml").read_text())
        doc["model"]["path"] = str((REPO / "scenarios" / doc["model"]["path"]).resolve())
    else:
        path = models / f"{case}.ply"
        if not path.is_file():
            SHAPES[case]().export(path)
        doc = {"name": case, "model": {"path": str(path)}}
    doc["name"] = f"{doc['name']}_{autopilot}" + (f"_{aim}" if aim else "")
    doc.setdefault("vehicle", {})["autopilot"] = autopilot
    doc.setdefault("solver", {})["runs"] = 1
    if aim is not None:
        doc[AIM_SECTION] = {AIM_FIELD: aim}
    return doc


def plan(doc: dict, folder: Path) -> Path:
    """Plan ``doc`` into ``folder/out`` (plan-mission, its output kept in plan.txt)."""
    folder.mkdir(parents=True, exist_ok=True)
    scenario = folder / "scenario.yaml"
    scenario.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = folder / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        rc = plan_main([str(scenario), "-o", str(out)])
    (folder / "plan.txt").write_text(buf.getvalue())
    if rc != 0:
        raise RuntimeError(f"plan-mission failed ({rc}): {buf.getvalue().strip().splitlines()[-1:]}")
    return out


def fence_overrides(out: Path) -> dict:
    """A simulated fence that lets the plan fly (the simulator's default is 120 m high,
    500 m around home; ``fly-mission --sim`` sets it from the plan once issue 13 part A
    lands)."""
    mj = json.loads((out / "missions.json").read_text())
    high = mj["checks"]["altitude"]["highest_rel_alt_m"]
    far = max(math.hypot(w["x"] - d["launch"]["x"], w["y"] - d["launch"]["y"])
              for d in mj["drones"] for s in d["sorties"] for w in s["waypoints"])
    return {"fence_alt_max_m": max(120.0, high + 30.0), "fence_radius_m": max(500.0, far + 100.0)}


@dataclass
class Flight:
    log_path: Path
    photos: list  # per drone, the simulator's Photo records
    outcome: str
    wall_s: float


def fly(out: Path, speedup: float, base_port: int) -> Flight:
    mission = load_fleet_mission(out)
    log_path = out.parent / "flight.mcap"
    t0 = time.monotonic()
    with SimulatedFleet(mission, speedup=speedup, base_port=base_port, seed=0,
                        overrides=fence_overrides(out)) as fleet:
        flight = FleetFlight(mission, fleet.urls,
                             params=FlightParams(time_scale=speedup, sortie_timeout_s=1800, land_timeout_s=120),
                             log_path=log_path, expect_sysids=True, battery_swap=fleet.battery_swap)
        asyncio.run(flight.run())
        photos = [list(v.photos) for v in fleet.vehicles]
    return Flight(log_path, photos, flight.outcome, time.monotonic() - t0)


# --------------------------------------------------------------------------- figures
def measure(out: Path, flight: Flight) -> dict:
    """The figures of one flown case (see the module docstring)."""
    mj = json.loads((out / "missions.json").read_text())
    report = json.loads((out / "report.json").read_text())
    o = mj["origin"]
    origin = GeoOrigin(lat_deg=o["lat_deg"], lon_deg=o["lon_deg"], alt_amsl_m=o["alt_amsl_m"],
                       heading_deg=o.get("heading_deg", 0.0))
    d = float(report["formation"].get("camera", {}).get("distance_m", 20.0))
    off, bearing_photos, pos, qs = 0, 0, [], []
    for dr, photos in zip(mj["drones"], flight.photos):
        planned = [w for s in dr["sorties"] for w in s["waypoints"] if w["photo"]]
        for ph, w in zip(photos, planned):
            if w["gimbal_pitch_deg"] > -STEEP_DEG:
                bearing_photos += 1
                off += abs(float(wrap180(ph.bearing_deg - (w["heading_deg"] + w["gimbal_yaw_deg"])))) > OFF_AIM_DEG
        for ph in photos:
            pos.append(geodetic_to_model(ph.lat, ph.lon, ph.alt, origin))
            qs.append(ph.camera_q_wxyz)
    mesh = trimesh.load(out / "model.ply", process=False)
    index, _ = ray_index(mesh, 200_000)
    fwd = enu_to_model(camera_axes_enu(np.array(qs, float))[0], origin) if qs else np.zeros((0, 3))
    hit, _, inc = axis_hits(np.array(pos).reshape(-1, 3), fwd, index, max_range_m=AXIS_RANGE_FACTOR * d)
    rep, _ = analyse_flight(flight.log_path, plan_dir=out)
    cov = rep.coverage or {}
    return {
        "photos": len(pos), "photos_planned": sum(1 for dr in mj["drones"] for s in dr["sorties"]
                                                  for w in s["waypoints"] if w["photo"]),
        "off_aim": off, "bearing_photos": bearing_photos,
        "axis_hit": float(hit.mean()) if len(hit) else math.nan,
        "inc_median": float(np.median(inc[hit])) if hit.any() else math.nan,
        "inc_p90": float(np.percentile(inc[hit], 90)) if hit.any() else math.nan,
        "planned": (report.get("coverage") or {}).get("overall"),
        "flown": (cov.get("flown") or {}).get("overall"),
        "outcome": flight.outcome, "wall_s": flight.wall_s,
    }


def _pct(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def row(case: str, autopilot: str, aim: str, f: dict) -> str:
    return (f"{case:12s} {autopilot:9s} {aim:9s} {f['photos']:>4d}/{f['photos_planned']:<4d} "
            f"{f['off_aim']:>4d}/{f['bearing_photos']:<4d} {_pct(f['axis_hit']):>6s} "
            f"{f['inc_median']:>6.1f} {f['inc_p90']:>6.1f} {_pct(f['planned']):>7s} {_pct(f['flown']):>6s} "
            f"{f['outcome']:>9s} {f['wall_s']:>6.0f}")


HEADER = (f"{'case':12s} {'autopilot':9s} {'aim':9s} {'photos':>9s} {'off-aim':>9s} {'axis %':>6s} "
          f"{'inc50':>6s} {'inc90':>6s} {'cov pl%':>7s} {'flown%':>6s} {'outcome':>9s} {'wall s':>6s}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--autopilots", default=",".join(AUTOPILOTS))
    ap.add_argument("--speedup", type=float, default=20.0, help="time warp of the small cases")
    ap.add_argument("--turtle-speedup", type=float, default=40.0, help="time warp of the Turtle Tower")
    ap.add_argument("--base-port", type=int, default=26540)
    ap.add_argument("--out", type=Path, default=Path("/tmp/colony_aim"))
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not args.verbose:  # the plans' check warnings and the fleet's holds: in plan.txt / -v
        logging.getLogger("mission").setLevel(logging.ERROR)
    cases = [c for c in args.cases.split(",") if c]
    bad = sorted(set(cases) - set(CASES))
    if bad:
        ap.error(f"--cases: unknown {', '.join(bad)} (known: {', '.join(CASES)})")
    aims = list(AIM_VALUES) if aim_switch() else [None]
    if aims == [None]:
        print(f"note: scenarios have no '{AIM_SECTION}: {AIM_FIELD}:' switch yet (issue 13 part B): "
              "only the plan's own aim is flown (the paper's parallel cameras)")
    models = args.out / "models"
    models.mkdir(parents=True, exist_ok=True)
    print(HEADER, flush=True)
    for case in cases:
        for autopilot in args.autopilots.split(","):
            for aim in aims:
                folder = args.out / case / autopilot / (aim or "as_planned")
                try:
                    out = plan(scenario_doc(case, autopilot, aim, models), folder)
                    speed = args.turtle_speedup if case == "turtle" else args.speedup
                    figures = measure(out, fly(out, speed, args.base_port))
                except Exception as e:  # noqa: BLE001 - a failing case must not hide the others
                    print(f"{case:12s} {autopilot:9s} {aim or 'parallel':9s} failed: {type(e).__name__}: {e}",
                          flush=True)
                    continue
                print(row(case, autopilot, aim or "parallel", figures), flush=True)
    print(f"(off-aim: camera bearing > {OFF_AIM_DEG:g} deg from the plan's, of the photos not looking straight down; "
          f"axis %: optical axes meeting the structure within {AXIS_RANGE_FACTOR:g} d; inc50 / inc90: median / 90th "
          "percentile incidence at the hit, deg; cov pl% / flown%: the plan's coverage estimate and replay-flight's "
          "flown coverage, overall; all but the coverage from the simulator's photo records)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Per-drone aim vs the paper's parallel cameras: planned, and flown on simulated PX4 vehicles.

Run: ``python bench/aim_figures.py [--cases builtin,turtle,column,dome,house] [--fly]
[--speedup 20] [--runs 1] [--slide F]`` (``--slide``: the per-drone plans' ``aim.slide_factor``).

Per case and aim (``parallel``, the paper's; ``per_drone``, the default; the generated
shapes also with ``formation.spacing: auto``) it plans the scenario with ``plan-mission``
(the built-in scenario, ``scenarios/turtle_tower.yaml``, and three generated shapes
written as STL files: a 10 m column 30 m tall, a dome of radius 15 m, a 20 m x 30 m
house with a 20 deg pitched roof; vehicle PX4, whose heading at every waypoint is the
plan's, so that the figures are those of the aim alone) and prints:

* from the plan (report.json ``aim``, ``coverage``): the cameras, the photos planned,
  the fraction of the photos whose optical axis meets the structure within 2 d, the
  median and 90th-percentile incidence at the axis hit, the coverage estimate;
* with ``--fly``: the missions flown on four simulated PX4 vehicles (the real MAVSDK
  against the simulator, time-warped) and the **simulator's own photo records**
  (``SimVehicle.photos``: where each photo was taken, the vehicle heading, the gimbal
  pitch and yaw): photos taken, the same axis figures cast from the recorded pose into
  the model (``model.ply``, the planner's ray caster), and the coverage of the recorded
  cameras (:func:`planner.coverage.camera_coverage`, the estimator's counting, same
  sample count) next to the plan's estimate; and from the flight log
  (:func:`mission.replay.analysis.analyse_flight`) the smallest separation between two
  drones in the air and the smallest clearance to the structure flown (the per-drone
  aim's moved cameras must keep both).

Nothing is hard-coded: every figure is measured in the run that prints it.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import json
import logging
import math
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import trimesh  # noqa: E402
import yaml  # noqa: E402

from mission.cli.plan import main as plan_main  # noqa: E402
from mission.config.origin import GeoOrigin  # noqa: E402
from mission.paths.geodetic import bearing_deg_to_model_yaw, geodetic_to_model  # noqa: E402
from mission.paths.gimbal import camera_axis  # noqa: E402
from planner.coverage import CoverageParams, camera_coverage  # noqa: E402
from planner.footprint import axis_hits, triangle_normals  # noqa: E402
from planner.formation import Camera, body_frames  # noqa: E402
from planner.raycast import SegmentIndex  # noqa: E402

log = logging.getLogger("bench.aim_figures")
CASES = ("builtin", "turtle", "column", "dome", "house")
SHAPES = ("column", "dome", "house")


def revolve(profile_rz: np.ndarray, sections: int = 48) -> trimesh.Trimesh:
    """A closed solid of revolution about z from (r, z) rows, bottom rim to the top (r = 0)."""
    prof = np.asarray(profile_rz, dtype=float)
    a = np.linspace(0.0, 2.0 * math.pi, sections, endpoint=False)
    rings = [np.column_stack([r * np.cos(a), r * np.sin(a), np.full(sections, z)]) for r, z in prof[:-1]]
    verts = np.vstack(rings + [[[0.0, 0.0, prof[-1, 1]]], [[0.0, 0.0, prof[0, 1]]]])
    top, bottom, m = len(verts) - 2, len(verts) - 1, len(rings)
    faces = []
    for i in range(m - 1):
        for j in range(sections):
            a0, a1 = i * sections + j, i * sections + (j + 1) % sections
            faces += [[a0, a1, a1 + sections], [a0, a1 + sections, a0 + sections]]
    for j in range(sections):
        faces += [[(m - 1) * sections + j, (m - 1) * sections + (j + 1) % sections, top],
                  [bottom, (j + 1) % sections, j]]
    mesh = trimesh.Trimesh(verts, np.array(faces))
    mesh.fix_normals()
    return mesh


def shape(name: str) -> trimesh.Trimesh:
    """The generated structures (metres, z up, on z = 0)."""
    if name == "column":
        return trimesh.creation.cylinder(radius=5.0, height=30.0, sections=64).apply_translation([0, 0, 15.0])
    if name == "dome":
        t = np.radians(np.linspace(0.0, 90.0, 19))
        return revolve(np.column_stack([15.0 * np.cos(t), 15.0 * np.sin(t)]))
    if name == "house":
        w, eave = 10.0, 8.0
        ridge = eave + w * math.tan(math.radians(20.0))
        sec = np.array([[-w, 0.0], [w, 0.0], [w, eave], [0.0, ridge], [-w, eave]])
        v = np.vstack([np.column_stack([sec[:, 0], np.full(5, y), sec[:, 1]]) for y in (-15.0, 15.0)])
        f = [[0, 1, 2], [0, 2, 4], [4, 2, 3], [5, 7, 6], [5, 9, 7], [9, 8, 7]]
        f += [q for i in range(5) for q in ([i, i + 5, (i + 1) % 5 + 5], [i, (i + 1) % 5 + 5, (i + 1) % 5])]
        mesh = trimesh.Trimesh(v, np.array(f))
        mesh.fix_normals()
        return mesh
    raise ValueError(name)


def scenario(case: str, aim: str, spacing: str, work: Path, runs: int, slide: float | None = None) -> Path:
    """A scenario file for ``case`` with the aim and spacing asked for (vehicle PX4)."""
    if case == "builtin":
        data = {"name": "small_tower", "model": {"procedural": "small_tower"}}
    elif case == "turtle":
        src = REPO / "scenarios" / "turtle_tower.yaml"
        data = yaml.safe_load(src.read_text())
        data["model"]["path"] = str((src.parent / data["model"]["path"]).resolve())
    else:
        stl = work / f"{case}.stl"
        if not stl.exists():
            shape(case).export(stl)
        # transit above the low shapes: the formation's take-off route around a low
        # structure can run the lower drones into the ground (left for the transit's owner)
        data = {"name": case, "model": {"path": str(stl)}, "mission": {"transit_alt_m": 25.0}}
    data.setdefault("solver", {})["runs"] = runs
    data.setdefault("vehicle", {})["autopilot"] = "px4"
    data.setdefault("formation", {})["spacing"] = spacing
    data["aim"] = {"mode": aim}
    if slide is not None and aim == "per_drone":
        data["aim"]["slide_factor"] = slide
    path = work / f"{case}_{aim}_{spacing}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _free_base_port(n: int = 4) -> int:
    for base in range(24000, 60000, 10):
        ok = True
        for p in range(base, base + n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                s.bind(("0.0.0.0", p))
            except OSError:
                ok = False
            finally:
                s.close()
        if ok:
            return base
    raise RuntimeError("no free UDP ports")


def fly(out: Path, speedup: float) -> tuple[list, str, float]:
    """Fly ``out`` on simulated PX4 vehicles; the photo records per drone, the outcome, wall s."""
    from mission.flight.fleet_flight import FleetFlight
    from mission.flight.fleet_mission import load_fleet_mission
    from mission.flight.params import FlightParams
    from mission.flight.simulated import SimulatedFleet

    mission = load_fleet_mission(out)
    t0 = time.monotonic()
    # the simulator's 120 m fence would refuse the Turtle Tower (231 m): the flight is
    # about the aim, the fence pre-flight is another part of issue 13
    with SimulatedFleet(mission, speedup=speedup, base_port=_free_base_port(), seed=0,
                        overrides={"fence_enabled": False}) as fleet:
        flight = FleetFlight(mission, fleet.urls, params=FlightParams(time_scale=speedup, sortie_timeout_s=1200,
                                                                      land_timeout_s=120),
                             log_path=out / "flight.mcap", expect_sysids=True, battery_swap=fleet.battery_swap)
        asyncio.run(flight.run())
        photos = [list(v.photos) for v in fleet.vehicles]
    return photos, flight.outcome, time.monotonic() - t0


def flown_figures(out: Path, photos: list, report: dict) -> dict:
    """The axis figures and coverage of the photos the simulator recorded."""
    mj = json.loads((out / "missions.json").read_text())
    o = mj["origin"]
    origin = GeoOrigin(lat_deg=o["lat_deg"], lon_deg=o["lon_deg"], alt_amsl_m=o["alt_amsl_m"],
                       heading_deg=o["heading_deg"])
    ph = [p for drone in photos for p in drone]
    if not ph:
        return {"photos": 0}
    pos = geodetic_to_model(np.array([p.lat for p in ph]), np.array([p.lon for p in ph]),
                            np.array([p.alt for p in ph]), origin)
    # the camera's compass bearing is the vehicle heading plus the gimbal yaw (clockwise)
    yaw = bearing_deg_to_model_yaw(np.array([p.heading_deg + p.gimbal_yaw_deg for p in ph]), origin)
    pitch = np.array([p.gimbal_pitch_deg for p in ph])
    axes = camera_axis(yaw, pitch)
    mesh = trimesh.load(out / "model.ply", process=False)
    index = SegmentIndex(mesh.triangles)
    sc = yaml.safe_load((out / "scenario_used.yaml").read_text()) if (out / "scenario_used.yaml").exists() else {}
    cam = Camera(**(sc.get("camera") or {}))
    hit, inc, _ = axis_hits(index, triangle_normals(index), pos, axes, range_m=2.0 * cam.distance_m)
    samples = int(report["coverage"]["samples"]) if report.get("coverage") else 30000
    cov = camera_coverage(mesh, pos, body_frames(yaw, pitch), cam,
                          CoverageParams(samples=max(100, samples)), rng=np.random.default_rng(0), index=index)
    inc_hit = inc[hit]
    sep = clear = None
    if (out / "flight.mcap").exists():
        # the fleet's smallest separation in the air and clearance to the structure, from the log
        from mission.replay.analysis import analyse_flight

        rep, _ = analyse_flight(out / "flight.mcap", plan_dir=out, coverage=False)
        sep, clear = rep.min_separation_m, rep.min_clearance_m
    return {
        "min_separation_m": sep,
        "min_clearance_m": clear,
        "photos": len(ph),
        "axis_on_structure": float(hit.mean()),
        "incidence_median_deg": float(np.median(inc_hit)) if len(inc_hit) else None,
        "incidence_p90_deg": float(np.percentile(inc_hit, 90)) if len(inc_hit) else None,
        "coverage": cov["overall"],
    }


def _f(x, fmt="{:.1f}", scale=1.0) -> str:
    return "n/a" if x is None else fmt.format(scale * x)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ", ".join(CASES))
    ap.add_argument("--fly", action="store_true", help="also fly every plan on simulated PX4 vehicles")
    ap.add_argument("--speedup", type=float, default=20.0)
    ap.add_argument("--runs", type=int, default=1, help="solver runs per plan")
    ap.add_argument("--work", help="keep the plans here (default: a temporary folder)")
    ap.add_argument("--slide", type=float, help="aim.slide_factor of the per-drone plans (default: the scenario's)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    cases = [c for c in args.cases.split(",") if c]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.work or tmp)
        work.mkdir(parents=True, exist_ok=True)
        for case in cases:
            variants = [("parallel", "paper"), ("per_drone", "paper")]
            if case in SHAPES:
                variants.append(("per_drone", "auto"))
            for aim, spacing in variants:
                scen = scenario(case, aim, spacing, work, args.runs, args.slide)
                out = work / scen.stem
                t = time.perf_counter()
                with contextlib.redirect_stdout(io.StringIO()):
                    rc = plan_main([str(scen), "-o", str(out)])
                if rc != 0:
                    print(f"{case} {aim} {spacing}: plan-mission failed", file=sys.stderr)
                    continue
                plan_s = time.perf_counter() - t
                (out / "scenario_used.yaml").write_text(scen.read_text())
                report = json.loads((out / "report.json").read_text())
                row = {"case": case, "aim": aim, "spacing": spacing, "plan_s": plan_s, "plan": report["aim"],
                       "coverage": report["coverage"]["overall"], "viewpoints": report["viewpoints"]["count"]}
                if args.fly:
                    photos, outcome, wall = fly(out, args.speedup)
                    row["flight"] = {"outcome": outcome, "wall_s": wall, **flown_figures(out, photos, report)}
                rows.append(row)
                print(json.dumps(row), file=sys.stderr)
    head = (f"{'case':<8} {'aim':<10} {'spacing':<7} {'vps':>4} {'photos':>11} {'axis hit':>8} {'med inc':>7} "
            f"{'p90 inc':>7} {'cover':>6}")
    if args.fly:
        head += f" | {'flown':>5} {'axis hit':>8} {'med inc':>7} {'p90 inc':>7} {'cover':>6} {'sep m':>5} {'clr m':>5}"
    print(head)
    for r in rows:
        p = r["plan"]
        line = (f"{r['case']:<8} {r['aim']:<10} {r['spacing']:<7} {r['viewpoints']:>4} "
                f"{p['photos']:>5}/{p['cameras']:<5} {_f(p['photos_axis_on_structure'], '{:.0f}%', 100):>8} "
                f"{_f(p['photos_incidence_median_deg']):>7} {_f(p['photos_incidence_p90_deg']):>7} "
                f"{_f(r['coverage'], '{:.1f}%', 100):>6}")
        if "flight" in r:
            f = r["flight"]
            line += (f" | {f['photos']:>5} {_f(f.get('axis_on_structure'), '{:.0f}%', 100):>8} "
                     f"{_f(f.get('incidence_median_deg')):>7} {_f(f.get('incidence_p90_deg')):>7} "
                     f"{_f(f.get('coverage'), '{:.1f}%', 100):>6} {_f(f.get('min_separation_m')):>5} "
                     f"{_f(f.get('min_clearance_m')):>5}")
            if f["outcome"] != "completed":
                line += f"  ({f['outcome']})"
        print(line)
    print("(plan: the planner's estimate with occlusion; flown: cast from the simulator's photo records; "
          "axis hit: the optical axis meets the structure within 2 d; incidence at that hit)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

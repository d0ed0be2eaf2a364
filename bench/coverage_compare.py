"""Coverage of the exposed surface: the paper's viewpoints, the default's, the authors' own.

Run: ``python bench/coverage_compare.py [SCENARIO] [--plan OUT] [--samples N] [--seed S]``
(default scenario ``scenarios/turtle_tower.yaml``).

Every set is scored by the same estimator, :func:`planner.coverage.exposed_coverage`,
on the same surface samples: the formation's four cameras at each viewpoint (the
mission's tilted frames), a sample seen when inside a camera's alpha x beta, within
1.5 d, facing it and unoccluded; the fractions are of the *exposed* surface (a free
line of sight of length d leaves it), for walls, tilted faces, upward faces and faces
looking down, plus the fraction of the *reachable* surface (where a viewpoint at d with
the viewpoints' clearance fits) and what is left unseen and why.

Sets:

* ``paper``: ``viewpoints.mode: paper`` (the paper's slices as written);
* ``default``: the scenario's viewpoints (``mode: full``: slices, roofs, tilted faces,
  the coverage top-up); with ``--plan OUT``, also the viewpoints an exported plan flies
  (``OUT/leader_path.csv``, after the export dropped the ones it could not fly safely);
* ``authors`` (the Turtle Tower only, if ``../shared/models`` has it): the authors' 116
  viewpoints (``turtle_tower_authors_viewpoints.mat``, key ``X``, in their frame: the
  offset to ours, (-75, -75, -90) m, is the one that puts most of them exactly 20 m
  horizontally from the section at their height), each looking horizontally at the
  nearest point of that section (they were made as horizontal offsets of it).

Nothing is hard-coded: the figures are computed in this run.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SHARED = Path(os.environ.get("COLONY_SHARED", REPO.parent / "shared"))
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from mission.config.scenario import load_scenario  # noqa: E402
from planner.coverage import exposed_coverage, exposure_samples  # noqa: E402
from planner.formation import make_formation  # noqa: E402
from planner.model_io import load_model  # noqa: E402
from planner.raycast import ray_index  # noqa: E402
from planner.slicing import section_segments  # noqa: E402
from planner.viewpoints import generate_viewpoints, viewpoint_occupancy  # noqa: E402

#: The authors' frame to ours (m), see the module docstring.
AUTHORS_OFFSET_M = np.array([-75.0, -75.0, -90.0])


def authors_set(mesh) -> tuple[np.ndarray, np.ndarray] | None:
    """The authors' viewpoints in our frame and their horizontal looks, or None."""
    f = SHARED / "models" / "turtle_tower_authors_viewpoints.mat"
    if not f.is_file():
        return None
    import scipy.io

    pts = np.asarray(scipy.io.loadmat(str(f))["X"], dtype=np.float64) + AUTHORS_OFFSET_M
    looks = []
    for p in pts:
        seg, _ = section_segments(mesh.vertices, mesh.faces, max(float(p[2]), 0.05))
        a, b = seg[:, 0, :2], seg[:, 1, :2]
        ab = b - a
        t = np.clip(((p[:2] - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-12), 0.0, 1.0)
        c = a + t[:, None] * ab
        v = c[int(np.argmin(np.linalg.norm(c - p[:2], axis=1)))] - p[:2]
        looks.append([v[0], v[1], 0.0])
    look = np.asarray(looks)
    return pts, look / np.linalg.norm(look, axis=1, keepdims=True)


def plan_set(out: Path) -> tuple[np.ndarray, np.ndarray]:
    """The viewpoints of an exported plan (``leader_path.csv``: x, y, z, lx, ly, lz)."""
    with open(out / "leader_path.csv", newline="") as fh:
        rows = np.array([[float(x) for x in r] for r in list(csv.reader(fh))[1:]])
    return rows[:, :3], rows[:, 3:6]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(REPO / "scenarios" / "turtle_tower.yaml"))
    ap.add_argument("--plan", type=Path, help="an exported plan's folder (its leader_path.csv)")
    ap.add_argument("--samples", type=int, help="surface samples (default: the scenario's coverage.samples)")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    scen = load_scenario(args.scenario)
    mesh = load_model(scen.model)
    formation = make_formation(scen.camera, scen.formation)
    cov = scen.coverage if args.samples is None else dataclasses.replace(scen.coverage, samples=args.samples)
    index, tol = ray_index(mesh, cov.proxy_max_faces)
    occ = viewpoint_occupancy(mesh, formation, scen.viewpoints)
    t = time.perf_counter()
    samples = exposure_samples(mesh, cov.samples, np.random.default_rng(args.seed), distance_m=formation.distance_m,
                               index=index, inside=occ, clearance_frac=scen.viewpoints.clearance_frac)
    print(f"{scen.name}: {len(samples.points)} samples, classes in {time.perf_counter() - t:.1f} s")
    sets: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for mode in ("paper", "full"):
        vp = generate_viewpoints(mesh, formation, dataclasses.replace(scen.viewpoints, mode=mode),
                                 rng=np.random.default_rng(0), index=index, occupancy=occ, coverage=cov,
                                 tolerance_m=tol)
        sets["paper" if mode == "paper" else "default"] = (vp.positions_m, vp.look)
    if args.plan is not None:
        sets["default, exported"] = plan_set(args.plan)
    if scen.name.startswith("turtle_tower"):
        a = authors_set(mesh)
        if a is not None:
            sets["authors"] = a

    def pct(x):
        return "  n/a" if x is None else f"{100 * x:5.1f}"

    head = (f"{'set':<18} {'vps':>4} {'overall':>7} {'walls':>6} {'tilted':>6} {'upward':>6} {'down':>6} "
            f"{'reach.':>6}   unseen: occluded / facing down / too narrow / not covered (% of surface)")
    print(head)
    for name, (p, lk) in sets.items():
        c = exposed_coverage(mesh, p, lk, formation, cov, index=index, tolerance_m=tol, samples=samples)
        u = c["unseen"]
        print(f"{name:<18} {len(p):>4} {pct(c['overall']):>7} {pct(c['walls']):>6} {pct(c['tilted']):>6} "
              f"{pct(c['upward']):>6} {pct(c['downward']):>6} {pct(c['of_reachable']):>6}   "
              f"{pct(u['occluded'])} / {pct(u['facing_down'])} / {pct(u['too_narrow'])} / {pct(u['not_covered'])}")
    c0 = samples.classes
    print(f"(exposed: {100 * c0['exposed'][c0['valid']].mean():.1f} % of the surface, reachable by a viewpoint at d: "
          f"{100 * c0['reachable'][c0['valid']].mean():.1f} %; overall, walls ... are % of the exposed surface seen, "
          "reach. the % of the reachable surface seen)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

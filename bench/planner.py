"""Path-solver benchmark: aco vs aco-paper vs BAF vs a best-known path from LKH (elkai).

Run: ``python bench/planner.py [--repeats 3] [--quick]`` (needs the ``bench`` extra: elkai).

Cases: the authors' own 116 Turtle Tower viewpoints (``../shared/models``), the Turtle
Tower and twin tower viewpoints of our generator, random uniform instances of 1,000 and
2,000 points in a 500 x 500 x 300 m box, and the twin tower with a launch point
(``endpoints: home``). For each case it prints the viewpoint count, the solver, J
(eq. 7; J with the home legs for the home case), J / best-known, the median wall time,
and the ratios of J and time to ``aco-paper`` measured in the same run.

The best-known value is LKH's (elkai) on the same cost matrix (free ends: a dummy node at
cost 0 from every viewpoint; home: the home point as a node), rounded to millimetres of
cost for LKH's integer weights and re-scored with the exact J. Nothing is hard-coded.

``aco`` runs with its defaults: no clock, it stops on stagnation or on its work budget
(deterministic; the note column gives the iterations and stop reasons).

``aco-paper`` (100 ants) runs its 500 iterations only where that is feasible in the
benchmark's time; on larger cases its iteration count is reduced (shown in the table).
Peak memory of ``aco`` on 2,000 points is measured in a fresh subprocess (VmHWM).
"""

from __future__ import annotations

import argparse
import logging
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SHARED = Path(os.environ.get("COLONY_SHARED", REPO.parent / "shared"))
# ``python bench/planner.py`` puts bench/ first on sys.path, where this very file would be
# found as ``planner``: drop this folder (and '' if it is the current one) before
# importing the package, and make the repository importable from anywhere.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from planner.aco import depot_cost_matrix  # noqa: E402
from planner.cost import matlab_path_cost, path_cost  # noqa: E402
from planner.solve import SolverParams, solve  # noqa: E402

log = logging.getLogger("bench.planner")


def authors_viewpoints() -> np.ndarray | None:
    f = SHARED / "models" / "turtle_tower_authors_viewpoints.mat"
    if not f.is_file():
        return None
    import scipy.io

    return np.asarray(scipy.io.loadmat(str(f))["X"], dtype=np.float64)


def generated_viewpoints(scenario: str):
    """Viewpoints of our generator for a scenario file, or None if that part fails."""
    try:
        from mission.config.scenario import load_scenario
        from planner.formation import make_formation
        from planner.model_io import load_model
        from planner.raycast import ray_index
        from planner.viewpoints import generate_viewpoints

        s = load_scenario(REPO / "scenarios" / scenario)
        mesh = load_model(s.model)
        formation = make_formation(s.camera, s.formation)
        index, _ = ray_index(mesh, s.coverage.proxy_max_faces)
        v = generate_viewpoints(mesh, formation, s.viewpoints, rng=np.random.default_rng(0), index=index)
        d = formation.distance_m
        home = np.array([mesh.bounds[0][0] - 2 * d, mesh.bounds[0][1] - 2 * d, 0.0])
        return v.positions_m, v.layer, v.cluster, home
    except Exception as e:  # noqa: BLE001 - a benchmark reports and goes on
        log.warning("viewpoints of %s unavailable (%s); using stand-in rings", scenario, e)
        return None


def stand_in_rings(n_layers: int, per: int, r_m: float, dz_m: float):
    a = np.linspace(0, 2 * np.pi, per, endpoint=False)
    pts = np.vstack([np.column_stack([r_m * np.cos(a), r_m * np.sin(a), np.full(per, 20 + i * dz_m)]) for i in range(n_layers)])
    return pts, np.repeat(np.arange(n_layers), per), np.zeros(len(pts), dtype=int), np.array([-2 * r_m, 0.0, 0.0])


def best_known(points: np.ndarray, home: np.ndarray | None, runs: int) -> tuple[float, float]:
    """(J of LKH's path, LKH wall time)."""
    import elkai

    cost = depot_cost_matrix(points, home, w1=1.0, w2=2.0)
    m = np.rint(cost * 1000.0).astype(np.int64)
    t = time.perf_counter()
    tour = np.asarray(elkai.DistanceMatrix(m.tolist()).solve_tsp(runs=runs)[:-1])
    wall = time.perf_counter() - t
    n = len(points)
    k = int(np.flatnonzero(tour == n)[0])
    order = np.roll(tour, -k)[1:]
    return path_cost(points, order, home_m=home), wall


def run_solver(points, layers, clusters, home, params: SolverParams, repeats: int):
    js, walls, its, stops = [], [], [], []
    first = None
    for r in range(repeats):
        res = solve(points, params, rng=np.random.default_rng(params.seed + r), layers=layers,
                    clusters=clusters, home_m=home)
        j = res.cost_with_home_j if home is not None else res.cost_j
        js.append(j)
        walls.append(res.wall_s)
        its.append(res.iterations)
        stops.append(res.stop_reason)
        first = first or res
    return js, walls, its, stops, first


def paper_iterations(n: int, quick: bool) -> int:
    if n <= 150:
        return 100 if quick else 500
    if n <= 600:
        return 20 if quick else 100
    return 2 if quick else 5


def peak_rss_mib() -> float:
    """This process's peak resident memory: VmHWM (Linux; reset by exec, unlike ru_maxrss,
    which a child started by this benchmark would inherit from it), else ru_maxrss."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def memory_probe() -> None:
    """Peak RSS of a fresh process before and after ``aco`` on 2,000 points."""
    rng = np.random.default_rng(2)
    pts = rng.uniform([0, 0, 0], [500, 500, 300], (2000, 3))
    solve(pts[:800], SolverParams(aco_iterations=2), rng=np.random.default_rng(0))  # load/compile
    before = peak_rss_mib()
    res = solve(pts, SolverParams(), rng=np.random.default_rng(0))
    print(f"{peak_rss_mib():.1f} {before:.1f} {res.wall_s:.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs (seeds) per stochastic solver")
    ap.add_argument("--quick", action="store_true", help="smaller aco-paper budgets, fewer LKH runs")
    ap.add_argument("--memory-probe", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.memory_probe:
        memory_probe()
        return 0
    try:
        import elkai  # noqa: F401
    except ImportError:
        log.error("the benchmark needs the 'bench' extra (elkai): pip install -e .[bench]")
        return 2

    # numba: first call in this process (loads the on-disk cache, or compiles) vs warm
    tiny = np.random.default_rng(0).uniform(0, 100, (60, 3))
    t = time.perf_counter()
    solve(tiny, SolverParams(aco_iterations=5), rng=np.random.default_rng(0))
    solve(tiny, SolverParams(name="aco-paper", ants=5, iterations=2), rng=np.random.default_rng(0))
    first_s = time.perf_counter() - t
    t = time.perf_counter()
    solve(tiny, SolverParams(aco_iterations=5), rng=np.random.default_rng(0))
    solve(tiny, SolverParams(name="aco-paper", ants=5, iterations=2), rng=np.random.default_rng(0))
    warm_s = time.perf_counter() - t

    cases = []
    x = authors_viewpoints()
    if x is not None:
        cases.append(("authors_116", x, None, None, None, "free"))
    for label, scen, stand in (("turtle_ours", "turtle_tower.yaml", (8, 13, 110.0, 30.0)),
                               ("twin_ours", "twin_tower.yaml", (20, 24, 90.0, 34.0))):
        g = generated_viewpoints(scen)
        if g is None:
            g = stand_in_rings(*stand)
            label += "(stand-in)"
        pts, lay, clu, home = g
        cases.append((label, pts, lay, clu, None, "free"))
        if label.startswith("twin"):
            cases.append((label + "+home", pts, lay, clu, home, "home"))
    for n in (1000, 2000):
        rng = np.random.default_rng(n)
        cases.append((f"random_{n}", rng.uniform([0, 0, 0], [500, 500, 300], (n, 3)), None, None, None, "free"))

    rows = []
    for label, pts, lay, clu, home, ends in cases:
        n = len(pts)
        log.info("case %s (n=%d): LKH...", label, n)
        bk, lkh_s = best_known(pts, home, runs=1 if (args.quick or n > 1000) else 3)
        res = {}
        for name in ("aco-paper", "aco", "baf"):
            iters = paper_iterations(n, args.quick)
            params = SolverParams(name=name, endpoints=ends, iterations=iters)
            reps = 1 if name == "baf" else (args.repeats if (name == "aco" or n <= 600) else 1)
            log.info("  %s x%d ...", name, reps)
            res[name] = run_solver(pts, lay, clu, home, params, reps) + (iters,)
        pj = statistics.median(res["aco-paper"][0])
        pw = statistics.median(res["aco-paper"][1])
        for name in ("aco-paper", "aco", "baf"):
            js, walls, its, stops, first, iters = res[name]
            jm = statistics.median(js)
            note = ""
            if name == "aco-paper":
                note = f"100 ants x {iters} it" + ("" if iters == 500 else " (reduced)")
            elif name == "aco":
                note = f"its {min(its)}-{max(its)}, {'/'.join(sorted(set(stops)))}"
            rows.append((label, n, name, jm, max(js) / bk, statistics.median(walls), jm / pj,
                         statistics.median(walls) / pw if pw > 0 else float("nan"), len(js), note))
        rows.append((label, n, "LKH (elkai)", bk, 1.0, lkh_s, bk / pj, lkh_s / pw, 1, "best-known"))
        if label == "authors_116":
            o = res["aco"][4].order
            ob = res["baf"][4].order
            op = res["aco-paper"][4].order
            log.info("  authors' MATLAB cost (Table I scale): aco %.4g, aco-paper %.4g, baf %.4g",
                     matlab_path_cost(pts, o), matlab_path_cost(pts, op), matlab_path_cost(pts, ob))

    hdr = f"{'case':<20} {'n':>5} {'solver':<12} {'J':>11} {'J/best':>8} {'wall_s':>8} {'J/paper':>8} {'t/paper':>8} {'runs':>4}  note"
    print()
    print(hdr)
    print("-" * len(hdr))
    for label, n, name, j, ratio, wall, jr, tr, k, note in rows:
        print(f"{label:<20} {n:>5} {name:<12} {j:>11.1f} {ratio:>8.4f} {wall:>8.3f} {jr:>8.4f} {tr:>8.3f} {k:>4}  {note}")
    print()
    print("J/best: worst run's J over LKH's; J, wall_s: medians over runs; J/paper, t/paper: vs aco-paper's medians.")
    print(f"numba: first calls in this process {first_s:.2f} s (cache load or compile), warm {warm_s:.3f} s")
    out = subprocess.run([sys.executable, __file__, "--memory-probe"], capture_output=True, text=True, check=False)
    if out.returncode == 0 and out.stdout.strip():
        mib, before, wall = out.stdout.split()
        print(f"peak memory, aco on 2,000 random points (fresh process, VmHWM): {mib} MiB "
              f"(before the solve, with numba's compiled code loaded: {before} MiB); wall {wall} s")
    else:
        print(f"memory probe failed: {out.stderr.strip()[-300:]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

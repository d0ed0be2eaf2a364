"""The planning pipeline: model -> formation -> viewpoints -> path -> coverage.

``plan`` takes an already loaded, cleaned mesh (see :mod:`planner.model_io`, the only
file-reading edge) and the validated parameter objects, and returns a
:class:`PlanResult`. ``PlanResult`` is the contract with mission/.

Huge meshes: above ``CoverageParams.proxy_max_faces`` faces, ray casting (the inside
test of viewpoints and the occlusion test of coverage) runs on a vertex-clustered proxy
(:func:`planner.mesh.vertex_cluster_proxy`, deviation about one cell) while slicing,
clearance and coverage samples use the full mesh; so the time grows with the face count
only through linear passes and one sort.

Routing and the solver (``routing: mode: detour``, the default): the distance field and
the roadmap are built before the solvers run, and ``aco`` / ``aco-paper`` minimise J on
:func:`planner.routing.routed_costs` (F of the straight leg where it is clear, of the
shortcut roadmap detour where it is blocked, a bounded penalty where no clear route
exists): an internal estimate of the legs as flown (median estimate / flown 1.00 on the
Turtle and twin towers). ``baf`` keeps its geometric order (the paper's baseline).

Every run is then scored two ways (``solver_runs``): the paper's J (eq. 10 on straight
legs, Table I: ``J_*``) and the J as flown (``J_flown_*``: each run's own order, BAF's
too, routed by :func:`planner.routing.route_legs` and F summed along the final
polylines), each with its improvement over BAF (``improvement_vs_baf_pct``,
``improvement_vs_baf_flown_pct``). The search objective stays in ``objective_*``
(``objective_note``: an internal estimate, not a J). With ``mode: straight`` the
solvers minimise the paper's J, as in the paper, and J flown = J.

Choosing the path among runs: the run with the least J as flown (with both straight home
legs for ``endpoints: home``), not the least paper J nor the least estimate.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from planner.coverage import CoverageParams, SegmentIndex, estimate_coverage
from planner.errors import PlannerError
from planner.formation import Camera, Formation, FormationSpec, make_formation
from planner.mesh import face_components, vertex_cluster_proxy
from planner.cost import matlab_path_cost, pair_cost, path_cost
from planner.routing import (
    RoutingParams, blocked_matrix, build_field, build_router, formation_clearance_m, route_legs,
    field_distance, segments_clear, segments_min_distance,
)
from planner.routing import routed_costs as estimate_routed_costs
from planner.solve import SolveResult, SolverParams, solve
from planner.viewpoints import ViewpointParams, Viewpoints, generate_viewpoints

#: progress(stage, done, total, best_cost): called during solver runs.
Progress = Callable[[str, int, int, float], None]


@dataclass(frozen=True)
class PlanResult:
    """Everything the mission side needs, in the planning frame (metres, z up).

    mesh : the cleaned trimesh.Trimesh the plan was made on (written as model.ply).
    order : (n,) int, the chosen solver's visiting order of ``viewpoints``.
    leader_points_m : (n, 3) float, viewpoints in visiting order.
    leader_look : (n, 3) float, unit look vectors in visiting order.
    home_m : (3,) float or None, the launch point used for ``endpoints: home``.
    solver_runs : per solver name, a summary dict (J mean/std, length, wall time...).
    coverage : coverage fractions (overall, vertical, horizontal), or None if disabled.
    timings_s : wall time of each stage.
    results : per solver name, the :class:`planner.solve.SolveResult` of every run.
    camera : the camera used.
    leader_detours : per leg ``i -> i + 1`` of ``leader_points_m`` (n - 1 of them), a
        (k, 3) float array of intermediate transit points (no photo) that route the leg
        around the structure; k = 0 for a straight leg (always, with ``routing: mode:
        straight``, the paper's).
    routing : JSON-able summary of :func:`route_summary` (blocked legs with the paper's
        straight legs and after routing, J straight vs routed for the same order, extra
        length, wall time), or None if routing was not run.
    router : the :class:`planner.routing.Router` (distance field + roadmap) for
        :func:`planner.routing.route_segment` of take-off / return legs, or None.
    """

    mesh: Any
    formation: Formation
    viewpoints: Viewpoints
    order: np.ndarray
    leader_points_m: np.ndarray
    leader_look: np.ndarray
    home_m: np.ndarray | None = None
    solver_runs: dict[str, Any] = field(default_factory=dict)
    coverage: dict[str, Any] | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    results: dict[str, list[SolveResult]] = field(default_factory=dict, repr=False)
    camera: Camera | None = None
    leader_detours: tuple[np.ndarray, ...] = ()
    routing: dict[str, Any] | None = None
    router: Any = field(default=None, repr=False, compare=False)


def default_home(mesh: Any, distance_m: float) -> np.ndarray:
    """A launch point on the ground beside the model: 2 d in front of its -x side."""
    lo, hi = mesh.bounds
    return np.array([lo[0] - 2.0 * distance_m, 0.5 * (lo[1] + hi[1]), lo[2]])


def ray_index(mesh: Any, max_faces: int) -> tuple[SegmentIndex, float]:
    """The ray caster for ``mesh`` (over a proxy above ``max_faces``) and its tolerance (m)."""
    if len(mesh.faces) <= max_faces:
        return SegmentIndex(mesh.triangles, face_components(mesh)), 0.05
    cell = math.sqrt(2.0 * mesh.area / max_faces)
    proxy = vertex_cluster_proxy(mesh, cell)
    return SegmentIndex(proxy.triangles, face_components(proxy)), 1.5 * cell


def _stats(x: np.ndarray, prefix: str) -> dict[str, float]:
    return {
        f"{prefix}_mean": float(x.mean()),
        f"{prefix}_std": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
        f"{prefix}_min": float(x.min()),
        f"{prefix}_max": float(x.max()),
    }


def best_run_index(runs: Sequence[SolveResult]) -> int:
    """Index of the run with the least objective actually minimised (first on ties)."""
    return int(np.argmin([r.objective_j for r in runs]))


def summarize_runs(
    runs: Sequence[SolveResult], seeds: Sequence[int], *, points_m: np.ndarray | None = None
) -> dict[str, Any]:
    """JSON-able summary of several runs of one solver.

    With ``points_m`` ((n, 3) float, the viewpoints the orders index) the summary also has
    ``J_matlab_*``: the authors' MATLAB cost of the same orders (:func:`planner.cost.
    matlab_path_cost`), the scale on which the paper's Table I is printed.

    ``J_*``: the paper's J (eq. 10 on straight legs, Table I) over the runs;
    ``objective`` names what the solver minimised ('J', 'J_with_home', 'J_routed',
    'J_routed_with_home') and ``objective_mean/std/min/max`` are its statistics;
    ``J_with_home_*`` and ``J_routed_*`` are given when they exist. ``best_run`` (and
    ``length_m_best``) is the run with the least objective. Standard deviations are sample
    ones (ddof 1), 0 for a single run.
    """
    j = np.array([r.cost_j for r in runs])
    length = np.array([r.length_m for r in runs])
    obj = np.array([r.objective_j for r in runs])
    best = best_run_index(runs)
    out = {
        "runs": len(runs),
        "J_mean": float(j.mean()),
        "J_std": float(j.std(ddof=1)) if len(j) > 1 else 0.0,
        "J_min": float(j.min()),
        "J_max": float(j.max()),
        "length_m_mean": float(length.mean()),
        "length_m_best": float(length[best]),
        "wall_s_mean": float(np.mean([r.wall_s for r in runs])),
        "objective": runs[0].objective,
        **_stats(obj, "objective"),
        "best_run": best,
        "per_run": [
            {
                "seed": r_seed,
                "J": float(r.cost_j),
                "J_with_home": None if r.cost_with_home_j is None else float(r.cost_with_home_j),
                "J_routed": None if r.cost_routed_j is None else float(r.cost_routed_j),
                "J_routed_with_home": None if r.cost_routed_with_home_j is None else float(r.cost_routed_with_home_j),
                "objective_J": float(r.objective_j),
                "length_m": float(r.length_m),
                "iterations": int(r.iterations),
                "stop_reason": r.stop_reason,
                "wall_s": float(r.wall_s),
            }
            for r_seed, r in zip(seeds, runs)
        ],
    }
    if all(r.cost_with_home_j is not None for r in runs):
        out.update(_stats(np.array([r.cost_with_home_j for r in runs]), "J_with_home"))
    if all(r.cost_routed_j is not None for r in runs):
        out.update(_stats(np.array([r.cost_routed_j for r in runs]), "J_routed"))
    if points_m is not None:
        out.update(_stats(np.array([matlab_path_cost(points_m, r.order) for r in runs]), "J_matlab"))
    return out


def add_flown(summary: dict[str, Any], flown_j: Sequence[float], runs: Sequence[SolveResult] | None = None) -> None:
    """Add the J as flown of each run (``flown_j``, same order as ``per_run``) to a
    :func:`summarize_runs` summary: ``J_flown_mean/std/min/max`` and
    ``per_run[i]['J_flown']``. ``best_run`` becomes the run with the least J as flown
    (plus both straight home legs for ``endpoints: home``, as the objective has them; the
    objective's choice stays in ``best_run_objective``), with ``J_flown_best`` and
    ``length_m_best``; ``objective_note`` says that the objective is the search's
    internal estimate."""
    x = np.asarray(flown_j, dtype=np.float64)
    summary.update(_stats(x, "J_flown"))
    for r, v in zip(summary["per_run"], x):
        r["J_flown"] = float(v)
    summary["best_run_objective"] = summary["best_run"]
    if runs is not None:
        home = np.array([0.0 if r.cost_with_home_j is None else r.cost_with_home_j - r.cost_j for r in runs])
        best = int(np.argmin(x + home))
        summary["best_run"] = best
        summary["length_m_best"] = float(runs[best].length_m)
    summary["J_flown_best"] = float(x[summary["best_run"]])
    if summary.get("objective", "J").startswith("J_routed"):
        summary["objective_note"] = (
            "internal estimate minimised by the search (routed cost matrix: shortcut roadmap routes, a bounded "
            "penalty for unroutable pairs); not a J: see J_flown_* for the legs as flown")


@dataclass(frozen=True)
class RoutingSetup:
    """The distance field and roadmap of one viewpoint set (built once per plan).

    field : planner.routing.DistanceField; router : planner.routing.Router;
    clearance_m : the leader's clearance; wall_s : {'field', 'roadmap'} seconds.
    """

    field: Any
    router: Any
    clearance_m: float
    wall_s: dict[str, float]


def build_routing(
    mesh: Any,
    points_m: np.ndarray,
    formation: Formation,
    params: RoutingParams,
    *,
    w1: float,
    w2: float,
    home_m: np.ndarray | None = None,
) -> RoutingSetup:
    """Distance field and roadmap for the viewpoints ``points_m`` ((n, 3) float)."""
    p = np.asarray(points_m, dtype=np.float64)
    clearance = formation_clearance_m(params, formation.offsets_m)
    t0 = time.perf_counter()
    floor = float(p[:, 2].min())
    if home_m is not None:
        floor = min(floor, float(np.asarray(home_m, float)[2]))
    field_ = build_field(mesh, clearance, voxel_m=params.voxel_m, max_voxels=params.max_voxels, floor_z_m=floor)
    t1 = time.perf_counter()
    router = build_router(field_, p, w1=w1, w2=w2, transit_spacing_m=params.transit_spacing_m,
                          neighbours=params.neighbours)
    t2 = time.perf_counter()
    return RoutingSetup(field_, router, clearance, {"field": t1 - t0, "roadmap": t2 - t1})


def routed_costs(router: Any) -> tuple[np.ndarray, np.ndarray]:
    """(n, n) routed F between viewpoints and the (n, n) bool matrix of blocked straight
    legs (:func:`planner.routing.routed_costs`, which computes Dijkstra in blocks of rows)."""
    rc = estimate_routed_costs(router)
    return rc.cost_m, rc.blocked


def route_plan(
    mesh: Any,
    points_m: np.ndarray,
    order: np.ndarray,
    formation: Formation,
    params: RoutingParams,
    *,
    w1: float,
    w2: float,
    home_m: np.ndarray | None = None,
    setup: RoutingSetup | None = None,
) -> tuple[tuple[np.ndarray, ...], dict[str, Any], Any]:
    """Detours of the legs of ``points_m[order]`` and their summary (both modes).

    points_m : (n, 3) float viewpoints; order : (n,) int. In ``straight`` mode the
    detours are all empty but the summary still counts the blocked straight legs, so
    both modes can be compared. ``setup``: the field and roadmap of :func:`build_routing`
    for these viewpoints (built here if None). Returns ``(detours, summary, router)``.
    """
    o = np.asarray(order, dtype=np.int64)
    p = np.asarray(points_m, dtype=np.float64)
    n_legs = max(len(o) - 1, 0)
    empty = tuple(np.zeros((0, 3)) for _ in range(n_legs))
    if setup is None:
        setup = build_routing(mesh, p, formation, params, w1=w1, w2=w2, home_m=home_m)
    field_, router, clearance = setup.field, setup.router, setup.clearance_m
    t2 = time.perf_counter()
    t0, t1 = t2 - setup.wall_s["field"] - setup.wall_s["roadmap"], t2 - setup.wall_s["roadmap"]
    legs = route_legs(router, o, relax_below_m=params.margin_m) if params.mode == "detour" and n_legs else None
    t3 = time.perf_counter()
    if legs is None:  # straight: only count what the paper's legs do
        a, b = p[o[:-1]], p[o[1:]]
        blocked = ~segments_clear(field_, a, b) if n_legs else np.zeros(0, bool)
        smin = segments_min_distance(field_, a, b) if n_legs else np.zeros(0)
        sc = pair_cost(a, b, w1=w1, w2=w2) if n_legs else np.zeros(0)
        legs = {"detours": empty, "blocked": blocked, "relaxed": np.zeros(n_legs, bool),
                "unroutable": np.zeros(n_legs, bool), "leg_cost": sc, "straight_cost": sc,
                "straight_min_m": smin, "flown_min_m": smin}
    detours = tuple(np.asarray(d, dtype=np.float64).reshape(-1, 3) for d in legs["detours"])
    routed = np.array([len(d) > 0 for d in detours], dtype=bool)
    a, b = p[o[:-1]], p[o[1:]]
    straight_len = np.linalg.norm(b - a, axis=1)
    flown_len = np.array([
        float(np.linalg.norm(np.diff(np.vstack([a[i], d, b[i]]), axis=0), axis=1).sum()) for i, d in enumerate(detours)
    ]) if n_legs else np.zeros(0)
    j_s, j_r = float(legs["straight_cost"].sum()), float(legs["leg_cost"].sum())
    still = legs["blocked"] & ~routed

    end_d = field_distance(field_, p[o]) if len(o) else np.zeros(0)

    def fmin(x):
        return None if len(x) == 0 else float(np.min(x))

    summary: dict[str, Any] = {
        "mode": params.mode,
        "clearance_m": clearance,
        "margin_m": float(params.margin_m),
        "formation_reach_m": clearance - float(params.margin_m) if params.clearance_m is None else None,
        "voxel_m": field_.voxel_m,
        "tol_m": field_.tol_m,
        "grid_shape": [int(x) for x in field_.dist_m.shape],
        "transit_nodes": int(len(router.nodes_m) - router.n_fixed),
        "roadmap_edges": int(router.graph.nnz // 2),
        "legs": n_legs,
        "blocked_straight": int(legs["blocked"].sum()),
        "through_structure_straight": int((legs["straight_min_m"] < 0).sum()),
        "detoured": int(routed.sum()),
        "relaxed": int(legs["relaxed"].sum()),
        "blocked_after": int(still.sum()),
        "through_structure_after": int((legs["flown_min_m"] < 0).sum()),
        "J_straight": j_s,
        "J_routed": j_r,
        "J_increase_pct": 100.0 * (j_r - j_s) / j_s if j_s > 0 else 0.0,
        "length_straight_m": float(straight_len.sum()),
        "length_routed_m": float(flown_len.sum()),
        "extra_length_m": float(flown_len.sum() - straight_len.sum()),
        "min_distance_straight_m": fmin(legs["straight_min_m"]),
        "min_distance_flown_m": fmin(legs["flown_min_m"]),
        "transit_points": int(sum(len(d) for d in detours)),
        "wall_s": {"field": t1 - t0, "roadmap": t2 - t1, "legs": t3 - t2, "total": t3 - t0},
        "tight_legs": [
            {"leg": int(i), "from": int(o[i]), "to": int(o[i + 1]),
             "kind": "relaxed" if legs["relaxed"][i] else "unroutable",
             "min_distance_m": float(legs["flown_min_m"][i]),
             "straight_min_m": float(legs["straight_min_m"][i]),
             "from_distance_m": float(end_d[i]), "to_distance_m": float(end_d[i + 1]),
             "clearance_m": clearance}
            for i in np.flatnonzero(legs["relaxed"] | legs["unroutable"] | (legs["blocked"] & ~routed))
        ],
        "blocked_legs": [
            {"leg": int(i), "from": int(o[i]), "to": int(o[i + 1]),
             "straight_min_m": float(legs["straight_min_m"][i]), "flown_min_m": float(legs["flown_min_m"][i]),
             "transit_points": int(len(detours[i])), "relaxed": bool(legs["relaxed"][i]),
             "unroutable": bool(legs["unroutable"][i]),
             "points_m": np.round(detours[i], 3).tolist(),
             "F_straight": float(legs["straight_cost"][i]), "F_flown": float(legs["leg_cost"][i])}
            for i in np.flatnonzero(legs["blocked"])
        ],
    }
    return detours, summary, router


def _stage_progress(progress: Progress, stage: str) -> Callable[[int, int, float], None]:
    """The solver's progress(done, total, best) for one named run."""

    def cb(done: int, total: int, best: float) -> None:
        progress(stage, done, total, best)

    return cb


def plan(
    mesh: Any,
    camera: Camera,
    formation_spec: FormationSpec,
    viewpoint_params: ViewpointParams,
    coverage_params: CoverageParams,
    solver_params: SolverParams,
    *,
    rng: np.random.Generator,
    solvers: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    home_m: Sequence[float] | None = None,
    compare_modes: bool = True,
    progress: Progress | None = None,
    routing: RoutingParams | None = None,
) -> PlanResult:
    """Plan the virtual leader's inspection path on a cleaned mesh.

    mesh : trimesh.Trimesh in the planning frame (metres, z up).
    rng : for the surface samples (viewpoint clearance and coverage).
    solvers : solver names to run (default ``[solver_params.name]``); the path of
        ``solver_params.name`` (or the first one) becomes ``order``.
    seeds : seeds of the runs of the stochastic solvers (default ``solver_params.seed``,
        ``+1``, ... ``runs`` of them); each run gets ``numpy.random.default_rng(seed)``.
        BAF is deterministic and runs once.
    home_m : launch point (default: :func:`default_home`); used by ``endpoints: home``.
    compare_modes : also generate the other viewpoint mode's viewpoints and coverage, for
        ``coverage["by_mode"]``.
    progress : ``progress(stage, done, total, best)`` during solver runs.
    routing : how the legs are flown (default ``RoutingParams()``: detours around the
        structure). With ``mode: detour`` the ant colonies minimise J on the routed cost
        matrix (legs as flown) and the blocked legs of the chosen order are then replaced
        by detours; with ``mode: straight`` they minimise the paper's J and fly straight
        (see the module docstring and :mod:`planner.routing`).
    """
    timings: dict[str, float] = {}
    t = time.perf_counter()
    formation = make_formation(camera, formation_spec)
    timings["formation"] = time.perf_counter() - t

    t = time.perf_counter()
    index, tol_m = ray_index(mesh, coverage_params.proxy_max_faces)
    timings["ray_index"] = time.perf_counter() - t

    t = time.perf_counter()
    vp_seed = int(rng.integers(2**63))  # both viewpoint modes draw the same surface samples
    cov_seed = int(rng.integers(2**63))  # both modes' coverage use the same samples
    vps = generate_viewpoints(mesh, formation, camera.distance_m, viewpoint_params,
                              rng=np.random.default_rng(vp_seed), index=index)
    timings["viewpoints"] = time.perf_counter() - t
    if len(vps) == 0:
        raise PlannerError(
            "no viewpoint is at least "
            f"{viewpoint_params.clearance_frac * camera.distance_m:.1f} m from the model: "
            "lower camera.distance_m or viewpoints.clearance_frac"
        )

    home = np.asarray(home_m, float) if home_m is not None else default_home(mesh, camera.distance_m)
    route_params = routing or RoutingParams()
    t = time.perf_counter()
    setup = build_routing(mesh, vps.positions_m, formation, route_params, w1=solver_params.w1,
                          w2=solver_params.w2, home_m=home)
    setup_s = time.perf_counter() - t
    cost_m = None
    n_blocked_pairs = None
    cost_info = None
    if route_params.mode == "detour" and len(vps) > 1:
        t = time.perf_counter()
        rc = estimate_routed_costs(setup.router)
        cost_m, blocked = rc.cost_m, rc.blocked
        n_blocked_pairs = int(np.triu(blocked, 1).sum())
        cost_info = rc.summary()
        timings["routed_cost_matrix"] = time.perf_counter() - t
    flown_cache: dict[bytes, float] = {}

    def flown(order: np.ndarray) -> float:
        """J as flown of ``order``: F along the final polylines (detours after shortcutting
        and smoothing; straight legs in ``mode: straight`` or where unroutable)."""
        o = np.asarray(order, dtype=np.int64)
        key = o.tobytes()
        if key not in flown_cache:
            if route_params.mode == "detour" and len(o) > 1:
                flown_cache[key] = float(route_legs(setup.router, o, relax_below_m=route_params.margin_m)["leg_cost"].sum())
            else:
                flown_cache[key] = path_cost(vps.positions_m, o, w1=solver_params.w1, w2=solver_params.w2)
        return flown_cache[key]

    names = list(solvers) if solvers else [solver_params.name]
    chosen = solver_params.name if solver_params.name in names else names[0]
    if seeds is None:
        seeds = [solver_params.seed + i for i in range(solver_params.runs)]
    results: dict[str, list[SolveResult]] = {}
    summaries: dict[str, Any] = {}
    for name in names:
        p = dataclasses.replace(solver_params, name=name)
        run_seeds = [int(seeds[0])] if name == "baf" else [int(s) for s in seeds]
        runs: list[SolveResult] = []
        t = time.perf_counter()
        for k, s in enumerate(run_seeds):
            cb = None if progress is None else _stage_progress(progress, f"{name} run {k + 1}/{len(run_seeds)}")
            res = solve(
                vps.positions_m, p, rng=np.random.default_rng(s),
                layers=vps.layer, clusters=vps.cluster, home_m=home, progress=cb, cost_m=cost_m,
            )
            if cb is not None:  # the run is over: done == total closes a progress bar
                cb(res.iterations, res.iterations, float(res.history[-1]))
            runs.append(res)
        timings[f"solve_{name}"] = time.perf_counter() - t
        results[name] = runs
        summaries[name] = summarize_runs(runs, run_seeds, points_m=vps.positions_m)
        t = time.perf_counter()
        add_flown(summaries[name], [flown(r.order) for r in runs], runs)
        timings["flown_J"] = timings.get("flown_J", 0.0) + time.perf_counter() - t
    if "baf" in summaries:
        baf = summaries["baf"]
        for name, s in summaries.items():
            for key, ref in (("improvement_vs_baf_pct", "J_mean"), ("improvement_vs_baf_objective_pct", "objective_mean"),
                             ("improvement_vs_baf_flown_pct", "J_flown_mean")):
                b = baf[ref]
                s[key] = 100.0 * (b - s[ref]) / b if b > 0 else 0.0
    best_run = results[chosen][summaries[chosen]["best_run"]]  # the least J as flown
    order = np.asarray(best_run.order, dtype=np.int64)

    t = time.perf_counter()
    detours, routing_summary, router = route_plan(
        mesh, vps.positions_m, order, formation, route_params,
        w1=solver_params.w1, w2=solver_params.w2, home_m=home, setup=setup,
    )
    timings["routing"] = time.perf_counter() - t + setup_s  # field, roadmap and legs, as before
    routing_summary["solver_cost"] = "routed" if cost_m is not None else "straight"
    routing_summary["blocked_pairs"] = n_blocked_pairs
    routing_summary["J_routed_matrix"] = None if best_run.cost_routed_j is None else float(best_run.cost_routed_j)
    routing_summary["J_routed_matrix_note"] = "the search's internal estimate (not a J as flown)"
    routing_summary["cost_matrix"] = cost_info
    if "routed_cost_matrix" in timings:
        routing_summary["wall_s"]["cost_matrix"] = timings["routed_cost_matrix"]

    coverage = None
    if coverage_params.enabled:
        t = time.perf_counter()
        coverage = estimate_coverage(
            mesh, vps.positions_m, vps.look, formation, camera, coverage_params,
            rng=np.random.default_rng(cov_seed), index=index, tolerance_m=tol_m,
            clearance_frac=viewpoint_params.clearance_frac,
        )
        coverage["mode"] = viewpoint_params.mode
        coverage["viewpoints"] = len(vps)
        timings["coverage"] = time.perf_counter() - t
        if compare_modes:
            t = time.perf_counter()
            other = "paper" if viewpoint_params.mode == "full" else "full"
            ovp = generate_viewpoints(
                mesh, formation, camera.distance_m,
                dataclasses.replace(viewpoint_params, mode=other), rng=np.random.default_rng(vp_seed), index=index,
            )
            ocov = estimate_coverage(
                mesh, ovp.positions_m, ovp.look, formation, camera, coverage_params,
                rng=np.random.default_rng(cov_seed), index=index,
                tolerance_m=tol_m,
            )
            ocov["viewpoints"] = len(ovp)
            main = {k: coverage[k] for k in ("overall", "vertical", "upward", "downward", "viewpoints")}
            coverage["by_mode"] = {viewpoint_params.mode: main, other: {
                k: ocov[k] for k in ("overall", "vertical", "upward", "downward", "viewpoints")}}
            timings["coverage_other_mode"] = time.perf_counter() - t

    return PlanResult(
        mesh=mesh,
        formation=formation,
        viewpoints=vps,
        order=order,
        leader_points_m=vps.positions_m[order],
        leader_look=vps.look[order],
        home_m=home,
        solver_runs=summaries,
        coverage=coverage,
        timings_s=timings,
        results=results,
        camera=camera,
        leader_detours=detours,
        routing=routing_summary,
        router=router,
    )

"""The planning pipeline: model -> formation -> viewpoints -> path -> coverage.

``plan`` takes an already loaded, cleaned mesh (see :mod:`planner.model_io`, the only
file-reading edge) and the validated parameter objects, and returns a
:class:`PlanResult`. ``PlanResult`` is the contract with mission/.

Huge meshes: above ``CoverageParams.proxy_max_faces`` faces, ray casting (the inside
test of viewpoints and the occlusion test of coverage) runs on a vertex-clustered proxy
(:func:`planner.mesh.vertex_cluster_proxy`, deviation about one cell) while slicing,
clearance and coverage samples use the full mesh; so the time grows with the face count
only through linear passes and one sort.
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


def summarize_runs(runs: list[SolveResult]) -> dict[str, Any]:
    """JSON-able summary of several runs of one solver (mean/std of J and length)."""
    j = np.array([r.cost_j for r in runs])
    length = np.array([r.length_m for r in runs])
    best = int(np.argmin(j))
    out = {
        "runs": len(runs),
        "J_mean": float(j.mean()),
        "J_std": float(j.std(ddof=1)) if len(j) > 1 else 0.0,
        "J_min": float(j.min()),
        "J_max": float(j.max()),
        "length_m_mean": float(length.mean()),
        "length_m_best": float(length[best]),
        "wall_s_mean": float(np.mean([r.wall_s for r in runs])),
        "per_run": [
            {
                "seed": r_seed,
                "J": float(r.cost_j),
                "J_with_home": None if r.cost_with_home_j is None else float(r.cost_with_home_j),
                "length_m": float(r.length_m),
                "iterations": int(r.iterations),
                "stop_reason": r.stop_reason,
                "wall_s": float(r.wall_s),
            }
            for r_seed, r in zip(getattr(runs, "seeds", [None] * len(runs)), runs)
        ],
    }
    return out


def _stage_progress(progress: Progress, stage: str) -> Callable[[int, int, float], None]:
    """The solver's progress(done, total, best) for one named run."""

    def cb(done: int, total: int, best: float) -> None:
        progress(stage, done, total, best)

    return cb


class _Runs(list):
    seeds: list[int]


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
    """
    timings: dict[str, float] = {}
    t = time.perf_counter()
    formation = make_formation(camera, formation_spec)
    timings["formation"] = time.perf_counter() - t

    t = time.perf_counter()
    index, tol_m = ray_index(mesh, coverage_params.proxy_max_faces)
    timings["ray_index"] = time.perf_counter() - t

    t = time.perf_counter()
    vp_rng = rng.spawn(1)[0]
    cov_seed = int(rng.integers(2**63))  # both modes' coverage use the same samples
    vps = generate_viewpoints(mesh, formation, camera.distance_m, viewpoint_params, rng=vp_rng, index=index)
    timings["viewpoints"] = time.perf_counter() - t
    if len(vps) == 0:
        raise PlannerError(
            "no viewpoint is at least "
            f"{viewpoint_params.clearance_frac * camera.distance_m:.1f} m from the model: "
            "lower camera.distance_m or viewpoints.clearance_frac"
        )

    home = np.asarray(home_m, float) if home_m is not None else default_home(mesh, camera.distance_m)
    names = list(solvers) if solvers else [solver_params.name]
    chosen = solver_params.name if solver_params.name in names else names[0]
    if seeds is None:
        seeds = [solver_params.seed + i for i in range(solver_params.runs)]
    results: dict[str, list[SolveResult]] = {}
    summaries: dict[str, Any] = {}
    for name in names:
        p = dataclasses.replace(solver_params, name=name)
        run_seeds = [int(seeds[0])] if name == "baf" else [int(s) for s in seeds]
        runs = _Runs()
        runs.seeds = run_seeds
        t = time.perf_counter()
        for k, s in enumerate(run_seeds):
            cb = None if progress is None else _stage_progress(progress, f"{name} run {k + 1}/{len(run_seeds)}")
            runs.append(
                solve(
                    vps.positions_m, p, rng=np.random.default_rng(s),
                    layers=vps.layer, clusters=vps.cluster, home_m=home, progress=cb,
                )
            )
        timings[f"solve_{name}"] = time.perf_counter() - t
        results[name] = list(runs)
        summaries[name] = summarize_runs(runs)
    if "baf" in summaries:
        baf_j = summaries["baf"]["J_mean"]
        for name, s in summaries.items():
            s["improvement_vs_baf_pct"] = 100.0 * (baf_j - s["J_mean"]) / baf_j if baf_j > 0 else 0.0
    best_run = min(results[chosen], key=lambda r: r.cost_j)
    order = np.asarray(best_run.order, dtype=np.int64)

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
                dataclasses.replace(viewpoint_params, mode=other), rng=vp_rng, index=index,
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
    )

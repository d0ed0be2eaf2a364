"""The stages of the planning pipeline, each a function of the previous stage's result.

::

    prepare_model      mesh                          -> PreparedModel   (ray caster)
    build_formation    camera, formation spec        -> Formation       (carries the camera: d)
    make_viewpoints    model, formation              -> PlanViewpoints
    leg_costs          model, formation, viewpoints  -> LegCosts        (field, roadmap, solver costs)
    order_viewpoints   viewpoints, leg costs         -> ViewpointOrder  (solver runs, summaries)
    route_path         viewpoints, leg costs, order  -> RoutedPath      (detours, routing summary)
    estimate_plan_coverage  model, formation, viewpoints -> PlanCoverage

A parameter enters once and flows on inside the results: d and the field of view live
in the formation's camera, the launch point and the weights of F in :class:`LegCosts`,
the viewpoint parameters and the seed of their surface samples in
:class:`PlanViewpoints`. Each result carries ``timings_s``, its stage's wall times under
the keys of :attr:`planner.pipeline.PlanResult.timings_s`.

Routing and the solver (``routing: mode: detour``, the default): the distance field and
the roadmap are built before the solvers run, and ``aco`` / ``aco-paper`` minimise J on
:func:`planner.routing.routed_costs` (F of the straight leg where it is clear, of the
shortcut roadmap detour where it is blocked, a bounded penalty where no clear route
exists): an internal estimate of the legs as flown (median estimate / flown 1.00 on the
Turtle and twin towers). ``baf`` keeps its geometric order (the paper's baseline). With
``mode: straight`` the solvers minimise the paper's J (eq. 7), as in the paper, and J
flown = J. How the runs are scored and the path chosen: :mod:`planner.pipeline.runs`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from planner.aim import AimLimits, AimParams, CameraAim
from planner.cost import pair_cost, path_cost
from planner.coverage import (
    CoverageParams,
    camera_coverage,
    exposed_coverage,
    exposure_samples,
)
from planner.errors import PlannerError
from planner.footprint import triangle_normals
from planner.formation import (
    Camera,
    Formation,
    FormationSpec,
    formation_frames,
    make_formation,
)
from planner.occupancy import CLOUD_SPACING_KEY
from planner.pipeline.aim_stage import photo_cameras, run_aim
from planner.pipeline.route_report import route_summary
from planner.pipeline.runs import add_flown, add_improvements_vs_baf, summarize_runs
from planner.raycast import SegmentIndex, ray_index
from planner.routing import (
    DistanceField,
    Router,
    RoutingParams,
    build_field,
    build_router,
    formation_clearance_m,
    leader_z_range_m,
    route_legs,
    routed_costs,
    segments_clear,
    segments_min_distance,
)
from planner.solve import SolveResult, SolverParams, solve
from planner.viewpoints import (
    ViewpointParams,
    Viewpoints,
    generate_viewpoints,
    viewpoint_occupancy,
)

#: progress(stage, done, total, best_cost): called during solver runs.
Progress = Callable[[str, int, int, float], None]

#: The coverage figures shown side by side for both viewpoint modes, and both aim modes.
_BY_MODE_KEYS = ("overall", "vertical", "upward", "downward", "viewpoints")
_BY_AIM_KEYS = ("overall", "vertical", "upward", "downward", "cameras")


# --------------------------------------------------------------------------- model, formation
@dataclass(frozen=True)
class PreparedModel:
    """The cleaned mesh (planning frame, metres, z up) and its ray caster.

    index : over ``mesh`` or, above ``proxy_max_faces`` faces, over a proxy of it;
    tolerance_m : the caster's deviation (hits closer than this do not occlude).
    face_normals : (F, 3) float, the outward normals of the caster's triangles.
    """

    mesh: Any
    index: SegmentIndex
    tolerance_m: float
    timings_s: dict[str, float]
    face_normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.face_normals is None:
            object.__setattr__(self, "face_normals", triangle_normals(self.index))


def prepare_model(mesh: Any, *, proxy_max_faces: int) -> PreparedModel:
    """Stage 1: the ray caster of ``mesh`` (trimesh.Trimesh, cleaned, planning frame).

    A splat mesh made from a point cloud casts against a proxy of a quarter of its faces
    (its squares overlap in thick, slow-to-cast layers; the proxy joins them into one
    surface) with a tolerance of three point spacings at least: neighbouring squares
    overlap at angles and must not occlude each other.
    """
    t = time.perf_counter()
    spacing = float((getattr(mesh, "metadata", None) or {}).get(CLOUD_SPACING_KEY, 0.0) or 0.0)
    if spacing > 0:
        proxy_max_faces = max(1000, min(proxy_max_faces, len(mesh.faces) // 4))
    index, tol_m = ray_index(mesh, proxy_max_faces)
    tol_m = max(tol_m, 3.0 * spacing)
    return PreparedModel(mesh, index, tol_m, {"ray_index": time.perf_counter() - t}, triangle_normals(index))


def build_formation(camera: Camera, spec: FormationSpec) -> Formation:
    """Stage 2: footprints and offsets (paper eqs. 1-3); the formation keeps ``camera``."""
    return make_formation(camera, spec)


# --------------------------------------------------------------------------- viewpoints
@dataclass(frozen=True)
class PlanViewpoints:
    """The viewpoints, the parameters they were made with and the seed of their samples.

    samples_seed : seed of the clearance test's surface samples; the other viewpoint mode
    (coverage ``by_mode``) is generated with the same samples.
    occupancy : the inside test the viewpoints were filtered with
    (:func:`planner.viewpoints.viewpoint_occupancy`), for the coverage classes.
    """

    viewpoints: Viewpoints
    params: ViewpointParams
    samples_seed: int
    timings_s: dict[str, float]
    occupancy: Any = None


def make_viewpoints(
    model: PreparedModel, formation: Formation, params: ViewpointParams, *, rng: np.random.Generator | None = None,
    seed: int | None = None, coverage: CoverageParams | None = None, ceiling_z_m: float | None = None,
) -> PlanViewpoints:
    """Stage 3: the viewpoints at the formation's d (paper eqs. 4-6; roofs, tilted faces
    and the coverage top-up in ``mode: full``, whose camera test is ``coverage``'s;
    ``ceiling_z_m``: the highest z of their drones).

    Draws one seed from ``rng`` for the surface samples (or takes ``seed``: another
    formation's viewpoints on the same samples). Raises :class:`PlannerError` if no
    viewpoint keeps its clearance.
    """
    t = time.perf_counter()
    if seed is None:
        if rng is None:
            raise PlannerError("make_viewpoints needs rng or seed")
        seed = int(rng.integers(2**63))
    occupancy = viewpoint_occupancy(model.mesh, formation, params)
    vps = generate_viewpoints(model.mesh, formation, params, rng=np.random.default_rng(seed), index=model.index,
                              occupancy=occupancy, coverage=coverage, tolerance_m=model.tolerance_m,
                              ceiling_z_m=ceiling_z_m)
    if len(vps) == 0:
        raise PlannerError(
            "no viewpoint is at least "
            f"{params.clearance_frac * formation.distance_m:.1f} m from the model: "
            "lower camera.distance_m or viewpoints.clearance_frac"
        )
    return PlanViewpoints(vps, params, seed, {"viewpoints": time.perf_counter() - t}, occupancy)


# --------------------------------------------------------------------------- leg costs
@dataclass(frozen=True)
class LegCosts:
    """What a leg between two viewpoints costs, and the routing that prices it.

    field, router : the distance field and the roadmap of the viewpoints
    (:mod:`planner.routing`); clearance_m : the leader's clearance; params : the routing
    parameters. w1, w2 : the weights of F (paper eq. 8). home_m : (3,) float, the launch
    point (the floor of the field, and the ends of ``endpoints: home``).
    cost_m : (n, n) float, the solver's routed cost matrix (``mode: detour`` with more
    than one viewpoint), or None: the paper's F. blocked_pairs, cost_summary : its
    blocked pair count and :meth:`planner.routing.RoutedCosts.summary` (None without).
    wall_s : ``field`` and ``roadmap`` seconds (and ``cost_matrix`` with ``cost_m``).
    """

    field: DistanceField
    router: Router
    clearance_m: float
    params: RoutingParams
    w1: float
    w2: float
    home_m: np.ndarray
    cost_m: np.ndarray | None
    blocked_pairs: int | None
    cost_summary: dict[str, Any] | None
    wall_s: dict[str, float]
    timings_s: dict[str, float]

    @property
    def setup_s(self) -> float:
        """Seconds spent on the field and the roadmap."""
        return self.wall_s["field"] + self.wall_s["roadmap"]


def leg_costs(
    model: PreparedModel,
    formation: Formation,
    viewpoints: PlanViewpoints,
    params: RoutingParams,
    *,
    w1: float,
    w2: float,
    home_m: np.ndarray,
    drone_z_range_m: tuple[float, float] | None = None,
) -> LegCosts:
    """Stage 4: distance field and roadmap of the viewpoints, and the solver's cost matrix.

    The leader's clearance keeps the whole formation clear (its largest offset); the
    field's floor is the lowest viewpoint or ``home_m`` ((3,) float), whichever is lower.
    ``drone_z_range_m``: the lowest and highest z any drone may fly at (the mission's
    ``min_alt_m`` and ``max_alt_m`` above the launch point); the model's base plus
    ``viewpoints.min_drone_height_m`` raises the floor. The roadmap's transit nodes keep
    every drone of the formation inside it (:func:`planner.routing.leader_z_range_m`), so
    no detour climbs over the ceiling or dips under the floor.
    """
    p = np.asarray(viewpoints.viewpoints.positions_m, dtype=np.float64)
    home = np.asarray(home_m, dtype=np.float64)
    clearance = formation_clearance_m(params, formation.offsets_m)
    t0 = time.perf_counter()
    floor = min(float(p[:, 2].min()), float(home[2]))
    base_z = float(model.mesh.bounds[0, 2]) + viewpoints.params.min_drone_height_m
    lo, hi = (base_z, np.inf) if drone_z_range_m is None else (max(float(drone_z_range_m[0]), base_z),
                                                                float(drone_z_range_m[1]))
    drone_band = (lo, hi) if lo <= hi else None
    leader_band = None if drone_band is None else leader_z_range_m(drone_band, formation.offsets_m)
    field_ = build_field(model.mesh, clearance, voxel_m=params.voxel_m, max_voxels=params.max_voxels, floor_z_m=floor,
                         z_range_m=leader_band, drone_z_range_m=drone_band)
    t1 = time.perf_counter()
    router = build_router(field_, p, w1=w1, w2=w2, transit_spacing_m=params.transit_spacing_m,
                          neighbours=params.neighbours)
    t2 = time.perf_counter()
    wall = {"field": t1 - t0, "roadmap": t2 - t1}
    timings: dict[str, float] = {}
    cost_m = blocked_pairs = cost_summary = None
    if params.mode == "detour" and len(p) > 1:
        rc = routed_costs(router)
        cost_m, blocked_pairs, cost_summary = rc.cost_m, int(np.triu(rc.blocked, 1).sum()), rc.summary()
        wall["cost_matrix"] = timings["routed_cost_matrix"] = time.perf_counter() - t2
    return LegCosts(field_, router, clearance, params, float(w1), float(w2), home, cost_m, blocked_pairs,
                    cost_summary, wall, timings)


# --------------------------------------------------------------------------- order
@dataclass(frozen=True)
class ViewpointOrder:
    """The solver runs and the chosen visiting order.

    order : (n,) int, the chosen run's order; chosen : the solver whose path it is;
    best_run : that run (the least J as flown among its runs); results : every run per
    solver; summaries : per solver, :func:`planner.pipeline.runs.summarize_runs` with the
    J as flown and the improvements vs BAF (``PlanResult.solver_runs``).
    """

    order: np.ndarray
    chosen: str
    best_run: SolveResult
    results: dict[str, list[SolveResult]]
    summaries: dict[str, Any]
    timings_s: dict[str, float]


def _stage_progress(progress: Progress, stage: str) -> Callable[[int, int, float], None]:
    """The solver's progress(done, total, best) for one named run."""

    def cb(done: int, total: int, best: float) -> None:
        progress(stage, done, total, best)

    return cb


def flown_j(costs: LegCosts, points_m: np.ndarray, order: np.ndarray) -> float:
    """J as flown of ``order`` ((n,) int into ``points_m``, (n, 3) float): F along the final
    polylines (detours after shortcutting and smoothing; straight legs in ``mode:
    straight`` or where unroutable)."""
    o = np.asarray(order, dtype=np.int64)
    if costs.params.mode == "detour" and len(o) > 1:
        return float(route_legs(costs.router, o, relax_below_m=costs.params.margin_m)["leg_cost"].sum())
    return path_cost(points_m, o, w1=costs.w1, w2=costs.w2)


def order_viewpoints(
    viewpoints: PlanViewpoints,
    costs: LegCosts,
    params: SolverParams,
    *,
    solvers: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    progress: Progress | None = None,
) -> ViewpointOrder:
    """Stage 5: run the solvers on the leg costs and choose the path.

    solvers : solver names to run (default ``[params.name]``); the path of ``params.name``
        (or the first one) is chosen. seeds : seeds of the runs of the stochastic solvers
        (default ``params.seed``, ``+1``, ... ``params.runs`` of them); each run gets
        ``numpy.random.default_rng(seed)``. BAF is deterministic and runs once.
    progress : ``progress(stage, done, total, best)`` during solver runs.
    The weights of F must be the ones the leg costs were made with.
    """
    if (params.w1, params.w2) != (costs.w1, costs.w2):
        raise PlannerError(f"the solver's w1, w2 ({params.w1:g}, {params.w2:g}) are not those of the leg costs "
                           f"({costs.w1:g}, {costs.w2:g})")
    vps = viewpoints.viewpoints
    timings: dict[str, float] = {}
    flown_cache: dict[bytes, float] = {}

    def flown(order: np.ndarray) -> float:
        key = np.asarray(order, dtype=np.int64).tobytes()
        if key not in flown_cache:
            flown_cache[key] = flown_j(costs, vps.positions_m, order)
        return flown_cache[key]

    names = list(solvers) if solvers else [params.name]
    chosen = params.name if params.name in names else names[0]
    if seeds is None:
        seeds = [params.seed + i for i in range(params.runs)]
    results: dict[str, list[SolveResult]] = {}
    summaries: dict[str, Any] = {}
    for name in names:
        p = dataclasses.replace(params, name=name)
        run_seeds = [int(seeds[0])] if name == "baf" else [int(s) for s in seeds]
        runs: list[SolveResult] = []
        t = time.perf_counter()
        for k, s in enumerate(run_seeds):
            cb = None if progress is None else _stage_progress(progress, f"{name} run {k + 1}/{len(run_seeds)}")
            res = solve(
                vps.positions_m, p, rng=np.random.default_rng(s),
                layers=vps.layer, clusters=vps.cluster, home_m=costs.home_m, progress=cb, cost_m=costs.cost_m,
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
    add_improvements_vs_baf(summaries)
    best_run = results[chosen][summaries[chosen]["best_run"]]  # the least J as flown
    return ViewpointOrder(np.asarray(best_run.order, dtype=np.int64), chosen, best_run, results, summaries, timings)


# --------------------------------------------------------------------------- routed path
@dataclass(frozen=True)
class RoutedPath:
    """The leader's legs in visiting order.

    detours : n - 1 arrays (k_i, 3) float, the transit points of each leg (k_i = 0:
    straight; always with ``mode: straight``). summary : report.json ``routing``
    (:func:`planner.pipeline.route_report.route_summary` plus the solver's cost matrix).
    """

    detours: tuple[np.ndarray, ...]
    summary: dict[str, Any]
    timings_s: dict[str, float]


def _straight_legs(costs: LegCosts, a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """The figures of :func:`planner.routing.route_legs` for straight legs ``a[i] -> b[i]``."""
    n_legs = len(a)
    blocked = ~segments_clear(costs.field, a, b) if n_legs else np.zeros(0, bool)
    smin = segments_min_distance(costs.field, a, b) if n_legs else np.zeros(0)
    sc = pair_cost(a, b, w1=costs.w1, w2=costs.w2) if n_legs else np.zeros(0)
    return {"detours": tuple(np.zeros((0, 3)) for _ in range(n_legs)), "blocked": blocked,
            "relaxed": np.zeros(n_legs, bool), "unroutable": np.zeros(n_legs, bool), "leg_cost": sc,
            "straight_cost": sc, "straight_min_m": smin, "flown_min_m": smin}


def route_path(viewpoints: PlanViewpoints, costs: LegCosts, order: ViewpointOrder) -> RoutedPath:
    """Stage 6: the detours of the blocked legs of the chosen order (``mode: detour``).

    In ``mode: straight`` the detours are all empty but the summary still counts the
    blocked straight legs, so both modes can be compared.
    """
    o = order.order
    p = np.asarray(viewpoints.viewpoints.positions_m, dtype=np.float64)
    n_legs = max(len(o) - 1, 0)
    t = time.perf_counter()
    detour = costs.params.mode == "detour" and n_legs > 0
    legs = route_legs(costs.router, o, relax_below_m=costs.params.margin_m) if detour else None
    legs_s = time.perf_counter() - t
    if legs is None:  # straight: only count what the paper's legs do
        legs = _straight_legs(costs, p[o[:-1]], p[o[1:]])
    detours = tuple(np.asarray(d, dtype=np.float64).reshape(-1, 3) for d in legs["detours"])
    summary = route_summary(p, o, legs, detours, field_=costs.field, router=costs.router,
                            clearance_m=costs.clearance_m, params=costs.params,
                            wall_s={**costs.wall_s, "legs": legs_s})
    summary["solver_cost"] = "routed" if costs.cost_m is not None else "straight"
    summary["blocked_pairs"] = costs.blocked_pairs
    summary["J_routed_matrix"] = None if order.best_run.cost_routed_j is None else float(order.best_run.cost_routed_j)
    summary["J_routed_matrix_note"] = "the search's internal estimate (not a J as flown)"
    summary["cost_matrix"] = costs.cost_summary
    if "cost_matrix" in costs.wall_s:
        summary["wall_s"]["cost_matrix"] = costs.wall_s["cost_matrix"]
    # field, roadmap and legs (the cost matrix has its own key)
    routing_s = time.perf_counter() - t + costs.setup_s
    return RoutedPath(detours, summary, {"routing": routing_s})


# --------------------------------------------------------------------------- coverage
@dataclass(frozen=True)
class PlanCoverage:
    """report.json ``coverage`` (None if disabled) and its wall times."""

    coverage: dict[str, Any] | None
    timings_s: dict[str, float]


def _cameras(model: PreparedModel, formation: Formation, vps: Viewpoints, aim: CameraAim | None
             ) -> tuple[np.ndarray, np.ndarray]:
    """The photo cameras of ``aim``, or the paper's parallel cameras of ``vps`` (aim None)."""
    if aim is not None:
        return photo_cameras(aim)
    frames = formation_frames(vps.look, tilt=True).frames
    cams = vps.positions_m[:, None, :] + np.einsum("nij,kj->nki", frames, formation.offsets_m)
    return cams.reshape(-1, 3), np.repeat(frames, formation.n_uav, axis=0)


def estimate_plan_coverage(
    model: PreparedModel,
    formation: Formation,
    viewpoints: PlanViewpoints,
    params: CoverageParams,
    *,
    rng: np.random.Generator,
    compare_modes: bool = True,
    aim: CameraAim | None = None,
    aim_params: AimParams | None = None,
    aim_limits: AimLimits | None = None,
    field: Any = None,
) -> PlanCoverage:
    """Stage 7: the coverage of the cameras that take photos (:func:`planner.coverage.camera_coverage`).

    aim : every camera's position, axis and photo flag (:class:`planner.aim.CameraAim`, the
    aim stage's); None: the paper's parallel cameras of ``viewpoints``. Draws one seed from
    ``rng`` for the coverage samples. ``compare_modes``: also generate the other viewpoint
    mode's viewpoints (same surface samples as ``viewpoints``) and their coverage (same
    coverage samples, the same aim mode: ``aim_params``, ``aim_limits`` and the clearance
    ``field``), for ``by_mode``; and, with ``aim``, the coverage of the other aim mode on
    the same viewpoints, for ``by_aim``.
    """
    seed = int(rng.integers(2**63))  # every estimate below uses the same samples
    if not params.enabled:
        return PlanCoverage(None, {})
    vp_params, vps = viewpoints.params, viewpoints.viewpoints
    camera = formation.require_camera()
    timings: dict[str, float] = {}

    def cover(cams, frames, **kw):
        return camera_coverage(model.mesh, cams, frames, camera, params, rng=np.random.default_rng(seed),
                               index=model.index, tolerance_m=model.tolerance_m, **kw)

    t = time.perf_counter()
    coverage = cover(*_cameras(model, formation, vps, aim), clearance_frac=vp_params.clearance_frac)
    coverage["mode"] = vp_params.mode
    coverage["aim"] = "parallel" if aim is None else aim.mode
    coverage["viewpoints"] = len(vps)
    # the exposed surface seen (planner.coverage.exposed_coverage): the same figures for
    # any viewpoint set; samples of their own seed (not the top-up's)
    occupancy = viewpoints.occupancy
    if occupancy is None:
        occupancy = viewpoint_occupancy(model.mesh, formation, vp_params)
    exp_rng = np.random.default_rng([seed, 1])
    samples = exposure_samples(model.mesh, params.samples, exp_rng, distance_m=formation.distance_m,
                               index=model.index, inside=occupancy, clearance_frac=vp_params.clearance_frac,
                               start_m=model.tolerance_m)
    coverage["exposed"] = exposed_coverage(model.mesh, vps.positions_m, vps.look, formation, params,
                                           index=model.index, tolerance_m=model.tolerance_m, samples=samples,
                                           cameras=_cameras(model, formation, vps, aim))
    timings["coverage"] = time.perf_counter() - t
    if compare_modes:
        t = time.perf_counter()
        other = "paper" if vp_params.mode == "full" else "full"
        ovp = generate_viewpoints(model.mesh, formation, dataclasses.replace(vp_params, mode=other),
                                  rng=np.random.default_rng(viewpoints.samples_seed), index=model.index,
                                  occupancy=occupancy, coverage=params, tolerance_m=model.tolerance_m)
        oaim = None
        if aim is not None and aim_params is not None and len(ovp):
            oaim = run_aim(model, formation, ovp, dataclasses.replace(aim_params, mode=aim.mode),
                           limits=aim_limits or AimLimits(), samples_seed=viewpoints.samples_seed, field=field)
        ocov = cover(*_cameras(model, formation, ovp, oaim))
        ocov["viewpoints"] = len(ovp)
        oexp = exposed_coverage(model.mesh, ovp.positions_m, ovp.look, formation, params, index=model.index,
                                tolerance_m=model.tolerance_m, samples=samples,
                                cameras=_cameras(model, formation, ovp, oaim))
        coverage["by_mode"] = {vp_params.mode: {k: coverage[k] for k in _BY_MODE_KEYS} | {"exposed": coverage["exposed"]},
                               other: {k: ocov[k] for k in _BY_MODE_KEYS} | {"exposed": oexp}}
        timings["coverage_other_mode"] = time.perf_counter() - t
        if aim is not None and aim_params is not None:
            t = time.perf_counter()
            other_aim = "parallel" if aim.mode == "per_drone" else "per_drone"
            if other_aim == "parallel":
                acams = aim.parallel_cameras()
            else:
                pa = run_aim(model, formation, vps, dataclasses.replace(aim_params, mode="per_drone"),
                             limits=aim_limits or AimLimits(), samples_seed=viewpoints.samples_seed, field=field)
                acams = photo_cameras(pa)
            acov = cover(*acams)
            coverage["by_aim"] = {aim.mode: {k: coverage[k] for k in _BY_AIM_KEYS},
                                  other_aim: {k: acov[k] for k in _BY_AIM_KEYS}}
            timings["coverage_other_aim"] = time.perf_counter() - t
    return PlanCoverage(coverage, timings)


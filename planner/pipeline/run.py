""":func:`plan`: the stages of :mod:`planner.pipeline.stages` in order, timed."""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np

from planner.aim import AimLimits
from planner.pipeline.aim_stage import aim_stage, choose_formation_spacing
from planner.pipeline.result import PlanResult
from planner.pipeline.settings import PlanSettings
from planner.pipeline.stages import (
    Progress,
    build_formation,
    estimate_plan_coverage,
    leg_costs,
    make_viewpoints,
    order_viewpoints,
    prepare_model,
    route_path,
)
from planner.validation import check_vector


def plan(
    mesh: Any,
    settings: PlanSettings,
    *,
    home_m: Sequence[float] | np.ndarray,
    rng: np.random.Generator,
    solvers: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    compare_modes: bool = True,
    progress: Progress | None = None,
    on_stage: Callable[[str], None] | None = None,
    aim_limits: AimLimits | None = None,
    drone_z_range_m: tuple[float, float] | None = None,
) -> PlanResult:
    """Plan the virtual leader's inspection path on a cleaned mesh.

    mesh : trimesh.Trimesh in the planning frame (metres, z up).
    settings : the parameters, one object per scenario section.
    home_m : (3,) float, the launch point, the caller's choice: the start and end of
        ``endpoints: home`` and the floor of the routing field.
    rng : for the surface samples (viewpoint clearance and coverage): two draws.
    solvers, seeds, progress : see :func:`planner.pipeline.stages.order_viewpoints`.
    on_stage : called with each stage's name as it starts (progress for the user).
    compare_modes : also generate the other viewpoint mode's viewpoints and coverage, for
        ``coverage["by_mode"]``, and the coverage of the other aim mode, ``by_aim``.
    aim_limits : what the drones allow the aim and the spacing (the caller's: the
        vehicle's gimbal pitch range, the mission's safety margin and minimum separation;
        default :class:`planner.aim.AimLimits`, the 3DR Solo and 5 m).
    drone_z_range_m : (lowest, highest) z any drone may fly at, planning frame (the
        mission's ``min_alt_m`` / ``max_alt_m`` above the launch point); the routes keep
        to it (:func:`planner.pipeline.stages.leg_costs`). None: only the model's base
        plus ``viewpoints.min_drone_height_m`` below.

    With ``routing: mode: detour`` (the default) the ant colonies minimise J on the
    routed cost matrix (legs as flown) and the blocked legs of the chosen order are then
    replaced by detours; with ``mode: straight`` they minimise the paper's J and fly
    straight (:mod:`planner.pipeline.stages`, :mod:`planner.routing`).
    """
    check_vector("home_m", home_m, 3)
    home = np.asarray(home_m, dtype=np.float64)

    def stage(name: str) -> None:
        if on_stage is not None:
            on_stage(name)

    t = time.perf_counter()
    stage("formation")
    formation = build_formation(settings.camera, settings.formation)
    timings = {"formation": time.perf_counter() - t}
    stage("ray caster")
    model = prepare_model(mesh, proxy_max_faces=settings.coverage.proxy_max_faces)
    limits = AimLimits() if aim_limits is None else aim_limits
    ceiling = None if drone_z_range_m is None else drone_z_range_m[1]
    stage("viewpoints")
    vps = make_viewpoints(model, formation, settings.viewpoints, rng=rng, coverage=settings.coverage,
                          ceiling_z_m=ceiling)
    stage("formation spacing")
    spacing = choose_formation_spacing(
        model, formation, vps, settings.formation, aim=settings.aim, limits=limits,
        remake=lambda f: make_viewpoints(model, f, settings.viewpoints, seed=vps.samples_seed,
                                         coverage=settings.coverage, ceiling_z_m=ceiling))
    formation, vps = spacing.formation, spacing.viewpoints
    stage(f"leg costs ({len(vps.viewpoints)} viewpoints)")
    costs = leg_costs(model, formation, vps, settings.routing, w1=settings.solver.w1, w2=settings.solver.w2,
                      home_m=home, drone_z_range_m=drone_z_range_m)
    stage("solver")
    order = order_viewpoints(vps, costs, settings.solver, solvers=solvers, seeds=seeds, progress=progress)
    stage("routing")
    path = route_path(vps, costs, order)
    stage("aim")
    aim = aim_stage(model, formation, vps, costs, order, settings.aim, limits=limits)
    stage("coverage")
    coverage = estimate_plan_coverage(model, formation, vps, settings.coverage, rng=rng, compare_modes=compare_modes,
                                      aim=aim.aim, aim_params=settings.aim, aim_limits=limits, field=costs.field)
    for result in (model, vps, spacing, costs, order, path, aim, coverage):
        timings.update(result.timings_s)
    points = vps.viewpoints
    return PlanResult(
        mesh=mesh,
        formation=formation,
        viewpoints=points,
        order=order.order,
        leader_points_m=points.positions_m[order.order],
        leader_look=points.look[order.order],
        home_m=home,
        solver_runs=order.summaries,
        coverage=coverage.coverage,
        timings_s=timings,
        results=order.results,
        camera=formation.camera,
        leader_detours=path.detours,
        routing=path.summary,
        router=costs.router,
        aim=aim.aim,
        aim_report=aim.report,
        spacing=spacing.report(aim.aim),
    )

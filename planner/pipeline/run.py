""":func:`plan`: the stages of :mod:`planner.pipeline.stages` in order, timed."""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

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
    drone_z_range_m: tuple[float, float] | None = None,
) -> PlanResult:
    """Plan the virtual leader's inspection path on a cleaned mesh.

    mesh : trimesh.Trimesh in the planning frame (metres, z up).
    settings : the parameters, one object per scenario section.
    home_m : (3,) float, the launch point, the caller's choice: the start and end of
        ``endpoints: home`` and the floor of the routing field.
    rng : for the surface samples (viewpoint clearance and coverage): two draws.
    solvers, seeds, progress : see :func:`planner.pipeline.stages.order_viewpoints`.
    compare_modes : also generate the other viewpoint mode's viewpoints and coverage, for
        ``coverage["by_mode"]``.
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
    t = time.perf_counter()
    formation = build_formation(settings.camera, settings.formation)
    timings = {"formation": time.perf_counter() - t}
    model = prepare_model(mesh, proxy_max_faces=settings.coverage.proxy_max_faces)
    vps = make_viewpoints(model, formation, settings.viewpoints, rng=rng, coverage=settings.coverage,
                          ceiling_z_m=None if drone_z_range_m is None else drone_z_range_m[1])
    costs = leg_costs(model, formation, vps, settings.routing, w1=settings.solver.w1, w2=settings.solver.w2,
                      home_m=home, drone_z_range_m=drone_z_range_m)
    order = order_viewpoints(vps, costs, settings.solver, solvers=solvers, seeds=seeds, progress=progress)
    path = route_path(vps, costs, order)
    coverage = estimate_plan_coverage(model, formation, vps, settings.coverage, rng=rng, compare_modes=compare_modes)
    for stage in (model, vps, costs, order, path, coverage):
        timings.update(stage.timings_s)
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
    )

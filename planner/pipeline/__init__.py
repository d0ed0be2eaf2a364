"""The planning pipeline: model -> formation -> viewpoints -> leg costs -> order -> routed path -> coverage.

:func:`plan` takes an already loaded, cleaned mesh (see :mod:`planner.model_io`, the only
file-reading edge), the validated parameters (:class:`PlanSettings`) and the launch point
chosen by the caller, and returns a :class:`PlanResult`, the contract with mission/.
Each stage is a function of the previous stage's result (:mod:`planner.pipeline.stages`),
callable and timed on its own; the solver runs are summarised by
:mod:`planner.pipeline.runs` and the routed legs by :mod:`planner.pipeline.route_report`.

Huge meshes: above ``CoverageParams.proxy_max_faces`` faces, ray casting (the inside
test of viewpoints and the occlusion test of coverage) runs on a vertex-clustered proxy
(:func:`planner.raycast.ray_index`) while slicing, clearance and coverage samples use the
full mesh; so the time grows with the face count only through linear passes and one sort.
"""

from __future__ import annotations

from planner.pipeline.aim_stage import (
    PlanAim,
    PlanSpacing,
    aim_stage,
    choose_formation_spacing,
)
from planner.pipeline.result import PlanResult
from planner.pipeline.run import plan
from planner.pipeline.runs import (
    add_flown,
    add_improvements_vs_baf,
    best_run_index,
    summarize_runs,
)
from planner.pipeline.settings import PlanSettings
from planner.pipeline.stages import (
    LegCosts,
    PlanCoverage,
    PlanViewpoints,
    PreparedModel,
    Progress,
    RoutedPath,
    ViewpointOrder,
    build_formation,
    estimate_plan_coverage,
    flown_j,
    leg_costs,
    make_viewpoints,
    order_viewpoints,
    prepare_model,
    route_path,
)

__all__ = [
    "LegCosts", "PlanAim", "PlanCoverage", "PlanResult", "PlanSettings", "PlanSpacing", "PlanViewpoints",
    "PreparedModel", "Progress", "aim_stage", "choose_formation_spacing",
    "RoutedPath", "ViewpointOrder", "add_flown", "add_improvements_vs_baf", "best_run_index", "build_formation",
    "estimate_plan_coverage", "flown_j", "leg_costs", "make_viewpoints", "order_viewpoints", "plan",
    "prepare_model", "route_path", "summarize_runs",
]

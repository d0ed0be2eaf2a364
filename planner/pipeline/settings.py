"""What a plan is made with: one validated parameter object per scenario section."""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.aim import AimParams
from planner.coverage import CoverageParams
from planner.errors import ParamError
from planner.formation import Camera, FormationSpec
from planner.routing import RoutingParams
from planner.solve import SolverParams
from planner.viewpoints import ViewpointParams

_SECTIONS = {
    "camera": Camera,
    "formation": FormationSpec,
    "viewpoints": ViewpointParams,
    "coverage": CoverageParams,
    "solver": SolverParams,
    "routing": RoutingParams,
    "aim": AimParams,
}


@dataclass(frozen=True)
class PlanSettings:
    """The parameters of :func:`planner.pipeline.plan`, named as the scenario's sections.

    camera : field of view and working distance d (paper eq. 1).
    formation : rows x cols and the overlaps of neighbouring footprints (paper eqs. 2-3).
    viewpoints : viewpoint generation (paper eqs. 4-6, mode, clearances).
    coverage : the coverage estimate (and the ray caster's proxy size).
    solver : the solver, the weights of F (paper eq. 8), path ends, seeds and runs.
    routing : how consecutive viewpoints are joined (detours or the paper's straight legs).
    aim : how each camera is aimed (per drone, the default, or the paper's parallel cameras).
    """

    camera: Camera = field(default_factory=Camera)
    formation: FormationSpec = field(default_factory=FormationSpec)
    viewpoints: ViewpointParams = field(default_factory=ViewpointParams)
    coverage: CoverageParams = field(default_factory=CoverageParams)
    solver: SolverParams = field(default_factory=SolverParams)
    routing: RoutingParams = field(default_factory=RoutingParams)
    aim: AimParams = field(default_factory=AimParams)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ParamError(name, f"must be a {cls.__module__}.{cls.__name__}, got {type(value).__name__}")

"""The result of :func:`planner.pipeline.plan`: the contract with mission/."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.aim import CameraAim
from planner.formation import Camera, Formation
from planner.solve import SolveResult
from planner.viewpoints import Viewpoints


@dataclass(frozen=True)
class PlanResult:
    """Everything the mission side needs, in the planning frame (metres, z up).

    mesh : the cleaned trimesh.Trimesh the plan was made on (written as model.ply).
    order : (n,) int, the chosen solver's visiting order of ``viewpoints``.
    leader_points_m : (n, 3) float, viewpoints in visiting order.
    leader_look : (n, 3) float, unit look vectors in visiting order.
    home_m : (3,) float or None, the launch point the plan was given (the start and end
        of ``endpoints: home``, and the floor of the routing field).
    solver_runs : per solver name, a summary dict (J mean/std, length, wall time...).
    coverage : coverage fractions (overall, vertical, horizontal), or None if disabled.
    timings_s : wall time of each stage.
    results : per solver name, the :class:`planner.solve.SolveResult` of every run.
    camera : the camera used (``formation.camera``).
    leader_detours : per leg ``i -> i + 1`` of ``leader_points_m`` (n - 1 of them), a
        (k, 3) float array of intermediate transit points (no photo) that route the leg
        around the structure; k = 0 for a straight leg (always, with ``routing: mode:
        straight``, the paper's).
    routing : JSON-able summary of the legs (:func:`planner.pipeline.route_report.
        route_summary`: blocked legs with the paper's straight legs and after routing, J
        straight vs routed for the same order, extra length, wall time), or None.
    router : the :class:`planner.routing.Router` (distance field + roadmap) for
        :func:`planner.routing.route_segment` of take-off / return legs, or None.
    aim : every drone's camera at every viewpoint in visiting order (position, axis,
        photo flag: :class:`planner.aim.CameraAim`; the mission flies its slots from it),
        or None (a hand-made plan: the paper's parallel cameras, a photo everywhere).
    aim_report : report.json ``aim`` (:meth:`planner.aim.CameraAim.report`), or None.
    spacing : report.json ``spacing`` (:func:`planner.spacing.spacing_report`: whether the
        formation is wider than the structure, what ``formation.spacing: auto`` does), or None.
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
    aim: CameraAim | None = field(default=None, repr=False, compare=False)
    aim_report: dict[str, Any] | None = None
    spacing: dict[str, Any] | None = None

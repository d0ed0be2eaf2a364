"""The formation's spacing and the cameras' aim, as stages of the planning pipeline.

::

    choose_formation_spacing  model, formation, viewpoints -> PlanSpacing  (formation.spacing)
    aim_stage                 model, formation, viewpoints, leg costs, order -> PlanAim

``choose_formation_spacing`` runs right after the viewpoints: it scores the spacings of
:mod:`planner.spacing` on them and, with ``formation.spacing: auto`` and a tighter choice,
rebuilds the formation and its viewpoints (same surface samples); with ``paper`` it
only reports what ``auto`` would do. ``aim_stage`` runs on the chosen order (the
formation's heading over a roof depends on the previous viewpoint, as flown): every
camera's position, axis and photo flag (:func:`planner.aim.aim_cameras`), its moves
kept clear of the structure by the routing's distance field (less its error bound) and
above the viewpoints' floor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.aim import AimLimits, AimParams, CameraAim, aim_cameras
from planner.footprint import surface_samples
from planner.formation import Formation, FormationSpec, make_formation
from planner.routing import field_distance
from planner.spacing import SpacingChoice, choose_spacing, spacing_report
from planner.viewpoints import Viewpoints


@dataclass(frozen=True)
class PlanSpacing:
    """The formation and viewpoints the plan goes on with, and what the spacing rule found.

    formation, viewpoints : the paper's, or those of the ``auto`` spacing.
    choice : the rule's choice (:class:`planner.spacing.SpacingChoice`).
    spacing : the scenario's ``formation.spacing``; paper_w_f_m, paper_h_f_m : the paper
        spacing's formation footprint.
    """

    formation: Formation
    viewpoints: Any  # planner.pipeline.stages.PlanViewpoints
    choice: SpacingChoice
    spacing: str
    paper_w_f_m: float
    paper_h_f_m: float
    timings_s: dict[str, float]

    def report(self, aim: CameraAim | None = None) -> dict[str, Any]:
        """report.json ``spacing`` (:func:`planner.spacing.spacing_report`), with the follower
        cameras that see no structure counted when ``aim`` is given."""
        return spacing_report(self.choice, spacing=self.spacing, paper_w_f_m=self.paper_w_f_m,
                              paper_h_f_m=self.paper_h_f_m,
                              no_structure=None if aim is None else int((~aim.parallel["sees"]).sum()),
                              followers=None if aim is None else int(aim.photo.size))


def choose_formation_spacing(model: Any, formation: Formation, viewpoints: Any, spec: FormationSpec, *,
                             aim: AimParams, limits: AimLimits, remake: Any) -> PlanSpacing:
    """Stage 3b: the formation's spacing (see the module docstring).

    model : PreparedModel; viewpoints : PlanViewpoints at the paper's spacing; spec : the
    scenario's formation; aim : for the range axes are scored within; limits : the
    drones' minimum separation. remake : ``remake(formation) -> PlanViewpoints``, the
    viewpoints of another formation (the same surface samples).
    """
    t = time.perf_counter()
    camera = formation.require_camera()
    choice = choose_spacing(model.index, model.face_normals, viewpoints.viewpoints, camera, spec,
                            min_separation_m=limits.min_separation_m, range_m=aim.range_factor * camera.distance_m)
    paper_w, paper_h = formation.w_f_m, formation.h_f_m
    timings = {"spacing": time.perf_counter() - t}
    if spec.spacing == "auto" and not choice.is_paper:
        t = time.perf_counter()
        formation = make_formation(camera, spec, scale_w=choice.scale_w, scale_h=choice.scale_h)
        viewpoints = remake(formation)
        timings["viewpoints_auto_spacing"] = time.perf_counter() - t
    return PlanSpacing(formation, viewpoints, choice, spec.spacing, paper_w, paper_h, timings)


@dataclass(frozen=True)
class PlanAim:
    """Every camera at every viewpoint in visiting order (:class:`planner.aim.CameraAim`)
    and its report (report.json ``aim``)."""

    aim: CameraAim
    report: dict[str, Any]
    timings_s: dict[str, float]


def run_aim(model: Any, formation: Formation, vps: Viewpoints, params: AimParams, *, limits: AimLimits,
            samples_seed: int, field: Any, order: np.ndarray | None = None) -> CameraAim:
    """:func:`planner.aim.aim_cameras` on ``vps`` (in ``order``, default as given), with the
    surface samples of ``samples_seed`` and the clearance of ``field`` (a
    :class:`planner.routing.DistanceField`, or None: unchecked)."""
    o = np.arange(len(vps)) if order is None else np.asarray(order, dtype=np.int64)
    samples = surface_samples(model.mesh, formation.require_camera(), np.random.default_rng(samples_seed))
    floor = (vps.height_report or {}).get("floor_z_m")
    dist = None if field is None else (lambda p: field_distance(field, p) - field.tol_m)
    return aim_cameras(model.index, model.face_normals, samples, vps.positions_m[o], vps.look[o], formation, params,
                       limits=limits, distance_m=dist, floor_z_m=-np.inf if floor is None else float(floor),
                       tolerance_m=model.tolerance_m)


def aim_stage(model: Any, formation: Formation, viewpoints: Any, costs: Any, order: Any, params: AimParams, *,
              limits: AimLimits) -> PlanAim:
    """Stage 6b: aim every camera along the chosen order (see the module docstring).

    viewpoints : PlanViewpoints; costs : LegCosts (its distance field); order : ViewpointOrder.
    """
    t = time.perf_counter()
    aim = run_aim(model, formation, viewpoints.viewpoints, params, limits=limits,
                  samples_seed=viewpoints.samples_seed, field=costs.field, order=order.order)
    return PlanAim(aim, aim.report(), {"aim": time.perf_counter() - t})


def photo_cameras(aim: CameraAim) -> tuple[np.ndarray, np.ndarray]:
    """The cameras that take photos: positions (k, 3) and frames (k, 3, 3)."""
    sel = aim.photo.reshape(-1)
    return aim.positions_m.reshape(-1, 3)[sel], aim.frames.reshape(-1, 3, 3)[sel]


__all__ = ["PlanAim", "PlanSpacing", "aim_stage", "choose_formation_spacing", "photo_cameras",
           "run_aim"]

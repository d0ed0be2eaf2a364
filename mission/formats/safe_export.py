"""Export only what keeps its clearance: build, measure the written plans, repair, refuse.

:func:`build_safe_missions` is what ``plan-mission`` exports with:

1. :func:`mission.formats.export.build_missions` computes every drone's ``.plan`` in
   memory (the router's detours, the per-drone leg routes, the transit around the
   structure: everything the mission builder does to keep the margin);
2. :func:`mission.formats.plan_clearance.check_plan_files` measures the legs of those
   ``.plan`` texts against the structure, independently of how they were made;
3. for every leg closer than ``mission.safety_margin_m`` the viewpoint it serves is
   dropped (:func:`planner.pipeline.prune.drop_viewpoints`): for an approach leg the
   sortie's first viewpoint, for a return leg its last, for an inspection leg whichever
   of the two viewpoints around it is nearer to where the leg comes closest; the plan
   is built and measured again, up to ``max_rounds`` times and at most
   ``mission.max_dropped_fraction`` of the viewpoints;
4. if legs are still too close, :class:`mission.formats.plan_clearance.ClearanceRefused`
   lists them, one line each, and nothing is written; with ``allow_violations`` (the
   CLI's ``--allow-clearance-violations``) the last plan is exported with the violations
   reported.

The coverage the dropped viewpoints cost is measured on the same samples before and
after (:func:`planner.pipeline.prune.coverage_lost`) and reported with them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.formats.export import BuiltMissions, build_missions
from mission.formats.plan_clearance import (
    ClearanceRefused,
    check_plan_files,
    violation_lines,
)
from mission.paths.checks import SurfaceIndex

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SafeMissions:
    """What :func:`build_safe_missions` exports.

    built : the mission files (in memory) of ``plan``.
    plan : the plan they were made from (the input, or it without the dropped viewpoints).
    clearance : the independent check's report of ``built`` (:func:`check_plan_files`),
        with ``rounds``, ``dropped`` (one entry per dropped viewpoint) and
        ``coverage_lost`` (None when nothing was dropped).
    """

    built: BuiltMissions
    plan: Any
    clearance: dict


def _drop_for(violations: list[dict], built: BuiltMissions) -> dict[int, dict]:
    """Visiting-order position -> the violation it is dropped for (see the module docstring)."""
    by_index = {s.index: s for s in built.sorties}
    out: dict[int, dict] = {}
    for v in violations:
        s = by_index.get(int(v["sortie"]))
        if s is None:
            continue
        drone = int(v["drone"]) - 1
        if not 0 <= drone < s.points_m.shape[0]:
            continue
        ins = np.flatnonzero(np.asarray(s.order_pos) >= 0)
        if len(ins) == 0:
            continue
        w = min(int(v["leg"]), s.points_m.shape[1] - 1)
        if v["phase"] == "approach":
            pick = ins[0]
        elif v["phase"] == "return":
            pick = ins[-1]
        else:
            before, after = ins[ins <= w - 1], ins[ins >= w]
            cands = [c for c in (before[-1] if len(before) else None, after[0] if len(after) else None) if c is not None]
            at = np.asarray(v["at"] if v["at"] is not None else v["to_m"], dtype=np.float64)
            pick = min(cands, key=lambda c: float(np.linalg.norm(s.points_m[drone, c] - at)))
        pos = int(s.order_pos[pick])
        out.setdefault(pos, v)
    return out


def build_safe_missions(plan, scenario, *, allow_violations: bool = False, max_rounds: int = 8,
                        max_drop_frac: float | None = None, with_plot: bool = True) -> SafeMissions:
    """Build the mission files of ``plan`` that keep the margin (see the module docstring).

    Parameters
    ----------
    plan : planner.pipeline.PlanResult
    scenario : mission.config.scenario.Scenario
    allow_violations : export the last plan even if legs are still too close.
    max_rounds : builds at most (the first one included).
    max_drop_frac : most viewpoints dropped, as a fraction of the plan's (default
        ``mission.max_dropped_fraction``).

    Raises
    ------
    ClearanceRefused
        Legs closer than the margin remain and ``allow_violations`` is False.
    """
    from planner.pipeline.prune import coverage_lost, drop_viewpoints
    from planner.routing import RouteCache

    mp = scenario.mission
    surface = SurfaceIndex(plan.mesh, mp.clearance_step_m, rng=np.random.default_rng(int(scenario.solver.seed)))
    cache = RouteCache(plan.router) if plan.router is not None else None
    frac = float(getattr(mp, "max_dropped_fraction", 0.15) if max_drop_frac is None else max_drop_frac)
    budget = int(frac * len(plan.order))
    original = plan
    dropped: list[dict] = []
    built = verdict = None
    for rounds in range(1, max(1, int(max_rounds)) + 1):
        built = build_missions(plan, scenario, with_plot=False)
        verdict = check_plan_files(built.files, surface, origin=scenario.origin, margin_m=mp.safety_margin_m,
                                   step_m=mp.clearance_step_m, min_alt_m=mp.min_alt_m)
        if verdict["pass"] or rounds == max_rounds:
            break
        drops = _drop_for(verdict["violations"], built)
        if not drops or len(dropped) + len(drops) > budget or len(drops) >= len(plan.order):
            break
        for pos, v in sorted(drops.items()):
            dropped.append({"viewpoint_m": [round(float(x), 3) for x in plan.leader_points_m[pos]],
                            "look": [round(float(x), 4) for x in plan.leader_look[pos]],
                            "round": rounds, "for": {k: v[k] for k in ("file", "leg", "phase", "min_distance_m")}})
        log.info("clearance: round %d: %d leg(s) under the margin, dropping %d viewpoint(s)",
                 rounds, len(verdict["violations"]), len(drops))
        plan = drop_viewpoints(plan, sorted(drops), cache=cache)
    if with_plot:  # the plot of the plan exported (the same title as build_missions's)
        from mission.formats.mission_view import mission_view
        from mission.formats.plot_missions import render_missions_png

        built.files["missions.png"] = render_missions_png(
            plan.mesh, mission_view(built.doc), axis_length_m=scenario.camera.distance_m,
            title=f"{scenario.name}: {built.doc['n_drones']} UAVs, {len(built.sorties)} sortie(s)")
        built.summary["files"] = sorted(built.files)
    report = dict(verdict)
    report["rounds"] = rounds
    report["dropped"] = dropped
    report["coverage_lost"] = (coverage_lost(original, plan, params=getattr(scenario, "coverage", None))
                               if dropped else None)
    if dropped:
        log.warning("clearance: %d viewpoint(s) dropped (no safe way to fly them): coverage %.1f%% -> %.1f%%",
                    len(dropped), 100 * report["coverage_lost"]["before"]["overall"],
                    100 * report["coverage_lost"]["after"]["overall"])
    if not verdict["pass"]:
        lines = violation_lines(verdict)
        if not allow_violations:
            raise ClearanceRefused(lines, report, margin_m=mp.safety_margin_m)
        for line in lines:
            log.warning("clearance (allowed): %s", line)
    return SafeMissions(built=built, plan=plan, clearance=report)


__all__ = ["SafeMissions", "build_safe_missions"]

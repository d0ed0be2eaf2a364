"""Per-drone mission files from a plan.

``export_missions(plan, scenario, out_dir)`` is called by ``plan-mission`` with the
staging folder (files written there are moved into OUT atomically at the end); it
returns a JSON-able summary that goes into report.json under ``missions``.

Everything is computed and checked in memory first; files are written only when
nothing stopped, each one atomically:

1. :func:`mission.paths.build.build_paths`: every drone's flight (formation slots and
   aim, launch points, slots, per-drone leg routes, sorties and transit) and the safety
   checks; an operator stop (:class:`mission.errors.CheckError`, a failed check named
   in ``mission.fail_on``) raises there and nothing is written;
2. :func:`mission.formats.dialects.sortie_items`: each drone's items per sortie in the
   autopilot's dialect;
3. files: ``uav{i}.plan`` and ``uav{i}.waypoints`` (``uav{i}_s{k}.*`` with several
   sorties), ``missions.json`` (:mod:`mission.formats.missions_json`), ``missions.png``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mission.formats.dialects import sortie_items
from mission.formats.missions_json import (
    dumps_missions,
    mission_summary,
    missions_document,
    sortie_entry,
)
from mission.formats.plan_file import dumps_plan, write_atomic
from mission.formats.waypoints_file import dumps_waypoints
from mission.paths.build import MissionPaths, build_paths
from mission.paths.sorties import SortiePath

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BuiltMissions:
    """Everything export writes, computed in memory.

    files : name -> text (or bytes for the PNG).
    summary : the JSON-able summary returned to plan-mission.
    doc : the missions.json document.
    sorties : the SortiePaths (for plots and tests).
    launch_m : (n_uav, 3) float.
    """

    files: dict[str, Any]
    summary: dict[str, Any]
    doc: dict[str, Any]
    sorties: list[SortiePath]
    launch_m: np.ndarray


def mission_files(paths: MissionPaths, scenario) -> tuple[dict[str, str], list[list[dict]]]:
    """Every drone's ``.plan`` and ``.waypoints`` per sortie, and their missions.json entries.

    Returns ``files`` (name -> text) and, per drone, the :func:`sortie_entry` of each sortie.
    """
    checks = paths.checks
    fence = {"polygons": [{"inclusion": True, "polygon": list(zip(checks.fence_lat_deg.tolist(),
                                                                  checks.fence_lon_deg.tolist()))}], "circles": []}
    files: dict[str, str] = {}
    per_drone = []
    multi = len(paths.sorties) > 1
    for i in range(paths.inspection.n_uav):
        entries = []
        for s in paths.sorties:
            stem = f"uav{i + 1}_s{s.index}" if multi else f"uav{i + 1}"
            plan_i, nav_seq, geo = sortie_items(s, i, profile=scenario.vehicle, origin=scenario.origin, fence=fence)
            files[f"{stem}.plan"] = dumps_plan(plan_i)
            files[f"{stem}.waypoints"] = dumps_waypoints(plan_i)
            entries.append(sortie_entry(s, i, stem=stem, n_items=len(plan_i.items), nav_seq=nav_seq, geo=geo,
                                        order=paths.inspection.order, slot=paths.sequence.slot,
                                        min_separation_m=scenario.mission.min_separation_m))
        per_drone.append(entries)
    return files, per_drone


def build_missions(plan, scenario, *, with_plot: bool = True) -> BuiltMissions:
    """Compute, check and render every mission file of a plan (no file is written).

    Parameters
    ----------
    plan : planner.pipeline.PlanResult
    scenario : mission.config.scenario.Scenario
    with_plot : bool
        Render missions.png.

    Returns
    -------
    BuiltMissions

    Raises
    ------
    CheckError
        A check named in ``scenario.mission.fail_on`` failed.
    MissionError
        The plan is unusable (empty, NaN, mismatched shapes).
    """
    paths = build_paths(plan, scenario)
    files: dict[str, Any]
    files, per_drone = mission_files(paths, scenario)
    doc = missions_document(paths, scenario, per_drone)
    files["missions.json"] = dumps_missions(doc)
    if with_plot:
        from mission.formats.mission_view import mission_view
        from mission.formats.plot_missions import render_missions_png

        files["missions.png"] = render_missions_png(
            plan.mesh, mission_view(doc), axis_length_m=scenario.camera.distance_m,
            title=f"{scenario.name}: {doc['n_drones']} UAVs, {len(paths.sorties)} sortie(s)")
    summary = mission_summary(paths, doc, files, plan)
    return BuiltMissions(files=files, summary=summary, doc=doc, sorties=paths.sorties, launch_m=paths.launch.launch_m)


def write_files(files: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write each file atomically into ``out_dir`` (text as UTF-8, bytes as is)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, content in files.items():
        path = out / name
        write_atomic(path, content)
        written.append(path)
    return written


def export_missions(plan: Any, scenario: Any, out_dir: Path) -> dict[str, Any]:
    """Write uavN.plan, uavN.waypoints, missions.json and the drone-path plot into ``out_dir``.

    Parameters
    ----------
    plan : planner.pipeline.PlanResult
    scenario : mission.config.scenario.Scenario
    out_dir : Path
        Staging folder (created if missing).

    Returns
    -------
    dict
        A summary for report.json (files, waypoints per drone, flight times, sorties,
        minimum clearance and separation, which checks passed).

    Raises
    ------
    CheckError
        An operator stop (see the module docstring); nothing is written.
    """
    built = build_missions(plan, scenario)
    write_files(built.files, Path(out_dir))
    log.info(
        "missions: %d drones, %d sortie(s), %s waypoints, flight %s s, min clearance %s m, min separation %s m",
        built.summary["n_drones"],
        built.summary["n_sorties"],
        built.summary["waypoints_per_drone"],
        built.summary["flight_time_s"],
        None if built.summary["min_clearance_m"] is None else round(built.summary["min_clearance_m"], 2),
        None if built.summary["min_separation_m"] is None else round(built.summary["min_separation_m"], 2),
    )
    return built.summary


__all__ = ["BuiltMissions", "build_missions", "export_missions", "mission_files", "write_files"]

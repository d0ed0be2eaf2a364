"""``plan-mission``: plan a formation inspection from a scenario file.

::

    plan-mission [SCENARIO] [-o OUT] [--seed N] [--runs K] [--solver NAME] [--compare]

Without SCENARIO the built-in ``small_tower`` scenario is planned. Writes into OUT
(default ``out/<scenario name>``), atomically: ``report.json``, ``leader_path.csv``,
``model.ply``, ``viewpoints.png``, ``inspection_path.png`` (the paper's straight legs),
``inspection_path_routed.png`` (with the detours, if any), ``convergence.png``, the
per-drone mission files of :func:`mission.formats.export.export_missions`, and the views
of those missions: ``plan.mcap`` (the 3D scene for Foxglove,
:mod:`mission.formats.scene`) and ``missions.kml`` (Google Earth, :mod:`mission.formats.kml`),
both drawn from the missions.json written. Prints a summary like
the paper's Table I: per solver the paper's J (eq. 7 on straight legs, as in Table I) and
the J as flown (each run's order, BAF's too, routed around the structure; F of eq. 8 along
the final polylines), each with its improvement over BAF; the search's internal objective is only in
report.json (``objective_*``, see ``objective_note``). Legs in pockets narrower than the
clearance (relaxed or unroutable) are counted in the summary and listed, with their least
distance, in report.json ``routing.tight_legs``.

Clearance is a hard rule: the written ``.plan`` files are measured against the structure
(:mod:`mission.formats.plan_clearance`), viewpoints that cannot be flown safely are
dropped (:mod:`mission.formats.safe_export`), and a plan that still has a leg closer
than ``mission.safety_margin_m`` is not written: exit 2, one line per offending leg
(file, drone, sortie, leg, distance, phase), unless ``--allow-clearance-violations``.

Before planning, the work the scenario asks for is estimated from the model and the
settings (:mod:`planner.budget`) and a plan over budget is refused with the field to
change; planning itself has a wall-time budget (``--max-time``, default
:data:`DEFAULT_MAX_TIME_S`), and on a terminal each stage is shown as it starts. OUT is
written whole beside itself and swapped in at once (:mod:`mission.formats.outputs`),
sealed with a manifest in missions.json (:mod:`mission.formats.manifest`); without
``-o`` it is ``out/<name>``, and the name cannot leave ``out/``.

Exit status (one line on stderr for every non-zero status, never a traceback):

===  ===================================================================="""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mission.config.scenario import Scenario, load_scenario
from mission.errors import MissionError
from mission.formats.export import write_files
from mission.formats.kml import missions_kml
from mission.formats.manifest import seal_plan_set
from mission.formats.mission_view import mission_view
from mission.formats.outputs import staged_output, write_json, write_leader_csv
from mission.formats.plan_clearance import ClearanceRefused
from mission.formats.plan_file import write_atomic
from mission.formats.safe_export import build_safe_missions
from mission.formats.scene import plan_scene
from mission.paths.launch import resolve_home
from mission.telemetry.plan_log import PLAN_LOG_NAME, write_plan_log
from planner.aim import AimLimits
from planner.budget import check_budget, model_size
from planner.errors import ParamError, PlannerError
from planner.model_io import load_model
from planner.pipeline import PlanResult, PlanSettings, plan
from planner.solve import SOLVERS

log = logging.getLogger("plan-mission")
PROG = "plan-mission"
#: The default wall-time budget of planning (seconds; the twin tower with --compare
#: plans in a few minutes on two cores).
DEFAULT_MAX_TIME_S = 1800.0
#: The root of the default output folders (``out/<scenario name>``).
OUT_ROOT = Path("out")


class PlanTimeout(PlannerError):
    """Planning ran past its wall-time budget."""


class Terminated(BaseException):
    """SIGTERM: unwind (the staging folder is removed) and exit 143."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Plan a cooperative UAV inspection mission.")
    p.add_argument("scenario", nargs="?", help="scenario YAML (default: the built-in small_tower)")
    p.add_argument("-o", "--out", help="output folder (default: out/<scenario name>)")
    p.add_argument("--seed", type=int, help="base seed (runs use seed, seed+1, ...)")
    p.add_argument("--runs", type=int, help="runs of the stochastic solvers (paper: 10)")
    p.add_argument("--solver", choices=SOLVERS, help="solver whose path is used")
    p.add_argument("--compare", action="store_true", help="run aco, aco-paper and baf")
    p.add_argument("--max-time", type=float, default=DEFAULT_MAX_TIME_S, metavar="S",
                   help=f"wall-time budget of planning in seconds (default {DEFAULT_MAX_TIME_S:g})")
    p.add_argument("--allow-clearance-violations", action="store_true",
                   help="write the plan even if legs pass closer than mission.safety_margin_m to the structure")
    p.add_argument("-v", "--verbose", action="store_true", help="log each stage")
    return p


class _Bar:
    """tqdm progress bar fed by the pipeline's progress callback.

    ``total`` is the solver's iteration cap, but ``aco`` usually stops earlier (on
    stagnation or its work budget): the pipeline then calls once more with
    ``done == total == iterations run``, and the bar is completed and closed.
    """

    def __init__(self, *, file: Any = None, disable: bool | None = None) -> None:
        """file : stream (default sys.stderr); disable : tqdm's (None: off unless a TTY)."""
        from tqdm import tqdm

        self._tqdm = tqdm
        self._file = file
        self._disable = disable
        self.bar = None
        self.stage = None

    def __call__(self, stage: str, done: int, total: int, best: float) -> None:
        if stage != self.stage:
            self.close()
            self.stage = stage
            self.bar = self._tqdm(total=total, desc=stage, unit="it", leave=False,
                                  file=self._file if self._file is not None else sys.stderr,
                                  disable=self._disable, mininterval=0.25)
        if self.bar is None:  # a stage that already finished reports again
            return
        if self.bar.total != total:
            self.bar.total = total
        self.bar.set_postfix(best=f"{best:.1f}", refresh=False)
        self.bar.update(done - self.bar.n)
        if done >= total:  # the run is over (early stop or last iteration)
            self.bar.refresh()
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class _Stages:
    """Tells the user which stage is running: a line per stage on stderr when it is a
    terminal (else only in the ``-v`` log), and the stage the time budget ran out in."""

    def __init__(self, *, tty: bool | None = None) -> None:
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.t0 = time.perf_counter()
        self.current = "start"

    def __call__(self, name: str) -> None:
        self.current = name
        log.info("stage: %s", name)
        if self.tty:
            print(f"{PROG}: [{time.perf_counter() - self.t0:6.1f} s] {name}", file=sys.stderr, flush=True)


class _TimeBudget:
    """Raises :class:`PlanTimeout` in the main thread after ``seconds`` of wall time
    (SIGALRM); a no-op outside the main thread or for an infinite budget."""

    def __init__(self, seconds: float, stages: _Stages) -> None:
        self.seconds = seconds
        self.stages = stages
        self.armed = False

    def _fire(self, signum, frame) -> None:
        raise PlanTimeout(f"planning took longer than its {self.seconds:g} s budget (in stage: "
                          f"{self.stages.current}); raise --max-time, or ask for less work "
                          "(solver.runs, camera.distance_m, coverage.samples)")

    def __enter__(self) -> "_TimeBudget":
        if math.isfinite(self.seconds) and threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGALRM, self._fire)
            signal.setitimer(signal.ITIMER_REAL, self.seconds)
            self.armed = True
        return self

    def __exit__(self, *exc) -> None:
        if self.armed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old)
            self.armed = False


def output_dir(args_out: str | None, scenario: Scenario) -> Path:
    """OUT: ``-o`` as given, or ``out/<name>``, which must stay inside ``out/``."""
    if args_out:
        return Path(args_out)
    out = OUT_ROOT / scenario.name
    root = OUT_ROOT.resolve()
    if out.resolve().parent != root:  # the scenario loader already refuses such names
        raise MissionError(f"{scenario.source}: name: {scenario.name!r} would write outside {OUT_ROOT}/")
    return out


def build_report(scenario: Scenario, result: PlanResult, chosen: str, seeds: list[int],
                 timings: dict[str, float]) -> dict[str, Any]:
    """The JSON-able report.json content."""
    mesh = result.mesh
    f = result.formation
    vp = result.viewpoints
    return {
        "scenario": {"name": scenario.name, "source": scenario.source, "description": scenario.description},
        "model": {
            "source": scenario.model.label,
            "faces": int(len(mesh.faces)),
            "vertices": int(len(mesh.vertices)),
            "extents_m": [float(x) for x in mesh.extents],
            "bounds_m": mesh.bounds.tolist(),
            "watertight": bool(mesh.is_watertight),
            "area_m2": float(mesh.area),
        },
        "formation": {
            "footprint_h_m": f.footprint_h_m,
            "footprint_w_m": f.footprint_w_m,
            "h_f_m": f.h_f_m,
            "w_f_m": f.w_f_m,
            "offsets_m": f.offsets_m.tolist(),
            "n_uav": f.n_uav,
            "camera": dataclasses.asdict(f.require_camera()),  # replay-flight's flown coverage
            "spacing": scenario.formation.spacing,
            "scale_w": f.scale_w,
            "scale_h": f.scale_h,
        },
        "viewpoints": {
            "count": len(vp),
            "mode": scenario.viewpoints.mode,
            "layers": int(len(np.unique(vp.layer))),
            "roof": int(vp.roof.sum()) if vp.roof is not None else 0,
            "slice_heights_m": [] if vp.heights_m is None else [float(z) for z in vp.heights_m],
        },
        "solver": {"chosen": chosen, "seeds": seeds, "w1": scenario.solver.w1, "w2": scenario.solver.w2,
                   "endpoints": scenario.solver.endpoints},
        "solvers": result.solver_runs,
        "home_m": None if result.home_m is None else [float(x) for x in result.home_m],
        "coverage": None if result.coverage is None
        else {**result.coverage, "params": dataclasses.asdict(scenario.coverage)},
        "aim": result.aim_report,
        "spacing": result.spacing,
        "routing": result.routing,
        "timings_s": timings,
    }


def aim_limits(scenario: Scenario) -> AimLimits:
    """What the drones allow the planner's aim and spacing: the vehicle's gimbal pitch range,
    the mission's safety margin (or the viewpoints' follower clearance, if larger) and
    minimum separation."""
    v, mp = scenario.vehicle, scenario.mission
    return AimLimits(pitch_min_deg=v.gimbal_pitch_min_deg, pitch_max_deg=v.gimbal_pitch_max_deg,
                     clearance_m=max(mp.safety_margin_m, scenario.viewpoints.follower_clearance_m),
                     min_separation_m=mp.min_separation_m)


def aim_lines(result: PlanResult) -> list[str]:
    """The summary's lines on the cameras' aim and the formation's spacing."""
    a, lines = result.aim_report, []
    if a:
        def pct(x):
            return "n/a" if x is None else f"{100 * x:.0f}%"

        def deg(x):
            return "n/a" if x is None else f"{x:.1f} deg"

        def pct1(x):
            return "n/a" if x is None else f"{100 * x:.1f}%"

        p = a["parallel"]
        lines.append(
            f"aim ({a['mode']}): {a['photos']} photos of {a['cameras']} cameras, {a['no_structure']} see no structure"
            + (" (no photo)" if a["mode"] == "per_drone" else "")
            + f"; axis on the structure {pct(a['photos_axis_on_structure'])}, incidence median "
            f"{deg(a['photos_incidence_median_deg'])}, 90th percentile {deg(a['photos_incidence_p90_deg'])}"
            + (f" (parallel cameras: {pct(p['axis_on_structure'])}, {deg(p['incidence_median_deg'])}, "
               f"{deg(p['incidence_p90_deg'])})" if a["mode"] == "per_drone" else "")
        )
        by_aim = (result.coverage or {}).get("by_aim")
        if by_aim:
            lines.append("coverage overall by aim: "
                         + ", ".join(f"{m} {pct1(c['overall'])}" for m, c in by_aim.items()))
    sp = result.spacing
    if sp and sp.get("message"):
        lines.append(sp["message"])
    return lines


def _m(x: float | None) -> str:
    return "n/a" if x is None else ("inside" if x < 0 else f"{x:.1f} m")


def summary_table(result: PlanResult, *, chosen: str) -> str:
    """A Table-I-like summary: per solver, runs, the paper's J (eq. 7 on straight legs, Table I:
    mean, std, improvement vs BAF), the J as flown (the routed legs after shortcutting,
    F along the final polylines; BAF's own order routed the same way: mean, std,
    improvement vs BAF) and the path length. The search's internal objective is only in
    report.json (``objective_*``, labelled ``objective_note``)."""
    runs = result.solver_runs
    flown = all("J_flown_mean" in s for s in runs.values())
    lines = [f"{'solver':<10} {'runs':>4} {'J paper':>10} {'std':>8} {'vs BAF %':>9}"
             + (f" {'J flown':>10} {'std':>8} {'vs BAF %':>9}" if flown else "") + f" {'length m':>10}"]
    for name, s in runs.items():
        imp = s.get("improvement_vs_baf_pct")
        mark = "*" if name == chosen else " "
        line = (f"{name + mark:<10} {s['runs']:>4} {s['J_mean']:>10.1f} {s['J_std']:>8.1f} "
                f"{'' if imp is None else f'{imp:.1f}':>9}")
        if flown:
            fimp = s.get("improvement_vs_baf_flown_pct")
            line += (f" {s['J_flown_mean']:>10.1f} {s['J_flown_std']:>8.1f} "
                     f"{'' if fimp is None else f'{fimp:.1f}':>9}")
        lines.append(line + f" {s['length_m_mean']:>10.1f}")
    lines.append("(J paper: eq. 7 on straight legs, as in Table I; J flown: the same F (eq. 8) along the legs as flown, "
                 "detours around the structure included; vs BAF: improvement over BAF's own order, same routing)")
    if all("J_matlab_mean" in s for s in runs.values()):
        lines.append("on the scale of the paper's printed Table I (the authors' MATLAB cost, not eq. 7): "
                     + ", ".join(f"{name} {s['J_matlab_mean']:.4g}" for name, s in runs.items()))
    vp = result.viewpoints
    f = result.formation
    lines.append(f"viewpoints: {len(vp)}   formation footprint: {f.w_f_m:.2f} m x {f.h_f_m:.2f} m")
    c = result.coverage
    if c:
        def pct(x):
            return "n/a" if x is None else f"{100 * x:.1f}%"
        lines.append(
            f"coverage ({c['mode']}): overall {pct(c['overall'])}, vertical {pct(c['vertical'])}, "
            f"upward {pct(c['upward'])}, downward {pct(c['downward'])}"
            + (f"; reachable head-on {pct(c['reachable'])}" if c.get("reachable") is not None else "")
        )
        for mode, m in c.get("by_mode", {}).items():
            if mode != c["mode"]:
                lines.append(f"coverage ({mode}, {m['viewpoints']} viewpoints): overall {pct(m['overall'])}, "
                             f"vertical {pct(m['vertical'])}, upward {pct(m['upward'])}")
        e = c.get("exposed")
        if e:
            u = e["unseen"]
            lines.append(
                f"exposed surface seen ({c['mode']}): overall {pct(e['overall'])}, walls {pct(e['walls'])}, "
                f"tilted {pct(e['tilted'])}, upward {pct(e['upward'])}, downward {pct(e['downward'])}; "
                f"of the reachable surface {pct(e['of_reachable'])}"
            )
            lines.append(
                f"unseen (of the whole surface): occluded {pct(u['occluded'])}, facing down {pct(u['facing_down'])}, "
                f"too narrow for the formation {pct(u['too_narrow'])}, reachable but not covered {pct(u['not_covered'])}"
            )
            for mode, m in c.get("by_mode", {}).items():
                if mode != c["mode"] and m.get("exposed"):
                    oe = m["exposed"]
                    lines.append(f"exposed surface seen ({mode}, {m['viewpoints']} viewpoints): overall "
                                 f"{pct(oe['overall'])}, walls {pct(oe['walls'])}, tilted {pct(oe['tilted'])}, "
                                 f"upward {pct(oe['upward'])}")
    top = getattr(vp, "topup_report", None)
    if top:
        def pct1(x):
            return "n/a" if x is None else f"{100 * x:.1f}%"

        lines.append(
            f"top-up: {top['added']} viewpoint(s) added (target {100 * top['target_coverage']:.0f}% of the reachable "
            f"surface, at most {top['budget']}; on its own samples {pct1(top['of_reachable_before'])} -> "
            f"{pct1(top['of_reachable_after'])})"
        )
    r = result.routing
    if r:
        lines.append(
            f"legs ({r['legs']}): straight (paper) {r['blocked_straight']} blocked "
            f"({r['through_structure_straight']} through the structure), J {r['J_straight']:.1f}, "
            f"{r['length_straight_m']:.1f} m, min distance {_m(r['min_distance_straight_m'])}"
        )
        if r["mode"] == "detour":
            lines.append(
                f"legs routed (clearance {r['clearance_m']:.1f} m): {r['detoured']} detoured, "
                f"{r['blocked_after']} still blocked, J {r['J_routed']:.1f} ({r['J_increase_pct']:+.1f}%), "
                f"{r['length_routed_m']:.1f} m, min distance {_m(r['min_distance_flown_m'])}, "
                f"{r['wall_s']['total']:.1f} s"
            )
            tight = r.get("tight_legs") or []
            if tight:
                n_rel = sum(t["kind"] == "relaxed" for t in tight)
                worst = min(tight, key=lambda t: t["min_distance_m"])
                lines.append(
                    f"tight legs (pockets narrower than the clearance): {n_rel} relaxed, {len(tight) - n_rel} "
                    f"unroutable, least distance {_m(worst['min_distance_m'])} (leg {worst['leg']}); "
                    "listed in report.json routing.tight_legs"
                )
        else:
            lines.append("legs flown straight (routing.mode: straight, the paper's)")
    lines.extend(aim_lines(result))
    lines.append("(* = path written to leader_path.csv)")
    return "\n".join(lines)


def write_mission_views(stage: Path, mesh: Any, scenario: Scenario) -> dict[str, float]:
    """``missions.kml`` and ``plan.mcap`` from the staged missions.json; their write times (s)."""
    view = mission_view(json.loads((stage / "missions.json").read_text(encoding="utf-8")),
                        source=str(stage / "missions.json"))
    t = time.perf_counter()
    write_atomic(stage / "missions.kml", missions_kml(view))
    t_kml = time.perf_counter() - t
    t = time.perf_counter()
    scene = plan_scene(mesh.vertices, mesh.faces, view, axis_length_m=scenario.camera.distance_m, t_ns=time.time_ns())
    write_plan_log(stage / PLAN_LOG_NAME, scene, metadata={"scenario": scenario.name, "model": scenario.model.label})
    return {"missions_kml": t_kml, "plan_mcap": time.perf_counter() - t}


def plan_settings(scenario: Scenario, solver) -> PlanSettings:
    """The planner's settings of ``scenario``, with the mission's margin as the floor of the
    router's (``routing.margin_m``) and of the followers' clearance at the viewpoints
    (``viewpoints.follower_clearance_m``, unless 0: off): the export enforces
    ``mission.safety_margin_m``, so the plan is made for it."""
    m = scenario.mission.safety_margin_m
    vp, rt = scenario.viewpoints, scenario.routing
    if 0 < vp.follower_clearance_m < m:
        vp = dataclasses.replace(vp, follower_clearance_m=m)
    if rt.margin_m < m:
        rt = dataclasses.replace(rt, margin_m=m)
    return PlanSettings(camera=scenario.camera, formation=scenario.formation, viewpoints=vp,
                        coverage=scenario.coverage, solver=solver, routing=rt, aim=scenario.aim)


def clearance_line(c: dict[str, Any]) -> str:
    """One line on the independent clearance check of the written plans."""
    line = (f"clearance (the written .plan legs): {c['legs_checked']} legs, closest {_m(c['min_clearance_m'])}, "
            f"margin {c['margin_m']:g} m, {len(c['violations'])} under it")
    if c.get("dropped"):
        lost = c["coverage_lost"]
        line += (f"; {len(c['dropped'])} viewpoint(s) dropped (no safe way to fly them), coverage "
                 f"{100 * lost['before']['overall']:.1f}% -> {100 * lost['after']['overall']:.1f}%, exposed surface "
                 f"seen {100 * lost['before']['exposed']['overall']:.1f}% -> "
                 f"{100 * lost['after']['exposed']['overall']:.1f}%")
    return line


def run(args: argparse.Namespace) -> int:
    t_all = time.perf_counter()
    stages = _Stages()
    if not (args.max_time > 0):
        raise MissionError(f"--max-time must be > 0 seconds, got {args.max_time}")
    stages("reading the scenario")
    scenario = load_scenario(args.scenario)
    try:
        solver = scenario.solver
        changes: dict[str, Any] = {}
        if args.seed is not None:
            changes["seed"] = args.seed
        if args.runs is not None:
            changes["runs"] = args.runs
        if args.solver is not None:
            changes["name"] = args.solver
        solver = dataclasses.replace(solver, **changes)
    except ParamError as e:
        raise MissionError(f"--{e.field}: {e.reason}") from e
    scenario = dataclasses.replace(scenario, solver=solver)
    out = output_dir(args.out, scenario)
    names = list(SOLVERS) if args.compare else [solver.name] + ([] if solver.name == "baf" else ["baf"])
    seeds = [solver.seed + i for i in range(solver.runs)]

    with _TimeBudget(args.max_time, stages):
        stages("loading the model")
        t = time.perf_counter()
        mesh = load_model(scenario.model)
        timings = {"load_model": time.perf_counter() - t}
        log.info("model %s: %d faces, extents %s m", scenario.model.label, len(mesh.faces), np.round(mesh.extents, 2))
        stages("estimating the work")
        size = model_size(mesh.vertices, mesh.faces, roof_max_tilt_deg=scenario.viewpoints.roof_max_tilt_deg,
                          proxy_max_faces=scenario.coverage.proxy_max_faces)
        try:
            est = check_budget(size, camera=scenario.camera, formation=scenario.formation,
                               viewpoints=scenario.viewpoints, coverage=scenario.coverage, routing=scenario.routing,
                               units=scenario.model.units)
        except PlannerError as e:
            raise MissionError(f"{scenario.source}: {e}") from e
        log.info("work estimate: %s", est.to_dict())
        # the launch point is the mission's, chosen before planning: the planner's order may
        # start and end there (solver.endpoints: home); the exporter flies the same one
        home = resolve_home(mesh, scenario.mission)
        log.info("home (%s): %s m", home.source, np.round(home.position_m, 2).tolist())
        bar = _Bar()
        try:
            result = plan(
                mesh, plan_settings(scenario, solver),
                home_m=home.position_m, rng=np.random.default_rng(solver.seed), solvers=names, seeds=seeds,
                progress=bar, on_stage=stages, aim_limits=aim_limits(scenario),
                drone_z_range_m=(float(home.position_m[2]) + scenario.mission.min_alt_m,
                                 float(home.position_m[2]) + scenario.mission.max_alt_m),
            )
        finally:
            bar.close()
    timings.update(result.timings_s)
    stages("checking the clearance of the written legs")
    t = time.perf_counter()
    safe = build_safe_missions(result, scenario, allow_violations=args.allow_clearance_violations)
    result = safe.plan
    timings["export_missions"] = time.perf_counter() - t
    stages("writing the outputs")
    with staged_output(out, seal=seal_plan_set) as stage:
        t = time.perf_counter()
        write_leader_csv(stage / "leader_path.csv", result.leader_points_m, result.leader_look)
        mesh.export(stage / "model.ply", file_type="ply")
        from mission.formats import plots

        plots.plot_viewpoints(mesh, result.viewpoints, stage / "viewpoints.png",
                              title=f"{scenario.name}: {len(result.viewpoints)} viewpoints")
        plots.plot_path(mesh, result.leader_points_m, stage / "inspection_path.png",
                        home_m=result.home_m if solver.endpoints == "home" else None,
                        title=f"{scenario.name}: {solver.name} path")
        if result.routing and result.routing["detoured"]:
            from planner.routing import flown_path

            flown, _ = flown_path(result.leader_points_m, result.leader_detours)
            r = result.routing
            plots.plot_path(mesh, flown, stage / "inspection_path_routed.png",
                            home_m=result.home_m if solver.endpoints == "home" else None,
                            title=f"{scenario.name}: {solver.name} path, {r['detoured']} of {r['legs']} legs "
                                  f"routed around the structure (J {r['J_straight']:.0f} -> {r['J_routed']:.0f})")
        plots.plot_convergence(result.results, stage / "convergence.png")
        timings["outputs"] = time.perf_counter() - t
        write_files(safe.built.files, stage)
        missions = safe.built.summary
        timings.update(write_mission_views(stage, mesh, scenario))
        missions["files"] = sorted(missions["files"] + ["missions.kml", PLAN_LOG_NAME])
        timings["total"] = time.perf_counter() - t_all
        report = build_report(scenario, result, solver.name, seeds, timings)
        report["missions"] = missions
        report["clearance"] = safe.clearance
        report["work_estimate"] = est.to_dict()
        write_json(stage / "report.json", report)
    print(summary_table(result, chosen=solver.name))
    print(clearance_line(safe.clearance))
    print(f"wrote {out}/ in {timings['total']:.1f} s")
    return 0


def _error(message: str) -> str:
    return f"{PROG}: error: " + " ".join(str(message).split())


def _terminate(signum, frame) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    old_term = None
    if threading.current_thread() is threading.main_thread():
        old_term = signal.signal(signal.SIGTERM, _terminate)
    try:
        return run(args)
    except ClearanceRefused as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        for line in e.lines:
            print(f"{PROG}:   {line}", file=sys.stderr)
        return 2
    except (MissionError, PlannerError) as e:
        print(_error(e), file=sys.stderr)
        return 2
    except MemoryError:
        print(_error("ran out of memory: the model or the settings ask for more than this machine has "
                     "(a finer model.voxel_m, fewer coverage.samples, a smaller model)"), file=sys.stderr)
        return 2
    except RecursionError:
        print(_error("the input is nested too deeply"), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the output folder is as it was", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{PROG}: terminated; the output folder is as it was", file=sys.stderr)
        return 143
    except Exception as e:  # a bug: one line, the traceback with -v
        log.debug("internal error", exc_info=True)
        if args.verbose:
            log.exception("internal error")
        print(f"{PROG}: internal error (a bug, not your input): {type(e).__name__}: "
              + " ".join(str(e).split())[:300] + ("" if args.verbose else "; -v shows the traceback"),
              file=sys.stderr)
        return 1
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":
    sys.exit(main())

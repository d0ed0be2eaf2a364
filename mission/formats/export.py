"""Per-drone mission files from a plan.

``export_missions(plan, scenario, out_dir)`` is called by ``plan-mission`` with the
staging folder (files written there are moved into OUT atomically at the end); it
returns a JSON-able summary that goes into report.json under ``missions``.

Pipeline (everything is computed and checked in memory first; files are written only
when nothing stopped, each one atomically):

1. :func:`mission.paths.formation_paths.follower_waypoints`: the formation's slots at each
   viewpoint (eq. 4); the planner's detour points (``PlanResult.leader_detours``) are
   inserted between viewpoints as transit waypoints without photo, flown in the frame
   of the viewpoint they leave;
2. :func:`mission.paths.gimbal.aim_along`: heading and gimbal pitch at each viewpoint;
3. launch points (:func:`launch_points`), slot assignment
   (:func:`mission.paths.formation_paths.assign_slots`, so legs do not cross when the
   formation turns) and :func:`mission.paths.sorties.split_sorties`: take-off, transit layers,
   inspection, return, landing, synchronised speeds, sorties. ``mission.route_over``
   (default true) keeps the take-off / return legs clear of the structure: with the
   planner's router (``PlanResult.router``) the direct legs are kept where every drone
   clears ``safety_margin_m`` and otherwise the formation flies the leader's
   :func:`planner.routing.route_segment` route plus each drone's offset
   (:class:`mission.paths.sorties.TransitRouter`); without a router (hand-made plans) the
   level legs are raised over the structure as before. ``route_over: false``: direct
   legs, only checked. With a router, each drone's inspection leg that passes closer
   than the margin (pockets narrower than the formation clearance, where the planner
   leaves the leader's leg straight) is routed for that drone alone at the margin and
   the other drones get as many extra points along their own legs
   (:func:`mission.paths.formation_paths.route_drone_legs`; kept only where the drones stay
   ``min_separation_m`` apart; summary ``drone_leg_routes``);
4. :mod:`mission.paths.checks`: clearance, separation, altitude, geofence;
5. :func:`mission.formats.dialects.sortie_items`: the items in the autopilot's dialect;
6. files: ``uav{i}.plan`` and ``uav{i}.waypoints`` (``uav{i}_s{k}.*`` with several
   sorties), ``missions.json``, ``missions.png``.

Operator stops (:class:`mission.errors.CheckError`, nothing written): the checks named
in ``mission.fail_on`` — by default altitude (above ``max_alt_m`` or below
``min_alt_m``), the operator's geofence, and a single viewpoint that does not fit the
battery. Clearance and separation failures are reported (each failing leg is listed in
``missions.json`` with its ``phase``: approach, inspection or return, and logged as a
warning); add them to ``fail_on`` to stop. The heading flown at each viewpoint is the
formation frame's (:func:`planner.formation.formation_frames`, the one the coverage
estimate uses), the gimbal pitch :func:`mission.paths.gimbal.aim_along`'s.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mission.paths.checks import ObstacleTops, SurfaceIndex, check_altitude, check_clearance, check_geofence, check_separation, fence_polygon
from mission.formats.dialects import sortie_items
from mission.errors import CheckError, MissionError
from mission.paths.formation_paths import apply_slots, assign_slots, follower_waypoints, route_drone_legs
from mission.paths.geodetic import model_to_geodetic
from mission.paths.gimbal import aim_along
from mission.formats.plan_file import dumps_plan, write_atomic
from mission.paths.sorties import SortiePath, TransitRouter, split_sorties
from mission.formats.waypoints_file import dumps_waypoints

log = logging.getLogger(__name__)

MISSIONS_JSON_VERSION = 1


# --------------------------------------------------------------------------- launch points
def default_home(mesh_vertices: np.ndarray, first_point_m: np.ndarray, clearance_m: float) -> np.ndarray:
    """A launch point beside the model, on the side of the first viewpoint.

    ``mesh_vertices`` : (k, 3) float; ``first_point_m`` : (3,) float. The point lies
    ``clearance_m`` outside the model's horizontal extent along the direction from the
    model's centre to the first viewpoint, at the model's lowest z.
    """
    v = np.asarray(mesh_vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    c = (lo[:2] + hi[:2]) / 2
    d = np.asarray(first_point_m, dtype=np.float64)[:2] - c
    if np.linalg.norm(d) < 1e-9:
        d = np.array([0.0, -1.0])
    d = d / np.linalg.norm(d)
    reach = float(((v[:, :2] - c) @ d).max())
    xy = c + d * (reach + clearance_m)
    return np.array([xy[0], xy[1], lo[2]])


def launch_points(
    home_m: np.ndarray,
    first_points_m: np.ndarray,
    toward_xy: np.ndarray,
    params,
    n_uav: int,
) -> np.ndarray:
    """Each drone's launch point around ``home_m``.

    Parameters
    ----------
    home_m : (3,) float
        Centre of the layout.
    first_points_m : (n_uav, 3) float
        Each drone's first inspection waypoint (drones are sorted along the launch row
        by where they go, so that transit legs do not cross).
    toward_xy : (2,) float
        A point the row faces (the model's centre).
    params : MissionParams
    n_uav : int

    Returns
    -------
    (n_uav, 3) float
    """
    home = np.asarray(home_m, dtype=np.float64)
    if params.launch_points_m is not None:
        pts = np.asarray(params.launch_points_m, dtype=np.float64)
        if pts.shape != (n_uav, 3):
            raise MissionError(
                f"mission.launch_points_m: must give {n_uav} points [x, y, z] (one per drone), got {len(pts)}"
            )
        return pts
    fwd = np.asarray(toward_xy, dtype=np.float64) - home[:2]
    if np.linalg.norm(fwd) < 1e-9:
        fwd = np.array([0.0, 1.0])
    fwd = fwd / np.linalg.norm(fwd)
    left = np.array([-fwd[1], fwd[0]])
    s = params.launch_spacing_m
    first = np.asarray(first_points_m, dtype=np.float64)
    rank_left = np.argsort(np.argsort((first[:, :2] - home[:2]) @ left, kind="stable"), kind="stable")
    out = np.empty((n_uav, 3))
    if params.launch_layout == "line":
        for i in range(n_uav):
            xy = home[:2] + left * (rank_left[i] - (n_uav - 1) / 2) * s
            out[i] = [xy[0], xy[1], home[2]]
        return out
    cols = int(math.ceil(math.sqrt(n_uav)))
    rows = int(math.ceil(n_uav / cols))
    order = np.argsort((first[:, :2] - home[:2]) @ left, kind="stable")
    for r_pos, i in enumerate(order):
        col, row = r_pos // rows, r_pos % rows
        xy = home[:2] + left * (col - (cols - 1) / 2) * s - fwd * (row - (rows - 1) / 2) * s
        out[i] = [xy[0], xy[1], home[2]]
    return out


# --------------------------------------------------------------------------- building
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


def _arr(plan, name: str, shape_tail: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(getattr(plan, name), dtype=np.float64)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail or len(a) == 0:
        raise MissionError(f"plan.{name}: expected shape (n, {', '.join(map(str, shape_tail))}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MissionError(f"plan.{name}: contains NaN or infinite values")
    return a


def _r(v: float, nd: int = 3) -> float:
    return round(float(v), nd)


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
    mp, prof, origin = scenario.mission, scenario.vehicle, scenario.origin
    lead = _arr(plan, "leader_points_m", (3,))
    look = _arr(plan, "leader_look", (3,))
    if len(look) != len(lead):
        raise MissionError(f"plan.leader_look has {len(look)} rows, plan.leader_points_m {len(lead)}")
    offsets = np.asarray(plan.formation.offsets_m, dtype=np.float64).reshape(-1, 3)
    if len(offsets) == 0 or not np.all(np.isfinite(offsets)):
        raise MissionError("plan.formation.offsets_m: needs one finite (x, y, z) offset per drone")
    n_uav, n = len(offsets), len(lead)
    order = np.asarray(plan.order, dtype=np.int64).reshape(-1) if plan.order is not None else np.arange(n)
    if len(order) != n:
        order = np.arange(n)

    # 1-2: formation waypoints and aiming
    fw = follower_waypoints(lead, look, offsets, tilt=mp.formation_tilt)
    aim = aim_along(look, pitch_min_deg=prof.gimbal_pitch_min_deg, pitch_max_deg=prof.gimbal_pitch_max_deg)
    n_clamped = int(aim.clamped.sum())
    if n_clamped:
        log.warning(
            "gimbal: %d viewpoint(s) need a pitch outside [%g, %g] deg (e.g. %.1f deg); clamped",
            n_clamped,
            prof.gimbal_pitch_min_deg,
            prof.gimbal_pitch_max_deg,
            float(aim.wanted_pitch_deg[aim.clamped][0]),
        )

    # 3: launch points and sorties
    verts = np.asarray(plan.mesh.vertices, dtype=np.float64)
    if mp.home_m is not None:
        home = np.asarray(mp.home_m, dtype=np.float64)
        home_source = "mission.home_m"
    elif getattr(plan, "home_m", None) is not None:
        home = np.asarray(plan.home_m, dtype=np.float64).reshape(3)
        home_source = "plan.home_m"
    else:
        home = default_home(verts, lead[0], mp.launch_clearance_m)
        home_source = "default beside the model"
    centre = (verts.min(axis=0)[:2] + verts.max(axis=0)[:2]) / 2
    # the planner's detour points between viewpoints (no photo): the formation keeps the
    # frame of the viewpoint it comes from and turns on the last leg into the next one
    seq_lead, seq_frame, seq_vp = _inspection_sequence(lead, getattr(plan, "leader_detours", ()) or ())
    slots_m = seq_lead[None, :, :] + np.einsum("kab,ib->ika", fw.frames[seq_frame], offsets)
    # the vehicle heading is the formation frame's (planner.formation.formation_headings:
    # over a roof the previous heading snapped to the roof tiles' axis), so that camera
    # footprints are those the coverage estimate assumed
    seq_yaw, seq_pitch = fw.yaw_rad[seq_frame], aim.gimbal_pitch_deg[seq_frame]
    launch = launch_points(home, slots_m[:, 0], centre, mp, n_uav)
    if mp.reassign_slots:
        slot = assign_slots(slots_m)
        inspect_m = apply_slots(slots_m, slot)
    else:
        slot = np.broadcast_to(np.arange(n_uav), (len(seq_vp), n_uav))
        inspect_m = slots_m
    # route_over with a router: each drone's leg closer than the margin to the structure
    # (pockets narrower than the formation clearance) is routed at the margin
    router = getattr(plan, "router", None)
    leg_routes = None
    if mp.route_over and router is not None and inspect_m.shape[1] > 1:
        leg_routes = route_drone_legs(inspect_m, router, mp.safety_margin_m, min_separation_m=mp.min_separation_m)
        if leg_routes.report["points_inserted"]:
            src = leg_routes.source
            lead_shift = (seq_lead - inspect_m.mean(axis=0))[src]
            inspect_m = leg_routes.points_m
            seq_lead = inspect_m.mean(axis=0) + lead_shift
            seq_frame, seq_yaw, seq_pitch = seq_frame[src], seq_yaw[src], seq_pitch[src]
            seq_vp = np.where(leg_routes.inserted, -1, seq_vp[src])
            slot = np.asarray(slot)[src]
            log.info(
                "drone legs: %d leg(s) routed at the %.1f m margin (%d drone legs, %d points added)",
                leg_routes.report["legs_routed"], mp.safety_margin_m, leg_routes.report["drone_legs_routed"],
                leg_routes.report["points_inserted"],
            )
    rng = np.random.default_rng(int(getattr(scenario.solver, "seed", 0)))
    surf = SurfaceIndex(plan.mesh, mp.clearance_step_m, rng=rng)
    # route_over: around the structure with the planner's router when the plan has one,
    # else over it (level legs raised, the behaviour without a router)
    transit = TransitRouter(router, mp.safety_margin_m) if mp.route_over and router is not None else None
    obstacles = ObstacleTops(surf.points, mp.safety_margin_m) if mp.route_over and transit is None else None
    sorties, endurance = split_sorties(
        inspect_m, seq_yaw, seq_pitch, launch, mp, prof, obstacles=obstacles, seq_vp=seq_vp,
        transit=transit, leader_m=seq_lead,
    )
    if len(sorties) > 1:
        log.warning("endurance: the mission needs %d sorties (budget %.0f s each)", len(sorties), endurance["budget_s"])

    # 4: checks
    clear_runs, sep_runs = [], []
    for s in sorties:
        clear_runs.append(
            check_clearance(
                s.points_m,
                s.kinds,
                surf,
                margin_m=mp.safety_margin_m,
                step_m=mp.clearance_step_m,
                ground_z_m=launch[:, 2],
                min_alt_m=mp.min_alt_m,
                sortie=s.index,
            )
        )
        sep_runs.append(
            check_separation(
                s.points_m,
                s.timing.leg_time_s,
                s.timing.arrival_s,
                min_separation_m=mp.min_separation_m,
                kinds=s.kinds,
                sortie=s.index,
            )
        )
    all_pts = np.concatenate([s.points_m for s in sorties], axis=1)
    all_kinds = tuple(k for s in sorties for k in s.kinds)
    altitude = check_altitude(all_pts, all_kinds, launch[:, 2], max_alt_m=mp.max_alt_m, min_alt_m=mp.min_alt_m)
    if mp.geofence_m is not None:
        fence_xy = np.asarray(mp.geofence_m, dtype=np.float64)
        fence_source = "mission.geofence_m"
    else:
        fence_xy = fence_polygon(np.vstack([all_pts.reshape(-1, 3)[:, :2], launch[:, :2]]), mp.geofence_margin_m)
        fence_source = "convex hull + geofence_margin_m"
    geofence = check_geofence(np.concatenate([s.points_m for s in sorties], axis=1), fence_xy, step_m=max(mp.clearance_step_m, 1.0))
    geofence["source"] = fence_source
    geofence["alt_max_m"] = mp.max_alt_m  # not part of a .plan: set FENCE_ALT_MAX on ArduPilot
    geofence["margin_m"] = mp.geofence_margin_m
    fence_lat, fence_lon, _ = model_to_geodetic(np.column_stack([fence_xy, np.zeros(len(fence_xy))]), origin)
    fence = {"polygons": [{"inclusion": True, "polygon": list(zip(fence_lat.tolist(), fence_lon.tolist()))}], "circles": []}
    geofence["polygon_latlon"] = [[_r(a, 8), _r(b, 8)] for a, b in zip(fence_lat, fence_lon)]
    geofence["polygon_xy_m"] = [[_r(a), _r(b)] for a, b in fence_xy]

    for s_, run in zip(sorties, clear_runs):
        _add_phases(run["violations"], s_.kinds)
    clearance = _merge_clearance(clear_runs, mp.safety_margin_m)
    separation = _merge_separation(sep_runs, mp.min_separation_m)
    sync = _sync_report(sorties)
    checks = {
        "clearance": clearance,
        "separation": separation,
        "altitude": altitude,
        "geofence": geofence,
        "endurance": endurance,
        "sync": sync,
        "gimbal": {
            "pitch_range_deg": [prof.gimbal_pitch_min_deg, prof.gimbal_pitch_max_deg],
            "clamped_viewpoints": n_clamped,
            "pass": n_clamped == 0,
        },
        "fail_on": list(mp.fail_on),
    }
    for v in clearance["violations"][:20]:
        log.warning(
            "clearance: drone %d sortie %d leg %d (%s -> %s) passes %.2f m from the structure%s (margin %.1f m)",
            v["drone"], v["sortie"], v["leg"], v["from"], v["to"], v["min_distance_m"],
            " and cuts through it" if v["cuts_structure"] else "", mp.safety_margin_m,
        )
    if len(clearance["violations"]) > 20:
        log.warning("clearance: %d more legs violate the margin (see missions.json)", len(clearance["violations"]) - 20)
    if not separation["pass"]:
        log.warning(
            "separation: %d leg/pair(s) closer than %.1f m; closest %.2f m (drones %s)",
            len(separation["violations"]), mp.min_separation_m, separation["min_separation_m"], separation["pair"],
        )
    _stops(checks, mp)

    # 5: items and files
    files: dict[str, Any] = {}
    drones_doc = []
    multi = len(sorties) > 1
    lla = model_to_geodetic(launch, origin)
    for i in range(n_uav):
        sorties_doc = []
        for s in sorties:
            stem = f"uav{i + 1}_s{s.index}" if multi else f"uav{i + 1}"
            plan_i, nav_seq, geo = sortie_items(s, i, profile=prof, origin=origin, fence=fence)
            files[f"{stem}.plan"] = dumps_plan(plan_i)
            files[f"{stem}.waypoints"] = dumps_waypoints(plan_i)
            wps = []
            for w in range(1, s.points_m.shape[1]):
                p = s.points_m[i, w]
                op = int(s.order_pos[w])
                wps.append(
                    {
                        "x": _r(p[0]),
                        "y": _r(p[1]),
                        "z": _r(p[2]),
                        "lat_deg": _r(geo["lat_deg"][w], 8),
                        "lon_deg": _r(geo["lon_deg"][w], 8),
                        "alt_amsl_m": _r(geo["alt_amsl_m"][w]),
                        "rel_alt_m": _r(geo["rel_alt_m"][w]),
                        "heading_deg": _r(geo["bearing_deg"][w], 2),
                        "gimbal_pitch_deg": _r(s.gimbal_pitch_deg[w], 2),
                        "gimbal_yaw_deg": 0.0,
                        "speed_m_s": _r(s.timing.speed_m_s[i, w - 1]),
                        "hold_s": _r(s.hold_s[i, w], 1),
                        "photo": bool(s.photo[w]),
                        "viewpoint": int(order[op]) if op >= 0 else None,
                        "order_pos": op if op >= 0 else None,
                        "slot": int(slot[s.seq_index[w], i]) if s.seq_index[w] >= 0 else None,
                        "detour": bool(s.seq_index[w] >= 0 and op < 0),
                        "kind": s.kinds[w],
                        "plan_seq": int(nav_seq[w]),
                    }
                )
            sorties_doc.append(
                {
                    "index": s.index,
                    "plan_file": f"{stem}.plan",
                    "waypoints_file": f"{stem}.waypoints",
                    "flight_time_s": _r(s.flight_time_s[i], 1),
                    "distance_m": _r(s.distance_m[i], 1),
                    "items": len(plan_i.items),
                    "photos": int(s.photo.sum()),
                    "viewpoints": [int(s.order_pos[s.photo].min()), int(s.order_pos[s.photo].max()) + 1],
                    "waypoints": wps,
                }
            )
        drones_doc.append(
            {
                "id": i + 1,
                "launch": {
                    "x": _r(launch[i, 0]),
                    "y": _r(launch[i, 1]),
                    "z": _r(launch[i, 2]),
                    "lat_deg": _r(lla[0][i], 8),
                    "lon_deg": _r(lla[1][i], 8),
                    "alt_amsl_m": _r(lla[2][i]),
                },
                "sorties": sorties_doc,
            }
        )
    doc = {
        "version": MISSIONS_JSON_VERSION,
        "scenario": scenario.name,
        "autopilot": prof.autopilot,
        "firmware_type": prof.firmware_type,
        "photo_command": prof.photo,
        "origin": {
            "lat_deg": origin.lat_deg,
            "lon_deg": origin.lon_deg,
            "alt_amsl_m": origin.alt_amsl_m,
            "heading_deg": origin.heading_deg,
        },
        "home": {"x": _r(home[0]), "y": _r(home[1]), "z": _r(home[2]), "source": home_source},
        "frame": "planning frame of model.ply (metres, z up); rel_alt_m above each drone's own launch point",
        "plan_seq_note": "index of the waypoint's NAV item in the .plan items (home excluded); "
        "ArduPilot's uploaded seq is plan_seq + 1 (seq 0 = home)",
        "n_drones": n_uav,
        "n_sorties": len(sorties),
        "formation_offsets_m": [[_r(v) for v in o] for o in offsets],
        "slot_note": "waypoint 'slot' indexes formation_offsets_m (leader body frame: x forward, y left, z up); "
        "drones may change slots between viewpoints so that their legs do not cross",
        "slot_changes": int((np.diff(slot, axis=0) != 0).any(axis=1).sum()),
        "drones": drones_doc,
        "checks": checks,
    }
    files["missions.json"] = json.dumps(doc, indent=1, allow_nan=False) + "\n"
    if with_plot:
        from mission.formats.plot_missions import render_missions_png

        files["missions.png"] = render_missions_png(plan.mesh, sorties, title=f"{scenario.name}: {n_uav} UAVs, {len(sorties)} sortie(s)")
    summary = {
        "files": sorted(files),
        "n_drones": n_uav,
        "n_sorties": len(sorties),
        "slot_changes": doc["slot_changes"],
        "detour_points": int((seq_vp < 0).sum()),
        "autopilot": prof.autopilot,
        "waypoints_per_drone": [sum(len(sd["waypoints"]) for sd in d["sorties"]) for d in drones_doc],
        "photos_per_drone": [sum(sd["photos"] for sd in d["sorties"]) for d in drones_doc],
        "flight_time_s": [_r(sum(sd["flight_time_s"] for sd in d["sorties"]), 1) for d in drones_doc],
        "distance_m": [_r(sum(sd["distance_m"] for sd in d["sorties"]), 1) for d in drones_doc],
        "min_clearance_m": clearance["min_clearance_m"],
        "clearance_violations": len(clearance["violations"]),
        "clearance_violations_by_phase": clearance["violations_by_phase"],
        "transit": endurance.get("transit"),
        "drone_leg_routes": None if leg_routes is None else leg_routes.report,
        "viewpoint_followers": getattr(getattr(plan, "viewpoints", None), "follower_report", None),
        "min_separation_m": separation["min_separation_m"],
        "separation_violations": len(separation["violations"]),
        "highest_rel_alt_m": altitude["highest_rel_alt_m"],
        "max_arrival_spread_s": sync["max_spread_s"],
        "checks_pass": {k: v["pass"] for k, v in checks.items() if isinstance(v, dict) and "pass" in v},
    }
    return BuiltMissions(files=files, summary=summary, doc=doc, sorties=sorties, launch_m=launch)


def _inspection_sequence(lead: np.ndarray, detours) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Viewpoints with the planner's detour points between them.

    Returns ``points`` (s, 3), ``frame`` (s,) int (the viewpoint whose formation frame
    each point uses) and ``vp`` (s,) int (visiting-order position, -1 for detours).
    """
    n = len(lead)
    if len(detours) != n - 1 or not any(len(np.asarray(d).reshape(-1, 3)) for d in detours):
        return lead, np.arange(n), np.arange(n)
    pts, frame, vp = [], [], []
    for k in range(n):
        pts.append(lead[k])
        frame.append(k)
        vp.append(k)
        if k < n - 1:
            d = np.asarray(detours[k], dtype=np.float64).reshape(-1, 3)
            if not np.all(np.isfinite(d)):
                raise MissionError(f"plan.leader_detours[{k}]: contains NaN or infinite values")
            for q in d:
                pts.append(q)
                frame.append(k)
                vp.append(-1)
    return np.asarray(pts), np.asarray(frame), np.asarray(vp)


def _add_phases(violations: list[dict], kinds: tuple[str, ...]) -> None:
    """Label each clearance violation with its flight phase: 'approach' (before the first
    viewpoint), 'inspection' (between viewpoints, detours included) or 'return'."""
    ins = [i for i, k in enumerate(kinds) if k == "inspect"]
    for v in violations:
        v["phase"] = "approach" if v["leg"] < ins[0] else "return" if v["leg"] >= ins[-1] else "inspection"


def _merge_clearance(runs: list[dict], margin: float) -> dict:
    mins = [r["min_clearance_m"] for r in runs if r["min_clearance_m"] is not None]
    per: dict[str, float | None] = {}
    for r in runs:
        for k, v in r["per_drone_min_m"].items():
            if v is not None:
                per[k] = v if per.get(k) is None else min(per[k], v)  # type: ignore[type-var]
    viol = [v for r in runs for v in r["violations"]]
    return {
        "margin_m": margin,
        "min_clearance_m": min(mins) if mins else None,
        "per_drone_min_m": per,
        "violations": viol,
        "legs_cutting_structure": sum(1 for v in viol if v["cuts_structure"]),
        "violations_by_phase": {p: sum(1 for v in viol if v.get("phase") == p) for p in ("approach", "inspection", "return")},
        "legs_checked": sum(r["legs_checked"] for r in runs),
        "pass": not viol,
    }


def _merge_separation(runs: list[dict], required: float) -> dict:
    best = min((r for r in runs if r["min_separation_m"] is not None), key=lambda r: r["min_separation_m"], default=None)
    viol = [v for r in runs for v in r["violations"]]
    return {
        "required_m": required,
        "min_separation_m": None if best is None else best["min_separation_m"],
        "pair": None if best is None else best["pair"],
        "violations": viol,
        "pass": not viol,
    }


def _sync_report(sorties: list[SortiePath]) -> dict:
    spreads, unsynced, residual, formation = [], [], [], []
    for s in sorties:
        t = s.timing
        kinds = s.kinds
        legs = len(t.leg_time_s)
        wait = s.wait_s[:, 1:]
        for j in range(legs - 1):  # the landing leg is not synchronised
            spreads.append(float(t.spread_s[j]))
            unsynced.append(float(t.unsynced_spread_s[j]))
            done = t.arrival_s[:, j] + wait[:, j]
            residual.append(float(done.max() - done.min()))
            if kinds[j] == "inspect" and kinds[j + 1] == "inspect":
                formation.append(float(t.spread_s[j]))
    return {
        "model": "trapezoidal speed profile, see mission.paths.sync",
        "max_spread_s": max(spreads) if spreads else 0.0,
        "max_spread_between_viewpoints_s": max(formation) if formation else 0.0,
        "max_spread_after_hold_s": max(residual) if residual else 0.0,
        "max_spread_unsynced_s": max(unsynced) if unsynced else 0.0,
        "legs": len(spreads),
        "pass": True,
    }


def _stops(checks: dict, mp) -> None:
    """Raise CheckError for the first failed check named in ``fail_on``."""
    for name in mp.fail_on:
        c = checks.get(name)
        if c is None or c.get("pass", True):
            continue
        if name == "altitude":
            if c["too_high"]:
                w = max(c["too_high"], key=lambda v: v["rel_alt_m"])
                raise CheckError(
                    f"altitude: drone {w['drone']} would fly {w['rel_alt_m']:.1f} m above its launch point, above "
                    f"mission.max_alt_m = {c['max_alt_m']:g} m; if this is allowed where you fly, raise "
                    f"mission.max_alt_m in the scenario"
                )
            w = min(c["too_low"], key=lambda v: v["rel_alt_m"])
            raise CheckError(
                f"altitude: drone {w['drone']} would fly {w['rel_alt_m']:.1f} m above its launch point, below "
                f"mission.min_alt_m = {c['min_alt_m']:g} m (a viewpoint near or under the ground); raise "
                f"viewpoints.min_drone_height_m above mission.min_alt_m, or lower mission.min_alt_m"
            )
        if name == "geofence":
            raise CheckError(
                f"geofence: {c['outside_samples']} path samples lie outside mission.geofence_m "
                f"(up to {-c['min_inside_distance_m']:.1f} m)"
            )
        if name == "clearance":
            v = min(c["violations"], key=lambda v: v["min_distance_m"])
            raise CheckError(
                f"clearance: drone {v['drone']} leg {v['leg']} of sortie {v['sortie']} passes "
                f"{v['min_distance_m']:.2f} m from the structure, less than mission.safety_margin_m = {c['margin_m']:g} m"
            )
        if name == "separation":
            v = min(c["violations"], key=lambda v: v["min_distance_m"])
            raise CheckError(
                f"separation: drones {v['drones']} come {v['min_distance_m']:.2f} m close on leg {v['leg']} "
                f"of sortie {v['sortie']}, less than mission.min_separation_m = {c['required_m']:g} m"
            )
        if name == "endurance":
            raise CheckError(c.get("message", "endurance: a sortie exceeds the battery budget"))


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


__all__ = ["MISSIONS_JSON_VERSION", "BuiltMissions", "default_home", "launch_points", "build_missions", "write_files", "export_missions"]

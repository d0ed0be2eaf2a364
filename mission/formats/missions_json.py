"""missions.json: every drone's waypoints per sortie, and the summary for report.json.

The document (``version`` :data:`MISSIONS_JSON_VERSION`) lists, per drone, its launch
point and per sortie its files and waypoints, each in the planning frame and geodetic,
with heading, gimbal pitch/yaw, speed, hold, photo flag, viewpoint, slot, kind and the
index of its NAV item in the .plan (``plan_seq``); then the vehicle envelope the plan
assumed (``vehicle``: every field of :class:`mission.config.vehicle_profile.VehicleProfile`),
the formation offsets, the home and where it came from, and the safety checks' figures. ``fly-mission`` flies by
it and ``replay-flight`` compares against it.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from mission.paths.build import MissionPaths
from mission.paths.geodetic import model_to_geodetic
from mission.paths.sorties import SortiePath

MISSIONS_JSON_VERSION = 1


def _r(v: float, nd: int = 3) -> float:
    return round(float(v), nd)


def sortie_entry(s: SortiePath, drone: int, *, stem: str, n_items: int, nav_seq: np.ndarray, geo: dict,
                 order: np.ndarray, slot: np.ndarray, min_separation_m: float = 0.0) -> dict[str, Any]:
    """One drone's sortie in missions.json.

    ``drone`` : 0-based drone index; ``stem`` : its file stem (``uav1`` or ``uav1_s2``);
    ``n_items`` : items in its .plan; ``nav_seq`` : (m,) int and ``geo`` (arrays (m,) of
    ``lat_deg``, ``lon_deg``, ``alt_amsl_m``, ``rel_alt_m``, ``bearing_deg``) from
    :func:`mission.formats.dialects.sortie_items`; ``order`` : (n,) int, the viewpoint
    at each visiting-order position; ``slot`` : (s, n_uav) int, each drone's slot along
    the inspection sequence; ``min_separation_m`` : the scenario's, for ``hold_safe``
    (a drone may be made to wait there: :func:`mission.paths.separation.hold_clearance`).
    ``arrive_s`` / ``depart_s`` are the planned clock (:mod:`mission.paths.timeline`).
    """
    i = drone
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
        if s.schedule is not None:
            # the planned clock (mission.paths.timeline), s after the mission start
            wps[-1]["arrive_s"] = _r(s.schedule.arrive_s[i, w], 2)
            wps[-1]["depart_s"] = _r(s.schedule.depart_s[i, w], 2)
        if s.hold_clearance_m is not None:
            wps[-1]["hold_safe"] = bool(s.hold_clearance_m[i, w] >= min_separation_m)
    return {
        "index": s.index,
        "plan_file": f"{stem}.plan",
        "waypoints_file": f"{stem}.waypoints",
        "flight_time_s": _r(s.flight_time_s[i], 1),
        "distance_m": _r(s.distance_m[i], 1),
        "items": n_items,
        "photos": int(s.photo.sum()),
        "viewpoints": [int(s.order_pos[s.photo].min()), int(s.order_pos[s.photo].max()) + 1],
        "waypoints": wps,
    }


def missions_document(paths: MissionPaths, scenario, sorties_per_drone: list[list[dict]]) -> dict[str, Any]:
    """The missions.json document.

    ``paths`` : the built flights; ``scenario`` : its name, vehicle and origin;
    ``sorties_per_drone`` : for each drone, its :func:`sortie_entry` of every sortie.
    """
    prof, origin = scenario.vehicle, scenario.origin
    launch = paths.launch.launch_m
    home = paths.launch.home.position_m
    lla = model_to_geodetic(launch, origin)
    drones = [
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
        for i, sorties_doc in enumerate(sorties_per_drone)
    ]
    return {
        "version": MISSIONS_JSON_VERSION,
        "scenario": scenario.name,
        "autopilot": prof.autopilot,
        "firmware_type": prof.firmware_type,
        "photo_command": prof.photo,
        "vehicle": dataclasses.asdict(prof),
        "origin": {
            "lat_deg": origin.lat_deg,
            "lon_deg": origin.lon_deg,
            "alt_amsl_m": origin.alt_amsl_m,
            "heading_deg": origin.heading_deg,
        },
        "home": {"x": _r(home[0]), "y": _r(home[1]), "z": _r(home[2]), "source": paths.launch.home.source},
        "frame": "planning frame of model.ply (metres, z up); rel_alt_m above each drone's own launch point",
        "plan_seq_note": "index of the waypoint's NAV item in the .plan items (home excluded); "
        "ArduPilot's uploaded seq is plan_seq + 1 (seq 0 = home)",
        "n_drones": len(drones),
        "n_sorties": len(paths.sorties),
        "formation_offsets_m": [[_r(v) for v in o] for o in paths.inspection.offsets_m],
        "slot_note": "waypoint 'slot' indexes formation_offsets_m (leader body frame: x forward, y left, z up); "
        "drones may change slots between viewpoints so that their legs do not cross",
        "slot_changes": int((np.diff(paths.sequence.slot, axis=0) != 0).any(axis=1).sum()),
        "drones": drones,
        "checks": paths.checks.report,
    }


def dumps_missions(doc: dict[str, Any]) -> str:
    """The missions.json text (strict JSON: no NaN)."""
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def mission_summary(paths: MissionPaths, doc: dict[str, Any], file_names, plan) -> dict[str, Any]:
    """The summary that goes into report.json under ``missions``.

    ``doc`` : the :func:`missions_document`; ``file_names`` : every file written;
    ``plan`` : the PlanResult (its viewpoints' follower report).
    """
    checks = paths.checks.report
    clearance, separation = checks["clearance"], checks["separation"]
    drones = doc["drones"]
    routes = paths.sequence.leg_routes
    return {
        "files": sorted(file_names),
        "n_drones": doc["n_drones"],
        "n_sorties": doc["n_sorties"],
        "slot_changes": doc["slot_changes"],
        "detour_points": int((paths.sequence.vp < 0).sum()),
        "autopilot": doc["autopilot"],
        "waypoints_per_drone": [sum(len(sd["waypoints"]) for sd in d["sorties"]) for d in drones],
        "photos_per_drone": [sum(sd["photos"] for sd in d["sorties"]) for d in drones],
        "flight_time_s": [_r(sum(sd["flight_time_s"] for sd in d["sorties"]), 1) for d in drones],
        "distance_m": [_r(sum(sd["distance_m"] for sd in d["sorties"]), 1) for d in drones],
        "min_clearance_m": clearance["min_clearance_m"],
        "clearance_violations": len(clearance["violations"]),
        "clearance_violations_by_phase": clearance["violations_by_phase"],
        "transit": checks["endurance"].get("transit"),
        "drone_leg_routes": None if routes is None else routes.report,
        "viewpoint_followers": getattr(getattr(plan, "viewpoints", None), "follower_report", None),
        "min_separation_m": separation["min_separation_m"],
        "separation_violations": len(separation["violations"]),
        "highest_rel_alt_m": checks["altitude"]["highest_rel_alt_m"],
        "max_arrival_spread_s": checks["sync"]["max_spread_s"],
        "checks_pass": {k: v["pass"] for k, v in checks.items() if isinstance(v, dict) and "pass" in v},
    }


__all__ = ["MISSIONS_JSON_VERSION", "dumps_missions", "mission_summary", "missions_document", "sortie_entry"]

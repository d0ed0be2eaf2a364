"""missions.json: every drone's waypoints per sortie, and the summary for report.json.

The document (``version`` :data:`MISSIONS_JSON_VERSION`) lists, per drone, its launch
point and per sortie its files and waypoints, each in the planning frame and geodetic,
with that drone's own heading (compass), gimbal pitch and yaw (relative to the nose,
clockwise positive), speed, hold, photo flag, the camera's optical axis where it takes a
photo (``camera_axis``, planning frame), viewpoint, slot, kind and the index of its NAV
item in the .plan (``plan_seq``). With per-drone aim every drone has its own heading and
gimbal angles at a viewpoint, and a drone whose footprint holds no structure there has
``photo: false`` (it still flies and holds). ``aim`` says which aim the plan flies and
how many cameras take no photo. Then the vehicle envelope the plan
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
from mission.paths.gimbal import camera_axis
from mission.paths.sorties import SortiePath

#: 2: per-drone aim (each drone's own heading, gimbal pitch and yaw, photo flag and
#: ``camera_axis`` per waypoint; ``aim`` at the top).
MISSIONS_JSON_VERSION = 2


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
    axis = camera_axis(s.yaw_rad[i], s.gimbal_pitch_deg[i], s.gimbal_yaw_deg[i])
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
                "gimbal_pitch_deg": _r(s.gimbal_pitch_deg[i, w], 2),
                "gimbal_yaw_deg": _r(s.gimbal_yaw_deg[i, w], 2),
                "speed_m_s": _r(s.timing.speed_m_s[i, w - 1]),
                "hold_s": _r(s.hold_s[i, w], 1),
                "photo": bool(s.photo[i, w]),
                "camera_axis": [_r(v, 4) for v in axis[w]] if s.photo[i, w] else None,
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
        "photos": int(s.photo[i].sum()),
        "viewpoints": [int(s.order_pos[s.viewpoint].min()), int(s.order_pos[s.viewpoint].max()) + 1],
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
        "aim": _aim_doc(paths),
        "drones": drones,
        "checks": paths.checks.report,
    }


def _aim_doc(paths: MissionPaths) -> dict[str, Any]:
    """missions.json ``aim``: the aim flown and the viewpoints where a drone takes no photo."""
    ins = paths.inspection
    at_vp = ins.vp >= 0
    none = np.argwhere(~ins.photo[:, at_vp])
    vp_pos = ins.vp[at_vp]
    return {
        "mode": ins.aim,
        "gimbal_yaw_note": "gimbal_yaw_deg is relative to the drone's nose, clockwise positive; "
        "camera bearing = heading_deg + gimbal_yaw_deg",
        "photos": int(ins.photo[:, at_vp].sum()),
        "no_photo": int(len(none)),
        "no_photo_at": [{"order_pos": int(vp_pos[k]), "slot": int(slot)} for slot, k in none],
        "clamped_viewpoints": ins.clamped_viewpoints,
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
        "aim": {k: doc["aim"][k] for k in ("mode", "photos", "no_photo")},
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

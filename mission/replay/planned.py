"""What was planned, as replay measures against it: per drone its launch point and, per
sortie, the waypoints (ENU around the plan's origin), the uploaded MAVLink seq of each,
the photos planned and their gimbal angles, the take-off altitude.

Read from the ``.plan`` files and ``missions.json`` attached to the log
(:func:`planned_from_files`) or from an OUT folder (:func:`planned_from_out`); without
missions.json from the ``uavN.plan`` / ``uavN_sK.plan`` files alone. The origin is
missions.json's, else the log's ``flight`` metadata, else the first plan's home.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.errors import LogError, PlanFileError
from mission.telemetry.reader import FlightLog

PHOTO_COMMANDS = (mavlink.MAV_CMD_DO_DIGICAM_CONTROL, mavlink.MAV_CMD_IMAGE_START_CAPTURE)
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF

#: Take-off altitude (m) of a sortie whose plan gives none.
DEFAULT_TAKEOFF_ALT_M = 10.0

#: (lat_deg, lon_deg, alt_amsl_m, heading_deg) of the planning frame.
Origin = tuple[float, float, float, float]


@dataclass
class PlannedSortie:
    """One planned sortie.

    enu : (n, 3) float, the waypoints, ENU around the origin.
    photo_gimbal : planned (pitch_deg, yaw_deg) per photo waypoint, in photo order.
    seqs : uploaded MAVLink seq of each waypoint (empty when unknown).
    photo, depart_s, speed_m_s : per waypoint (missions.json; empty without it): a photo
        there, the planned departure (:mod:`mission.paths.timeline`, NaN when the plan
        has no clock), the plan's speed of the leg into it.
    viewpoint : per waypoint (missions.json; empty without it): a viewpoint of the
        formation's (every drone holds there, with or without a photo of its own).
    photo_bearing_deg : planned compass bearing of the camera (heading + gimbal yaw) per
        photo waypoint, in photo order (empty without missions.json).
    """

    index: int
    enu: np.ndarray
    photos_planned: int
    photo_gimbal: list[tuple[float, float]]
    takeoff_alt_m: float
    seqs: list[int] = field(default_factory=list)
    photo: list[bool] = field(default_factory=list)
    depart_s: list[float] = field(default_factory=list)
    speed_m_s: list[float] = field(default_factory=list)
    photo_bearing_deg: list[float] = field(default_factory=list)
    viewpoint: list[bool] = field(default_factory=list)


@dataclass
class PlannedDrone:
    """One drone's plan: ``launch_enu`` (3,) float, its sorties in order, and the
    vehicle's timing envelope (missions.json ``vehicle``; the 3DR Solo's without it)."""

    drone_id: int
    launch_enu: np.ndarray
    sorties: list[PlannedSortie]
    accel_m_s2: float = 2.5
    climb_rate_m_s: float = 2.5
    descent_rate_m_s: float = 1.5


def _origin_from(missions: dict | None, log_: FlightLog, plans: dict[str, dict]) -> Origin:
    if missions and "origin" in missions:
        o = missions["origin"]
        return float(o["lat_deg"]), float(o["lon_deg"]), float(o["alt_amsl_m"]), float(o.get("heading_deg", 0.0))
    meta = log_.metadata.get("flight", {})
    if "origin" in meta:
        o = json.loads(meta["origin"])
        return float(o[0]), float(o[1]), float(o[2]), float(o[3])
    for doc in plans.values():
        h = doc["mission"].get("plannedHomePosition")
        if h:
            return float(h[0]), float(h[1]), float(h[2]), 0.0
    raise LogError("no origin: the log has neither missions.json nor a .plan with a home position")


def _plan_waypoints(doc: dict) -> tuple[list[tuple[float, float, float, int]], int, float]:
    """(lat, lon, rel_alt, uploaded seq) of the NAV_WAYPOINT items, photo-item count,
    take-off altitude. ArduPilot's uploaded seq is one more than the file's index (home
    at seq 0)."""
    wps, photos, takeoff = [], 0, math.nan
    offset = 1 if int(doc["mission"].get("firmwareType", 3)) == 3 else 0
    for k, it in enumerate(doc["mission"]["items"]):
        cmd = int(it.get("command", 0))
        p = it.get("params", [None] * 7)
        if cmd == NAV_WAYPOINT and p[4] is not None:
            wps.append((float(p[4]), float(p[5]), float(p[6]), k + offset))
        elif cmd == NAV_TAKEOFF and p[6] is not None:
            takeoff = float(p[6])
        elif cmd in PHOTO_COMMANDS:
            photos += 1
    return wps, photos, takeoff


def _reason(e: Exception) -> str:
    if isinstance(e, KeyError):
        return f"missing field {e.args[0]!r}"
    return f"{type(e).__name__}: {e}"


def _from_missions(missions: dict, plans: dict[str, dict], enu) -> list[PlannedDrone]:
    drones: list[PlannedDrone] = []
    off = 1 if missions.get("autopilot", "ardupilot") == "ardupilot" else 0
    for d in missions["drones"]:
        la = d["launch"]
        launch = enu(la["lat_deg"], la["lon_deg"], la["alt_amsl_m"])
        sorties = []
        for s in d["sorties"]:
            doc = plans.get(s["plan_file"])
            pw, photos, takeoff = _plan_waypoints(doc) if doc else ([], 0, math.nan)
            wps = s.get("waypoints") or []
            seqs = [int(w["plan_seq"]) + off for w in wps if "plan_seq" in w]
            if len(seqs) != len(wps):
                seqs = [q[3] for q in pw] if len(pw) == len(wps) else []
            pts = np.array([enu(w["lat_deg"], w["lon_deg"], la["alt_amsl_m"] + w["rel_alt_m"])
                            for w in wps]).reshape(-1, 3)
            gim = [(float(w.get("gimbal_pitch_deg", math.nan)), float(w.get("gimbal_yaw_deg", math.nan)))
                   for w in wps if w.get("photo")]
            bearing = [(float(w.get("heading_deg", math.nan)) + float(w.get("gimbal_yaw_deg", 0.0))) % 360.0
                       for w in wps if w.get("photo")]
            if doc is None:
                photos = len(gim)
            if not math.isfinite(takeoff):
                takeoff = float(pts[0, 2] - launch[2]) if len(pts) else DEFAULT_TAKEOFF_ALT_M
            sorties.append(PlannedSortie(
                int(s.get("index", len(sorties) + 1)), pts, photos, gim, takeoff, seqs,
                [bool(w.get("photo", False)) for w in wps], [float(w.get("depart_s", math.nan)) for w in wps],
                [float(w.get("speed_m_s", math.nan)) for w in wps], bearing,
                [w.get("viewpoint") is not None or bool(w.get("photo", False)) for w in wps]))
        veh = missions.get("vehicle") if isinstance(missions.get("vehicle"), dict) else {}
        drones.append(PlannedDrone(int(d["id"]), launch, sorties, float(veh.get("accel_m_s2", 2.5)),
                                   float(veh.get("climb_rate_m_s", 2.5)), float(veh.get("descent_rate_m_s", 1.5))))
    return drones


def _from_plans(plans: dict[str, dict], enu) -> list[PlannedDrone]:
    """Without missions.json: drone N's sorties are uavN.plan or uavN_sK.plan."""
    by_drone: dict[int, list[tuple[int, str]]] = {}
    for name in plans:
        stem = name[:-5]
        if not stem.startswith("uav"):
            continue
        head, _, k = stem[3:].partition("_s")
        if head.isdigit():
            by_drone.setdefault(int(head), []).append((int(k) if k.isdigit() else 1, name))
    drones: list[PlannedDrone] = []
    for did, lst in sorted(by_drone.items()):
        sorties = []
        launch = None
        for k, name in sorted(lst):
            doc = plans[name]
            h = doc["mission"].get("plannedHomePosition")
            if h is None:
                raise PlanFileError(f"{name}: no plannedHomePosition")
            launch = enu(*h)
            wps, photos, takeoff = _plan_waypoints(doc)
            pts = np.array([enu(lat, lon, h[2] + alt) for lat, lon, alt, _ in wps]).reshape(-1, 3)
            sorties.append(PlannedSortie(k, pts, photos, [], takeoff if math.isfinite(takeoff) else DEFAULT_TAKEOFF_ALT_M,
                                         [q[3] for q in wps]))
        drones.append(PlannedDrone(did, launch, sorties))
    return drones


def planned_from_files(files: dict[str, bytes], log_: FlightLog) -> tuple[list[PlannedDrone], Origin]:
    """The planned paths from attachment-like files (name -> bytes). A file that does
    not hold what replay needs raises :class:`PlanFileError` naming it."""
    plans: dict[str, dict] = {}
    for name, data in files.items():
        if name.endswith(".plan"):
            try:
                plans[name] = json.loads(data)
            except ValueError as e:
                raise PlanFileError(f"{name}: not JSON: {e}") from e
    missions = None
    if "missions.json" in files:
        try:
            missions = json.loads(files["missions.json"])
        except ValueError as e:
            raise PlanFileError(f"missions.json: not JSON: {e}") from e
    try:
        origin = _origin_from(missions, log_, plans)
        o3 = origin[:3]

        def enu(lat, lon, alt):
            e, n, u = pymap3d.geodetic2enu(lat, lon, alt, *o3)
            return np.array([float(e), float(n), float(u)])

        drones = _from_missions(missions, plans, enu) if missions is not None else _from_plans(plans, enu)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        where = "missions.json" if missions is not None else "the .plan files"
        raise PlanFileError(f"{where}: not a plan replay can read: {_reason(e)}") from e
    return drones, origin


def required_separation_m(out_dir: Path | None, log_: FlightLog) -> float | None:
    """The plan's required separation (missions.json ``checks.separation.required_m``,
    of ``out_dir`` or attached to the log); None when there is none."""
    raw = None
    if out_dir is not None and (Path(out_dir) / "missions.json").is_file():
        raw = (Path(out_dir) / "missions.json").read_bytes()
    elif "missions.json" in log_.attachments:
        raw = log_.attachments["missions.json"]
    try:
        v = json.loads(raw)["checks"]["separation"]["required_m"] if raw is not None else None
    except (ValueError, KeyError, TypeError):
        return None
    return float(v) if isinstance(v, (int, float)) else None


def planned_from_out(out_dir: Path, log_: FlightLog) -> tuple[list[PlannedDrone], Origin]:
    """The planned paths of an OUT folder (its missions.json and the .plan files it
    names, or its uavN.plan files)."""
    out_dir = Path(out_dir)
    files: dict[str, bytes] = {}
    mj = out_dir / "missions.json"
    if mj.is_file():
        files["missions.json"] = mj.read_bytes()
        try:
            names = [s["plan_file"] for d in json.loads(files["missions.json"])["drones"] for s in d["sorties"]]
        except (KeyError, TypeError, ValueError) as e:
            raise PlanFileError(f"{mj}: not a plan replay can read: {_reason(e)}") from e
        for name in names:
            p = out_dir / name
            if p.is_file():
                files[p.name] = p.read_bytes()
    else:
        for p in out_dir.glob("uav*.plan"):
            files[p.name] = p.read_bytes()
    if not files:
        raise PlanFileError(f"{out_dir}: no missions.json or uavN.plan")
    return planned_from_files(files, log_)

"""Replay a flight log: what each drone flew against what was planned.

:func:`analyse_flight` reads the log's telemetry (``/uavN/location``, ``/armed``,
``/flight_mode``, ``/mission``, ``/photo``, ``/gimbal``, ``/battery``) and the plan —
the ``.plan`` files and ``missions.json`` attached to the log, or those of an OUT
folder (``--plan OUT``) — and measures per drone:

* flight time (in the air, from the ``in_air`` state; log time base, so simulated
  seconds for a simulated flight) and distance flown (3D, in the air);
* waypoints reached of planned: a waypoint is reached when the flown track (the
  polyline through the position samples) passes within ``reach_tol_m`` of it, or, where
  a gap in the samples (a chord longer than ``2 reach_tol_m``) hides it, when the
  autopilot's mission progress went past it and the chord passes within half its
  length (counted in ``waypoints_by_progress``);
* photos taken of planned (camera-trigger items in the plans), and the largest gimbal
  error at a photo: the k-th photo is matched to the k-th planned photo waypoint of
  ``missions.json`` (yaw is not compared for photos looking within 5 deg of straight
  down, where it is undefined);
* the largest deviation from the planned path: the distance of every position sample
  flown in MISSION mode from the planned polyline (launch point at take-off altitude,
  then the waypoints, per sortie);
* battery used (sum of the drops of the remaining percentage; a rise is a battery swap);

* the largest telemetry gap: the longest interval between two position samples with the
  drone in the air (a loaded host can stall the logging process for seconds);

and for the fleet: the smallest separation between two drones both in the air (tracks
interpolated on a common time grid of ``grid_dt_s``) and the smallest clearance to the
structure flown, from ``model.ply`` (OUT's, or the one attached to the log) in the
planning frame (:mod:`mission.paths.geodetic`).

Separation is measured only where it is known: a grid time counts for a pair only if
each of the two drones has position samples on both sides of it at most
``max_gap_s`` (:data:`SEPARATION_MAX_GAP_S`, 1 s) apart. Across a longer gap a straight
chord says nothing about where the drone was (in the simulator's stalls, chords across
4 s gaps gave 4.7 m where the sampled tracks never came closer than 5.9 m), so those
times are left out and the flight time they cover is reported
(``separation_excluded_s``: time with two or more drones in the air where some pair's
separation is unknown). The logger asks for 10 Hz of position, so a 1 s gap is ten
missed samples.
"""

from __future__ import annotations

import io
import json
import logging
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.errors import LogError, PlanFileError
from mission.telemetry.reader import FlightLog, read_flight_log

log = logging.getLogger(__name__)

PHOTO_COMMANDS = (mavlink.MAV_CMD_DO_DIGICAM_CONTROL, mavlink.MAV_CMD_IMAGE_START_CAPTURE)
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF

#: Longest interval between two position samples of a drone across which its position
#: is interpolated for the separation figure (seconds of log time). Longer gaps are left
#: out of the separation and counted in ``FlightReport.separation_excluded_s``.
SEPARATION_MAX_GAP_S = 1.0


@dataclass
class PlannedSortie:
    index: int
    enu: np.ndarray  # (n, 3) waypoints, ENU around the origin
    photos_planned: int
    photo_gimbal: list[tuple[float, float]]  # planned (pitch, yaw) per photo waypoint
    takeoff_alt_m: float
    seqs: list[int] = field(default_factory=list)  # uploaded MAVLink seq of each waypoint


@dataclass
class PlannedDrone:
    drone_id: int
    launch_enu: np.ndarray  # (3,)
    sorties: list[PlannedSortie]


@dataclass
class DroneReport:
    drone_id: int
    flight_time_s: float
    distance_flown_m: float
    waypoints_reached: int
    waypoints_planned: int
    photos_taken: int
    photos_planned: int
    max_gimbal_error_deg: float | None
    max_deviation_m: float | None
    battery_used_percent: float | None
    min_clearance_m: float | None
    missed_waypoints: list[int] = field(default_factory=list)
    waypoints_by_progress: int = 0
    max_telemetry_gap_s: float | None = None  # longest interval between samples in the air


@dataclass
class FlightReport:
    drones: list[DroneReport]
    min_separation_m: float | None
    min_separation_pair: tuple[int, int] | None
    min_clearance_m: float | None
    truncated: bool
    events: list[str]
    separation_excluded_s: float = 0.0  # flight time left out of the separation (gaps)
    separation_max_gap_s: float = SEPARATION_MAX_GAP_S

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return json.loads(json.dumps(d, default=float))


# ---------------------------------------------------------------------------------
# Plan
# ---------------------------------------------------------------------------------
def _origin_from(missions: dict | None, log_: FlightLog, plans: dict[str, dict]) -> tuple[float, float, float, float]:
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


def planned_from_files(files: dict[str, bytes], log_: FlightLog) -> tuple[list[PlannedDrone], tuple]:
    """The planned paths from attachment-like files (name -> bytes)."""
    plans: dict[str, dict] = {}
    for name, data in files.items():
        if name.endswith(".plan"):
            try:
                plans[name] = json.loads(data)
            except ValueError as e:
                raise PlanFileError(f"{name}: not JSON: {e}") from e
    missions = json.loads(files["missions.json"]) if "missions.json" in files else None
    origin = _origin_from(missions, log_, plans)
    o3 = origin[:3]

    def enu(lat, lon, alt):
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt, *o3)
        return np.array([float(e), float(n), float(u)])

    drones: list[PlannedDrone] = []
    if missions is not None:
        for d in missions["drones"]:
            la = d["launch"]
            launch = enu(la["lat_deg"], la["lon_deg"], la["alt_amsl_m"])
            sorties = []
            for s in d["sorties"]:
                doc = plans.get(s["plan_file"])
                pw, photos, takeoff = _plan_waypoints(doc) if doc else ([], 0, math.nan)
                wps = s.get("waypoints") or []
                off = 1 if missions.get("autopilot", "ardupilot") == "ardupilot" else 0
                seqs = [int(w["plan_seq"]) + off for w in wps if "plan_seq" in w]
                if len(seqs) != len(wps):
                    seqs = [q[3] for q in pw] if len(pw) == len(wps) else []
                pts = np.array([enu(w["lat_deg"], w["lon_deg"], la["alt_amsl_m"] + w["rel_alt_m"]) for w in wps]).reshape(-1, 3)
                gim = [(float(w.get("gimbal_pitch_deg", math.nan)), float(w.get("gimbal_yaw_deg", math.nan)))
                       for w in wps if w.get("photo")]
                if doc is None:
                    photos = len(gim)
                sorties.append(PlannedSortie(int(s.get("index", len(sorties) + 1)), pts, photos, gim,
                                             takeoff if math.isfinite(takeoff) else (float(pts[0, 2] - launch[2]) if len(pts) else 10.0),
                                             seqs))
            drones.append(PlannedDrone(int(d["id"]), launch, sorties))
    else:
        by_drone: dict[int, list[tuple[int, str]]] = {}
        for name in plans:
            stem = name[:-5]
            if not stem.startswith("uav"):
                continue
            head, _, k = stem[3:].partition("_s")
            if head.isdigit():
                by_drone.setdefault(int(head), []).append((int(k) if k.isdigit() else 1, name))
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
                sorties.append(PlannedSortie(k, pts, photos, [], takeoff if math.isfinite(takeoff) else 10.0,
                                             [q[3] for q in wps]))
            drones.append(PlannedDrone(did, launch, sorties))
    return drones, origin


def planned_from_out(out_dir: Path, log_: FlightLog) -> tuple[list[PlannedDrone], tuple]:
    out_dir = Path(out_dir)
    files: dict[str, bytes] = {}
    mj = out_dir / "missions.json"
    if mj.is_file():
        files["missions.json"] = mj.read_bytes()
        for d in json.loads(files["missions.json"])["drones"]:
            for s in d["sorties"]:
                p = out_dir / s["plan_file"]
                if p.is_file():
                    files[p.name] = p.read_bytes()
    else:
        for p in out_dir.glob("uav*.plan"):
            files[p.name] = p.read_bytes()
    if not files:
        raise PlanFileError(f"{out_dir}: no missions.json or uavN.plan")
    return planned_from_files(files, log_)


# ---------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------
def point_polyline_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point to a polyline.

    points : (m, 3) float; poly : (n, 3) float (n >= 1). Returns (m,) float.
    """
    points = np.asarray(points, float).reshape(-1, 3)
    poly = np.asarray(poly, float).reshape(-1, 3)
    if len(poly) == 1:
        return np.linalg.norm(points - poly[0], axis=1)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    L2 = np.maximum((ab * ab).sum(1), 1e-12)
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab[None]).sum(2) / L2[None], 0.0, 1.0)
    proj = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - proj, axis=2).min(1)


def _nearest_segment(points: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point (m, 3): its distance to a polyline (n, 3) and the length of the
    polyline segment nearest to it. Returns ((m,) float, (m,) float)."""
    points = np.asarray(points, float).reshape(-1, 3)
    poly = np.asarray(poly, float).reshape(-1, 3)
    if len(poly) == 1:
        return np.linalg.norm(points - poly[0], axis=1), np.zeros(len(points))
    a, b = poly[:-1], poly[1:]
    ab = b - a
    L2 = np.maximum((ab * ab).sum(1), 1e-12)
    t = np.clip(((points[:, None, :] - a[None]) * ab[None]).sum(2) / L2[None], 0.0, 1.0)
    d = np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2)
    i = d.argmin(1)
    return d[np.arange(len(points)), i], np.sqrt(L2[i])


def _step_series(msgs, key) -> tuple[np.ndarray, list]:
    return np.array([m.log_time_ns for m in msgs], dtype=np.int64), [m.data.get(key) for m in msgs]


def _value_at(times: np.ndarray, values: list, t: np.ndarray, default) -> list:
    if len(times) == 0:
        return [default] * len(t)
    idx = np.searchsorted(times, t, side="right") - 1
    return [values[i] if i >= 0 else default for i in idx]


def _load_structure(path_or_bytes: Path | bytes):
    import trimesh

    if isinstance(path_or_bytes, (bytes, bytearray)):
        geom = trimesh.load(io.BytesIO(path_or_bytes), file_type="ply", process=False)
    else:
        geom = trimesh.load(str(path_or_bytes), process=False)
    if isinstance(geom, trimesh.Scene):
        geom = geom.dump(concatenate=True)
    return geom


def structure_distance(geom, pts_model: np.ndarray) -> np.ndarray:
    """Distance of each point (planning frame, (m, 3)) to a mesh (or to a point cloud)."""
    import trimesh
    from scipy.spatial import cKDTree

    if len(pts_model) == 0:
        return np.zeros(0)
    faces = getattr(geom, "faces", None)
    if faces is not None and len(faces) > 0:
        _, dist, _ = trimesh.proximity.closest_point(geom, pts_model)
        return np.asarray(dist)
    verts = np.asarray(geom.vertices)
    return cKDTree(verts).query(pts_model)[0]


# ---------------------------------------------------------------------------------
# Analysis
# ---------------------------------------------------------------------------------
def analyse_flight(
    source: str | Path | FlightLog,
    *,
    plan_dir: Path | None = None,
    reach_tol_m: float = 3.0,
    grid_dt_s: float = 0.5,
    air_height_m: float = 0.5,
    max_gap_s: float = SEPARATION_MAX_GAP_S,
) -> tuple[FlightReport, dict[str, Any]]:
    """Measure a flight log against its plan. Returns the report and the tracks used
    (for plotting: ``tracks[drone_id]`` (m, 3) ENU, ``planned`` list of PlannedDrone).

    ``max_gap_s``: the separation is computed only where both drones have position
    samples at most this far apart around the grid time (see the module docstring)."""
    flog = source if isinstance(source, FlightLog) else read_flight_log(source)
    if plan_dir is not None:
        planned, origin = planned_from_out(plan_dir, flog)
    else:
        planned, origin = planned_from_files(flog.attachments, flog)
    o3 = origin[:3]
    pmap = {p.drone_id: p for p in planned}
    ids = sorted(set(flog.drone_ids()) | set(pmap))
    tracks: dict[int, dict[str, np.ndarray]] = {}
    reports: list[DroneReport] = []
    for d in ids:
        loc = flog.drone(d, "location")
        t = np.array([m.log_time_ns for m in loc], dtype=np.int64)
        if len(loc):
            lat = np.array([m.data["latitude"] for m in loc])
            lon = np.array([m.data["longitude"] for m in loc])
            alt = np.array([m.data["altitude"] for m in loc])
            e, n, u = pymap3d.geodetic2enu(lat, lon, alt, *o3)
            enu = np.stack([e, n, u], axis=1)
        else:
            lat = lon = alt = np.zeros(0)
            enu = np.zeros((0, 3))
        # in the air: the autopilot says so (EXTENDED_SYS_STATE, which can lag behind at
        # a low status rate) or the drone is above its launch point
        at, air = _step_series(flog.drone(d, "armed"), "in_air")
        in_air = np.array([bool(x) for x in _value_at(at, air, t, False)], dtype=bool)
        if len(t):
            base = pmap[d].launch_enu[2] if d in pmap else enu[:, 2].min()
            in_air |= enu[:, 2] > base + air_height_m
        mt, modes = _step_series(flog.drone(d, "flight_mode"), "mode")
        mode = _value_at(mt, modes, t, "UNKNOWN")
        pt, cur = _step_series(flog.drone(d, "mission"), "current")
        _, srt = _step_series(flog.drone(d, "mission"), "sortie")
        current = np.array(_value_at(pt, cur, t, -1), dtype=np.int64)
        sortie_at = np.array(_value_at(pt, srt, t, 1), dtype=np.int64)
        tracks[d] = {"t": t, "enu": enu, "in_air": in_air, "lat": lat, "lon": lon, "alt": alt}

        # flight time: every sample interval with the drone in the air at both ends;
        # from the in_air state transitions when they say more
        flight_ns = 0
        if len(t) > 1:
            dt = np.diff(t)
            flight_ns = int(dt[in_air[1:] & in_air[:-1]].sum())
        if len(at):
            times = list(at) + [t[-1] if len(t) else at[-1]]
            state_ns = sum(max(0, int(times[i + 1]) - int(at[i])) for i, a in enumerate(air) if a)
            flight_ns = max(flight_ns, state_ns)
        seg_air = in_air[1:] & in_air[:-1] if len(t) > 1 else np.zeros(0, bool)
        max_gap = float(np.diff(t)[seg_air].max() / 1e9) if seg_air.any() else None
        dist = float(np.linalg.norm(np.diff(enu, axis=0), axis=1)[seg_air].sum()) if len(t) > 1 else 0.0

        p = pmap.get(d)
        wp_planned = sum(len(s.enu) for s in p.sorties) if p else 0
        reached, missed, by_progress = 0, [], 0
        flown_air = enu[in_air] if len(enu) else enu
        k = 0
        if p:
            for s in p.sorties:
                if len(s.enu):
                    if len(flown_air):
                        dd, seg = _nearest_segment(s.enu, flown_air)
                    else:
                        dd, seg = np.full(len(s.enu), np.inf), np.zeros(len(s.enu))
                    # the highest item the autopilot reported flying in this sortie
                    done = max((c for c, q in zip(cur, srt) if q == s.index), default=-1) if len(pt) else -1
                    for j, x in enumerate(dd):
                        if x <= reach_tol_m:
                            reached += 1
                        elif (s.seqs and done > s.seqs[j] and seg[j] > 2 * reach_tol_m
                              and x <= seg[j] / 2):
                            # a gap in the position samples: geometry cannot tell; the
                            # autopilot went past it, and the gap's chord passes near it
                            reached += 1
                            by_progress += 1
                        else:
                            missed.append(k + j)
                k += len(s.enu)
        # deviation: samples flown in MISSION mode towards one of the planned waypoints
        # (mission progress between the sortie's first and last waypoint), against that
        # sortie's polyline (take-off point at take-off altitude, then the waypoints)
        max_dev = None
        if p and len(enu):
            in_mission = np.array([m == "MISSION" for m in mode], dtype=bool) & in_air
            devs = []
            for s in p.sorties:
                if not len(s.enu):
                    continue
                m = in_mission.copy()
                if s.seqs and len(pt):
                    m &= (current >= min(s.seqs)) & (current <= max(s.seqs)) & (sortie_at == s.index)
                elif len(p.sorties) > 1:
                    m &= sortie_at == s.index
                if m.any():
                    start = p.launch_enu + np.array([0.0, 0.0, s.takeoff_alt_m])
                    devs.append(point_polyline_distance(enu[m], np.vstack([start, s.enu])).max())
            if devs:
                max_dev = float(max(devs))
        # photos and gimbal
        photos = flog.drone(d, "photo")
        photos_planned = sum(s.photos_planned for s in p.sorties) if p else 0
        gim_plan = [g for s in p.sorties for g in s.photo_gimbal] if p else []
        gerr = None
        if gim_plan and photos:
            errs = []
            for ph, (pp, py) in zip(photos, gim_plan):
                gp, gy = ph.data.get("gimbal_pitch_deg"), ph.data.get("gimbal_yaw_deg")
                if gp is not None and math.isfinite(pp):
                    errs.append(abs(gp - pp))
                # looking (nearly) straight down, yaw is undefined: not compared
                if gy is not None and math.isfinite(py) and not (math.isfinite(pp) and abs(pp) >= 85.0):
                    errs.append(abs((gy - py + 180.0) % 360.0 - 180.0))
            gerr = float(max(errs)) if errs else None
        # battery
        bat = [m.data.get("remaining_percent") for m in flog.drone(d, "battery")]
        bat = [b for b in bat if b is not None]
        used = float(sum(max(0.0, a - b) for a, b in zip(bat[:-1], bat[1:]))) if len(bat) > 1 else None
        reports.append(DroneReport(
            drone_id=d, flight_time_s=flight_ns / 1e9, distance_flown_m=dist, waypoints_reached=reached,
            waypoints_planned=wp_planned, photos_taken=len(photos), photos_planned=photos_planned,
            max_gimbal_error_deg=gerr, max_deviation_m=max_dev, battery_used_percent=used, min_clearance_m=None,
            missed_waypoints=missed, waypoints_by_progress=by_progress, max_telemetry_gap_s=max_gap,
        ))

    # separation: on one grid for the whole fleet, at times where both drones of a pair are
    # in the air and each has samples at most max_gap_s apart around the grid time
    min_sep, pair = None, None
    grid_ns = int(grid_dt_s * 1e9)
    gap_ns = int(max_gap_s * 1e9)
    usable = [d for d in ids if len(tracks[d]["t"]) >= 2]
    excluded_s = 0.0
    if len(usable) >= 2:
        lo = min(int(tracks[d]["t"][0]) for d in usable)
        hi = max(int(tracks[d]["t"][-1]) for d in usable)
        g = np.arange(lo, hi + 1, grid_ns, dtype=np.int64)
        pos, air, known = {}, {}, {}
        for d in usable:
            tr = tracks[d]
            tt = tr["t"]
            pos[d] = np.stack([np.interp(g, tt, tr["enu"][:, c]) for c in range(3)], 1)
            inside = (g >= tt[0]) & (g <= tt[-1])
            air[d] = inside & (np.interp(g, tt, tr["in_air"].astype(float)) > 0.99)
            # the sample interval around each grid time (a grid time on a sample is known)
            j = np.clip(np.searchsorted(tt, g, side="right"), 1, len(tt) - 1)
            on_sample = tt[j - 1] == g
            known[d] = inside & (on_sample | (tt[j] - tt[j - 1] <= gap_ns))
        unknown_any = np.zeros(len(g), bool)
        for i, a in enumerate(usable):
            for b in usable[i + 1:]:
                both = air[a] & air[b]
                ok = both & known[a] & known[b]
                unknown_any |= both & ~ok
                if not ok.any():
                    continue
                dmin = float(np.linalg.norm(pos[a] - pos[b], axis=1)[ok].min())
                if min_sep is None or dmin < min_sep:
                    min_sep, pair = dmin, (a, b)
        excluded_s = float(unknown_any.sum()) * grid_dt_s
        if excluded_s > 0:
            log.info("separation: %.1f s of flight left out (telemetry gaps > %.1f s)", excluded_s, max_gap_s)

    # clearance to the structure
    min_clear = None
    model_src = None
    if plan_dir is not None and (Path(plan_dir) / "model.ply").is_file():
        model_src = Path(plan_dir) / "model.ply"
    elif "model.ply" in flog.attachments:
        model_src = flog.attachments["model.ply"]
    if model_src is not None:
        try:
            from mission.paths.geodetic import GeoOrigin, geodetic_to_model

            geom = _load_structure(model_src)
            go = GeoOrigin(lat_deg=origin[0], lon_deg=origin[1], alt_amsl_m=origin[2], heading_deg=origin[3])
            for r in reports:
                tr = tracks[r.drone_id]
                m = tr["in_air"]
                if not m.any():
                    continue
                pts = geodetic_to_model(tr["lat"][m], tr["lon"][m], tr["alt"][m], go)
                c = float(structure_distance(geom, pts).min())
                r.min_clearance_m = c
                min_clear = c if min_clear is None else min(min_clear, c)
        except Exception as e:  # noqa: BLE001 - a bad model must not hide the other figures
            log.warning("clearance not computed: %s", e)
    events = [m.data.get("message", "") for m in flog.messages.get("/events", [])]
    report = FlightReport(reports, min_sep, pair, min_clear, flog.truncated, events,
                          separation_excluded_s=excluded_s, separation_max_gap_s=float(max_gap_s))
    structure_enu = None
    if model_src is not None:
        try:
            from mission.paths.geodetic import GeoOrigin, model_to_enu

            go = GeoOrigin(lat_deg=origin[0], lon_deg=origin[1], alt_amsl_m=origin[2], heading_deg=origin[3])
            structure_enu = model_to_enu(np.asarray(_load_structure(model_src).vertices), go)
        except Exception:  # noqa: BLE001 - only the plot uses it
            structure_enu = None
    return report, {"tracks": tracks, "planned": planned, "structure_enu": structure_enu}


def format_report(rep: FlightReport) -> str:
    """The human-facing table."""
    def f(x, fmt="{:.1f}"):
        return "-" if x is None else fmt.format(x)

    head = f"{'drone':6s} {'time s':>8s} {'dist m':>8s} {'wp':>9s} {'photos':>9s} {'max dev m':>9s} {'gimbal err':>10s} {'clear m':>8s} {'batt %':>7s} {'max gap s':>9s}"
    lines = [head]
    for r in rep.drones:
        lines.append(
            f"uav{r.drone_id:<3d} {r.flight_time_s:8.1f} {r.distance_flown_m:8.1f} "
            f"{r.waypoints_reached:>4d}/{r.waypoints_planned:<4d} {r.photos_taken:>4d}/{r.photos_planned:<4d} "
            f"{f(r.max_deviation_m, '{:.2f}'):>9s} {f(r.max_gimbal_error_deg, '{:.2f}'):>10s} "
            f"{f(r.min_clearance_m, '{:.2f}'):>8s} {f(r.battery_used_percent):>7s} "
            f"{f(r.max_telemetry_gap_s, '{:.2f}'):>9s}"
            + ("  (telemetry gap)" if r.max_telemetry_gap_s is not None
               and r.max_telemetry_gap_s > rep.separation_max_gap_s else "")
        )
    pair = f" (uav{rep.min_separation_pair[0]}-uav{rep.min_separation_pair[1]})" if rep.min_separation_pair else ""
    lines.append(f"smallest separation between drones: {f(rep.min_separation_m, '{:.2f}')} m{pair}")
    if rep.separation_excluded_s > 0:
        lines.append(f"  not measured over {rep.separation_excluded_s:.1f} s of flight "
                     f"(telemetry gaps longer than {rep.separation_max_gap_s:.1f} s)")
    lines.append(f"smallest clearance to the structure: {f(rep.min_clearance_m, '{:.2f}')} m")
    if rep.truncated:
        lines.append("note: the log ends early (no footer): figures cover the flight up to the cut")
    return "\n".join(lines)


def plot_flight(tracks: dict[int, dict[str, np.ndarray]], planned: list, path: Path,
                *, structure_enu: np.ndarray | None = None) -> None:
    """Flown paths (solid) over planned ones (dashed): top view and side view (PNG),
    written atomically. ``structure_enu`` : (n, 3) float, the model's vertices in ENU,
    drawn as its outline (convex hull) when given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 6))
    cmap = plt.get_cmap("tab10")
    if structure_enu is not None and len(structure_enu) >= 3:
        from scipy.spatial import ConvexHull, QhullError

        for ax, (i, j) in ((ax1, (0, 1)), (ax2, (0, 2))):
            pts = structure_enu[:, [i, j]]
            try:
                hull = pts[ConvexHull(pts).vertices]
                ax.fill(hull[:, 0], hull[:, 1], color="0.8", zorder=0, label="structure" if ax is ax1 else None)
            except QhullError:
                pass
    for p in planned:
        c = cmap((p.drone_id - 1) % 10)
        for s in p.sorties:
            if len(s.enu):
                ax1.plot(s.enu[:, 0], s.enu[:, 1], "--o", color=c, ms=3, lw=0.8, alpha=0.6)
                ax2.plot(s.enu[:, 0], s.enu[:, 2], "--o", color=c, ms=3, lw=0.8, alpha=0.6)
    for d, tr in sorted(tracks.items()):
        c = cmap((d - 1) % 10)
        e = tr["enu"]
        if len(e):
            ax1.plot(e[:, 0], e[:, 1], "-", color=c, lw=1.4, label=f"uav{d} flown")
            ax2.plot(e[:, 0], e[:, 2], "-", color=c, lw=1.4)
    ax1.set_xlabel("east (m)")
    ax1.set_ylabel("north (m)")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_title("top view (dashed: planned)")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("east (m)")
    ax2.set_ylabel("up (m)")
    ax2.set_title("side view")
    fig.tight_layout()
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", suffix=".png.tmp")
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)

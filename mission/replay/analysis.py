"""Replay a flight log: what each drone flew against what was planned
(:func:`analyse_flight`).

It reads the log's telemetry (``/uavN/location``, ``/armed``, ``/flight_mode``,
``/mission``, ``/photo``, ``/gimbal``, ``/battery``; :mod:`mission.replay.tracks`) and
the plan — the ``.plan`` files and ``missions.json`` attached to the log, or those of an
OUT folder (``--plan OUT``; :mod:`mission.replay.planned`) — and measures per drone:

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
* where each camera looked: the k-th photo's camera bearing (its earth-frame attitude,
  ``camera_q_ned`` of either source: CAMERA_IMAGE_CAPTURED.q, or built from
  CAMERA_FEEDBACK and the gimbal status) against the k-th photo waypoint's planned bearing (heading +
  gimbal yaw): the largest error, and the photos more than ``OFF_AIM_DEG`` (10 deg) off
  (photos looking within 5 deg of straight down have no bearing and are not compared);
* the largest deviation from the planned path: the distance of every position sample
  flown in MISSION mode from the planned polyline (launch point at take-off altitude,
  then the waypoints, per sortie);
* battery used (sum of the drops of the remaining percentage; a rise is a battery swap);
* the largest telemetry gap: the longest interval between two position samples with the
  drone in the air (a loaded host can stall the logging process for seconds);

and for the fleet: the smallest separation between two drones both in the air over the
whole flight, and the share of the airborne time it covers (:mod:`mission.replay.separation`),
the largest spread of the drones' departures from one viewpoint
(:mod:`mission.replay.formation`), and the smallest clearance to the structure flown
(:mod:`mission.replay.clearance`), and the flown coverage: what the photos imaged, from
their positions and camera attitudes in the log, next to the plan's estimate
(:mod:`mission.replay.coverage`); ``FlightReport.fleet`` gathers the formation's figures.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from mission.replay.clearance import clearances, geo_origin, model_source, structure_enu
from mission.replay.coverage import flown_coverage
from mission.replay.geometry import nearest_segment, point_polyline_distance
from mission.replay.formation import departure_skew
from mission.replay.planned import PlannedDrone, planned_from_files, planned_from_out, required_separation_m
from mission.replay.report import DroneReport, FlightReport, fleet_figures
from mission.replay.separation import SEPARATION_ACCEL_M_S2, SEPARATION_MAX_GAP_S, fleet_separation
from mission.replay.tracks import DroneTrack, drone_track, unqueued_times
from mission.telemetry.reader import FlightLog, LoggedMessage, read_flight_log
from mission.telemetry.topics import EVENTS_TOPIC

log = logging.getLogger(__name__)

#: A photo looking down at least this steeply has no defined gimbal yaw.
STRAIGHT_DOWN_PITCH_DEG = 85.0
#: A photo whose camera bearing is more than this off the plan's is off-aim.
OFF_AIM_DEG = 10.0


def _flight_time_ns(tr: DroneTrack) -> int:
    """Every sample interval with the drone in the air at both ends; from the in_air
    state changes when they say more."""
    t, in_air = tr.t, tr.in_air
    flight_ns = 0
    if len(t) > 1:
        dt = np.diff(t)
        flight_ns = int(dt[in_air[1:] & in_air[:-1]].sum())
    at, air = tr.armed_t, tr.armed_in_air
    if len(at):
        times = list(at) + [t[-1] if len(t) else at[-1]]
        state_ns = sum(max(0, int(times[i + 1]) - int(at[i])) for i, a in enumerate(air) if a)
        flight_ns = max(flight_ns, state_ns)
    return flight_ns


def _waypoints_reached(tr: DroneTrack, p: PlannedDrone, reach_tol_m: float) -> tuple[int, list[int], int]:
    """(reached, indices missed over all sorties, reached by the autopilot's progress)."""
    reached, missed, by_progress = 0, [], 0
    flown_air = tr.enu[tr.in_air] if len(tr.enu) else tr.enu
    cur, srt = tr.progress_current, tr.progress_sortie
    k = 0
    for s in p.sorties:
        if len(s.enu):
            if len(flown_air):
                dd, seg = nearest_segment(s.enu, flown_air)
            else:
                dd, seg = np.full(len(s.enu), np.inf), np.zeros(len(s.enu))
            # the highest item the autopilot reported flying in this sortie
            done = max((c for c, q in zip(cur, srt) if q == s.index), default=-1) if len(tr.progress_t) else -1
            for j, x in enumerate(dd):
                if x <= reach_tol_m:
                    reached += 1
                elif s.seqs and done > s.seqs[j] and seg[j] > 2 * reach_tol_m and x <= seg[j] / 2:
                    # a gap in the position samples: geometry cannot tell; the
                    # autopilot went past it, and the gap's chord passes near it
                    reached += 1
                    by_progress += 1
                else:
                    missed.append(k + j)
        k += len(s.enu)
    return reached, missed, by_progress


def _max_deviation(tr: DroneTrack, p: PlannedDrone) -> float | None:
    """Samples flown in MISSION mode towards one of the planned waypoints (mission
    progress between the sortie's first and last waypoint), against that sortie's
    polyline (take-off point at take-off altitude, then the waypoints)."""
    if not len(tr.enu):
        return None
    in_mission = np.array([m == "MISSION" for m in tr.mode], dtype=bool) & tr.in_air
    devs = []
    for s in p.sorties:
        if not len(s.enu):
            continue
        m = in_mission.copy()
        if s.seqs and len(tr.progress_t):
            m &= (tr.current >= min(s.seqs)) & (tr.current <= max(s.seqs)) & (tr.sortie == s.index)
        elif len(p.sorties) > 1:
            m &= tr.sortie == s.index
        if m.any():
            start = p.launch_enu + np.array([0.0, 0.0, s.takeoff_alt_m])
            devs.append(point_polyline_distance(tr.enu[m], np.vstack([start, s.enu])).max())
    return float(max(devs)) if devs else None


def _gimbal_error(photos: list[LoggedMessage], p: PlannedDrone | None) -> float | None:
    """Largest gimbal error (deg) of the k-th photo against the k-th planned one."""
    gim_plan = [g for s in p.sorties for g in s.photo_gimbal] if p else []
    if not (gim_plan and photos):
        return None
    errs = []
    for ph, (pp, py) in zip(photos, gim_plan):
        gp, gy = ph.data.get("gimbal_pitch_deg"), ph.data.get("gimbal_yaw_deg")
        if gp is not None and math.isfinite(pp):
            errs.append(abs(gp - pp))
        # looking (nearly) straight down, yaw is undefined: not compared
        if gy is not None and math.isfinite(py) and not (math.isfinite(pp) and abs(pp) >= STRAIGHT_DOWN_PITCH_DEG):
            errs.append(abs((gy - py + 180.0) % 360.0 - 180.0))
    return float(max(errs)) if errs else None


def _bearing_errors(photos: list[LoggedMessage], p: PlannedDrone | None) -> tuple[float | None, int]:
    """(largest camera bearing error in deg, photos more than OFF_AIM_DEG off) of the
    k-th photo against the k-th planned photo waypoint; photos looking straight down,
    and photos without the camera's attitude, are not compared."""
    plan = [(b, g[0]) for s in p.sorties for b, g in zip(s.photo_bearing_deg, s.photo_gimbal)] if p else []
    errs = []
    for ph, (bearing, pitch) in zip(photos, plan):
        h = ph.data.get("camera_heading_deg")
        if h is None or not math.isfinite(bearing) or (math.isfinite(pitch) and abs(pitch) >= STRAIGHT_DOWN_PITCH_DEG):
            continue
        errs.append(abs((h - bearing + 180.0) % 360.0 - 180.0))
    if not errs:
        return None, 0
    return float(max(errs)), int(sum(e > OFF_AIM_DEG for e in errs))


def _battery_used(msgs: list[LoggedMessage]) -> float | None:
    """Sum of the drops of the remaining percentage (a rise is a battery swap)."""
    bat = [m.data.get("remaining_percent") for m in msgs]
    bat = [b for b in bat if b is not None]
    return float(sum(max(0.0, a - b) for a, b in zip(bat[:-1], bat[1:]))) if len(bat) > 1 else None


def drone_report(flog: FlightLog, tr: DroneTrack, drone_id: int, p: PlannedDrone | None, *,
                 reach_tol_m: float) -> DroneReport:
    """The figures of one drone (its clearance is filled in later)."""
    t, enu = tr.t, tr.enu
    seg_air = tr.in_air[1:] & tr.in_air[:-1] if len(t) > 1 else np.zeros(0, bool)
    max_gap = float(np.diff(t)[seg_air].max() / 1e9) if seg_air.any() else None
    dist = float(np.linalg.norm(np.diff(enu, axis=0), axis=1)[seg_air].sum()) if len(t) > 1 else 0.0
    reached, missed, by_progress = _waypoints_reached(tr, p, reach_tol_m) if p else (0, [], 0)
    photos = flog.drone(drone_id, "photo")
    bearing_err, off_aim = _bearing_errors(photos, p)
    return DroneReport(
        drone_id=drone_id, flight_time_s=_flight_time_ns(tr) / 1e9, distance_flown_m=dist,
        waypoints_reached=reached, waypoints_planned=sum(len(s.enu) for s in p.sorties) if p else 0,
        photos_taken=len(photos), photos_planned=sum(s.photos_planned for s in p.sorties) if p else 0,
        max_gimbal_error_deg=_gimbal_error(photos, p), max_deviation_m=_max_deviation(tr, p) if p else None,
        battery_used_percent=_battery_used(flog.drone(drone_id, "battery")), min_clearance_m=None,
        missed_waypoints=missed, waypoints_by_progress=by_progress, max_telemetry_gap_s=max_gap,
        max_bearing_error_deg=bearing_err, off_aim_photos=off_aim,
    )


def analyse_flight(
    source: str | Path | FlightLog,
    *,
    plan_dir: Path | None = None,
    reach_tol_m: float = 3.0,
    grid_dt_s: float = 0.1,
    air_height_m: float = 0.5,
    max_gap_s: float = SEPARATION_MAX_GAP_S,
    coverage: bool = True,
) -> tuple[FlightReport, dict[str, Any]]:
    """Measure a flight log against its plan. Returns the report and what it was
    measured on, for plotting: ``tracks[drone_id]`` (``t``, ``enu`` (m, 3) ENU,
    ``in_air``, ``lat``, ``lon``, ``alt``), ``planned`` (list of
    :class:`mission.replay.planned.PlannedDrone`), ``structure_enu`` ((n, 3) or None) and
    ``coverage_plot`` (``samples_enu`` (n, 3), ``imaged`` (n,) bool; empty without a model).

    ``coverage``: measure the flown coverage (needs the model; False leaves it None).
    ``max_gap_s``: the separation is computed only where both drones have position
    samples at most this far apart around the grid time (:mod:`mission.replay.separation`)."""
    flog = source if isinstance(source, FlightLog) else read_flight_log(source)
    if plan_dir is not None:
        planned, origin = planned_from_out(plan_dir, flog)
    else:
        planned, origin = planned_from_files(flog.attachments, flog)
    pmap = {p.drone_id: p for p in planned}
    ids = sorted(set(flog.drone_ids()) | set(pmap))
    tracks: dict[int, dict[str, np.ndarray]] = {}
    drone_tracks: dict[int, DroneTrack] = {}
    reports: list[DroneReport] = []
    for d in ids:
        p = pmap.get(d)
        tr = drone_track(flog, d, origin[:3], launch_up_m=p.launch_enu[2] if p else None, air_height_m=air_height_m)
        tracks[d] = tr.as_dict()
        drone_tracks[d] = tr
        reports.append(drone_report(flog, tr, d, p, reach_tol_m=reach_tol_m))
    # the formation's figures compare drones with each other: on the vehicles' sending
    # times, the ground station's queueing taken out (mission.replay.tracks.unqueued_times)
    fleet_tracks = {d: dict(tr, t=unqueued_times(tr["t"])) for d, tr in tracks.items()}
    accel = max((p.accel_m_s2 for p in planned), default=SEPARATION_ACCEL_M_S2)
    sep = fleet_separation(fleet_tracks, ids, grid_dt_s=grid_dt_s, max_gap_s=max_gap_s, accel_m_s2=accel)
    skew = departure_skew({d: dataclasses.replace(tr, t=fleet_tracks[d]["t"]) for d, tr in drone_tracks.items()},
                          planned)
    model = model_source(flog, plan_dir)
    min_clear = None
    if model is not None:
        clear = clearances(model, tracks, origin)
        for r in reports:
            r.min_clearance_m = clear.get(r.drone_id)
        min_clear = min(clear.values()) if clear else None
    cov, cov_plot = None, {}
    if coverage:
        if model is None:
            cov = {"available": False, "reason": "no model.ply (neither attached to the log nor in --plan OUT)"}
        else:
            try:
                cov, cov_plot = flown_coverage(flog, model, geo_origin(origin), plan_dir=plan_dir)
            except Exception as e:  # noqa: BLE001 - a bad model must not hide the other figures
                log.warning("flown coverage not computed: %s", e)
                cov = {"available": False, "reason": f"{type(e).__name__}: {e}"}
    events = [m.data.get("message", "") for m in flog.messages.get(EVENTS_TOPIC, [])]
    report = FlightReport(reports, sep.min_m, sep.pair, min_clear, flog.truncated, events,
                          separation_excluded_s=sep.excluded_s, separation_max_gap_s=float(max_gap_s),
                          fleet=fleet_figures(sep, skew, required_separation_m(plan_dir, flog)), coverage=cov)
    structure = structure_enu(model, origin) if model is not None else None
    return report, {"tracks": tracks, "planned": planned, "structure_enu": structure, "coverage_plot": cov_plot}

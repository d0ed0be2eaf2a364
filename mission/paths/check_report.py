"""The safety checks of a whole mission: every check over every sortie, in one report.

:func:`check_mission` runs :mod:`mission.paths.checks` on each sortie (clearance,
separation) and on all sorties together (altitude, geofence), merges the results with
the endurance figures of :func:`mission.paths.sorties.split_sorties`, the
synchronisation spread and the gimbal clamping into missions.json's ``checks``, logs
what failed, and stops (:class:`mission.errors.CheckError`) on the first failed check
named in ``mission.fail_on``: by default altitude (above ``max_alt_m`` or below
``min_alt_m``; the message names the kind of waypoint out of range: a viewpoint, a
transit or a return waypoint), the operator's geofence, and a single viewpoint that does
not fit the battery. Clearance and separation failures are reported here (each failing
leg is listed with its ``phase``: approach, inspection or return, and logged as a
warning); add them to ``fail_on`` to stop here. Clearance is decided again, and always
enforced, on the written ``.plan`` files (:mod:`mission.formats.safe_export`): this
report is the builder's own book, that check is the export's.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from mission.errors import CheckError
from mission.paths.checks import (
    SurfaceIndex,
    check_altitude,
    check_clearance,
    check_geofence,
    check_separation,
    fence_polygon,
)
from mission.paths.geodetic import model_to_geodetic
from mission.paths.separation import tolerated_skew_s
from mission.paths.sorties import SortiePath

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MissionChecks:
    """The checks' report and the geofence written into every .plan.

    report : the JSON-able ``checks`` of missions.json (one dict per check, each with
        ``"pass"``), in the order clearance, separation, altitude, geofence, endurance,
        sync, gimbal, then ``fail_on``.
    fence_xy_m : (k, 2) float, the inclusion polygon in the planning frame.
    fence_lat_deg, fence_lon_deg : (k,) float each, the same polygon in WGS-84.
    """

    report: dict
    fence_xy_m: np.ndarray
    fence_lat_deg: np.ndarray
    fence_lon_deg: np.ndarray


def _r(v: float, nd: int = 3) -> float:
    return round(float(v), nd)


def check_mission(
    sorties: list[SortiePath],
    launch_m: np.ndarray,
    surface: SurfaceIndex,
    endurance: dict,
    scenario,
    *,
    clamped_viewpoints: int,
) -> MissionChecks:
    """Run every check on the sorties and stop on the failures ``mission.fail_on`` names.

    Parameters
    ----------
    sorties : list of SortiePath
    launch_m : (n_uav, 3) float
        Launch points (the ground under each drone for the clearance and altitude checks).
    surface : SurfaceIndex
        The structure's surface samples.
    endurance : dict
        The endurance report of :func:`mission.paths.sorties.split_sorties`.
    scenario : mission.config.scenario.Scenario
        ``mission`` (margins, limits, fence, ``fail_on``), ``vehicle`` (gimbal range),
        ``origin`` (the fence in WGS-84).
    clamped_viewpoints : int
        Viewpoints whose gimbal pitch was clamped to the gimbal's range.

    Returns
    -------
    MissionChecks

    Raises
    ------
    CheckError
        A check named in ``scenario.mission.fail_on`` failed.
    """
    mp, prof = scenario.mission, scenario.vehicle
    launch = np.asarray(launch_m, dtype=np.float64)
    clear_runs, sep_runs = [], []
    for s in sorties:
        clear_runs.append(
            check_clearance(
                s.points_m,
                s.kinds,
                surface,
                margin_m=mp.safety_margin_m,
                step_m=mp.clearance_step_m,
                ground_z_m=launch[:, 2],
                min_alt_m=mp.min_alt_m,
                sortie=s.index,
            )
        )
        sep = check_separation(s.points_m, s.timing.leg_time_s, s.timing.arrival_s,
                               min_separation_m=mp.min_separation_m, schedule=s.schedule, kinds=s.kinds,
                               sortie=s.index)
        if s.schedule is not None:
            sep["tolerated_skew_s"] = tolerated_skew_s(s.points_m, s.schedule, min_separation_m=mp.min_separation_m)
        if s.hold_clearance_m is not None:
            inner = s.hold_clearance_m[:, 1:-1]
            sep["hold_points"] = int(inner.size)
            sep["hold_safe_points"] = int((inner >= mp.min_separation_m).sum())
        sep["waits_moved"] = [dict(v, sortie=s.index) for v in s.waits_moved]
        sep_runs.append(sep)
    all_pts = np.concatenate([s.points_m for s in sorties], axis=1)
    all_kinds = tuple(k for s in sorties for k in s.kinds)
    altitude = check_altitude(all_pts, all_kinds, launch[:, 2], max_alt_m=mp.max_alt_m, min_alt_m=mp.min_alt_m)
    if mp.geofence_m is not None:
        fence_xy = np.asarray(mp.geofence_m, dtype=np.float64)
        fence_source = "mission.geofence_m"
    else:
        fence_xy = fence_polygon(np.vstack([all_pts.reshape(-1, 3)[:, :2], launch[:, :2]]), mp.geofence_margin_m)
        fence_source = "convex hull + geofence_margin_m"
    geofence = check_geofence(all_pts, fence_xy, step_m=max(mp.clearance_step_m, 1.0))
    geofence["source"] = fence_source
    geofence["alt_max_m"] = mp.max_alt_m  # not part of a .plan: set FENCE_ALT_MAX on ArduPilot
    geofence["margin_m"] = mp.geofence_margin_m
    fence_lat, fence_lon, _ = model_to_geodetic(np.column_stack([fence_xy, np.zeros(len(fence_xy))]), scenario.origin)
    geofence["polygon_latlon"] = [[_r(a, 8), _r(b, 8)] for a, b in zip(fence_lat, fence_lon)]
    geofence["polygon_xy_m"] = [[_r(a), _r(b)] for a, b in fence_xy]

    for s_, run in zip(sorties, clear_runs):
        _add_phases(run["violations"], s_.kinds)
    clearance = _merge_clearance(clear_runs, mp.safety_margin_m)
    separation = _merge_separation(sep_runs, mp.min_separation_m)
    checks = {
        "clearance": clearance,
        "separation": separation,
        "altitude": altitude,
        "geofence": geofence,
        "endurance": endurance,
        "sync": _sync_report(sorties),
        "gimbal": {
            "pitch_range_deg": [prof.gimbal_pitch_min_deg, prof.gimbal_pitch_max_deg],
            "clamped_viewpoints": clamped_viewpoints,
            "pass": clamped_viewpoints == 0,
        },
        "fail_on": list(mp.fail_on),
    }
    _log_failures(clearance, separation, mp)
    _stops(checks, mp)
    return MissionChecks(report=checks, fence_xy_m=fence_xy, fence_lat_deg=fence_lat, fence_lon_deg=fence_lon)


def _log_failures(clearance: dict, separation: dict, mp) -> None:
    """Warn about the legs under the margin (the first 20) and the drones too close."""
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
    skews = [r["tolerated_skew_s"] for r in runs if "tolerated_skew_s" in r]
    return {
        "required_m": required,
        "min_separation_m": None if best is None else best["min_separation_m"],
        "pair": None if best is None else best["pair"],
        "violations": viol,
        # the largest skew of the planned clock at which every sortie keeps the
        # required separation (mission.paths.separation.tolerated_skew_s)
        "tolerated_skew_s": min(skews) if skews else None,
        "hold_points": sum(r.get("hold_points", 0) for r in runs),
        "hold_safe_points": sum(r.get("hold_safe_points", 0) for r in runs),
        "waits_moved": [v for r in runs for v in r.get("waits_moved", [])],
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
            if s.schedule is not None:
                # when each drone's own hold runs out, against the planned departure (a
                # wait moved to an earlier waypoint leaves that one later)
                d = s.schedule.depart_s
                done = d[:, j] + t.arrival_s[:, j] + s.hold_s[:, j + 1] - d[:, j + 1]
            else:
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


#: How the altitude refusal names the waypoint kind that is out of range.
_KIND_TEXT = {
    "inspect": "a viewpoint",
    "transit": "a transit waypoint (the approach, or a detour between viewpoints)",
    "return": "a return waypoint",
    "takeoff": "the take-off",
    "land": "the landing",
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
                    f"altitude: drone {w['drone']} would fly {w['rel_alt_m']:.1f} m above its launch point at "
                    f"{_KIND_TEXT.get(w.get('kind'), 'a waypoint')}, above mission.max_alt_m = {c['max_alt_m']:g} m"
                    + ("; lower camera.distance_m or, if this is allowed where you fly, raise mission.max_alt_m in "
                       "the scenario" if w.get("kind") == "inspect" else
                       "; if this is allowed where you fly, raise mission.max_alt_m in the scenario")
                )
            w = min(c["too_low"], key=lambda v: v["rel_alt_m"])
            fix = ("raise viewpoints.min_drone_height_m above mission.min_alt_m, or lower mission.min_alt_m"
                   if w.get("kind") == "inspect" else "lower mission.min_alt_m")
            raise CheckError(
                f"altitude: drone {w['drone']} would fly {w['rel_alt_m']:.1f} m above its launch point at "
                f"{_KIND_TEXT.get(w.get('kind'), 'a waypoint')}, below mission.min_alt_m = {c['min_alt_m']:g} m; {fix}"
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


__all__ = ["MissionChecks", "check_mission"]

"""The figures of a replayed flight (:class:`DroneReport` per drone, :class:`FlightReport`
for the fleet) and their table (:func:`format_report`).

``FlightReport.fleet`` (``--json``'s ``fleet`` key, :func:`fleet_figures`): how the
formation flew, measured on the logged tracks:

* ``max_departure_skew_s``: the largest spread of the drones' departures from one
  viewpoint (:mod:`mission.replay.formation`), with ``departure_skew_at`` (sortie,
  waypoint index) and ``viewpoints_measured`` / ``viewpoints_planned``;
* ``min_separation_m``: the smallest separation between two drones in the air over the
  whole flight (straight across telemetry gaps up to 2 s, :mod:`mission.replay.separation`),
  its ``min_separation_pair``, ``min_separation_lower_bound_m`` (less what the
  acceleration limit lets a drone stray from the chord of a gap), and the plan's
  ``required_separation_m``;
* ``separation_measured_fraction``: the share of the airborne time (two or more drones
  in the air, ``airborne_s``) over which that separation was measured.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from mission.replay.formation import Skew
from mission.replay.separation import SEPARATION_MAX_GAP_S, Separation


@dataclass
class DroneReport:
    """What one drone flew (see :mod:`mission.replay.analysis` for how each is measured).

    flight_time_s : in the air, log time (simulated seconds for a simulated flight).
    distance_flown_m : 3D, in the air.
    max_gimbal_error_deg : largest gimbal error at a photo (None: nothing to compare).
    max_deviation_m : largest distance from the planned path flown in MISSION mode.
    battery_used_percent : sum of the drops of the remaining percentage.
    min_clearance_m : smallest distance to the structure (None: no model).
    missed_waypoints : indices (over all sorties) of the waypoints not reached.
    waypoints_by_progress : reached ones counted from the autopilot's progress (a gap).
    max_telemetry_gap_s : longest interval between two position samples in the air.
    max_bearing_error_deg : largest camera bearing error at a photo, from the camera's
        attitude in the log (None: nothing to compare).
    off_aim_photos : photos whose camera bearing is more than 10 deg off the plan's.
    """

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
    max_telemetry_gap_s: float | None = None
    max_bearing_error_deg: float | None = None
    off_aim_photos: int = 0


@dataclass
class FlightReport:
    """The fleet's figures: the drones', the smallest separation between two drones in
    the air (and the pair), the smallest clearance, whether the log was cut short, the
    fleet's events; ``separation_excluded_s`` is the flight time left out of the
    separation (telemetry gaps longer than ``separation_max_gap_s``); ``fleet`` the
    formation's figures (module docstring); ``coverage`` the flown coverage
    (:func:`mission.replay.coverage.flown_coverage`; None: not measured)."""

    drones: list[DroneReport]
    min_separation_m: float | None
    min_separation_pair: tuple[int, int] | None
    min_clearance_m: float | None
    truncated: bool
    events: list[str]
    separation_excluded_s: float = 0.0
    separation_max_gap_s: float = SEPARATION_MAX_GAP_S
    fleet: dict[str, Any] = field(default_factory=dict)
    coverage: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready built-in types (``--json``)."""
        d = asdict(self)
        return json.loads(json.dumps(d, default=float))


def _r(v: float | None, nd: int = 3) -> float | None:
    return None if v is None else round(float(v), nd)


def fleet_figures(sep: Separation, skew: Skew, required_m: float | None) -> dict[str, Any]:
    """The ``fleet`` key of the report (module docstring)."""
    return {
        "max_departure_skew_s": _r(skew.max_s),
        "departure_skew_at": None if skew.worst is None else {"sortie": skew.worst[0], "waypoint": skew.worst[1]},
        "viewpoints_measured": skew.viewpoints_measured,
        "viewpoints_planned": skew.viewpoints_planned,
        "min_separation_m": _r(sep.min_m),
        "min_separation_pair": None if sep.pair is None else list(sep.pair),
        "min_separation_lower_bound_m": _r(sep.lower_bound_m),
        "required_separation_m": required_m,
        "separation_measured_fraction": _r(sep.measured_fraction, 4),
        "airborne_s": _r(sep.airborne_s, 1),
    }


def format_report(rep: FlightReport) -> str:
    """The human-facing table."""
    def f(x, fmt="{:.1f}"):
        return "-" if x is None else fmt.format(x)

    head = f"{'drone':6s} {'time s':>8s} {'dist m':>8s} {'wp':>9s} {'photos':>9s} {'max dev m':>9s} {'gimbal err':>10s} {'aim err':>7s} {'off-aim':>7s} {'clear m':>8s} {'batt %':>7s} {'max gap s':>9s}"
    lines = [head]
    for r in rep.drones:
        lines.append(
            f"uav{r.drone_id:<3d} {r.flight_time_s:8.1f} {r.distance_flown_m:8.1f} "
            f"{r.waypoints_reached:>4d}/{r.waypoints_planned:<4d} {r.photos_taken:>4d}/{r.photos_planned:<4d} "
            f"{f(r.max_deviation_m, '{:.2f}'):>9s} {f(r.max_gimbal_error_deg, '{:.2f}'):>10s} "
            f"{f(r.max_bearing_error_deg, '{:.1f}'):>7s} {r.off_aim_photos:>7d} "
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
    fl = rep.fleet
    if fl:
        req = fl.get("required_separation_m")
        lines.append(f"  measured over {100 * (fl.get('separation_measured_fraction') or 0):.1f} % of "
                     f"{fl.get('airborne_s') or 0:.0f} s airborne" + (f"; required {req:g} m" if req is not None else ""))
        lines.append(f"largest departure skew at a viewpoint: {f(fl.get('max_departure_skew_s'), '{:.2f}')} s "
                     f"({fl.get('viewpoints_measured', 0)} of {fl.get('viewpoints_planned', 0)} viewpoints measured)")
    lines.append(f"smallest clearance to the structure: {f(rep.min_clearance_m, '{:.2f}')} m")
    if rep.coverage is not None:
        lines += format_coverage(rep.coverage)
    if rep.truncated:
        lines.append("note: the log ends early (no footer): figures cover the flight up to the cut")
    return "\n".join(lines)


def _pct(x) -> str:
    return "-" if x is None else f"{100.0 * x:.1f} %"


def format_coverage(c: dict[str, Any]) -> list[str]:
    """The flown-coverage lines of the table (:mod:`mission.replay.coverage`)."""
    if not c.get("available"):
        return [f"flown coverage: not measured ({c.get('reason', 'unknown reason')})"]
    r = c["rule"]
    lines = [f"flown coverage ({c['photos']} photos, {c['photos_with_attitude']} with the camera's attitude; "
             f"{r['samples']} surface samples, alpha x beta {r['alpha_deg']:g} x {r['beta_deg']:g} deg, "
             f"range {r['max_range_m']:g} m, incidence < {r['max_incidence_deg']:g} deg):"]
    n = c["photos_with_attitude"]
    lines.append(f"  optical axis meets the structure within {r['axis_range_m']:g} m: {c['axis_hits']} of {n}"
                 + (f" ({_pct(c['axis_hit_fraction'])})" if n else ""))
    inc, dist, gsd = c["incidence_deg"], c["distance_m"], c["gsd_cm_per_px"]
    if inc is not None:
        lines.append(f"  incidence at the hit: median {inc['median']:.1f} deg, 90th percentile {inc['p90']:.1f} deg; "
                     f"distance: median {dist['median']:.1f} m ({dist['min']:.1f}-{dist['max']:.1f})")
    lines.append("  ground sampling distance: " + (f"median {gsd['median']:.2f} cm/px, 90th percentile "
                                                   f"{gsd['p90']:.2f}" if gsd else c.get("gsd_note") or "-"))
    planned = c.get("planned") or {}
    lines.append(f"  {'surface':10s} {'flown':>8s} {'planned':>8s}")
    for key, name in (("overall", "overall"), ("vertical", "walls"), ("upward", "upward"), ("downward", "downward")):
        lines.append(f"  {name:10s} {_pct(c['flown'].get(key)):>8s} {_pct(planned.get(key)):>8s}")
    return lines

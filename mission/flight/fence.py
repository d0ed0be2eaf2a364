"""Can the vehicles fly the plan: their fence and yaw-rate parameters against what it needs.

Before take-off :func:`check_vehicle_limits` reads each vehicle's fence parameters
(MAVSDK Param) and compares them with what its plan needs (:func:`fence_needs`: the
highest waypoint above its home, the farthest one from it; straight legs never go higher
or farther than their ends). A fence that would stop the plan is one line naming the
drone, the parameter, its value and what the plan needs, and nothing takes off; with
``--set-fence`` (``FlightParams.set_fence``) the limits are raised instead, never
lowered, and read back. Which parameters, as each autopilot documents them:

=========================  ===================================================================
ArduPilot (AC_Fence)       FENCE_ENABLE (0: no fence, nothing to check); FENCE_TYPE bits 1 max
                           altitude, 2 circle, 4 polygon; FENCE_ALT_MAX (m above home, bit 1);
                           FENCE_RADIUS (m from home, bit 2). ArduCopter does not check a
                           mission against its fence: it flies until the breach, then
                           FENCE_ACTION (RTL) (``Copter::fence_check``), so this check is the
                           only one before take-off.
PX4 (Geofence)             GF_MAX_VER_DIST (m above home), GF_MAX_HOR_DIST (m from home); 0
                           disables each. PX4 refuses a mission outside them ("Geofence
                           violation for waypoint N", ``FeasibilityChecker::checkGeofence``):
                           named here before take-off instead of at the mission start.
=========================  ===================================================================

Every limit must leave :data:`FENCE_MARGIN_M` to the plan (the vehicle overshoots a
waypoint by its braking distance, and its home can be a few metres off the planned
launch point). The plan's own geofence (the ``.plan`` ``geoFence``: an inclusion polygon
around every path) is uploaded to each vehicle (MissionRaw, MAV_MISSION_TYPE_FENCE,
the items QGroundControl writes: 5001 polygon vertices, 5003 circles; ArduPilot 4.x and
PX4 take it; a vehicle that refuses it is named in a warning, its own limits still
apply). The yaw rate the plan's settle holds assume (``VehicleProfile.yaw_rate_deg_s``)
is compared with the vehicle's (ArduPilot ATC_SLEW_YAW, cdeg/s; PX4 MPC_YAWRAUTO_MAX,
deg/s): a slower vehicle is a warning (its photos may be taken before the turn ends).
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass
from typing import Callable, Sequence

from mission.errors import CheckError, FlightError
from mission.flight.drone_run import DroneRun
from mission.flight.fleet_mission import DroneMission
from mission.flight.frames import horizontal_distance_m
from mission.formats.plan_items import FRAME_GLOBAL, MISSION_TYPE_FENCE, PlanItem

log = logging.getLogger(__name__)

#: The plan must stay this far inside every fence limit.
FENCE_MARGIN_M = 5.0
#: ArduPilot FENCE_TYPE bits (AC_Fence AC_FENCE_TYPE_ALT_MAX, _CIRCLE, _POLYGON).
FENCE_TYPE_ALT_MAX, FENCE_TYPE_CIRCLE, FENCE_TYPE_POLYGON = 1, 2, 4
#: The parameters read, per autopilot: name -> 'int' or 'float' (their type on the vehicle).
FENCE_PARAMS = {
    "ardupilot": {"FENCE_ENABLE": "int", "FENCE_TYPE": "int", "FENCE_ALT_MAX": "float", "FENCE_RADIUS": "float",
                  "ATC_SLEW_YAW": "float"},
    "px4": {"GF_ACTION": "int", "GF_MAX_HOR_DIST": "float", "GF_MAX_VER_DIST": "float", "MPC_YAWRAUTO_MAX": "float"},
}
#: MAV_CMD of the fence items (QGroundControl's GeoFence upload)
FENCE_POLYGON_VERTEX_INCLUSION, FENCE_POLYGON_VERTEX_EXCLUSION = 5001, 5002
FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION = 5003, 5004


@dataclass(frozen=True)
class FenceNeeds:
    """What one drone's plan needs of its fence: ``alt_m`` the highest waypoint above its
    home (its launch point), ``radius_m`` the farthest waypoint from it horizontally."""

    alt_m: float
    radius_m: float


def fence_needs(drone: DroneMission) -> FenceNeeds:
    """The :class:`FenceNeeds` of a drone's every sortie."""
    lat0, lon0, _ = drone.launch
    alt, radius = 0.0, 0.0
    for s in drone.sorties:
        for w in s.waypoints:
            alt = max(alt, float(w.rel_alt_m))
            radius = max(radius, horizontal_distance_m(lat0, lon0, w.lat_deg, w.lon_deg))
    return FenceNeeds(alt_m=alt, radius_m=radius)


def _needed(v: float) -> float:
    return float(math.ceil(v + FENCE_MARGIN_M))


def fence_problems(name: str, values: dict[str, float], needs: FenceNeeds, autopilot: str) -> list[str]:
    """One line per fence limit of vehicle ``name`` that would stop the plan (empty: none).

    ``values`` : the parameters of :data:`FENCE_PARAMS` as read from the vehicle.
    """
    hint = "or pass --set-fence"
    out = []
    if autopilot == "ardupilot":
        if not int(values["FENCE_ENABLE"]):
            return []
        types = int(values["FENCE_TYPE"])
        alt, radius = values["FENCE_ALT_MAX"], values["FENCE_RADIUS"]
        if types & FENCE_TYPE_ALT_MAX and alt < needs.alt_m + FENCE_MARGIN_M:
            out.append(f"{name}: FENCE_ALT_MAX = {alt:g} m but the plan climbs to {needs.alt_m:.0f} m above home "
                       f"(set it to at least {_needed(needs.alt_m):g}, {hint})")
        if types & FENCE_TYPE_CIRCLE and radius < needs.radius_m + FENCE_MARGIN_M:
            out.append(f"{name}: FENCE_RADIUS = {radius:g} m but the plan flies {needs.radius_m:.0f} m from home "
                       f"(set it to at least {_needed(needs.radius_m):g}, {hint})")
        return out
    ver, hor = values["GF_MAX_VER_DIST"], values["GF_MAX_HOR_DIST"]
    if ver > 0 and ver < needs.alt_m + FENCE_MARGIN_M:
        out.append(f"{name}: GF_MAX_VER_DIST = {ver:g} m but the plan climbs to {needs.alt_m:.0f} m above home "
                   f"(set it to at least {_needed(needs.alt_m):g}, {hint})")
    if hor > 0 and hor < needs.radius_m + FENCE_MARGIN_M:
        out.append(f"{name}: GF_MAX_HOR_DIST = {hor:g} m but the plan flies {needs.radius_m:.0f} m from home "
                   f"(set it to at least {_needed(needs.radius_m):g}, {hint})")
    return out


def fence_settings(values: dict[str, float], needs: FenceNeeds, autopilot: str) -> dict[str, float]:
    """The parameters ``--set-fence`` writes: each active limit that is too low, raised to
    what the plan needs plus the margin (enabled fences stay enabled, off ones off)."""
    out: dict[str, float] = {}
    if autopilot == "ardupilot":
        if not int(values["FENCE_ENABLE"]):
            return out
        types = int(values["FENCE_TYPE"])
        if types & FENCE_TYPE_ALT_MAX and values["FENCE_ALT_MAX"] < needs.alt_m + FENCE_MARGIN_M:
            out["FENCE_ALT_MAX"] = _needed(needs.alt_m)
        if types & FENCE_TYPE_CIRCLE and values["FENCE_RADIUS"] < needs.radius_m + FENCE_MARGIN_M:
            out["FENCE_RADIUS"] = _needed(needs.radius_m)
        return out
    if 0 < values["GF_MAX_VER_DIST"] < needs.alt_m + FENCE_MARGIN_M:
        out["GF_MAX_VER_DIST"] = _needed(needs.alt_m)
    if 0 < values["GF_MAX_HOR_DIST"] < needs.radius_m + FENCE_MARGIN_M:
        out["GF_MAX_HOR_DIST"] = _needed(needs.radius_m)
    return out


def yaw_rate_warning(name: str, values: dict[str, float], yaw_rate_deg_s: float, autopilot: str) -> str | None:
    """A warning when the vehicle turns slower than the plan's settle holds assume."""
    if autopilot == "ardupilot":
        raw, rate = values["ATC_SLEW_YAW"], values["ATC_SLEW_YAW"] / 100.0
        param, unit, need = "ATC_SLEW_YAW", "cdeg/s", yaw_rate_deg_s * 100.0
    else:
        raw = rate = values["MPC_YAWRAUTO_MAX"]
        param, unit, need = "MPC_YAWRAUTO_MAX", "deg/s", yaw_rate_deg_s
    if rate >= yaw_rate_deg_s - 1e-6:
        return None
    return (f"{name}: {param} = {raw:g} {unit} ({rate:g} deg/s) is slower than the {yaw_rate_deg_s:g} deg/s the "
            f"plan's photo holds assume: photos may be taken before a turn ends (set {param} to at least "
            f"{need:g}, or plan with vehicle.yaw_rate_deg_s: {rate:g})")


def fence_items(fence: dict) -> list[PlanItem]:
    """A plan's geofence (``{"polygons": [...], "circles": [...]}``, as :class:`Plan`
    keeps it) as MAV_MISSION_TYPE_FENCE items: polygon vertices (p1 = vertex count) and
    circles (p1 = radius), frame MAV_FRAME_GLOBAL."""
    items: list[PlanItem] = []

    def add(command: int, p1: float, lat: float, lon: float) -> None:
        items.append(PlanItem(seq=len(items), frame=FRAME_GLOBAL, command=command, param1=float(p1),
                              x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), mission_type=MISSION_TYPE_FENCE))

    for poly in fence.get("polygons", []):
        pts = poly["polygon"]
        cmd = FENCE_POLYGON_VERTEX_INCLUSION if poly.get("inclusion", True) else FENCE_POLYGON_VERTEX_EXCLUSION
        for lat, lon in pts:
            add(cmd, len(pts), lat, lon)
    for c in fence.get("circles", []):
        cmd = FENCE_CIRCLE_INCLUSION if c.get("inclusion", True) else FENCE_CIRCLE_EXCLUSION
        add(cmd, c["radius"], c["center"][0], c["center"][1])
    return items


async def read_limits(run: DroneRun, autopilot: str) -> dict[str, float]:
    """The :data:`FENCE_PARAMS` of ``run``'s vehicle (FlightError naming the one that fails)."""
    v = run.vehicle
    return {name: await v.get_param(name, kind) for name, kind in FENCE_PARAMS[autopilot].items()}


async def _check_one(run: DroneRun, autopilot: str, yaw_rate_deg_s: float, *, set_fence: bool,
                     event: Callable[[str, str], None]) -> list[str]:
    values = await read_limits(run, autopilot)
    needs = fence_needs(run.mission)
    problems = fence_problems(run.name, values, needs, autopilot)
    if problems and set_fence:
        kinds = FENCE_PARAMS[autopilot]
        for name, value in fence_settings(values, needs, autopilot).items():
            await run.vehicle.set_param(name, value, kinds[name])
            event("INFO", f"{run.name}: {name} {values[name]:g} -> {value:g} m (--set-fence)")
        values = await read_limits(run, autopilot)
        problems = fence_problems(run.name, values, needs, autopilot)
    warning = yaw_rate_warning(run.name, values, yaw_rate_deg_s, autopilot)
    if warning:
        event("WARNING", warning)
    fence = run.mission.sorties[0].plan.fence if run.mission.sorties else {}
    items = fence_items(fence or {})
    if items:
        try:
            await run.vehicle.upload_geofence(items)
            event("INFO", f"{run.name}: geofence uploaded ({len(items)} items)")
        except FlightError as e:
            event("WARNING", f"{run.name}: the vehicle did not take the plan's geofence ({e}); its own fence "
                             "limits still apply")
    return problems


async def check_vehicle_limits(runs: Sequence[DroneRun], autopilot: str, yaw_rate_deg_s: float, *,
                               set_fence: bool, force: bool, event: Callable[[str, str], None]) -> None:
    """Check (or, with ``set_fence``, raise) every vehicle's fence against its plan and upload
    the plan's geofence (module docstring).

    Raises
    ------
    CheckError
        A fence would stop the plan (one line per limit, drone and parameter) and not
        ``force``; or a vehicle's parameters cannot be read.
    """
    res = await asyncio.gather(*(_check_one(r, autopilot, yaw_rate_deg_s, set_fence=set_fence, event=event)
                                 for r in runs), return_exceptions=True)
    lines: list[str] = []
    for r, x in zip(runs, res):
        if isinstance(x, BaseException):
            if not isinstance(x, FlightError):
                raise x
            lines.append(f"{r.name}: cannot read its fence parameters ({x})")
        else:
            lines.extend(x)
    if not lines:
        return
    for line in lines:
        event("ERROR" if not force else "WARNING", line)
    if force:
        event("WARNING", "--force: flying although a vehicle's fence would stop the plan")
        return
    raise CheckError("the vehicles' fences would stop the plan:\n" + "\n".join(lines) + "\nnothing took off")


__all__ = [
    "FENCE_MARGIN_M",
    "FENCE_PARAMS",
    "FenceNeeds",
    "check_vehicle_limits",
    "fence_items",
    "fence_needs",
    "fence_problems",
    "fence_settings",
    "read_limits",
    "yaw_rate_warning",
]

"""The export's last word on clearance: the legs of the written ``.plan`` files, measured.

The router and the mission builder keep their own books on clearance (the planner's
distance field, ``routing.tight_legs``, ``missions.json`` ``checks.clearance``). The
decision to export is taken here instead, from what a vehicle would actually be given:

1. every ``.plan`` is parsed back (:func:`mission.formats.plan_file.loads_plan`) and its
   navigation items are turned into the straight legs the autopilot flies
   (:func:`plan_legs`), converted back into the planning frame
   (:func:`mission.paths.geodetic.geodetic_to_model`);
2. every leg is sampled every ``mission.clearance_step_m`` and measured against the
   structure with :class:`mission.paths.checks.SurfaceIndex` (exact distance to the
   triangles and to a point cloud's raw points; a sample inside the closed voxel
   occupancy, or a leg crossing a face, counts as distance 0), by
   :func:`mission.paths.checks.check_clearance`;
3. each leg closer than ``mission.safety_margin_m`` is a violation, labelled with its
   file, drone, sortie, leg, distance and phase.

How the navigation items are flown (the firmware behaviour each one relies on):

* home (``plannedHomePosition``) is where the drone stands: the launch point;
* ``NAV_TAKEOFF``: a vertical climb above the current position to the item's altitude.
  ArduCopter ignores the item's latitude and longitude
  (``ArduCopter/mode_auto.cpp``, ``ModeAuto::takeoff_start``: "set horizontal target"
  to ``current_loc``; ArduPilot master, commit 0013253); PX4 climbs at the current
  position and then flies to the item's position (``src/modules/navigator/mission.cpp``,
  ``Mission::set_mission_items``, ``WORK_ITEM_TYPE_TAKEOFF``), so for a PX4 plan the
  horizontal move is a leg of its own;
* ``NAV_WAYPOINT`` / ``NAV_LOITER_*``: a straight leg to the item; a zero latitude and
  longitude means the current position and a zero altitude the current altitude
  (ArduCopter ``ModeAuto::loc_from_cmd``);
* ``NAV_LAND`` with a position: first to that position at the current altitude, then
  straight down (ArduCopter ``ModeAuto::do_land``, ``State::FlyToLocation``; PX4
  ``WORK_ITEM_TYPE_MOVE_TO_LAND``); without a position, straight down;
* altitudes in frames 3 and 6 are relative to home, in frame 0 above mean sea level.

Phases are read from the file too: legs before the first photo waypoint (a
``NAV_WAYPOINT`` followed, before the next navigation item, by ``IMAGE_START_CAPTURE`` or
``DO_DIGICAM_CONTROL``) are the approach, legs after the last one the return, the others
the inspection. On the take-off and landing legs only what is higher than
``mission.min_alt_m`` above home counts (a model with a ground plate is not a violation
of every landing), as in the mission's own check.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.errors import CheckError
from mission.formats.plan_file import loads_plan
from mission.formats.plan_items import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    Plan,
)
from mission.paths.checks import SurfaceIndex, check_clearance
from mission.paths.geodetic import GeoOrigin, geodetic_to_model

#: Navigation items flown as a straight leg to their position.
FLY_TO = frozenset({
    mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TURNS,
    mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_LOITER_TO_ALT, mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT,
})
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
PHOTO = frozenset({mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_DO_DIGICAM_CONTROL})
#: MAV_AUTOPILOT of a PX4 plan (``firmwareType``).
FIRMWARE_PX4 = mavlink.MAV_AUTOPILOT_PX4
_NAME = re.compile(r"uav(\d+)(?:_s(\d+))?\.plan$")


class ClearanceRefused(CheckError):
    """The written plan has legs closer than ``mission.safety_margin_m`` to the structure.

    ``lines`` : one line per offending leg (file, drone, sortie, leg, distance, phase);
    ``verdict`` : the :func:`check_plan_files` report.
    """

    def __init__(self, lines: list[str], verdict: dict, *, margin_m: float):
        self.lines = list(lines)
        self.verdict = verdict
        super().__init__(
            f"clearance: {len(lines)} leg(s) of the exported plans pass closer than mission.safety_margin_m = "
            f"{margin_m:g} m to the structure; nothing was written (--allow-clearance-violations writes them anyway)"
        )


@dataclass(frozen=True)
class PlanLegs:
    """The straight legs one ``.plan`` file makes its vehicle fly (see the module docstring).

    name : the file name; drone, sortie : from the name ``uavN[_sK].plan`` (1-based).
    points_m : (m, 3) float, planning frame; vertex 0 is home (the launch point).
    kinds : (m,) str: 'launch', 'takeoff' (end of the vertical climb), 'after-takeoff'
        (PX4: the take-off item's position), 'waypoint', 'photo' (a waypoint with a
        photo), 'to-land' (above the landing point), 'land' (end of the descent).
    item : (m,) int, index in the file's mission items of the navigation item each
        vertex belongs to (-1 for home).
    nav : (m,) int, 1-based number of that navigation item among the file's
        navigation items (0 for home): leg j (vertex j -> j + 1) is reported as "leg
        ``nav[j + 1]``", the leg that ends at that item.
    """

    name: str
    drone: int
    sortie: int
    points_m: np.ndarray
    kinds: tuple[str, ...]
    item: np.ndarray
    nav: np.ndarray

    def phases(self) -> list[str]:
        """Phase of each leg: 'approach', 'inspection' or 'return' (see the module docstring)."""
        photos = [i for i, k in enumerate(self.kinds) if k == "photo"]
        out = []
        for j in range(len(self.kinds) - 1):
            if not photos or j < photos[0]:
                out.append("approach")
            elif j >= photos[-1]:
                out.append("return")
            else:
                out.append("inspection")
        return out


def _names(name: str, default_drone: int) -> tuple[int, int]:
    m = _NAME.search(name)
    if not m:
        return default_drone, 1
    return int(m.group(1)), int(m.group(2) or 1)


def plan_legs(plan: Plan, origin: GeoOrigin, *, name: str = "<plan>", default_drone: int = 1) -> PlanLegs:
    """The legs the vehicle of ``plan`` flies, in the planning frame of ``origin``.

    Raises :class:`mission.errors.CheckError` for a plan without home or with a frame
    whose altitude cannot be placed (terrain frames).
    """
    if plan.home is None or any(not math.isfinite(v) for v in plan.home):
        raise CheckError(f"{name}: no plannedHomePosition: the legs cannot be placed")
    h_lat, h_lon, h_alt = (float(v) for v in plan.home)
    px4 = plan.firmware_type == FIRMWARE_PX4
    geo: list[tuple[float, float, float]] = [(h_lat, h_lon, h_alt)]
    kinds, item, nav = ["launch"], [-1], [0]
    items = list(plan.items)
    n_nav = 0
    for k, it in enumerate(items):
        cmd = it.command
        if cmd not in FLY_TO and cmd not in (NAV_TAKEOFF, NAV_LAND):
            continue
        n_nav += 1
        cur = geo[-1]
        if it.frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt = h_alt + float(it.z)
        elif it.frame == FRAME_GLOBAL:
            alt = float(it.z)
        else:
            raise CheckError(f"{name}: item {k} (command {cmd}) is in frame {it.frame}: its altitude cannot be placed")
        lat, lon = it.x * 1e-7, it.y * 1e-7
        has_pos = it.x != 0 or it.y != 0
        if not has_pos:
            lat, lon = cur[0], cur[1]
        if cmd == NAV_TAKEOFF:
            geo.append((cur[0], cur[1], alt))
            kinds.append("takeoff")
            item.append(k)
            nav.append(n_nav)
            if px4 and has_pos and (lat, lon) != (cur[0], cur[1]):
                geo.append((lat, lon, alt))
                kinds.append("after-takeoff")
                item.append(k)
                nav.append(n_nav)
            continue
        if cmd == NAV_LAND:
            if has_pos:
                geo.append((lat, lon, cur[2]))
                kinds.append("to-land")
                item.append(k)
                nav.append(n_nav)
            ground = alt if it.z != 0 or it.frame == FRAME_GLOBAL else h_alt
            geo.append((lat, lon, ground))
            kinds.append("land")
            item.append(k)
            nav.append(n_nav)
            continue
        if it.z == 0 and it.frame != FRAME_GLOBAL:  # ArduCopter: zero altitude keeps the current one
            alt = cur[2]
        photo = False
        for nxt in items[k + 1:]:
            if nxt.command in FLY_TO or nxt.command in (NAV_TAKEOFF, NAV_LAND):
                break
            photo |= nxt.command in PHOTO
        geo.append((lat, lon, alt))
        kinds.append("photo" if photo else "waypoint")
        item.append(k)
        nav.append(n_nav)
    g = np.asarray(geo, dtype=np.float64)
    pts = geodetic_to_model(g[:, 0], g[:, 1], g[:, 2], origin)
    drone, sortie = _names(name, default_drone)
    return PlanLegs(name=name, drone=drone, sortie=sortie, points_m=np.asarray(pts, dtype=np.float64).reshape(-1, 3),
                    kinds=tuple(kinds), item=np.asarray(item, dtype=np.int64), nav=np.asarray(nav, dtype=np.int64))


def measure_legs(legs: PlanLegs, surface: SurfaceIndex, *, margin_m: float, step_m: float,
                 min_alt_m: float) -> dict:
    """Clearance of every leg of one file (:func:`mission.paths.checks.check_clearance`,
    home as the ground of the take-off and landing legs). Returns its report with each
    violation relabelled: file, drone, sortie, leg (``nav`` number of the item it ends
    at), item index and command, phase."""
    p = legs.points_m[None, :, :]
    kinds = tuple("takeoff" if k == "takeoff" else "land" if k == "land" else k for k in legs.kinds)
    rep = check_clearance(p, kinds, surface, margin_m=margin_m, step_m=step_m,
                          ground_z_m=np.array([legs.points_m[0, 2]]), min_alt_m=min_alt_m,
                          drone_ids=np.array([legs.drone]), sortie=legs.sortie)
    phases = legs.phases()
    out = []
    for v in rep["violations"]:
        j = int(v["leg"])
        out.append({
            "file": legs.name, "drone": legs.drone, "sortie": legs.sortie, "leg": int(legs.nav[j + 1]),
            "item": int(legs.item[j + 1]), "to": legs.kinds[j + 1], "phase": phases[j],
            "min_distance_m": v["min_distance_m"], "at": v["at"], "cuts_structure": v["cuts_structure"],
            "from_m": [round(float(x), 3) for x in legs.points_m[j]],
            "to_m": [round(float(x), 3) for x in legs.points_m[j + 1]],
        })
    rep["violations"] = out
    return rep


def check_plan_files(files: dict[str, Any], surface: SurfaceIndex, *, origin: GeoOrigin, margin_m: float,
                     step_m: float, min_alt_m: float) -> dict:
    """The independent clearance check of every ``*.plan`` among ``files`` (name -> text).

    Returns a JSON-able report: ``method``, ``margin_m``, ``files``, ``legs_checked``,
    ``min_clearance_m``, ``per_file_min_m``, ``violations`` (one per leg closer than the
    margin: file, drone, sortie, leg, item, phase, distance, where), ``pass``.
    """
    names = sorted(n for n in files if n.endswith(".plan"))
    viol: list[dict] = []
    per: dict[str, float | None] = {}
    legs_checked = 0
    for k, name in enumerate(names):
        text = files[name]
        plan = loads_plan(text.decode() if isinstance(text, bytes) else text, source=name)
        legs = plan_legs(plan, origin, name=name, default_drone=k + 1)
        rep = measure_legs(legs, surface, margin_m=margin_m, step_m=step_m, min_alt_m=min_alt_m)
        viol.extend(rep["violations"])
        per[name] = rep["min_clearance_m"]
        legs_checked += rep["legs_checked"]
    mins = [v for v in per.values() if v is not None]
    viol.sort(key=lambda v: (v["drone"], v["sortie"], v["leg"]))
    return {
        "method": "legs of the written .plan files, back in the planning frame, against the structure "
                  "(mission.formats.plan_clearance)",
        "margin_m": float(margin_m),
        "files": len(names),
        "legs_checked": int(legs_checked),
        "min_clearance_m": min(mins) if mins else None,
        "per_file_min_m": per,
        "violations": viol,
        "pass": not viol,
    }


def violation_lines(verdict: dict) -> list[str]:
    """One line per offending leg of :func:`check_plan_files`'s report."""
    lines = []
    for v in verdict["violations"]:
        what = " (through the structure)" if v["cuts_structure"] else ""
        lines.append(
            f"{v['file']}: drone {v['drone']}, sortie {v['sortie']}, leg {v['leg']} (to item {v['item']}, "
            f"{v['to']}): {v['min_distance_m']:.2f} m from the structure{what}, phase {v['phase']}"
        )
    return lines


__all__ = ["ClearanceRefused", "PlanLegs", "check_plan_files", "measure_legs", "plan_legs", "violation_lines"]

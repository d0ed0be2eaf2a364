"""What ``fly-mission`` checks before it connects to any vehicle: the plan set is the one
``plan-mission`` sealed, and every item it would upload is within the plan's own limits.

1. **The set** (:func:`read_plan_set`, :func:`manifest_check`): OUT is read once into
   memory (missions.json, every file its manifest lists, every unlisted ``.plan`` /
   ``.waypoints``) and checked against the manifest
   (:func:`mission.formats.manifest.manifest_problems`): an edited, missing, stale or
   foreign file is refused, named. The mission is then loaded from those same bytes.
   ``accept_edited`` (``--accept-edited``) flies the ``.plan`` files as they are instead,
   without fleet sync, and says so.
2. **The items** (:func:`item_problems`), edited or not, for every sortie of every drone,
   as uploaded: at least one waypoint; every position a valid latitude / longitude in a
   frame whose altitude can be checked (global AMSL, or relative to home), its altitude
   above home in [-0.5 m, ``max_alt_m`` + 0.5 m] and inside the plan's geofence
   (the ``.plan``'s own inclusion polygons, or missions.json's); every DO_CHANGE_SPEED
   within (0, ``max_speed_m_s``] of the vehicle envelope; and with ``model.ply`` in the
   set, every waypoint outside the structure and every leg between them no closer to it
   than the plan's own least clearance (missions.json ``checks.clearance``: the smaller
   of ``margin_m`` and the ``min_clearance_m`` it measured, less
   :data:`CLEARANCE_TOL_M` for the surface sampling here).

The limits are the plan's own: missions.json ``checks.altitude.max_alt_m`` (the
scenario's ``mission.max_alt_m``), the geofence, ``checks.clearance`` and ``vehicle``;
without missions.json (``--accept-edited`` on bare ``.plan`` files) the defaults of
:class:`mission.config.params.MissionParams` and of the vehicle profile.
Problems are refused as :class:`mission.errors.PlanRejected` (``fly-mission`` exits 2).
"""

from __future__ import annotations

import io
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.config.origin import GeoOrigin
from mission.config.params import MissionParams
from mission.errors import PlanFileError, PlanRejected
from mission.flight.fleet_mission import FleetMission, Sortie, load_fleet_mission
from mission.formats.manifest import (
    MANIFEST_KEY,
    MISSIONS_JSON,
    is_flyable,
    manifest_problems,
    set_files,
)
from mission.formats.plan_items import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
)
from mission.paths.geodetic import geodetic_to_model

log = logging.getLogger(__name__)

#: Altitude tolerance (m) of the altitude limits (the .plan rounds to centimetres).
ALT_TOL_M = 0.5
#: What the clearance measured here may differ from the planner's (surface samples).
CLEARANCE_TOL_M = 0.75
#: Spacing of the samples along the legs for the clearance check.
LEG_STEP_M = 0.5
#: Commands whose x, y, z are a position.
POSITION_COMMANDS = frozenset({
    mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_LOITER_TURNS,
    mavlink.MAV_CMD_NAV_SPLINE_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TO_ALT,
})
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT


@dataclass(frozen=True)
class PlanSet:
    """OUT read into memory: ``contents`` name -> bytes (missions.json, every listed file,
    every unlisted flyable file), ``names`` every file in OUT, ``doc`` missions.json parsed
    (None without one)."""

    out_dir: Path
    contents: dict[str, bytes]
    names: tuple[str, ...]
    doc: dict | None


def read_plan_set(out_dir: Path) -> PlanSet:
    """Read OUT once (see the module docstring). Raises :class:`PlanFileError`."""
    out = Path(out_dir)
    if not out.is_dir():
        raise PlanFileError(f"{out}: no such folder (the OUT folder of plan-mission)")
    names = tuple(set_files(out))
    contents: dict[str, bytes] = {}
    doc = None
    mj = out / MISSIONS_JSON
    try:
        if mj.is_file():
            contents[MISSIONS_JSON] = mj.read_bytes()
            doc = json.loads(contents[MISSIONS_JSON].decode("utf-8"))
            if not isinstance(doc, dict):
                raise PlanFileError(f"{mj}: not a readable missions.json: not a JSON object")
        listed = doc.get(MANIFEST_KEY, {}).get("files", {}) if isinstance(doc, dict) and \
            isinstance(doc.get(MANIFEST_KEY), Mapping) else {}
        for name in names:
            if name in listed or is_flyable(name):
                contents[name] = (out / name).read_bytes()
    except (ValueError, UnicodeDecodeError) as e:
        raise PlanFileError(f"{mj}: not a readable missions.json: {e}") from e
    except OSError as e:
        raise PlanFileError(f"{out}: cannot read the plan set: {e}") from e
    return PlanSet(out, contents, names, doc)


def manifest_check(ps: PlanSet) -> list[str]:
    """The manifest's problems, each starting with the file's path ([] when none)."""
    if ps.doc is None:
        return [f"{ps.out_dir}: no missions.json: not a plan set of plan-mission"]
    return [f"{ps.out_dir / p.split(':', 1)[0]}:{p.split(':', 1)[1]}"
            for p in manifest_problems(ps.doc, ps.contents, ps.names)]


# ---------------------------------------------------------------------------------
# Limits
# ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlanLimits:
    """The plan's own limits (see the module docstring).

    fence_latlon : ((lat_deg, lon_deg), ...) inclusion polygons of missions.json, used for
    a .plan without its own. clearance_m : None: no clearance check.
    """

    max_alt_m: float
    max_speed_m_s: float
    fence_latlon: tuple[tuple[tuple[float, float], ...], ...] = ()
    clearance_m: float | None = None
    origin: GeoOrigin | None = None
    structure: Any = field(default=None, compare=False, repr=False)


def _num(x: Any, default: float) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


def plan_limits(ps: PlanSet, mission: FleetMission) -> PlanLimits:
    """The limits of a plan set (missions.json, else the defaults)."""
    doc = ps.doc if isinstance(ps.doc, dict) else {}
    checks = doc.get("checks") if isinstance(doc.get("checks"), dict) else {}
    alt = checks.get("altitude") if isinstance(checks.get("altitude"), dict) else {}
    max_alt = _num(alt.get("max_alt_m"), MissionParams().max_alt_m)
    fence = checks.get("geofence") if isinstance(checks.get("geofence"), dict) else {}
    poly = fence.get("polygon_latlon")
    fence_latlon: tuple = ()
    if isinstance(poly, list) and len(poly) >= 3:
        try:
            fence_latlon = (tuple((float(a), float(b)) for a, b in poly),)
        except (TypeError, ValueError):
            fence_latlon = ()
    clearance = None
    origin = None
    structure = None
    clr = checks.get("clearance") if isinstance(checks.get("clearance"), dict) else {}
    if "model.ply" in ps.contents and clr:
        margin = _num(clr.get("margin_m"), MissionParams().safety_margin_m)
        least = _num(clr.get("min_clearance_m"), margin)
        clearance = max(0.0, min(margin, least) - CLEARANCE_TOL_M)
        o = doc.get("origin", {})
        try:
            origin = GeoOrigin(lat_deg=float(o["lat_deg"]), lon_deg=float(o["lon_deg"]),
                               alt_amsl_m=float(o["alt_amsl_m"]), heading_deg=float(o.get("heading_deg", 0.0)))
            structure = _structure(ps.contents["model.ply"])
        except Exception as e:  # noqa: BLE001 - an unreadable model: no clearance check, said
            log.warning("%s: no clearance check (%s: %s)", ps.out_dir / "model.ply", type(e).__name__, e)
            clearance = None
    return PlanLimits(max_alt_m=max_alt, max_speed_m_s=float(mission.vehicle.max_speed_m_s),
                      fence_latlon=fence_latlon, clearance_m=clearance, origin=origin, structure=structure)


@dataclass(frozen=True)
class _Structure:
    """Dense surface samples of model.ply (a KD-tree) and the mesh (inside test)."""

    tree: Any
    mesh: Any
    spacing_m: float


def _structure(ply: bytes) -> _Structure:
    import trimesh
    from scipy.spatial import cKDTree

    mesh = trimesh.load(io.BytesIO(ply), file_type="ply", process=False)
    area = float(mesh.area)
    n = int(np.clip(area / 0.25, 20_000, 400_000))  # about one sample per 0.5 m x 0.5 m
    rng = np.random.default_rng(0)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=rng)
    samples = np.vstack([pts, mesh.vertices])
    return _Structure(cKDTree(samples), mesh, math.sqrt(area / n))


# ---------------------------------------------------------------------------------
# Items
# ---------------------------------------------------------------------------------
def _inside(lat: float, lon: float, poly: tuple[tuple[float, float], ...]) -> bool:
    """Point in polygon (even-odd) in a local flat frame around the point."""
    k = math.cos(math.radians(lat))
    xs = [(b - lon) * k for _, b in poly]
    ys = [a - lat for a, _ in poly]
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        if (ys[i] > 0) != (ys[j] > 0):
            x = xs[i] + (0 - ys[i]) * (xs[j] - xs[i]) / (ys[j] - ys[i])
            if x > 0:
                inside = not inside
        j = i
    return inside


def _plan_fences(sortie: Sortie) -> tuple[tuple[tuple[float, float], ...], ...]:
    fences = []
    for poly in (sortie.plan.fence or {}).get("polygons", []) or []:
        if isinstance(poly, dict) and poly.get("inclusion", True):
            try:
                pts = tuple((float(a), float(b)) for a, b in poly.get("polygon", []))
            except (TypeError, ValueError):
                continue
            if len(pts) >= 3:
                fences.append(pts)
    return tuple(fences)


def sortie_problems(name: str, sortie: Sortie, launch: tuple[float, float, float], limits: PlanLimits, *,
                    ardupilot: bool) -> list[str]:
    """The problems of one sortie's upload items (``name``: its file, for the messages)."""
    items = list(sortie.items)
    if ardupilot and items and items[0].seq == 0 and items[0].frame == FRAME_GLOBAL:
        items = items[1:]  # home: the vehicle replaces it with its own
    out: list[str] = []
    if not any(it.command == NAV_WAYPOINT for it in items):
        return [f"{name}: no waypoints ({len(items)} mission items): nothing to fly"]
    fences = _plan_fences(sortie) or limits.fence_latlon
    home_alt = float(launch[2])
    positions = []
    for k, it in enumerate(items, start=1):
        where = f"{name}: item {k} (command {it.command})"
        if it.command == DO_CHANGE_SPEED:
            speed = float(it.param2)
            if speed != -1 and not (0 < speed <= limits.max_speed_m_s + 1e-6):
                out.append(f"{where}: speed {speed:g} m/s outside (0, {limits.max_speed_m_s:g}] "
                           "(vehicle.max_speed_m_s of the plan)")
            continue
        if it.command not in POSITION_COMMANDS:
            continue
        has_xy = it.x != 0 or it.y != 0
        if it.frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            rel = float(it.z)
        elif it.frame == FRAME_GLOBAL:
            rel = float(it.z) - home_alt
        else:
            out.append(f"{where}: frame {it.frame}: its altitude cannot be checked (only global or "
                       "relative to home)")
            continue
        if not math.isfinite(rel) or not (-ALT_TOL_M <= rel <= limits.max_alt_m + ALT_TOL_M):
            out.append(f"{where}: altitude {rel:g} m above home outside [0, {limits.max_alt_m:g}] "
                       "(mission.max_alt_m of the plan)")
            continue
        if not has_xy:
            continue
        lat, lon = it.x / 1e7, it.y / 1e7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            out.append(f"{where}: position {lat:g}, {lon:g} is not a latitude / longitude")
            continue
        if fences and not any(_inside(lat, lon, f) for f in fences):
            out.append(f"{where}: position {lat:.7f}, {lon:.7f} outside the plan's geofence")
            continue
        positions.append((k, lat, lon, home_alt + rel))
    if limits.clearance_m is not None and limits.structure is not None and limits.origin is not None and positions:
        out += _clearance_problems(name, positions, launch, limits)
    return out


def _clearance_problems(name: str, positions: list, launch: tuple[float, float, float],
                        limits: PlanLimits) -> list[str]:
    s = limits.structure
    lat = np.array([launch[0]] + [p[1] for p in positions])
    lon = np.array([launch[1]] + [p[2] for p in positions])
    alt = np.array([launch[2]] + [p[3] for p in positions])
    pts = np.asarray(geodetic_to_model(lat, lon, alt, limits.origin), dtype=float).reshape(-1, 3)
    out = []
    if s.mesh.is_watertight:
        inside = s.mesh.contains(pts[1:])
        for (k, *_), bad in zip(positions, inside):
            if bad:
                out.append(f"{name}: item {k}: waypoint inside the structure (model.ply)")
        if out:
            return out
    a, b = pts[:-1], pts[1:]
    lengths = np.linalg.norm(b - a, axis=1)
    n = np.maximum(np.ceil(lengths / LEG_STEP_M).astype(np.int64), 1) + 1
    leg = np.repeat(np.arange(len(a)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n)
    samples = a[leg] + (b - a)[leg] * t[:, None]
    # only whether a sample is nearer than the limit matters: farther ones stop early (inf)
    dist, _ = s.tree.query(samples, distance_upper_bound=limits.clearance_m + s.spacing_m + 1.0)
    worst = np.full(len(a), np.inf)
    np.minimum.at(worst, leg, dist - 0.5 * s.spacing_m)
    for j in np.flatnonzero(worst < limits.clearance_m):
        k = positions[j][0]
        out.append(f"{name}: the leg to item {k} passes {max(worst[j], 0.0):.1f} m from the structure "
                   f"(the plan keeps at least {limits.clearance_m + CLEARANCE_TOL_M:.1f} m)")
    return out


def item_problems(mission: FleetMission, limits: PlanLimits) -> list[str]:
    """Every problem of every sortie of every drone ([] when all is within limits)."""
    out = []
    for d in mission.drones:
        if not d.sorties:
            out.append(f"uav{d.drone_id}: no sortie")
        for s in d.sorties:
            out += sortie_problems(str(s.plan_path), s, d.launch, limits, ardupilot=mission.autopilot == "ardupilot")
    return out


def _refuse(problems: list[str], hint: str) -> PlanRejected:
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return PlanRejected(f"{problems[0]}{more}; {hint}")


def guarded_mission(out_dir: Path, *, accept_edited: bool = False) -> tuple[FleetMission, list[str]]:
    """The mission of OUT if it may fly, and the notes to tell the user.

    Raises :class:`PlanRejected` (a set that does not match its manifest, items outside
    the plan's limits) or :class:`PlanFileError` (unreadable files), naming the file.
    """
    ps = read_plan_set(Path(out_dir))
    notes = []
    problems = manifest_check(ps)
    if problems and not accept_edited:
        raise _refuse(problems, "plan it again, or fly the .plan files as they are with --accept-edited")
    if accept_edited:
        mission = load_fleet_mission(ps.out_dir, contents=ps.contents, plans_only=True)
        notes.append("--accept-edited: flying the .plan files as they are, without fleet sync"
                     + (f" ({len(problems)} file(s) differ from the plan set: {problems[0]})" if problems else ""))
    else:
        mission = load_fleet_mission(ps.out_dir, contents=ps.contents)
    limits = plan_limits(ps, mission)
    problems = item_problems(mission, limits)
    if problems:
        raise _refuse(problems, "nothing was sent to any vehicle")
    if limits.clearance_m is None:
        log.info("%s: no clearance check against the structure (no model.ply or no clearance figures)", out_dir)
    return mission, notes


__all__ = ["PlanLimits", "PlanSet", "guarded_mission", "item_problems", "manifest_check", "plan_limits",
           "read_plan_set", "sortie_problems"]

"""What ``plan-mission`` exported into OUT, ready to fly: :func:`load_fleet_mission`.

OUT's ``missions.json`` names every drone's sorties and their ``.plan`` files; each
``.plan`` is read with :func:`mission.formats.plan_file.read_plan` and numbered for the
autopilot with :func:`mission.formats.plan_file.items_for_upload` (ArduPilot: home at
seq 0), exactly what QGroundControl would upload. Without ``missions.json`` every
``uavN.plan`` in OUT is flown as drone N's only sortie.

Every file is read once, from a snapshot of OUT (``contents``: name -> bytes, taken by
:mod:`mission.flight.plan_guard` when it verified the manifest), so what is flown is
exactly what was verified even if OUT is replaced meanwhile. ``plans_only`` (fly-mission
``--accept-edited``) reads every ``uavN.plan`` / ``uavN_sK.plan`` as drone N's sortie K
and their waypoints from their items, not missions.json's (``synchronised`` False).

The vehicle envelope (:class:`mission.config.vehicle_profile.VehicleProfile`) comes from
missions.json's ``"vehicle"`` object (``dataclasses.asdict`` of the profile the plan was
made with); outputs written before it existed get the profile's defaults for the
autopilot they name, and a log line says so.
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.config.vehicle_profile import VehicleProfile
from mission.errors import FieldError, PlanFileError
from mission.formats.plan_file import items_for_upload, loads_plan
from mission.formats.plan_items import FRAME_GLOBAL, Plan, PlanItem

log = logging.getLogger(__name__)

MAV_CMD_NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT


@dataclass(frozen=True)
class Waypoint:
    """A planned waypoint as missions.json lists it (the fields Colony flies by);
    ``plan_seq`` here is the uploaded MAVLink seq (ArduPilot: the file's index + 1).
    ``speed_m_s`` is the leg's into it, ``arrive_s`` / ``depart_s`` the planned clock
    (:mod:`mission.paths.timeline`; NaN in files written before it), ``hold_safe``
    whether the fleet may make the drone wait there (:mod:`mission.paths.separation`)."""

    lat_deg: float
    lon_deg: float
    rel_alt_m: float
    plan_seq: int
    photo: bool = False
    gimbal_pitch_deg: float = math.nan
    gimbal_yaw_deg: float = math.nan
    heading_deg: float = math.nan
    speed_m_s: float = math.nan
    hold_s: float = 0.0
    arrive_s: float = math.nan
    depart_s: float = math.nan
    hold_safe: bool = False
    kind: str = ""


@dataclass(frozen=True)
class Sortie:
    """One sortie of one drone: its plan, the items to upload, the planned waypoints."""

    index: int
    plan_path: Path
    plan: Plan
    waypoints: tuple[Waypoint, ...]
    items: tuple[PlanItem, ...] = ()


@dataclass(frozen=True)
class DroneMission:
    """One drone's sorties; ``launch`` is its planned launch point (lat_deg, lon_deg,
    alt_amsl_m)."""

    drone_id: int
    launch: tuple[float, float, float]
    sorties: tuple[Sortie, ...]


@dataclass(frozen=True)
class FleetMission:
    """What ``plan-mission`` exported into OUT, ready to fly.

    origin : (lat_deg, lon_deg, alt_amsl_m, heading_deg) of the planning frame.
    drones : in drone-id order.
    attachments : the files a flight log carries (missions.json, the .plan files,
        scenario.yaml and report.json when present).
    vehicle : the envelope the plan was made for (the simulator flies it).
    tolerated_skew_s : the largest skew of the planned clock at which the plan keeps its
        separation (missions.json ``checks.separation.tolerated_skew_s``; None: unknown).
    synchronised : the waypoints come from missions.json and the fleet keeps the drones
        in step by them; False: the ``.plan`` files are flown as they are (each drone's
        waypoints read from its items), without holding for a drone that falls behind.
    """

    out_dir: Path
    autopilot: str
    origin: tuple[float, float, float, float]
    drones: tuple[DroneMission, ...]
    attachments: tuple[Path, ...]
    vehicle: VehicleProfile = field(default_factory=VehicleProfile)
    tolerated_skew_s: float | None = None
    synchronised: bool = True


def _waypoints_from_items(items: Sequence[PlanItem]) -> tuple[Waypoint, ...]:
    """The NAV_WAYPOINT items with a relative-altitude position, as waypoints."""
    wps = []
    for it in items:
        if it.command == MAV_CMD_NAV_WAYPOINT and it.frame != FRAME_GLOBAL:
            wps.append(Waypoint(it.x / 1e7, it.y / 1e7, float(it.z), it.seq))
    return tuple(wps)


def _waypoint(w: dict[str, Any], seq_offset: int) -> Waypoint:
    return Waypoint(
        float(w["lat_deg"]), float(w["lon_deg"]), float(w["rel_alt_m"]),
        int(w["plan_seq"]) + seq_offset if "plan_seq" in w else -1,
        bool(w.get("photo", False)), float(w.get("gimbal_pitch_deg", math.nan)),
        float(w.get("gimbal_yaw_deg", math.nan)), float(w.get("heading_deg", math.nan)),
        float(w.get("speed_m_s", math.nan)), float(w.get("hold_s", 0.0)), float(w.get("arrive_s", math.nan)),
        float(w.get("depart_s", math.nan)), bool(w.get("hold_safe", False)), str(w.get("kind", "")),
    )


def vehicle_from_missions(doc: dict[str, Any], path: Path, autopilot: str) -> VehicleProfile:
    """The vehicle profile of a missions.json document (``"vehicle"``), or the defaults
    for ``autopilot`` when the document predates it. Raises :class:`PlanFileError`
    naming the file and the field."""
    raw = doc.get("vehicle")
    if raw is None:
        log.info("%s: no vehicle profile (written before missions.json had one); "
                 "using the default %s profile", path, autopilot)
        return VehicleProfile(autopilot=autopilot)
    if not isinstance(raw, dict):
        raise PlanFileError(f"{path}: vehicle: must be an object, got {type(raw).__name__}")
    try:
        profile = VehicleProfile(**raw)
    except FieldError as e:
        raise PlanFileError(f"{path}: vehicle.{e}") from e
    except TypeError as e:  # an unknown field
        raise PlanFileError(f"{path}: vehicle: {e}") from e
    if profile.autopilot != autopilot:
        raise PlanFileError(f"{path}: vehicle.autopilot {profile.autopilot!r} differs from "
                            f"autopilot {autopilot!r}")
    return profile


#: ``uavN.plan`` (sortie 1) or ``uavN_sK.plan`` (sortie K) of drone N.
PLAN_NAME = re.compile(r"uav(\d+)(?:_s(\d+))?\.plan")

#: ``read(path) -> text``: how the loader reads a file of OUT.
Reader = Callable[[Path], str]


def snapshot_reader(out_dir: Path, contents: Mapping[str, bytes] | None) -> Reader:
    """A reader of OUT's files from ``contents`` (name -> bytes) where it has them, from
    the disk otherwise. Raises :class:`PlanFileError` naming the file."""
    def read(path: Path) -> str:
        name = path.relative_to(out_dir).as_posix() if path.is_relative_to(out_dir) else path.name
        try:
            data = contents[name] if contents is not None and contents.get(name) is not None else path.read_bytes()
            return data.decode("utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise PlanFileError(f"{path}: cannot read it: {e}") from e

    return read


def _read_plan(path: Path, read: Reader):
    return loads_plan(read(path), source=str(path))


def _load_missions_json(out_dir: Path, mj: Path, read: Reader) -> FleetMission:
    attachments: list[Path] = [mj]
    drones: list[DroneMission] = []
    try:
        doc = json.loads(read(mj))
        o = doc.get("origin", {})
        origin = (float(o["lat_deg"]), float(o["lon_deg"]), float(o["alt_amsl_m"]),
                  float(o.get("heading_deg", 0.0)))
        autopilot = str(doc.get("autopilot", "ardupilot"))
        vehicle = vehicle_from_missions(doc, mj, autopilot)
        # missions.json's plan_seq indexes the .plan items (home excluded); ArduPilot
        # numbers the uploaded items from home at seq 0
        seq_offset = 1 if autopilot == "ardupilot" else 0
        for d in doc["drones"]:
            la = d["launch"]
            sorties = []
            for s in d["sorties"]:
                p = out_dir / s["plan_file"]
                plan = _read_plan(p, read)
                items = tuple(items_for_upload(plan, autopilot))
                wps = tuple(_waypoint(w, seq_offset) for w in s.get("waypoints", [])) \
                    or _waypoints_from_items(items)
                sorties.append(Sortie(int(s.get("index", len(sorties) + 1)), p, plan, wps, items))
                attachments.append(p)
            launch = (float(la["lat_deg"]), float(la["lon_deg"]), float(la["alt_amsl_m"]))
            drones.append(DroneMission(int(d["id"]), launch, tuple(sorties)))
    except PlanFileError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise PlanFileError(f"{mj}: not a readable missions.json: {type(e).__name__}: {e}") from e
    if not drones:
        raise PlanFileError(f"{mj}: no drones")
    checks = doc.get("checks")
    sep = checks.get("separation") if isinstance(checks, dict) else None
    skew = sep.get("tolerated_skew_s") if isinstance(sep, dict) else None
    return FleetMission(out_dir, autopilot, origin, tuple(drones), tuple(attachments), vehicle,
                        float(skew) if isinstance(skew, (int, float)) else None)


def plan_files(out_dir: Path) -> dict[int, dict[int, Path]]:
    """OUT's ``uavN.plan`` / ``uavN_sK.plan`` files: drone id -> sortie -> path."""
    found: dict[int, dict[int, Path]] = {}
    for p in sorted(out_dir.glob("uav*.plan")):
        m = PLAN_NAME.fullmatch(p.name)
        if m:
            found.setdefault(int(m.group(1)), {})[int(m.group(2) or 1)] = p
    return found


def _load_plan_files(out_dir: Path, read: Reader, *, vehicle: VehicleProfile | None = None) -> FleetMission:
    files = plan_files(out_dir)
    if not files:
        raise PlanFileError(f"{out_dir}: no missions.json and no uavN.plan files")
    autopilot = "ardupilot"
    origin = None
    drones: list[DroneMission] = []
    attachments: list[Path] = []
    for drone_id, by_sortie in sorted(files.items()):
        sorties = []
        home = None
        for k, p in sorted(by_sortie.items()):
            plan = _read_plan(p, read)
            if plan.home is None:
                raise PlanFileError(f"{p}: mission.plannedHomePosition is missing")
            autopilot = "ardupilot" if plan.firmware_type == 3 else "px4"
            origin = origin or (plan.home[0], plan.home[1], plan.home[2], 0.0)
            home = home or tuple(plan.home)
            items = tuple(items_for_upload(plan, autopilot))
            sorties.append(Sortie(k, p, plan, _waypoints_from_items(items), items))
            attachments.append(p)
        drones.append(DroneMission(drone_id, home, tuple(sorties)))
    if vehicle is None or vehicle.autopilot != autopilot:
        log.info("%s: flying the .plan files alone; using the default %s vehicle profile", out_dir, autopilot)
        vehicle = VehicleProfile(autopilot=autopilot)
    return FleetMission(out_dir, autopilot, origin, tuple(drones), tuple(attachments), vehicle, synchronised=False)


def load_fleet_mission(out_dir: Path, *, contents: Mapping[str, bytes] | None = None,
                       plans_only: bool = False) -> FleetMission:
    """Read OUT/missions.json and the ``.plan`` files it names (or, without missions.json
    or with ``plans_only``, every ``uavN.plan`` / ``uavN_sK.plan`` in OUT), from
    ``contents`` where given (see the module docstring). Raises :class:`PlanFileError`
    naming the file."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise PlanFileError(f"{out_dir}: no such folder (the OUT folder of plan-mission)")
    read = snapshot_reader(out_dir, contents)
    mj = out_dir / "missions.json"
    if plans_only or not mj.is_file():
        vehicle = None
        if mj.is_file():
            try:  # the envelope the plan was made for, if missions.json still tells it
                doc = json.loads(read(mj))
                vehicle = vehicle_from_missions(doc, mj, str(doc.get("autopilot", "ardupilot")))
            except (PlanFileError, ValueError, AttributeError) as e:
                log.info("%s: no vehicle profile from it (%s)", mj, e)
        fm = _load_plan_files(out_dir, read, vehicle=vehicle)
    else:
        fm = _load_missions_json(out_dir, mj, read)
    extras = tuple(out_dir / x for x in ("scenario.yaml", "report.json") if (out_dir / x).is_file())
    drones = tuple(sorted(fm.drones, key=lambda d: d.drone_id))
    return FleetMission(fm.out_dir, fm.autopilot, fm.origin, drones, fm.attachments + extras, fm.vehicle,
                        fm.tolerated_skew_s, synchronised=fm.synchronised)

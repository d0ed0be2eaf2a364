"""QGroundControl ``.plan`` files: write our missions, read any plan QGC or MAVSDK would.

Format (QGroundControl's plan file format, and MAVSDK's ``mission_import.cpp``)::

    {"fileType": "Plan", "version": 1, "groundStation": ...,
     "mission": {"version": 2, "firmwareType": 3|12, "vehicleType": 2,
                 "cruiseSpeed": .., "hoverSpeed": .., "globalPlanAltitudeMode": 1,
                 "plannedHomePosition": [lat, lon, alt_amsl], "items": [...]},
     "geoFence": {"version": 2, "polygons": [{"inclusion": true, "polygon": [[lat, lon], ..],
                                              "version": 1}], "circles": []},
     "rallyPoints": {"version": 2, "points": []}}

Home. The ``items`` never contain the home position: it is ``plannedHomePosition``.
ArduPilot's mission has home at seq 0; QGroundControl inserts it when uploading, and so
does MAVSDK's ``import_qgroundcontrol_mission`` when the connected autopilot is
ArduPilot. :class:`mission.formats.plan_items.Plan` follows the file: ``items`` without home,
``home`` separate, and :func:`items_for_upload` adds home at seq 0 for ArduPilot.

Writing: simple items only (MAVSDK rejects Structure Scan complex items), frame 3
(global, altitude relative to home) with AltitudeMode 1 for positions, frame 2
(mission) for DO/condition commands; NaN parameters are written as ``null`` (QGC's
convention, read back by MAVSDK as NaN).

Reading accepts what QGroundControl reads: overall version 1, mission version 2, the
older item layout (``coordinate`` + 4 params), geofence and rally point sections of
version 1 or 2 (or none), survey complex items (version 5) with their baked ``Items``.
It rejects, with :class:`mission.errors.PlanFileError` naming the file and the reason:
other versions, no mission section, Structure Scan and other complex items, a survey
without items, NaN/Infinity literals, commands that are not in MAVLink's MAV_CMD,
unknown frames, latitude outside [-90, 90] or longitude outside [-180, 180].
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.errors import PlanFileError
from mission.formats.plan_items import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    MISSION_TYPE_MISSION,
    Plan,
    PlanItem,
)

PLAN_FILE_TYPE = "Plan"
PLAN_VERSION = 1
MISSION_VERSION = 2
GEOFENCE_VERSION = 2
RALLY_VERSION = 2
SURVEY_VERSION = 5
GROUND_STATION = "Colony"
ALTITUDE_MODE_RELATIVE = 1

#: MAV_FRAMEs whose x/y are latitude/longitude (scaled by 1e7 in MISSION_ITEM_INT).
GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
#: Frames whose z is relative to home.
RELATIVE_FRAMES = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})

#: The process umask, read once (mkstemp creates 0600 files; outputs get the usual mode).
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _enum_values(name: str) -> frozenset[int]:
    """The values of one of pymavlink's ardupilotmega enums (a superset of common's)."""
    return frozenset(k for k, v in mavlink.enums[name].items() if not v.name.endswith("ENUM_END"))


#: MAV_CMD and MAV_FRAME values of MAVLink (pymavlink's ardupilotmega dialect).
MAV_CMD_VALUES = _enum_values("MAV_CMD")
MAV_FRAME_VALUES = _enum_values("MAV_FRAME")


def is_known_command(command: int) -> bool:
    """Is ``command`` a MAV_CMD of MAVLink (common + ardupilotmega)?"""
    return int(command) in MAV_CMD_VALUES


# --------------------------------------------------------------------------- writing
def _num(v: float) -> float | int | None:
    """A JSON number (ints stay ints), or None for NaN."""
    if v is None:
        return None
    f = float(v)
    if math.isnan(f):
        return None
    if math.isinf(f):
        raise PlanFileError(f"cannot write an infinite parameter ({f})")
    return int(f) if f.is_integer() and abs(f) < 2**53 else f


def _deg(v: int) -> float:
    return round(int(v) / 1e7, 7)


def item_to_json(item: PlanItem, do_jump_id: int) -> dict[str, Any]:
    """One PlanItem as a QGroundControl SimpleItem."""
    if item.frame in GLOBAL_FRAMES:
        x, y = _deg(item.x), _deg(item.y)
    else:
        x, y = _num(item.x), _num(item.y)
    params = [_num(item.param1), _num(item.param2), _num(item.param3), _num(item.param4), x, y, _num(item.z)]
    out: dict[str, Any] = {}
    if item.frame in GLOBAL_FRAMES:
        out["AMSLAltAboveTerrain"] = None
        out["Altitude"] = _num(item.z)
        out["AltitudeMode"] = ALTITUDE_MODE_RELATIVE if item.frame in RELATIVE_FRAMES else 2
    out.update(
        {
            "autoContinue": bool(item.autocontinue),
            "command": int(item.command),
            "doJumpId": int(do_jump_id),
            "frame": int(item.frame),
            "params": params,
            "type": "SimpleItem",
        }
    )
    return out


def plan_to_json(plan: Plan, *, ground_station: str = GROUND_STATION) -> dict[str, Any]:
    """The JSON document of a plan (simple items only)."""
    polygons = []
    for poly in plan.fence.get("polygons", []):
        polygons.append(
            {
                "inclusion": bool(poly.get("inclusion", True)),
                "polygon": [[round(float(lat), 8), round(float(lon), 8)] for lat, lon in poly["polygon"]],
                "version": 1,
            }
        )
    circles = []
    for c in plan.fence.get("circles", []):
        circles.append(
            {
                "circle": {"center": [float(c["center"][0]), float(c["center"][1])], "radius": float(c["radius"])},
                "inclusion": bool(c.get("inclusion", True)),
                "version": 1,
            }
        )
    home = plan.home if plan.home is not None else (0.0, 0.0, 0.0)
    mission: dict[str, Any] = {
        "cruiseSpeed": _num(plan.cruise_speed_m_s if plan.cruise_speed_m_s is not None else 5.0),
        "firmwareType": int(plan.firmware_type),
        "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
        "hoverSpeed": _num(plan.hover_speed_m_s if plan.hover_speed_m_s is not None else 5.0),
        "items": [item_to_json(it, k + 1) for k, it in enumerate(plan.items)],
        "plannedHomePosition": [round(float(home[0]), 8), round(float(home[1]), 8), _num(round(float(home[2]), 3))],
        "vehicleType": int(plan.vehicle_type),
        "version": MISSION_VERSION,
    }
    return {
        "fileType": PLAN_FILE_TYPE,
        "geoFence": {"circles": circles, "polygons": polygons, "version": GEOFENCE_VERSION},
        "groundStation": ground_station,
        "mission": mission,
        "rallyPoints": {"points": [], "version": RALLY_VERSION},
        "version": PLAN_VERSION,
    }


def dumps_plan(plan: Plan) -> str:
    """The plan as QGroundControl-style JSON text (4-space indent, sorted keys)."""
    return json.dumps(plan_to_json(plan), indent=4, sort_keys=True, allow_nan=False) + "\n"


def write_atomic(path: str | os.PathLike, content: str | bytes) -> None:
    """Write text (UTF-8, ``\\n`` line ends) or bytes to ``path`` atomically.

    The content goes to a temporary file in the same folder, which is then renamed over
    ``path``: a reader never sees a half-written file, and a failure leaves no file.
    """
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        if isinstance(content, bytes):
            with os.fdopen(fd, "wb") as f:
                f.write(content)
        else:
            with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
                f.write(content)
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text(target: str | os.PathLike | IO[str], text: str) -> None:
    """Write ``text`` to a path (atomically, :func:`write_atomic`) or a text stream.

    The one path-or-stream writer of the mission file formats (``.plan``, ``.waypoints``).
    """
    if hasattr(target, "write"):
        target.write(text)  # type: ignore[union-attr]
    else:
        write_atomic(target, text)


def read_text(source: str | os.PathLike | IO[str], what: str) -> tuple[str, str]:
    """``(text, name)`` of a path (UTF-8) or a text stream; ``what`` names the file kind.

    The one path-or-stream reader of the mission file formats; a path that cannot be
    read raises PlanFileError ``"<path>: cannot read the <what>: <reason>"``.
    """
    if hasattr(source, "read"):
        return source.read(), getattr(source, "name", "<stream>")  # type: ignore[union-attr]
    p = Path(source)
    try:
        return p.read_text(encoding="utf-8"), str(p)
    except (OSError, UnicodeDecodeError) as e:
        raise PlanFileError(f"{p}: cannot read the {what}: {e}") from e


def write_plan(target: str | os.PathLike | IO[str], plan: Plan) -> None:
    """Write a plan to a path (atomically) or a text stream."""
    write_text(target, dumps_plan(plan))


# --------------------------------------------------------------------------- reading
def _reject_constant(name: str):
    raise ValueError(f"{name} is not a valid number in a plan file")


def _finite(v: Any, where: str, src: str, *, allow_null: bool = True) -> float:
    if v is None:
        if allow_null:
            return math.nan
        raise PlanFileError(f"{src}: {where}: missing number")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PlanFileError(f"{src}: {where}: must be a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise PlanFileError(f"{src}: {where}: must be finite, got {v!r}")
    return f


def _check_latlon(lat: float, lon: float, where: str, src: str) -> None:
    if not -90.0 <= lat <= 90.0:
        raise PlanFileError(f"{src}: {where}: latitude must be in [-90, 90], got {lat!r}")
    if not -180.0 <= lon <= 180.0:
        raise PlanFileError(f"{src}: {where}: longitude must be in [-180, 180], got {lon!r}")


def _simple_item(js: Any, seq: int, where: str, src: str) -> PlanItem:
    if not isinstance(js, dict):
        raise PlanFileError(f"{src}: {where}: an item must be an object, got {type(js).__name__}")
    for key in ("command", "frame", "params"):
        if key not in js:
            raise PlanFileError(f"{src}: {where}: missing field {key!r}")
    command, frame = js["command"], js["frame"]
    for key, v in (("command", command), ("frame", frame)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise PlanFileError(f"{src}: {where}.{key}: must be an integer, got {v!r}")
    if command not in MAV_CMD_VALUES:
        raise PlanFileError(f"{src}: {where}.command: {command} is not a MAVLink MAV_CMD")
    if frame not in MAV_FRAME_VALUES:
        raise PlanFileError(f"{src}: {where}.frame: {frame} is not a MAVLink MAV_FRAME")
    params = js["params"]
    if not isinstance(params, list):
        raise PlanFileError(f"{src}: {where}.params: must be a list, got {params!r}")
    if "coordinate" in js:  # QGC's older item layout: 4 params + coordinate [lat, lon, alt]
        coord = js["coordinate"]
        if not isinstance(coord, list) or len(coord) != 3 or len(params) != 4:
            raise PlanFileError(f"{src}: {where}: old-style item needs 4 params and a 3-number coordinate")
        params = list(params) + list(coord)
    if len(params) != 7:
        raise PlanFileError(f"{src}: {where}.params: must have 7 entries, got {len(params)}")
    p = [_finite(v, f"{where}.params[{i}]", src) for i, v in enumerate(params)]
    if frame in GLOBAL_FRAMES:
        lat = 0.0 if math.isnan(p[4]) else p[4]
        lon = 0.0 if math.isnan(p[5]) else p[5]
        _check_latlon(lat, lon, where, src)
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    else:
        x = 0 if math.isnan(p[4]) else int(p[4])
        y = 0 if math.isnan(p[5]) else int(p[5])
    auto = js.get("autoContinue", True)
    if not isinstance(auto, bool):
        raise PlanFileError(f"{src}: {where}.autoContinue: must be true or false, got {auto!r}")
    return PlanItem(
        seq=seq,
        frame=frame,
        command=command,
        current=1 if seq == 0 else 0,
        autocontinue=int(auto),
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=x,
        y=y,
        z=p[6],
        mission_type=MISSION_TYPE_MISSION,
    )


def _items(mission: dict, src: str) -> list[PlanItem]:
    raw = mission.get("items", [])
    if not isinstance(raw, list):
        raise PlanFileError(f"{src}: mission.items: must be a list")
    out: list[PlanItem] = []
    for k, js in enumerate(raw):
        where = f"mission.items[{k}]"
        kind = js.get("type") if isinstance(js, dict) else None
        if kind == "SimpleItem":
            out.append(_simple_item(js, len(out), where, src))
        elif kind == "ComplexItem":
            cplx = js.get("complexItemType")
            if cplx != "survey":
                raise PlanFileError(
                    f"{src}: {where}: complex item {cplx!r} is not supported (only survey with baked "
                    f"items; export a Structure Scan as simple items)"
                )
            if js.get("version") != SURVEY_VERSION:
                raise PlanFileError(
                    f"{src}: {where}: survey version {js.get('version')!r} not supported, expected {SURVEY_VERSION}"
                )
            tsc = js.get("TransectStyleComplexItem")
            if not isinstance(tsc, dict) or not isinstance(tsc.get("Items"), list) or not tsc["Items"]:
                raise PlanFileError(f"{src}: {where}: survey has no TransectStyleComplexItem.Items")
            for s, sub in enumerate(tsc["Items"]):
                out.append(_simple_item(sub, len(out), f"{where}.TransectStyleComplexItem.Items[{s}]", src))
        else:
            raise PlanFileError(f"{src}: {where}: item type {kind!r} not understood")
    return out


def _fence(doc: dict, src: str) -> dict:
    gf = doc.get("geoFence")
    if gf is None:
        return {}
    if not isinstance(gf, dict):
        raise PlanFileError(f"{src}: geoFence: must be an object")
    ver = gf.get("version")
    if ver not in (1, 2):
        raise PlanFileError(f"{src}: geoFence.version {ver!r} not supported, expected 1 or 2")
    out: dict[str, list] = {"polygons": [], "circles": []}
    if ver == 1:
        pts = gf.get("polygon", [])
        if pts:
            out["polygons"].append({"inclusion": True, "polygon": _latlon_list(pts, "geoFence.polygon", src)})
        return out
    for k, poly in enumerate(gf.get("polygons", []) or []):
        pts = _latlon_list(poly.get("polygon", []), f"geoFence.polygons[{k}].polygon", src)
        out["polygons"].append({"inclusion": bool(poly.get("inclusion", True)), "polygon": pts})
    for k, c in enumerate(gf.get("circles", []) or []):
        circ = c.get("circle", {})
        center = _latlon_list([circ.get("center")], f"geoFence.circles[{k}].circle.center", src)[0]
        radius = _finite(circ.get("radius"), f"geoFence.circles[{k}].circle.radius", src, allow_null=False)
        out["circles"].append({"inclusion": bool(c.get("inclusion", True)), "center": center, "radius": radius})
    return out


def _latlon_list(pts: Any, where: str, src: str) -> list[tuple[float, float]]:
    if not isinstance(pts, list):
        raise PlanFileError(f"{src}: {where}: must be a list of [lat, lon]")
    out = []
    for i, pt in enumerate(pts):
        if not isinstance(pt, list) or len(pt) < 2:
            raise PlanFileError(f"{src}: {where}[{i}]: must be [lat, lon], got {pt!r}")
        lat = _finite(pt[0], f"{where}[{i}]", src, allow_null=False)
        lon = _finite(pt[1], f"{where}[{i}]", src, allow_null=False)
        _check_latlon(lat, lon, f"{where}[{i}]", src)
        out.append((lat, lon))
    return out


def loads_plan(text: str, *, source: str = "<plan>") -> Plan:
    """Parse and validate the text of a ``.plan`` file."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except ValueError as e:
        raise PlanFileError(f"{source}: not a valid plan file (JSON): {e}") from e
    if not isinstance(doc, dict):
        raise PlanFileError(f"{source}: a plan file must be a JSON object")
    if doc.get("fileType", PLAN_FILE_TYPE) != PLAN_FILE_TYPE:
        raise PlanFileError(f"{source}: fileType {doc.get('fileType')!r} is not {PLAN_FILE_TYPE!r}")
    if doc.get("version") != PLAN_VERSION:
        raise PlanFileError(f"{source}: plan version {doc.get('version')!r} not supported, expected {PLAN_VERSION}")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise PlanFileError(f"{source}: no mission section")
    if mission.get("version") != MISSION_VERSION:
        raise PlanFileError(
            f"{source}: mission version {mission.get('version')!r} not supported, expected {MISSION_VERSION}"
        )
    rally = doc.get("rallyPoints")
    if rally is not None and (not isinstance(rally, dict) or rally.get("version") not in (1, 2)):
        raise PlanFileError(f"{source}: rallyPoints.version {rally.get('version') if isinstance(rally, dict) else rally!r} not supported, expected 1 or 2")
    items = _items(mission, source)
    home = mission.get("plannedHomePosition")
    home_t = None
    if home is not None:
        if not isinstance(home, list) or len(home) != 3:
            raise PlanFileError(f"{source}: mission.plannedHomePosition: must be [lat, lon, alt], got {home!r}")
        lat = _finite(home[0], "mission.plannedHomePosition[0]", source, allow_null=False)
        lon = _finite(home[1], "mission.plannedHomePosition[1]", source, allow_null=False)
        alt = _finite(home[2], "mission.plannedHomePosition[2]", source)  # null: unknown (NaN)
        _check_latlon(lat, lon, "mission.plannedHomePosition", source)
        home_t = (lat, lon, alt)
    fw = mission.get("firmwareType", 0)
    vt = mission.get("vehicleType", 2)
    for key, v in (("firmwareType", fw), ("vehicleType", vt)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise PlanFileError(f"{source}: mission.{key}: must be an integer, got {v!r}")
    cruise = mission.get("cruiseSpeed")
    hover = mission.get("hoverSpeed")
    return Plan(
        items=tuple(items),
        home=home_t,
        firmware_type=fw,
        vehicle_type=vt,
        cruise_speed_m_s=None if cruise is None else _finite(cruise, "mission.cruiseSpeed", source),
        hover_speed_m_s=None if hover is None else _finite(hover, "mission.hoverSpeed", source),
        fence=_fence(doc, source),
    )


def read_plan(source: str | os.PathLike | IO[str]) -> Plan:
    """Read a ``.plan`` file from a path or a text stream (see the module docstring)."""
    text, name = read_text(source, "plan file")
    return loads_plan(text, source=name)


def home_item(home: tuple[float, float, float]) -> PlanItem:
    """ArduPilot's mission item 0: home ``(lat_deg, lon_deg, alt_amsl_m)`` as a NAV_WAYPOINT.

    Frame 0 (global, AMSL altitude; NaN altitude -> 0), seq 0, as QGroundControl,
    MAVSDK's importer and the ``.waypoints`` format's line 0 have it.
    """
    lat, lon, alt = home
    return PlanItem(
        seq=0,
        frame=FRAME_GLOBAL,
        command=mavlink.MAV_CMD_NAV_WAYPOINT,
        x=int(round(lat * 1e7)),
        y=int(round(lon * 1e7)),
        z=0.0 if math.isnan(alt) else float(alt),
    )


def items_for_upload(plan: Plan, autopilot: str) -> list[PlanItem]:
    """The mission items as the autopilot numbers them.

    For ArduPilot, seq 0 is home (``plannedHomePosition``, frame 0, AMSL altitude) and
    the plan's items follow from seq 1, as QGroundControl and MAVSDK's importer do.
    For PX4 the items are sent as they are (seq from 0).
    """
    items = list(plan.items)
    if autopilot == "ardupilot" and plan.home is not None:
        items = [home_item(plan.home)] + items
    first = 1 if len(items) > len(plan.items) else 0
    return [replace(it, seq=k, current=1 if k == first else 0) for k, it in enumerate(items)]


__all__ = [
    "PLAN_VERSION",
    "MISSION_VERSION",
    "GEOFENCE_VERSION",
    "RALLY_VERSION",
    "GLOBAL_FRAMES",
    "is_known_command",
    "item_to_json",
    "plan_to_json",
    "dumps_plan",
    "write_atomic",
    "write_text",
    "read_text",
    "home_item",
    "write_plan",
    "loads_plan",
    "read_plan",
    "items_for_upload",
]

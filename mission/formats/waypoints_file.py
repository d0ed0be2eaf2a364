"""Mission Planner's ``QGC WPL 110`` text format (``.waypoints``).

One header line ``QGC WPL 110``, then one tab-separated line per item::

    seq  current  frame  command  p1  p2  p3  p4  x(lat)  y(lon)  z(alt)  autocontinue

Line 0 is home (frame 0, altitude AMSL), as ArduPilot numbers its mission; our items
follow from seq 1. Reading gives a :class:`mission.formats.plan_items.Plan` with ``home`` from
line 0 and ``items`` from line 1 on, renumbered from 0, exactly like a ``.plan``.

MAVSDK's importer (``import_mission_planner_mission``) needs exactly 12 fields per
line and a plain integer in the last one, so lines end in ``\\n`` only. The format
has no ``null``: NaN parameters are written as 0 (ArduPilot ignores unused params).
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from typing import IO

from mission.errors import PlanFileError
from mission.formats.plan_file import GLOBAL_FRAMES, MAV_CMD_VALUES, MAV_FRAME_VALUES, home_item, read_text, write_text
from mission.formats.plan_items import MISSION_TYPE_MISSION, Plan, PlanItem

HEADER = "QGC WPL 110"


def _f(v: float, digits: int) -> str:
    f = float(v)
    if math.isnan(f):
        f = 0.0
    if math.isinf(f):
        raise PlanFileError(f"cannot write an infinite value ({f}) to a .waypoints file")
    return f"{f:.{digits}f}"


def _line(seq: int, current: int, item: PlanItem) -> str:
    if item.frame in GLOBAL_FRAMES:
        x, y = _f(item.x / 1e7, 8), _f(item.y / 1e7, 8)
    else:
        x, y = _f(item.x, 6), _f(item.y, 6)
    fields = [
        str(seq),
        str(current),
        str(item.frame),
        str(item.command),
        _f(item.param1, 6),
        _f(item.param2, 6),
        _f(item.param3, 6),
        _f(item.param4, 6),
        x,
        y,
        _f(item.z, 6),
        str(int(item.autocontinue)),
    ]
    return "\t".join(fields)


def dumps_waypoints(plan: Plan) -> str:
    """The plan as ``QGC WPL 110`` text: home on line 0, the items from seq 1."""
    if plan.home is None:
        raise PlanFileError("a .waypoints file needs a home position (line 0)")
    lines = [HEADER, _line(0, 1, home_item(plan.home))]
    lines += [_line(k + 1, 0, it) for k, it in enumerate(plan.items)]
    return "\n".join(lines) + "\n"


def write_waypoints(target: str | os.PathLike | IO[str], plan: Plan) -> None:
    """Write a plan as ``.waypoints`` to a path (atomically) or a text stream."""
    write_text(target, dumps_waypoints(plan))


def loads_waypoints(text: str, *, source: str = "<waypoints>", firmware_type: int = 3) -> Plan:
    """Parse ``QGC WPL 110`` text (line 0 = home) into a Plan."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise PlanFileError(f"{source}: line 1: not a Mission Planner file (expected {HEADER!r})")
    rows: list[PlanItem] = []
    for n, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split("\t") if "\t" in line else line.split()
        if len(fields) != 12:
            raise PlanFileError(f"{source}: line {n}: expected 12 tab-separated fields, got {len(fields)}")
        try:
            seq, current, frame, command = (int(v) for v in fields[:4])
            nums = [float(v) for v in fields[4:11]]
            auto = int(fields[11])
        except ValueError as e:
            raise PlanFileError(f"{source}: line {n}: {e}") from e
        if not all(math.isfinite(v) for v in nums):
            raise PlanFileError(f"{source}: line {n}: NaN or infinite value")
        if command not in MAV_CMD_VALUES:
            raise PlanFileError(f"{source}: line {n}: command {command} is not a MAVLink MAV_CMD")
        if frame not in MAV_FRAME_VALUES:
            raise PlanFileError(f"{source}: line {n}: frame {frame} is not a MAVLink MAV_FRAME")
        p1, p2, p3, p4, x, y, z = nums
        if frame in GLOBAL_FRAMES:
            if not -90 <= x <= 90:
                raise PlanFileError(f"{source}: line {n}: latitude must be in [-90, 90], got {x!r}")
            if not -180 <= y <= 180:
                raise PlanFileError(f"{source}: line {n}: longitude must be in [-180, 180], got {y!r}")
            xi, yi = int(round(x * 1e7)), int(round(y * 1e7))
        else:
            xi, yi = int(round(x)), int(round(y))
        if seq != len(rows):
            raise PlanFileError(f"{source}: line {n}: seq {seq} out of order (expected {len(rows)})")
        rows.append(
            PlanItem(
                seq=seq,
                frame=frame,
                command=command,
                current=current,
                autocontinue=auto,
                param1=p1,
                param2=p2,
                param3=p3,
                param4=p4,
                x=xi,
                y=yi,
                z=z,
                mission_type=MISSION_TYPE_MISSION,
            )
        )
    if not rows:
        raise PlanFileError(f"{source}: no items (line 0 must be home)")
    h = rows[0]
    home = (h.x / 1e7, h.y / 1e7, float(h.z))
    items = tuple(replace(it, seq=k, current=1 if k == 0 else 0) for k, it in enumerate(rows[1:]))
    return Plan(items=items, home=home, firmware_type=firmware_type)


def read_waypoints(source: str | os.PathLike | IO[str], *, firmware_type: int = 3) -> Plan:
    """Read a ``.waypoints`` file from a path or a text stream."""
    text, name = read_text(source, "waypoints file")
    return loads_waypoints(text, source=name, firmware_type=firmware_type)


__all__ = ["HEADER", "dumps_waypoints", "write_waypoints", "loads_waypoints", "read_waypoints"]

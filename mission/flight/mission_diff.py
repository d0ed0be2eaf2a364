"""Comparing the mission a vehicle holds with the one uploaded (:func:`compare_missions`):
the check behind every verified upload (:mod:`mission.flight.upload`)."""

from __future__ import annotations

import math
from typing import Sequence

from mission.formats.plan_items import PlanItem

#: Relative tolerance of the float fields (MAVLink carries them as float32).
FLOAT32_REL_TOL = 1e-6


def _same_float(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    if math.isnan(a) or math.isnan(b):
        return False
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def compare_missions(
    planned: Sequence[PlanItem], downloaded: Sequence[PlanItem], *, ignore_home: bool = False
) -> list[str]:
    """Differences between an uploaded mission and the one downloaded back, item by item.

    Floats are compared at float32 precision (MAVLink carries them as float32);
    ``current`` is not compared (the vehicle sets it). ``ignore_home``: an ArduPilot
    vehicle replaces seq 0 (home) with its actual home position, so its position is not
    compared. Returns human-readable differences (empty: identical).
    """
    diffs: list[str] = []
    if len(planned) != len(downloaded):
        diffs.append(f"{len(downloaded)} items on the vehicle, {len(planned)} planned")
    for p, d in zip(planned, downloaded):
        names = ["seq", "frame", "command", "autocontinue", "mission_type"]
        for name in names:
            if getattr(p, name) != getattr(d, name):
                diffs.append(f"item {p.seq}: {name} {getattr(d, name)} != planned {getattr(p, name)}")
        if ignore_home and p.seq == 0:
            continue
        for name in ("param1", "param2", "param3", "param4", "z"):
            if not _same_float(float(getattr(p, name)), float(getattr(d, name)), FLOAT32_REL_TOL):
                diffs.append(f"item {p.seq}: {name} {getattr(d, name)} != planned {getattr(p, name)}")
        for name in ("x", "y"):
            if getattr(p, name) != getattr(d, name):
                diffs.append(f"item {p.seq}: {name} {getattr(d, name)} != planned {getattr(p, name)}")
    return diffs

"""The end of a sortie: waiting for the drones to be down and disarmed
(:func:`wait_landed`), and the battery swap before the next sortie
(:func:`swap_batteries`)."""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Any, Callable, Sequence

from mission.errors import FlightError
from mission.flight.drone_run import DroneRun

log = logging.getLogger(__name__)

#: Seconds on the ground, still armed, after which the drone is disarmed.
DISARM_AFTER_S = 2.0

#: ``battery_swap(drone_id)``: a fresh battery in the landed drone (may be a coroutine).
BatterySwap = Callable[[int], Any]


async def wait_landed(runs: Sequence[DroneRun], *, timeout_s: float,
                      event: Callable[[str, str], None], refresh: Callable[[], None]) -> None:
    """Wait up to ``timeout_s`` for the connected drones to be on the ground and
    disarmed, disarming one that stays armed :data:`DISARM_AFTER_S` on the ground; a
    warning names those that did not make it."""
    deadline = time.monotonic() + timeout_s
    ground_since: dict[str, float] = {}
    while time.monotonic() < deadline:
        refresh()
        pending = []
        for r in runs:
            st = r.vehicle.state
            if not st.connected:
                continue
            if st.in_air:
                pending.append(r)
                ground_since.pop(r.name, None)
                continue
            if st.armed:
                t0 = ground_since.setdefault(r.name, time.monotonic())
                if time.monotonic() - t0 > DISARM_AFTER_S:
                    try:
                        await r.vehicle.disarm()
                    except FlightError as e:
                        log.info("%s", e)
                    ground_since[r.name] = time.monotonic()
                pending.append(r)
        if not pending:
            return
        await asyncio.sleep(0.1)
    event("WARNING", "not every drone landed and disarmed in time: "
          + ", ".join(r.name for r in runs if r.vehicle.state.in_air or r.vehicle.state.armed))


async def swap_batteries(runs: Sequence[DroneRun], k: int, battery_swap: BatterySwap | None, *,
                         event: Callable[[str, str], None]) -> None:
    """After sortie ``k``: a fresh battery in every drone that flies sortie ``k + 1``."""
    if battery_swap is None:
        return
    for r in runs:
        if len(r.mission.sorties) > k:
            res = battery_swap(r.mission.drone_id)
            if asyncio.iscoroutine(res):
                await res
            event("INFO", f"{r.name}: battery swapped before sortie {k + 1}")

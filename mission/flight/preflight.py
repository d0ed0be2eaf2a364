"""Connecting the fleet and the pre-flight checks.

:func:`connect_all` connects every vehicle concurrently; :func:`ask_position_rate` asks
each for 10 Hz of position (of flight time: the log and replay see every turn also under
a time warp).
:func:`preflight_problems` is the check of one vehicle: connected, GPS fix and global
position, valid home, battery above ``min_battery_percent``, home within
``max_home_offset_m`` of the planned launch point, not yet armed or in the air.
:func:`wait_preflight` waits up to ``check_timeout_s`` for every vehicle to pass, then
names the failing ones; nothing takes off unless all pass or ``force``.
:func:`preflight_all` is the whole pre-flight of a sortie: :func:`wait_preflight`, then
the vehicles' fences and yaw rates against the plan and the plan's geofence upload
(:func:`mission.flight.fence.check_vehicle_limits`; ``FlightParams.set_fence`` raises
the limits instead of refusing).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from typing import Callable, Sequence

from mission.errors import CheckError, FlightError
from mission.flight.drone_run import DroneRun
from mission.flight.fence import check_vehicle_limits
from mission.flight.frames import horizontal_distance_m
from mission.flight.params import FlightParams

log = logging.getLogger(__name__)

#: Position rate asked of each vehicle: this many Hz of flight time ...
POSITION_RATE_FLIGHT_HZ = 10.0
#: ... but at most this many Hz of wall time.
POSITION_RATE_MAX_WALL_HZ = 50.0


async def connect_all(runs: Sequence[DroneRun], *, timeout_s: float = 30.0) -> None:
    """Connect every run's vehicle concurrently; :class:`CheckError` naming each that fails."""
    results = await asyncio.gather(*(r.vehicle.connect(timeout_s=timeout_s) for r in runs), return_exceptions=True)
    bad = [(r, e) for r, e in zip(runs, results) if isinstance(e, BaseException)]
    if bad:
        raise CheckError("; ".join(f"{r.name}: {e}" for r, e in bad))


async def ask_position_rate(runs: Sequence[DroneRun], *, time_scale: float) -> None:
    """Ask every vehicle for :data:`POSITION_RATE_FLIGHT_HZ` of flight time, of position
    and of attitude (the logged pose; ArduPilot sends ATTITUDE_QUATERNION only when
    asked); a vehicle that refuses keeps its default rate."""
    rate = min(POSITION_RATE_MAX_WALL_HZ, POSITION_RATE_FLIGHT_HZ * time_scale)

    async def ask_rate(r: DroneRun) -> None:
        try:
            await r.vehicle.set_position_rate(rate)
        except FlightError as e:
            log.info("%s: %s (keeping its default position rate)", r.name, e)
        try:
            await r.vehicle.set_attitude_rate(rate)
        except FlightError as e:
            log.info("%s: %s (logging the attitude it sends)", r.name, e)

    await asyncio.gather(*(ask_rate(r) for r in runs))


def preflight_problems(run: DroneRun, params: FlightParams) -> list[str]:
    """The pre-flight checks of one vehicle: what fails (empty: ready)."""
    p = params
    st = run.vehicle.state
    probs = []
    if not st.connected:
        probs.append("not connected")
    if st.gps_fix < p.gps_min_fix or not math.isfinite(st.lat_deg):
        probs.append(f"no GPS fix (fix type {st.gps_fix}, need {p.gps_min_fix})")
    if not math.isfinite(st.home_lat_deg):
        probs.append("no home position")
    if not math.isfinite(st.battery_percent):
        probs.append("no battery reading")
    elif st.battery_percent < p.min_battery_percent:
        probs.append(f"battery {st.battery_percent:.0f}% below {p.min_battery_percent:.0f}%")
    if math.isfinite(st.home_lat_deg):
        lat, lon, _ = run.mission.launch
        off = horizontal_distance_m(lat, lon, st.home_lat_deg, st.home_lon_deg)
        if off > p.max_home_offset_m:
            probs.append(f"home is {off:.1f} m from the planned launch point (max {p.max_home_offset_m:g} m)")
    if st.armed or st.in_air:
        probs.append("already armed or in the air")
    return probs


async def wait_preflight(runs: Sequence[DroneRun], params: FlightParams, *,
                         event: Callable[[str, str], None], refresh: Callable[[], None]) -> None:
    """Wait up to ``check_timeout_s`` for every vehicle to pass; :class:`CheckError`
    naming the failing ones (unless ``force``: then a warning). ``event(level, message)``
    tells the user, ``refresh()`` redraws the live view while waiting."""
    deadline = time.monotonic() + params.check_timeout_s
    while True:
        problems = {r.name: preflight_problems(r, params) for r in runs}
        failing = {k: v for k, v in problems.items() if v}
        if not failing or time.monotonic() > deadline:
            break
        refresh()
        await asyncio.sleep(0.1)
    for r in runs:
        if not problems[r.name]:
            event("INFO", f"{r.name}: pre-flight checks passed")
    if failing:
        msg = "pre-flight checks failed: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in failing.items())
        if params.force:
            event("WARNING", msg + " (--force: flying anyway)")
        else:
            event("ERROR", msg + "; nothing took off")
            raise CheckError(msg)


async def preflight_all(runs: Sequence[DroneRun], params: FlightParams, *, autopilot: str, yaw_rate_deg_s: float,
                        event: Callable[[str, str], None], refresh: Callable[[], None]) -> None:
    """The pre-flight of a sortie (module docstring); :class:`CheckError` names what fails."""
    await wait_preflight(runs, params, event=event, refresh=refresh)
    await check_vehicle_limits(runs, autopilot, yaw_rate_deg_s, set_fence=params.set_fence, force=params.force,
                               event=event)

"""Aim again after a mission resume (ArduPilot): the ROI or heading of the waypoint flown.

When the fleet holds a drone (it ran ahead, or the operator paused) the mission is
paused and later resumed. ArduCopter then re-enters AUTO, which clears an ROI
(``ModeAuto::init``: ROI -> HOLD), had already put the mount back to its default mode
on leaving AUTO (``ModeAuto::exit``), and restarts the current NAV item, whose waypoint
start resets the yaw to WP_YAW_BEHAVIOR's default (``ModeAuto::wp_start``); the DO items
that aimed the camera for that waypoint already ran and are not run again
(``AP_Mission::resume`` restarts only the NAV item and a DO item still running). Left
alone, the photo at the end of the resumed leg would face the direction of travel.

:func:`reaim` sends the aim items of the waypoint being flown again, as commands
(COMMAND_LONG, which every ArduCopter version handles for these: DO_SET_ROI with the
location in p5/p6 degrees and p7 metres above home, DO_MOUNT_CONTROL, CONDITION_YAW), in
the order the mission has them, right after the resume and again once the mission runs
(:func:`reaim`). PX4 needs nothing: its heading is in the NAV item itself. An ROI keeps
aiming wherever the drone was paused; a CONDITION_YAW heading (``vehicle.aim: heading``)
is lost for the moments between the resumed waypoint start and the second copy, and the
turn back may not end before the photo when the pause was late in the leg.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Callable, Sequence

from mission.errors import FlightError, MissionError
from mission.formats.plan_file import GLOBAL_FRAMES
from mission.formats.plan_items import PlanItem

log = logging.getLogger(__name__)

#: The aim items (MAV_CMD): DO_SET_ROI, DO_MOUNT_CONTROL, CONDITION_YAW.
AIM_COMMANDS = (201, 205, 115)
#: NAV items that end a block of DO items.
NAV_COMMANDS = (16, 17, 19, 20, 21, 22)
#: MAV_AUTOPILOT of ArduPilot (the .plan ``firmwareType``).
ARDUPILOT = 3
#: Wall seconds after the vehicle reports MISSION again before the aim is sent a second time.
RESEND_AFTER_S = 0.05


def aim_items(items: Sequence[PlanItem], current_seq: int) -> list[PlanItem]:
    """The aim items between the NAV item before ``current_seq`` and the NAV item at
    ``current_seq`` (empty when ``current_seq`` is not a NAV item)."""
    by_seq = {it.seq: k for k, it in enumerate(items)}
    k = by_seq.get(int(current_seq))
    if k is None or items[k].command not in NAV_COMMANDS:
        return []
    out = []
    j = k - 1
    while j >= 0 and items[j].command not in NAV_COMMANDS:
        if items[j].command in AIM_COMMANDS:
            out.append(items[j])
        j -= 1
    return out[::-1]


def command_params(item: PlanItem) -> list[float]:
    """The seven COMMAND_LONG parameters of a mission item (a location in degrees)."""
    if item.frame in GLOBAL_FRAMES:
        x, y = item.x / 1e7, item.y / 1e7
    else:
        x, y = float(item.x), float(item.y)
    return [item.param1, item.param2, item.param3, item.param4, x, y, item.z]


async def _send(run, items: Sequence[PlanItem], warn: Callable[[str], None]) -> bool:
    for it in items:
        try:
            result = await run.vehicle.send_command_long(it.command, command_params(it))
        except MissionError as e:
            warn(f"{run.name}: aiming again after the resume failed: {e}")
            return False
        if result != 0:
            warn(f"{run.name}: the vehicle refused command {it.command} aiming again after the resume "
                 f"(MAV_RESULT {result})")
    return True


async def reaim(run, warn: Callable[[str], None], *, settle_s: float = RESEND_AFTER_S) -> int:
    """Send again the aim of the waypoint ``run``'s vehicle flies (ArduPilot sorties only);
    returns the number of commands sent. A refusal or a lost command is passed to
    ``warn``, not raised.

    The items are sent at once (an ROI survives the resumed waypoint start whenever it
    arrives), and again once the vehicle reports MISSION mode and ``settle_s`` later: after
    the waypoint start that would reset a CONDITION_YAW heading (the resumed NAV item starts
    in the vehicle's next loop after the mode change; the first copy may arrive before it),
    and for the item the vehicle reports then (the progress known at the resume may be a
    moment old).
    """
    sortie = run.sortie
    if sortie is None or sortie.plan.firmware_type != ARDUPILOT:
        return 0
    v = run.vehicle
    current = v.state.mission_current
    items = aim_items(sortie.items, current)
    if not items or not await _send(run, items, warn):
        return 0
    try:
        await v.wait_for(lambda s: s.flight_mode == "MISSION", timeout_s=5.0, what="the resumed mission")
    except FlightError:
        warn(f"{run.name}: the mission did not resume within 5 s; its aim was sent once")
        return len(items)
    await asyncio.sleep(settle_s)
    # the item flown as reported now (the first copy used what was known at the resume)
    fresh = aim_items(sortie.items, v.state.mission_current)
    if fresh:
        await _send(run, fresh, warn)
    log.info("%s: aim of item %d sent again after the resume (%d commands)", run.name, v.state.mission_current,
             len(fresh or items))
    return len(items) + len(fresh)


__all__ = ["AIM_COMMANDS", "aim_items", "command_params", "reaim"]

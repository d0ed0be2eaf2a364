"""The raw MAVLink mission item: the one representation shared by the .plan/.waypoints
reader and writer, the uploader (MAVSDK MissionRaw) and the simulator's checks.

Field names and meanings follow MAVLink ``MISSION_ITEM_INT`` and MAVSDK's
``MissionRaw.MissionItem``: ``x``/``y`` are latitude/longitude in degE7 for global
frames, ``z`` is the altitude in metres (relative to home for frame 3 and 6).
"""

from __future__ import annotations

from dataclasses import dataclass, field

# MAV_FRAME
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_RELATIVE_ALT_INT = 6

# MAV_MISSION_TYPE
MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2


@dataclass(frozen=True)
class PlanItem:
    """One mission item, as MAVLink MISSION_ITEM_INT carries it."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MISSION_TYPE_MISSION


@dataclass(frozen=True)
class Plan:
    """A whole mission file: its items plus the context QGroundControl stores with them.

    ``home`` is ``(lat_deg, lon_deg, alt_amsl_m)`` (``plannedHomePosition``),
    ``firmware_type`` is MAV_AUTOPILOT (3 ArduPilot, 12 PX4), ``fence`` holds the
    geofence polygons/circles as read (possibly empty).
    """

    items: tuple[PlanItem, ...]
    home: tuple[float, float, float] | None = None
    firmware_type: int = 3
    vehicle_type: int = 2
    cruise_speed_m_s: float | None = None
    hover_speed_m_s: float | None = None
    fence: dict = field(default_factory=dict)

"""The mission items a simulated vehicle stores and flies, as MAVLink carries them.

The simulator's own representation (it speaks MAVLink like a real vehicle and knows
nothing of how its mission was made): one frozen dataclass with the fields of
``MISSION_ITEM_INT``, in its order. ``x``/``y`` are latitude/longitude in degE7 in the
global frames, ``z`` the altitude in metres: above mean sea level in
:data:`AMSL_FRAMES`, above home in the relative frames, and above home in the terrain
frames too (the simulator's ground is flat at home's altitude). Frame and mission-type
numbers are pymavlink's ``MAV_FRAME`` / ``MAV_MISSION_TYPE``.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.validation import check_number

# MAV_FRAME
FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL  # 0: AMSL
FRAME_MISSION = mavlink.MAV_FRAME_MISSION  # 2: no position (do / condition items)
FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT  # 3
FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT  # 5: AMSL
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # 6
FRAME_GLOBAL_TERRAIN_ALT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT  # 10
FRAME_GLOBAL_TERRAIN_ALT_INT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT  # 11
#: frames whose ``z`` is metres above mean sea level
AMSL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_INT)
#: frames whose ``z`` is metres above the terrain (flown as above home: flat ground)
TERRAIN_FRAMES = (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT)
#: frames a mission upload may use (any other is answered MAV_MISSION_UNSUPPORTED_FRAME)
SUPPORTED_FRAMES = (FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                    FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT,
                    FRAME_GLOBAL_TERRAIN_ALT_INT)

# MAV_MISSION_TYPE
MISSION_TYPE_MISSION = mavlink.MAV_MISSION_TYPE_MISSION  # 0
MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE  # 1
MISSION_TYPE_RALLY = mavlink.MAV_MISSION_TYPE_RALLY  # 2
MISSION_TYPE_ALL = mavlink.MAV_MISSION_TYPE_ALL  # 255: only in MISSION_CLEAR_ALL
#: the lists a vehicle keeps
MISSION_TYPES = (MISSION_TYPE_MISSION, MISSION_TYPE_FENCE, MISSION_TYPE_RALLY)

# the integer fields and their wire ranges (uint8 / uint16 / int32)
_INT_FIELDS = (("seq", 0, 65535), ("frame", 0, 255), ("command", 0, 65535),
               ("current", 0, 255), ("autocontinue", 0, 255), ("x", -2**31, 2**31 - 1),
               ("y", -2**31, 2**31 - 1), ("mission_type", 0, 255))


@dataclass(frozen=True)
class MissionItem:
    """One mission item, as MISSION_ITEM_INT carries it (``param1..4`` may be NaN)."""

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

    def __post_init__(self) -> None:
        for name, lo, hi in _INT_FIELDS:
            check_number(f"mission item {name}", getattr(self, name), lo=lo, hi=hi,
                         integer=True)

    @classmethod
    def from_msg(cls, m) -> "MissionItem":
        """The item of a received MISSION_ITEM_INT message (pymavlink)."""
        return cls(seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                   autocontinue=m.autocontinue, param1=m.param1, param2=m.param2,
                   param3=m.param3, param4=m.param4, x=m.x, y=m.y, z=m.z,
                   mission_type=getattr(m, "mission_type", MISSION_TYPE_MISSION))

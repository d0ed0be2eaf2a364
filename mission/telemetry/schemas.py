"""JSON schemas of the flight log's channels, as named constants.

The three ``foxglove.*`` schemas follow Foxglove's published JSON schemas
(``foxglove/foxglove-sdk``, ``schemas/jsonschema/*.json``) field for field, with the
optional newer fields Colony never writes left out (``heading``/``velocity``/``metadata`` of
LocationFix, ``message_id``/``lineage`` of PoseInFrame); Foxglove's Map, 3D and Log panels
read these channels as they are. The ``colony.*`` schemas are Colony's own, one per
telemetry stream; their field names carry units (``voltage_v``, ``pitch_deg``).

Every message has a ``timestamp`` ``{sec, nsec}`` in the log's time base (the same value
as the MCAP message's ``log_time``; see :mod:`mission.telemetry.topics`).
"""

from __future__ import annotations

import json
from typing import Any

from mission.telemetry.scene_schemas import SCENE_UPDATE, SCENE_UPDATE_NAME  # noqa: F401 (re-exported)

#: MCAP schema encoding of every channel (Foxglove's name for JSON Schema).
SCHEMA_ENCODING = "jsonschema"
#: MCAP message encoding of every channel.
MESSAGE_ENCODING = "json"
#: MCAP header profile: empty is the documented choice for JSON-encoded logs.
PROFILE = ""

_TIME: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "required": ["sec", "nsec"],
}

_VECTOR3: dict[str, Any] = {
    "title": "foxglove.Vector3",
    "type": "object",
    "properties": {
        "x": {"type": "number", "description": "x coordinate length"},
        "y": {"type": "number", "description": "y coordinate length"},
        "z": {"type": "number", "description": "z coordinate length"},
    },
    "required": ["x", "y", "z"],
}

_QUATERNION: dict[str, Any] = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {
        "x": {"type": "number", "description": "x value"},
        "y": {"type": "number", "description": "y value"},
        "z": {"type": "number", "description": "z value"},
        "w": {"type": "number", "description": "w value"},
    },
    "required": ["x", "y", "z", "w"],
}

_COLOR: dict[str, Any] = {
    "title": "foxglove.Color",
    "description": "Color used to visualize the location",
    "type": "object",
    "properties": {c: {"type": "number", "minimum": 0, "maximum": 1} for c in "rgba"},
    "required": ["r", "g", "b", "a"],
}

LOCATION_FIX_NAME = "foxglove.LocationFix"
LOCATION_FIX: dict[str, Any] = {
    "title": LOCATION_FIX_NAME,
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of the message"},
        "frame_id": {"type": "string", "description": "Frame for the sensor."},
        "latitude": {"type": "number", "description": "Latitude in degrees"},
        "longitude": {"type": "number", "description": "Longitude in degrees"},
        "altitude": {"type": "number", "description": "Altitude in meters (AMSL)"},
        "position_covariance": {
            "type": "array",
            "items": {"type": "number"},
            "minItems": 9,
            "maxItems": 9,
            "description": "Position covariance (m^2), ENU, row-major.",
        },
        "position_covariance_type": {
            "title": "foxglove.PositionCovarianceType",
            "oneOf": [
                {"title": "UNKNOWN", "const": 0},
                {"title": "APPROXIMATED", "const": 1},
                {"title": "DIAGONAL_KNOWN", "const": 2},
                {"title": "KNOWN", "const": 3},
            ],
        },
        "color": _COLOR,
    },
    "required": [
        "timestamp",
        "frame_id",
        "latitude",
        "longitude",
        "altitude",
        "position_covariance",
        "position_covariance_type",
    ],
}

POSE_IN_FRAME_NAME = "foxglove.PoseInFrame"
POSE_IN_FRAME: dict[str, Any] = {
    "title": POSE_IN_FRAME_NAME,
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of pose"},
        "frame_id": {
            "type": "string",
            "description": "Frame of reference for pose position and orientation",
        },
        "pose": {
            "title": "foxglove.Pose",
            "type": "object",
            "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
            "required": ["position", "orientation"],
        },
    },
    "required": ["timestamp", "frame_id", "pose"],
}

FRAME_TRANSFORM_NAME = "foxglove.FrameTransform"
FRAME_TRANSFORM: dict[str, Any] = {
    "title": FRAME_TRANSFORM_NAME,
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of transform"},
        "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
        "child_frame_id": {"type": "string", "description": "Name of the child frame"},
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}

LOG_NAME = "foxglove.Log"
#: foxglove.Log levels.
LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
LOG: dict[str, Any] = {
    "title": LOG_NAME,
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of log message"},
        "level": {
            "title": "foxglove.LogLevel",
            "oneOf": [{"title": k, "const": v} for k, v in LOG_LEVELS.items()],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}


def _colony(name: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "title": name,
        "description": description,
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "drone_id": {"type": "integer", "minimum": 1},
            **properties,
        },
        "required": ["timestamp", "drone_id", *properties],
        "additionalProperties": False,
    }


_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}

BATTERY_NAME = "colony.Battery"
BATTERY = _colony(
    BATTERY_NAME,
    "Battery state (MAVLink BATTERY_STATUS / SYS_STATUS as MAVSDK reports it)",
    {
        "voltage_v": _NUM_OR_NULL,
        "remaining_percent": {"type": ["number", "null"], "minimum": 0, "maximum": 100},
    },
)

FLIGHT_MODE_NAME = "colony.FlightMode"
FLIGHT_MODE = _colony(
    FLIGHT_MODE_NAME,
    "Flight mode as MAVSDK names it (HOLD, MISSION, RETURN_TO_LAUNCH, LAND, ...)",
    {"mode": {"type": "string"}},
)

ARMED_NAME = "colony.ArmedState"
ARMED = _colony(
    ARMED_NAME,
    "Armed and in-air state",
    {"armed": {"type": "boolean"}, "in_air": {"type": ["boolean", "null"]}},
)

MISSION_PROGRESS_NAME = "colony.MissionProgress"
MISSION_PROGRESS = _colony(
    MISSION_PROGRESS_NAME,
    "Mission progress: current is the raw MAVLink seq of the item being flown, total the "
    "number of items; sortie is 1-based",
    {
        "sortie": {"type": "integer", "minimum": 1},
        "current": {"type": "integer"},
        "total": {"type": "integer", "minimum": 0},
    },
)

GIMBAL_NAME = "colony.GimbalAttitude"
GIMBAL = _colony(
    GIMBAL_NAME,
    "Gimbal attitude: pitch (negative down) and yaw relative to the vehicle's heading",
    {"roll_deg": _NUM_OR_NULL, "pitch_deg": _NUM, "yaw_deg": _NUM},
)

ATTITUDE_NAME = "colony.Attitude"
ATTITUDE = _colony(
    ATTITUDE_NAME,
    "The vehicle's attitude as the autopilot reported it (mission.telemetry.attitude): "
    "heading_deg the compass heading of the nose in [0, 360), pitch_deg nose up positive, "
    "roll_deg right wing down positive; source the message it came from (quaternion: "
    "ATTITUDE_QUATERNION, euler: ATTITUDE, heading: GLOBAL_POSITION_INT.hdg with roll and "
    "pitch taken as level); vehicle_time_s the autopilot's own timestamp of it "
    "(time_boot_ms, seconds; simulated time in the simulator; null when not given)",
    {
        "roll_deg": _NUM,
        "pitch_deg": _NUM,
        "heading_deg": {"type": "number", "minimum": 0, "exclusiveMaximum": 360},
        "source": {"enum": ["quaternion", "euler", "heading"]},
        "vehicle_time_s": _NUM_OR_NULL,
    },
)

PHOTO_NAME = "colony.Photo"
PHOTO = _colony(
    PHOTO_NAME,
    "A photo the camera reported (MAVLink CAMERA_IMAGE_CAPTURED). latitude, longitude, "
    "altitude (AMSL): where it was taken. camera_q_ned: the camera's attitude in the earth "
    "frame from CAMERA_IMAGE_CAPTURED.q, [w, x, y, z] rotating the camera frame (x the "
    "optical axis, y right, z down) into north-east-down; [1, 0, 0, 0] is a level camera "
    "looking north; null if the camera sent none. camera_heading_deg (compass bearing of "
    "the optical axis, [0, 360); straight down: of the image's top edge), camera_pitch_deg "
    "(elevation of the optical axis, negative down) and camera_roll_deg derive from it. "
    "gimbal_pitch_deg / gimbal_yaw_deg: the gimbal relative to the vehicle's nose. "
    "vehicle_time_s: the autopilot's timestamp of the shot (time_boot_ms, seconds)",
    {
        "index": {"type": "integer"},
        "latitude": _NUM,
        "longitude": _NUM,
        "altitude": _NUM,
        "relative_altitude_m": _NUM_OR_NULL,
        "gimbal_pitch_deg": _NUM_OR_NULL,
        "gimbal_yaw_deg": _NUM_OR_NULL,
        "success": {"type": "boolean"},
        "camera_q_ned": {"type": ["array", "null"], "items": _NUM, "minItems": 4, "maxItems": 4},
        "camera_heading_deg": {"type": ["number", "null"], "minimum": 0, "exclusiveMaximum": 360},
        "camera_pitch_deg": {"type": ["number", "null"], "minimum": -90, "maximum": 90},
        "camera_roll_deg": _NUM_OR_NULL,
        "vehicle_time_s": _NUM_OR_NULL,
    },
)

#: Every schema by its MCAP schema name.
ALL: dict[str, dict[str, Any]] = {
    s["title"]: s
    for s in (
        LOCATION_FIX,
        POSE_IN_FRAME,
        FRAME_TRANSFORM,
        LOG,
        BATTERY,
        FLIGHT_MODE,
        ARMED,
        MISSION_PROGRESS,
        GIMBAL,
        ATTITUDE,
        PHOTO,
        SCENE_UPDATE,
    )
}


def schema_bytes(name: str) -> bytes:
    """The schema ``name`` as the UTF-8 JSON stored in the MCAP schema record."""
    return json.dumps(ALL[name], separators=(",", ":"), sort_keys=True).encode()

"""The flight log's layout: one MCAP file per flight, its topics and their schemas.

Topics (``N`` is the drone id, 1-based, as in ``uavN.plan``):

==========================  ==========================  ===================================
topic                       schema                      content
==========================  ==========================  ===================================
``/uavN/location``          ``foxglove.LocationFix``    WGS-84 position, altitude AMSL
``/uavN/pose``              ``foxglove.PoseInFrame``    ENU position around the plan's
                                                        origin (frame ``enu``) + the
                                                        latest attitude (body FLU -> ENU)
``/uavN/attitude``          ``colony.Attitude``         every attitude sample: heading,
                                                        pitch, roll, source, autopilot time
``/uavN/battery``           ``colony.Battery``          voltage, remaining percent
``/uavN/flight_mode``       ``colony.FlightMode``       on every change
``/uavN/armed``             ``colony.ArmedState``       armed / in air, on every change
``/uavN/mission``           ``colony.MissionProgress``  current item / total, sortie
``/uavN/gimbal``            ``colony.GimbalAttitude``   gimbal pitch / yaw
``/uavN/photo``             ``colony.Photo``            every photo the camera reported,
                                                        with the camera's earth-frame
                                                        attitude (CAMERA_IMAGE_CAPTURED.q)
``/events``                 ``foxglove.Log``            fleet events: pauses, link loss, ...
==========================  ==========================  ===================================

Attachments: the ``.plan`` files flown (``uavN.plan``, ``uavN_sK.plan``), ``missions.json``,
``report.json`` (the plan's camera and coverage estimate), ``scenario.yaml`` when the plan
has one, and ``model.ply`` (up to 20 MiB), so a log alone is enough for ``replay-flight``
and its flown coverage. Schema encoding
``jsonschema``, message encoding ``json`` (:mod:`mission.telemetry.schemas`). Times are
nanoseconds in the writer's time base (``log_time`` = message ``timestamp``): a flight
logs on a clock that runs ``speedup`` times faster than the wall clock in the simulator
(:mod:`mission.flight.clock`), so durations in the log are flight (simulated) durations.
Written by :mod:`mission.telemetry.writer`, read by :mod:`mission.telemetry.reader`.
"""

from __future__ import annotations

from mission.telemetry import schemas as S

EVENTS_TOPIC = "/events"
#: The frame of ``/uavN/pose``: east, north, up around the plan's origin.
ENU_FRAME = "enu"

#: Stream name -> schema name, for the per-drone topics ``/uavN/<stream>``.
DRONE_STREAMS: dict[str, str] = {
    "location": S.LOCATION_FIX_NAME,
    "pose": S.POSE_IN_FRAME_NAME,
    "battery": S.BATTERY_NAME,
    "flight_mode": S.FLIGHT_MODE_NAME,
    "armed": S.ARMED_NAME,
    "mission": S.MISSION_PROGRESS_NAME,
    "gimbal": S.GIMBAL_NAME,
    "attitude": S.ATTITUDE_NAME,
    "photo": S.PHOTO_NAME,
}


def drone_topic(drone_id: int, stream: str) -> str:
    """The topic of one drone's stream: ``/uav3/location``."""
    return f"/uav{drone_id}/{stream}"


def drone_of_topic(topic: str) -> int | None:
    """The drone id of a per-drone topic (``/uav3/location`` -> 3), else None."""
    parts = topic.split("/")
    if len(parts) == 3 and parts[1].startswith("uav") and parts[1][3:].isdigit():
        return int(parts[1][3:])
    return None

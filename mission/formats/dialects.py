"""Mission items of one drone's sortie, in the autopilot's dialect.

Both dialects fly the same waypoints; the vehicle profile picks the commands.

ArduPilot (``firmwareType`` 3; the 3DR Solo)::

    NAV_TAKEOFF (22)                        climb above the launch point
    per following waypoint:
      DO_CHANGE_SPEED (178)                 p1 = 1 (ground speed), p2 = this leg's speed
      CONDITION_YAW (115)                   p1 = compass heading, p2 = yaw rate, p4 = 0 absolute
      DO_MOUNT_CONTROL (205)                p1 = gimbal pitch, p3 = gimbal yaw (0: no yaw axis), p7 = mode 2
      NAV_WAYPOINT (16)                     p1 = hold (whole seconds), frame 3
      DO_DIGICAM_CONTROL (203) p5 = 1       or IMAGE_START_CAPTURE (2000) p3 = 1: the photo
    NAV_LAND (21)                           on the own launch point

    (CONDITION_YAW and DO_MOUNT_CONTROL only when the heading / pitch changes.)

    Ordering: ArduPilot runs the DO/condition commands that follow a NAV command once
    that NAV command is complete (after its hold time), one after another, while the next
    leg starts. So the photo right after NAV_WAYPOINT k is taken at viewpoint k after the
    hold, and the speed, heading and gimbal for leg k + 1 are set while leaving k. (The
    vehicle keeps the CONDITION_YAW heading during the leg because the command is started
    after the next waypoint; setting WP_YAW_BEHAVIOR = 0 on the vehicles makes sure.)

PX4 (``firmwareType`` 12)::

    NAV_TAKEOFF, then per waypoint DO_CHANGE_SPEED, DO_GIMBAL_MANAGER_PITCHYAW (1000;
    p1 pitch, p2 gimbal yaw relative to the vehicle (0 without a yaw axis), p5 flags 0),
    NAV_WAYPOINT with the heading in p4, IMAGE_START_CAPTURE (or DO_DIGICAM_CONTROL), and
    NAV_LAND.

Frames: positions in frame 3 (global, altitude relative to the drone's own home: its
launch point), commands in frame 2 (mission). Home is not an item (see
:mod:`mission.formats.plan_file`).
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.paths.geodetic import GeoOrigin, model_to_geodetic, model_yaw_to_bearing_deg
from mission.formats.plan_items import FRAME_GLOBAL_RELATIVE_ALT, FRAME_MISSION, Plan, PlanItem

# MAVLink ids from pymavlink's ardupilotmega dialect (a superset of common): one source
# of truth for the command numbers written here and checked by mission.formats.plan_file.
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
CONDITION_YAW = mavlink.MAV_CMD_CONDITION_YAW
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
DO_DIGICAM_CONTROL = mavlink.MAV_CMD_DO_DIGICAM_CONTROL
DO_MOUNT_CONTROL = mavlink.MAV_CMD_DO_MOUNT_CONTROL
DO_GIMBAL_MANAGER_PITCHYAW = mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
IMAGE_START_CAPTURE = mavlink.MAV_CMD_IMAGE_START_CAPTURE
NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF})
MAV_MOUNT_MODE_MAVLINK_TARGETING = mavlink.MAV_MOUNT_MODE_MAVLINK_TARGETING
SPEED_TYPE_GROUND = mavlink.SPEED_TYPE_GROUNDSPEED
VEHICLE_TYPE_QUADROTOR = mavlink.MAV_TYPE_QUADROTOR
NAN = math.nan

#: Heading / pitch changes smaller than this reuse the previous command.
ANGLE_TOL_DEG = 0.05


def _angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _aim_changed(pitch: float, gyaw: float, last_pitch: float, last_gyaw: float) -> bool:
    return abs(pitch - last_pitch) > ANGLE_TOL_DEG or _angle_diff_deg(gyaw, last_gyaw) > ANGLE_TOL_DEG


def sortie_items(
    sortie,
    drone: int,
    *,
    profile,
    origin: GeoOrigin,
    fence: dict | None = None,
) -> tuple[Plan, np.ndarray, dict]:
    """The Plan of drone ``drone`` (0-based) for one sortie.

    Parameters
    ----------
    sortie : mission.paths.sorties.SortiePath
    drone : int
    profile : VehicleProfile
    origin : GeoOrigin
    fence : dict or None
        Geofence as :class:`Plan` stores it (``{"polygons": [...], "circles": []}``).

    Returns
    -------
    plan : Plan
    nav_seq : (m,) int
        Index in ``plan.items`` of each waypoint's NAV item (-1 for the launch point).
    geo : dict
        ``lat_deg``, ``lon_deg``, ``alt_amsl_m``, ``rel_alt_m``, ``bearing_deg`` arrays (m,).
    """
    pts = sortie.points_m[drone]
    m = len(pts)
    lat, lon, alt = model_to_geodetic(pts, origin)
    rel = pts[:, 2] - pts[0, 2]
    bearing = model_yaw_to_bearing_deg(sortie.yaw_rad[drone], origin)
    px4 = profile.autopilot == "px4"
    photo_cmd = profile.photo
    items: list[PlanItem] = []
    nav_seq = np.full(m, -1, dtype=np.int64)

    def e7(v: float) -> int:
        return int(round(float(v) * 1e7))

    def add(command: int, frame: int, p=(0.0, 0.0, 0.0, 0.0), x: int = 0, y: int = 0, z: float = 0.0) -> int:
        items.append(
            PlanItem(
                seq=len(items),
                frame=frame,
                command=command,
                current=1 if not items else 0,
                autocontinue=1,
                param1=float(p[0]),
                param2=float(p[1]),
                param3=float(p[2]),
                param4=float(p[3]),
                x=int(x),
                y=int(y),
                z=float(z),
            )
        )
        return len(items) - 1

    photos = 0
    last_yaw: float | None = None
    last_pitch: float | None = None
    last_gyaw = 0.0
    for w in range(1, m):
        kind = sortie.kinds[w]
        if kind == "takeoff":
            nav_seq[w] = add(NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, NAN), e7(lat[w]), e7(lon[w]), rel[w])
            continue
        speed = float(sortie.timing.speed_m_s[drone, w - 1])
        add(DO_CHANGE_SPEED, FRAME_MISSION, (SPEED_TYPE_GROUND, round(speed, 3), -1.0, 0.0))
        yaw_deg = float(bearing[w])
        pitch = float(sortie.gimbal_pitch_deg[drone, w])
        gyaw = float(sortie.gimbal_yaw_deg[drone, w])
        if kind == "land":
            nav_seq[w] = add(NAV_LAND, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, NAN), e7(lat[w]), e7(lon[w]), 0.0)
            continue
        if px4:
            if last_pitch is None or _aim_changed(pitch, gyaw, last_pitch, last_gyaw):
                add(DO_GIMBAL_MANAGER_PITCHYAW, FRAME_MISSION, (round(pitch, 3), round(gyaw, 3), NAN, NAN), 0, 0, 0.0)
                last_pitch, last_gyaw = pitch, gyaw
        else:
            if last_yaw is None or _angle_diff_deg(yaw_deg, last_yaw) > ANGLE_TOL_DEG:
                add(CONDITION_YAW, FRAME_MISSION, (round(yaw_deg, 3), profile.yaw_rate_deg_s, 0.0, 0.0))
                last_yaw = yaw_deg
            if last_pitch is None or _aim_changed(pitch, gyaw, last_pitch, last_gyaw):
                add(DO_MOUNT_CONTROL, FRAME_MISSION, (round(pitch, 3), 0.0, round(gyaw, 3), 0.0), 0, 0,
                    MAV_MOUNT_MODE_MAVLINK_TARGETING)
                last_pitch, last_gyaw = pitch, gyaw
        hold = float(sortie.hold_s[drone, w])
        nav_seq[w] = add(
            NAV_WAYPOINT,
            FRAME_GLOBAL_RELATIVE_ALT,
            (hold, 0.0, 0.0, round(yaw_deg, 3) if px4 else NAN),
            e7(lat[w]),
            e7(lon[w]),
            round(float(rel[w]), 3),
        )
        if sortie.photo[drone, w]:
            photos += 1
            if photo_cmd == "digicam":
                add(DO_DIGICAM_CONTROL, FRAME_MISSION, (0.0, 0.0, 0.0, 0.0), 1, 0, 0.0)
            else:
                add(IMAGE_START_CAPTURE, FRAME_MISSION, (0.0, 0.0, 1.0, float(photos)), 0, 0, 0.0)
    plan = Plan(
        items=tuple(items),
        home=(round(float(lat[0]), 8), round(float(lon[0]), 8), round(float(alt[0]), 3)),
        firmware_type=profile.firmware_type,
        vehicle_type=VEHICLE_TYPE_QUADROTOR,
        cruise_speed_m_s=float(profile.cruise_speed_m_s),
        hover_speed_m_s=float(profile.cruise_speed_m_s),
        fence=fence or {},
    )
    geo = {"lat_deg": lat, "lon_deg": lon, "alt_amsl_m": alt, "rel_alt_m": rel, "bearing_deg": bearing}
    return plan, nav_seq, geo


__all__ = ["sortie_items", "NAV_COMMANDS"]

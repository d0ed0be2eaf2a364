"""Mission items of one drone's sortie, in the autopilot's dialect.

Both dialects fly the same waypoints; the vehicle profile picks the commands, and
:class:`mission.paths.settle.AimPlan` (computed with the sortie) says how each waypoint
is aimed. Every item below is listed with the firmware behaviour it relies on.

ArduPilot (``firmwareType`` 3; the 3DR Solo), ``vehicle.aim: roi`` (default)::

    NAV_TAKEOFF (22)                        climb above the launch point (yaw held)
    per photo waypoint:
      DO_CHANGE_SPEED (178)                 p1 = 1 (ground speed), p2 = this leg's speed
      DO_SET_ROI (201)                      p1 = 3 (MAV_ROI_LOCATION), x/y/z = a point on the
                                            planned optical axis, frame 3 (mission.paths.settle)
      [CONDITION_YAW (115)]                 only with a panning mount (gimbal_yaw): the nose
      NAV_WAYPOINT (16)                     p1 = hold (whole seconds: settle + hold_s), frame 3
      DO_DIGICAM_CONTROL (203) p5 = 1       or IMAGE_START_CAPTURE (2000) p3 = 1: the photo
    per other waypoint (transit, detour, return):
      DO_CHANGE_SPEED (178)
      [DO_SET_ROI (201) all zero]           clears the ROI, if one is active
      [DO_MOUNT_CONTROL (205)]              p1 = pitch, p3 = yaw (0; a panning mount: its yaw), p7 = 2 (MAVLink
                                            targeting); when the pitch changes or an ROI was cleared
      CONDITION_YAW (115)                   p1 = compass heading, p2 = yaw rate, p3 = 0, p4 = 0 absolute
      NAV_WAYPOINT (16)
    [DO_SET_ROI all zero] NAV_LAND (21)     on the own launch point

``vehicle.aim: heading`` writes the second form at every waypoint (and the photo after
the photo waypoints); PX4 is described at the end.

Firmware behaviour relied on (ArduCopter 3.3-3.5, the Solo's generation; 4.x; master):

* **Scheduling** (AP_Mission ``advance_current_nav_cmd`` / ``update``, the same in 3.x
  and 4.x; reproduced by ``sim.executor``): when NAV k completes (after its hold) the
  first DO item after it is started at once, *before* NAV k + 1 starts; the remaining DO
  items before NAV k + 1 then run one per update while it flies; a DO item still running
  when the NAV item completes is abandoned. So the photo right after NAV k is taken at k
  after the hold, and the aim items of waypoint k + 1 (never the first DO item: the photo
  or DO_CHANGE_SPEED is) run after its waypoint start.
* **Waypoint start resets the yaw unless an ROI is active**: ArduCopter 3.3/3.4/3.5
  ``Copter::auto_wp_start`` (``control_auto.cpp``): ``if (auto_yaw_mode != AUTO_YAW_ROI)
  set_auto_yaw_mode(get_default_auto_yaw_mode(false))``; 3.6 ``FlightMode_AUTO::wp_start``
  the same; master ``ModeAuto::wp_start`` (``mode_auto.cpp``) also keeps a FIXED
  (CONDITION_YAW) yaw when WP_YAW_BEHAVIOR = 0. With WP_YAW_BEHAVIOR = 0 the 3.x default
  is HOLD of the current, possibly half-turned, heading. That is why a CONDITION_YAW
  written only where the heading changes (this dialect before issue 13) was lost at the
  next waypoint start: 16 of 44 wall photos of the built-in scenario up to 90 deg off.
* **ROI**: ``DO_SET_ROI`` (201) starts ``do_roi`` on every version (3.x
  ``Copter::do_roi`` -> ``set_auto_yaw_roi``; master ``ModeAuto::start_command`` ->
  ``do_roi`` -> ``AutoYaw::set_roi``, ``autoyaw.cpp``). DO_SET_ROI_LOCATION (195) and
  DO_SET_ROI_NONE (197) exist only in 4.x's ``start_command``; 3.x skips them, hence
  201 for both setting and clearing. A non-zero location: when the mount has no pan
  control (``!camera_mount.has_pan_control()``; the Solo gimbal's ``AP_Mount_SoloGimbal``
  returns false) or there is no mount (``HAL_MOUNT_ENABLED`` / ``MOUNT`` off), the yaw
  mode becomes ROI: every loop the heading target is the bearing from the vehicle to the
  ROI (3.x ``get_roi_yaw``, master ``AutoYaw::roi_yaw``), slewed at ATC_SLEW_YAW; in
  every case the mount gets ``set_roi_target`` (MAV_MOUNT_MODE_GPS_POINT: it pitches,
  and pans if it can, toward the location, ``AP_Mount_Backend::calc_angle_to_location``:
  in 3.x ``target.alt - current_loc.alt`` with both above home, so the ROI is written in
  frame 3, relative altitude). An ROI survives every waypoint start (above). The zero
  location (lat, lon, alt all 0) turns it off: yaw back to the WP_YAW_BEHAVIOR default,
  the mount back to its default mode (3.x ``set_mode_to_default``, master
  ``clear_roi_target``). Entering AUTO clears an ROI left from a previous run (3.x
  ``auto_init`` / 3.6 ``FlightMode_AUTO::init``, master ``ModeAuto::init``: ROI -> HOLD).
* **The ROI point** is on the drone's own planned optical axis, so from the planned
  position its bearing and elevation are the planned heading and pitch; steep looks
  move it out along the axis, a look straight down is aimed 89 deg down
  (:func:`mission.paths.settle.roi_points`). No mount command follows an ROI (it would
  take the mount out of GPS-point mode).
* **DO_MOUNT_CONTROL** p3 (yaw) on a mount without pan control differs by version:
  3.3-3.5 ``Copter::do_mount_control`` only passes the angles to the mount
  (``set_angle_targets``); 3.6-4.5 also turn the *vehicle* to p3 as an absolute heading
  (PR 7446, ``auto_yaw.set_yaw_angle_rate``); master treats p3 as a body-frame offset
  (PR 27071, ``set_yaw_angle_offset_deg``). p3 = 0 is right for 3.x and master; on
  3.6-4.5 it points the nose north until the CONDITION_YAW that always follows it
  takes over. So a mount command is written only at heading-aimed waypoints, always
  before their CONDITION_YAW, and the settle model (:mod:`mission.paths.settle`) starts
  such legs from an unknown heading in the heading scheme.
* **CONDITION_YAW**: absolute heading p1, rate p2 (master ``AutoYaw::set_fixed_yaw``:
  ``MIN(ATC_SLEW_YAW, p2)``, 0 = ATC_SLEW_YAW; 3.3-3.5 turn at ATC_SLEW_YAW whatever p2
  says), direction p3 = 0 (the short way). Its verify re-asserts the FIXED yaw every
  update until the heading is within 2 deg (master ``verify_yaw``) and blocks the DO items
  after it, so it is the last aim item. It runs after the waypoint start (scheduling,
  above), so the reset cannot undo it; it is re-issued at every heading-aimed waypoint.
* **Hold**: NAV_WAYPOINT p1 is stored as an integer (AP_Mission ``cmd.p1``, uint16) and
  counted in whole seconds from arrival (``ModeAuto::verify_nav_wp``:
  ``(millis() - loiter_time) / 1000 >= loiter_time_max``); the settle hold is rounded up.

Compared on the simulator's photo records (``bench/aim_heading.py``, speedup 40, on the
built-in scenario and the Turtle Tower, each on the simulated ArduCopter 3.5, 4.5 and
master): both schemes take every photo within 0.4 deg of the planned bearing when the
flight runs through, and the Turtle Tower's flight is 7 s shorter with the ROI (its
steep and roof looks need no mount command, which on 3.6-4.5 costs a turn from north).
They differ when the fleet pauses and resumes a drone (it ran ahead): ArduCopter then
drops the aim of the waypoint being flown, and :mod:`mission.flight.reaim` sends it again;
an ROI keeps aiming from wherever the drone is, whenever the copy arrives, while a
CONDITION_YAW heading copied before the resumed waypoint start is reset by it. Measured
before that second copy: 1-3 Turtle Tower photos up to 160 deg off in the heading
scheme, against 0-1 with the ROI. The ROI is the default; ``vehicle.aim: heading``
stays for comparison.

PX4 (``firmwareType`` 12)::

    NAV_TAKEOFF, then per waypoint DO_CHANGE_SPEED, DO_GIMBAL_MANAGER_PITCHYAW (1000;
    p1 pitch, p2 gimbal yaw relative to the vehicle (0 without a yaw axis), p5 flags 0)
    when the pitch or the gimbal yaw changes, NAV_WAYPOINT with the heading in p4,
    IMAGE_START_CAPTURE (or DO_DIGICAM_CONTROL), and NAV_LAND.

Frames: positions in frame 3 (global, altitude relative to the drone's own home: its
launch point), commands in frame 2 (mission). Home is not an item (see
:mod:`mission.formats.plan_file`).
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.formats.plan_items import (
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    Plan,
    PlanItem,
)
from mission.paths.geodetic import (
    GeoOrigin,
    model_to_geodetic,
    model_yaw_to_bearing_deg,
)
from mission.paths.settle import AimPlan, aim_plan, per_drone
from mission.paths.sorties import DEFAULT_AIM_DISTANCE_M

# MAVLink ids from pymavlink's ardupilotmega dialect (a superset of common): one source
# of truth for the command numbers written here and checked by mission.formats.plan_file.
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
CONDITION_YAW = mavlink.MAV_CMD_CONDITION_YAW
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
DO_DIGICAM_CONTROL = mavlink.MAV_CMD_DO_DIGICAM_CONTROL
DO_MOUNT_CONTROL = mavlink.MAV_CMD_DO_MOUNT_CONTROL
DO_SET_ROI = mavlink.MAV_CMD_DO_SET_ROI
DO_GIMBAL_MANAGER_PITCHYAW = mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
IMAGE_START_CAPTURE = mavlink.MAV_CMD_IMAGE_START_CAPTURE
NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF})
MAV_MOUNT_MODE_MAVLINK_TARGETING = mavlink.MAV_MOUNT_MODE_MAVLINK_TARGETING
MAV_ROI_NONE = mavlink.MAV_ROI_NONE
MAV_ROI_LOCATION = mavlink.MAV_ROI_LOCATION
SPEED_TYPE_GROUND = mavlink.SPEED_TYPE_GROUNDSPEED
VEHICLE_TYPE_QUADROTOR = mavlink.MAV_TYPE_QUADROTOR
NAN = math.nan
#: A gimbal yaw change smaller than this reuses the last mount command.
GIMBAL_YAW_TOL_DEG = 0.05


def sortie_aim(sortie, profile) -> AimPlan:
    """The sortie's :class:`AimPlan` (computed again, at the default camera distance, for
    a sortie built by hand without one)."""
    if getattr(sortie, "aim", None) is not None:
        return sortie.aim
    return aim_plan(sortie.points_m, sortie.yaw_rad, sortie.gimbal_pitch_deg, sortie.photo, sortie.kinds,
                    sortie.timing, profile, distance_m=DEFAULT_AIM_DISTANCE_M,
                    gimbal_yaw_deg=getattr(sortie, "gimbal_yaw_deg", None))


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
        Its ``yaw_rad``, ``gimbal_pitch_deg`` and ``photo`` may be the formation's (m,) or
        each drone's own (n_uav, m).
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
    n_uav = sortie.points_m.shape[0]
    pts = sortie.points_m[drone]
    m = len(pts)
    yaw = per_drone(sortie.yaw_rad, n_uav)[drone]
    pitch_all = per_drone(sortie.gimbal_pitch_deg, n_uav)[drone]
    photo = per_drone(sortie.photo, n_uav)[drone]
    gyaw_src = getattr(sortie, "gimbal_yaw_deg", None)
    gyaw_all = np.zeros(m) if gyaw_src is None else per_drone(np.asarray(gyaw_src, float), n_uav)[drone]
    aim = sortie_aim(sortie, profile)
    lat, lon, alt = model_to_geodetic(pts, origin)
    rel = pts[:, 2] - pts[0, 2]
    bearing = model_yaw_to_bearing_deg(yaw, origin)
    roi_ok = aim.roi[drone]
    roi_pts = np.where(roi_ok[:, None], aim.roi_m[drone], pts)
    roi_lat, roi_lon, _ = model_to_geodetic(roi_pts, origin)
    roi_rel = roi_pts[:, 2] - pts[0, 2]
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

    def clear_roi() -> None:
        add(DO_SET_ROI, FRAME_GLOBAL_RELATIVE_ALT, (MAV_ROI_NONE, 0.0, 0.0, 0.0), 0, 0, 0.0)

    photos = 0
    roi_active = False
    last_gyaw = 0.0
    for w in range(1, m):
        kind = sortie.kinds[w]
        if kind == "takeoff":
            nav_seq[w] = add(NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, NAN), e7(lat[w]), e7(lon[w]), rel[w])
            continue
        speed = float(sortie.timing.speed_m_s[drone, w - 1])
        add(DO_CHANGE_SPEED, FRAME_MISSION, (SPEED_TYPE_GROUND, round(speed, 3), -1.0, 0.0))
        yaw_deg = round(float(bearing[w]), 3)
        pitch = round(float(pitch_all[w]), 3)
        # gimbal yaw relative to the nose (clockwise; only a gimbal with a yaw axis has one)
        gyaw = round(float(gyaw_all[w]), 3) if profile.gimbal_yaw else 0.0
        if kind == "land":
            if roi_active:
                clear_roi()
                roi_active = False
            nav_seq[w] = add(NAV_LAND, FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, NAN), e7(lat[w]), e7(lon[w]), 0.0)
            continue
        if px4:
            if aim.mount[drone, w] or abs(gyaw - last_gyaw) > GIMBAL_YAW_TOL_DEG:
                add(DO_GIMBAL_MANAGER_PITCHYAW, FRAME_MISSION, (pitch, gyaw, NAN, NAN), 0, 0, 0.0)
                last_gyaw = gyaw
        elif roi_ok[w]:
            add(DO_SET_ROI, FRAME_GLOBAL_RELATIVE_ALT, (MAV_ROI_LOCATION, 0.0, 0.0, 0.0), e7(roi_lat[w]),
                e7(roi_lon[w]), round(float(roi_rel[w]), 3))
            roi_active = True
            if profile.gimbal_yaw:  # the mount pans to the ROI; the nose faces the surface
                add(CONDITION_YAW, FRAME_MISSION, (yaw_deg, profile.yaw_rate_deg_s, 0.0, 0.0))
        else:
            if roi_active:
                clear_roi()
                roi_active = False
            if aim.mount[drone, w] or abs(gyaw - last_gyaw) > GIMBAL_YAW_TOL_DEG:
                # p3: the mount's yaw on a panning mount; 0 on a pitch-only one (see above)
                add(DO_MOUNT_CONTROL, FRAME_MISSION, (pitch, 0.0, gyaw, 0.0), 0, 0, MAV_MOUNT_MODE_MAVLINK_TARGETING)
                last_gyaw = gyaw
            add(CONDITION_YAW, FRAME_MISSION, (yaw_deg, profile.yaw_rate_deg_s, 0.0, 0.0))
        hold = float(sortie.hold_s[drone, w])
        nav_seq[w] = add(
            NAV_WAYPOINT,
            FRAME_GLOBAL_RELATIVE_ALT,
            (hold, 0.0, 0.0, yaw_deg if px4 else NAN),
            e7(lat[w]),
            e7(lon[w]),
            round(float(rel[w]), 3),
        )
        if photo[w]:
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


__all__ = ["NAV_COMMANDS", "sortie_aim", "sortie_items"]

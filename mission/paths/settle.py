"""How each camera is aimed along a sortie, and how long each photo waypoint holds for it.

Aim (:class:`AimPlan`, per drone and waypoint; the items themselves are
:mod:`mission.formats.dialects`'s):

* ArduPilot, ``vehicle.aim: roi`` (default): every photo waypoint is aimed by a region of
  interest, a point on the drone's own planned optical axis (its position, heading and
  gimbal pitch: :func:`roi_points`). From the planned position the bearing and the
  elevation to that point are the planned heading and pitch, so ArduCopter, which turns
  a vehicle with a pitch-only mount toward the ROI and points the mount at it every loop,
  aims the camera as planned, and keeps doing so across waypoint starts.
  The point is the one the camera should see, at the working distance d, unless it would
  lie closer than :data:`ROI_MIN_HORIZONTAL_M` horizontally (steep looks): the bearing to
  a point almost straight below is undefined and swings with every metre of position
  error, so the ROI moves out along the same axis until it is that far; a look straight
  down (a roof) is aimed :data:`ROI_STEEPEST_DEG` below the horizon instead of 90 (the
  footprint moves by d / 57, 0.35 m at 20 m), which makes its heading well defined.
* ArduPilot, ``vehicle.aim: heading``, and every non-photo waypoint of either scheme
  (take-off climb, transit, detours, return): CONDITION_YAW to the planned heading and,
  when the pitch changes or an ROI was active, DO_MOUNT_CONTROL (:attr:`AimPlan.mount`).
* PX4: the heading in NAV_WAYPOINT and DO_GIMBAL_MANAGER_PITCHYAW when the pitch changes.

Settle time (:attr:`AimPlan.settle_s`): after arriving at a photo waypoint the heading and
the gimbal may still be turning. Each leg into a photo waypoint is replayed in
:data:`SETTLE_STEPS` steps along the planned rest-to-rest profile (at the drone's planned
leg time, :func:`mission.paths.sync.trapezoid_fraction`): the heading turns toward its
target (ROI: the bearing from where the drone is to the ROI, so the target moves along
the leg; heading: the planned heading) at most ``yaw_rate_deg_s`` (ArduCopter's
ATC_SLEW_YAW), the gimbal toward its pitch target at ``gimbal_rate_deg_s``. What is left
on arrival, over the rate, is the settle time; the sortie holds the slowest drone's
settle time plus ``hold_s`` at the waypoint (:func:`mission.paths.sorties.build_sortie`).
The start of a leg: the previous waypoint's planned heading and pitch when it is a photo
waypoint (its own hold settled them); otherwise the heading is taken as unknown, half a
turn away (after take-off, after a transit or a detour, which have no hold; and, in the
heading scheme on a pitch-only mount, after a DO_MOUNT_CONTROL, which ArduCopter 3.6-4.5
turn into an absolute heading command of its yaw field: ``ModeAuto::do_mount_control``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.paths.gimbal import camera_axis
from mission.paths.sync import trapezoid_fraction

#: The ROI is at least this far from the planned position horizontally (see the module doc).
ROI_MIN_HORIZONTAL_M = 10.0
#: A look steeper than this (below or above the horizon) is aimed at this elevation.
ROI_STEEPEST_DEG = 89.0
#: Steps per leg of the settle replay.
SETTLE_STEPS = 24
#: Heading error assumed at the start of a leg whose start heading is unknown.
UNKNOWN_START_DEG = 180.0
#: Pitch changes smaller than this reuse the previous mount command (the dialects' tolerance).
PITCH_TOL_DEG = 0.05
#: Waypoint kinds that carry no aim items (NAV_TAKEOFF climbs with the yaw held, NAV_LAND lands).
UNAIMED_KINDS = ("launch", "takeoff", "land")


@dataclass(frozen=True)
class AimPlan:
    """How each drone's camera is aimed at each waypoint of a sortie (n_uav drones, m waypoints).

    scheme : 'roi' or 'heading' (ArduPilot's ``vehicle.aim``; PX4: 'heading').
    roi : (n_uav, m) bool, the waypoint is aimed by an ROI (ArduPilot DO_SET_ROI).
    roi_m : (n_uav, m, 3) float, the ROI point in the planning frame (NaN where not ``roi``).
    roi_pitch_deg : (n_uav, m) float, the elevation of the ROI from the planned position
        (the planned pitch, or :data:`ROI_STEEPEST_DEG` below/above the horizon).
    mount : (n_uav, m) bool, a mount command (DO_MOUNT_CONTROL / DO_GIMBAL_MANAGER_PITCHYAW)
        is written before the waypoint.
    settle_s : (n_uav, m) float, seconds after arrival until heading and gimbal are on
        target (0 where no photo is taken).
    turn_left_deg, pitch_left_deg : (n_uav, m) float, what is left of the turn and of the
        pitch change on arrival at photo waypoints.
    unknown_start : (n_uav, m) bool, the leg into the waypoint starts with an unknown heading.
    distance_m : the working distance the ROI points are placed at.
    """

    scheme: str
    roi: np.ndarray
    roi_m: np.ndarray
    roi_pitch_deg: np.ndarray
    mount: np.ndarray
    settle_s: np.ndarray
    turn_left_deg: np.ndarray
    pitch_left_deg: np.ndarray
    unknown_start: np.ndarray
    distance_m: float


def per_drone(a: np.ndarray, n_uav: int) -> np.ndarray:
    """``a`` of shape (m,) or (n_uav, m) as (n_uav, m) (a read-only view when broadcast)."""
    a = np.asarray(a)
    return a if a.ndim == 2 else np.broadcast_to(a, (n_uav,) + a.shape)


def roi_points(points_m: np.ndarray, yaw_rad: np.ndarray, pitch_deg: np.ndarray, distance_m: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """ROI points on each camera's planned optical axis (module docstring).

    Parameters
    ----------
    points_m : (..., 3) float
        Planned camera positions (planning frame).
    yaw_rad, pitch_deg : (...,) float
        Planned heading (CCW from +x) and gimbal pitch at each.
    distance_m : float
        The camera's working distance d.

    Returns
    -------
    roi_m : (..., 3) float
    aim_pitch_deg : (...,) float, the elevation of ``roi_m`` seen from ``points_m``.
    """
    pitch = np.clip(np.asarray(pitch_deg, dtype=np.float64), -ROI_STEEPEST_DEG, ROI_STEEPEST_DEG)
    axis = camera_axis(yaw_rad, pitch)
    horiz = np.hypot(axis[..., 0], axis[..., 1])
    dist = np.maximum(float(distance_m), ROI_MIN_HORIZONTAL_M / horiz)
    return np.asarray(points_m, dtype=np.float64) + dist[..., None] * axis, pitch


def mount_commands(roi: np.ndarray, pitch_deg: np.ndarray, kinds, *, has_mount: bool = True) -> np.ndarray:
    """Where a mount command is written: a heading-aimed waypoint whose pitch differs from
    the last one commanded, or that follows an ROI-aimed one (clearing an ROI sends the
    mount back to its default mode). ``roi``, ``pitch_deg`` : (n_uav, m) -> (n_uav, m) bool."""
    out = np.zeros(roi.shape, dtype=bool)
    n, m = roi.shape
    if not has_mount:
        return out
    for i in range(n):
        last: float | None = None
        roi_active = False
        for w in range(m):
            if kinds[w] in UNAIMED_KINDS:
                continue
            if roi[i, w]:
                roi_active = True
                continue
            p = float(pitch_deg[i, w])
            if roi_active or last is None or abs(p - last) > PITCH_TOL_DEG:
                out[i, w] = True
                last = p
            roi_active = False
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def aim_plan(points_m: np.ndarray, yaw_rad: np.ndarray, pitch_deg: np.ndarray, photo: np.ndarray, kinds,
             timing, profile, *, distance_m: float, gimbal_yaw_deg: np.ndarray | None = None) -> AimPlan:
    """The aim and the settle times of one sortie (module docstring).

    Parameters
    ----------
    points_m : (n_uav, m, 3) float
        Every drone's waypoints.
    yaw_rad, pitch_deg : (m,) or (n_uav, m) float
        Planned heading and gimbal pitch (the formation's, or each drone's own).
    photo : (m,) or (n_uav, m) bool
        Photo waypoints (the formation's, or each drone's own).
    kinds : (m,) str
        Waypoint kinds (:class:`mission.paths.sorties.SortiePath`).
    timing : mission.paths.sync.LegTiming
        The sortie's legs (leg j ends at waypoint j + 1).
    profile : VehicleProfile
    distance_m : float
        The camera's working distance d (where the ROI points lie).
    gimbal_yaw_deg : (m,) or (n_uav, m) float or None
        Gimbal yaw relative to the nose, clockwise (a gimbal with a yaw axis: the camera's
        bearing is the heading plus it, so the ROI lies on the camera's axis, not the
        nose's); None: 0.

    Returns
    -------
    AimPlan
    """
    pts = np.asarray(points_m, dtype=np.float64)
    n = pts.shape[0]
    yaw = per_drone(np.asarray(yaw_rad, dtype=np.float64), n)
    pitch = per_drone(np.asarray(pitch_deg, dtype=np.float64), n)
    shot = per_drone(np.asarray(photo, dtype=bool), n)
    ardupilot = profile.autopilot == "ardupilot"
    scheme = profile.aim if ardupilot else "heading"
    roi = shot & (scheme == "roi")
    cam_az = yaw if gimbal_yaw_deg is None else yaw - np.radians(per_drone(np.asarray(gimbal_yaw_deg, float), n))
    roi_all, roi_pitch = roi_points(pts, cam_az, pitch, distance_m)
    roi_m = np.where(roi[..., None], roi_all, np.nan)
    mount = mount_commands(roi, pitch, kinds, has_mount=profile.has_mount)

    # legs j -> j + 1, as (n, m - 1) arrays
    p0, p1 = pts[:, :-1], pts[:, 1:]
    t_leg = np.asarray(timing.arrival_s, dtype=np.float64)
    v = np.asarray(timing.speed_m_s, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ramp = np.where(t_leg > 0, np.minimum(v / profile.accel_m_s2, 0.5 * t_leg) / t_leg, 0.0)
    end_roi = roi[:, 1:]
    target_pt = roi_all[:, 1:]
    yaw_end, pitch_end = yaw[:, 1:], pitch[:, 1:]
    pan = profile.gimbal_yaw  # a mount with pan control: the ROI turns the mount, not the vehicle
    w_yaw = math.radians(profile.gimbal_rate_deg_s if (pan and scheme == "roi") else profile.yaw_rate_deg_s)
    w_pitch = profile.gimbal_rate_deg_s

    def targets(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = target_pt - p
        hd = np.hypot(d[..., 0], d[..., 1])
        b = np.where(end_roi, np.arctan2(d[..., 1], d[..., 0]), yaw_end)
        e = np.where(end_roi, np.degrees(np.arctan2(d[..., 2], np.maximum(hd, 1e-9))), pitch_end)
        return b, e

    b0, _ = targets(p0)
    start_photo = shot[:, :-1]
    unknown = ~start_photo
    if ardupilot and scheme == "heading" and profile.has_mount and not pan:
        unknown |= mount[:, 1:]
    h = np.where(unknown, b0 + math.radians(UNKNOWN_START_DEG) - 1e-6, yaw[:, :-1])
    g = np.where(start_photo, np.where(roi[:, :-1], roi_pitch[:, :-1], pitch[:, :-1]), pitch[:, :-1])
    dt = t_leg / SETTLE_STEPS
    b, e = b0, g
    for k in range(1, SETTLE_STEPS + 1):
        frac = trapezoid_fraction(k / SETTLE_STEPS, ramp)
        b, e = targets(p0 + frac[..., None] * (p1 - p0))
        h = h + np.clip(_wrap(b - h), -w_yaw * dt, w_yaw * dt)
        g = g + np.clip(e - g, -w_pitch * dt, w_pitch * dt)
    # on arrival the ROI's bearing and elevation are the planned heading and roi_pitch_deg
    turn_left = np.degrees(np.abs(_wrap(b - h)))
    pitch_left = np.abs(e - g) if profile.has_mount else np.zeros_like(g)
    settle = np.maximum(turn_left / math.degrees(w_yaw), pitch_left / w_pitch)
    end_shot = shot[:, 1:]
    pad = np.zeros((n, 1))
    return AimPlan(
        scheme=scheme,
        roi=roi,
        roi_m=roi_m,
        roi_pitch_deg=np.where(roi, roi_pitch, np.nan),
        mount=mount,
        settle_s=np.hstack([pad, np.where(end_shot, settle, 0.0)]),
        turn_left_deg=np.hstack([pad, np.where(end_shot, turn_left, 0.0)]),
        pitch_left_deg=np.hstack([pad, np.where(end_shot, pitch_left, 0.0)]),
        unknown_start=np.hstack([np.zeros((n, 1), dtype=bool), unknown]),
        distance_m=float(distance_m),
    )


__all__ = [
    "PITCH_TOL_DEG",
    "ROI_MIN_HORIZONTAL_M",
    "ROI_STEEPEST_DEG",
    "SETTLE_STEPS",
    "UNAIMED_KINDS",
    "UNKNOWN_START_DEG",
    "AimPlan",
    "aim_plan",
    "mount_commands",
    "per_drone",
    "roi_points",
]

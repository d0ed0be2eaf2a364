"""Camera aiming: vehicle heading and gimbal pitch/yaw from the camera's wanted direction.

Each drone's camera has its own wanted direction at each viewpoint: the planner's
per-drone aim (:class:`planner.aim.CameraAim`: azimuth and elevation, each camera
perpendicular to its own patch) or, in the paper's mode, the leader's look vector for
all. :func:`split_aim` splits each into what the vehicle can do:

* **no gimbal yaw** (``vehicle.gimbal_yaw: false``, the 3DR Solo): the vehicle heading is
  the camera's azimuth (each drone turns to aim its own camera) and the gimbal yaw is 0;
* **gimbal yaw** (``gimbal_yaw: true``): the vehicle keeps the formation's heading and the
  gimbal takes the difference, within ``gimbal_yaw_min_deg .. gimbal_yaw_max_deg``; what
  the gimbal cannot take, the vehicle heading does;
* the gimbal pitch is the camera's elevation, clamped to ``gimbal_pitch_min_deg ..
  gimbal_pitch_max_deg`` (the Solo's -90..0: it cannot look up) and reported.

Gimbal yaw here is relative to the vehicle's nose, **clockwise positive** (the sense of
MAVLink's mount and gimbal-manager yaw, of the simulator's photo records and of
missions.json); vehicle headings are in the planning frame (CCW from +x, radians).

The paper's mode (:func:`aim_along`) points every camera along the leader's look vector.
We split that direction into

* the vehicle heading: the formation frame's heading
  (:func:`planner.formation.formation_headings`, the one the export flies and the
  coverage estimate assumes): the horizontal direction of the look vector; a look
  straight down (a roof) keeps the previous heading snapped to 0 or pi, the roof
  tiles' axis;
* the gimbal pitch: the elevation of the look vector, 0 for a vertical wall (a
  horizontal look), negative below the horizon, -90 straight down (a roof);
* the gimbal yaw relative to the vehicle: always 0, because the vehicle yaws to aim.
  The 3DR Solo gimbal has no yaw axis; PX4's gimbal manager gets yaw 0 in the vehicle
  frame too, so both dialects behave alike.

All angles here are in the planning frame; compass bearings come from
:func:`mission.paths.geodetic.model_yaw_to_bearing_deg`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.formation import VERTICAL_EPS, formation_headings, look_elevation_deg

#: The heading logic is the formation's (one piece of code for planning and flying):
#: :func:`planner.formation.formation_headings` gives the vehicle heading at each
#: viewpoint, :func:`planner.formation.look_elevation_deg` the wanted gimbal pitch. The
#: names below are kept for callers of this module.
headings_from_look = formation_headings
look_pitch_deg = look_elevation_deg


@dataclass(frozen=True)
class Aim:
    """Aiming of one drone at each waypoint.

    yaw_rad : (n,) float, vehicle heading in the planning frame (CCW from +x).
    gimbal_pitch_deg : (n,) float, commanded gimbal pitch (after clamping).
    gimbal_yaw_deg : (n,) float, gimbal yaw relative to the vehicle's nose (0).
    clamped : (n,) bool, True where the wanted pitch was outside the gimbal's range.
    wanted_pitch_deg : (n,) float, the pitch the look vector asks for.
    """

    yaw_rad: np.ndarray
    gimbal_pitch_deg: np.ndarray
    gimbal_yaw_deg: np.ndarray
    clamped: np.ndarray
    wanted_pitch_deg: np.ndarray


def aim_along(
    look: np.ndarray,
    *,
    pitch_min_deg: float = -90.0,
    pitch_max_deg: float = 0.0,
    initial_yaw_rad: float | None = None,
) -> Aim:
    """Vehicle heading and gimbal angles that point the camera along ``look``.

    Parameters
    ----------
    look : (n, 3) float
        Look vectors, towards the surface.
    pitch_min_deg, pitch_max_deg : float
        Gimbal pitch range; the 3DR Solo's is [-90, 0] (it cannot look up).
    initial_yaw_rad : float or None
        See :func:`planner.formation.formation_headings`.

    Returns
    -------
    Aim
        ``yaw_rad`` is :func:`planner.formation.formation_headings`' (the heading of
        :func:`planner.formation.formation_frames`, which :mod:`mission.paths.build` flies).
    """
    yaw = formation_headings(look, initial_yaw_rad=initial_yaw_rad)
    wanted = look_elevation_deg(look)
    pitch = np.clip(wanted, pitch_min_deg, pitch_max_deg)
    clamped = np.abs(pitch - wanted) > 1e-9
    return Aim(
        yaw_rad=yaw,
        gimbal_pitch_deg=pitch,
        gimbal_yaw_deg=np.zeros_like(pitch),
        clamped=clamped,
        wanted_pitch_deg=wanted,
    )


def camera_axis(yaw_rad: np.ndarray, gimbal_pitch_deg: np.ndarray, gimbal_yaw_deg: np.ndarray | float = 0.0) -> np.ndarray:
    """The camera's optical axis (unit vectors) for a vehicle heading and gimbal angles.

    ``yaw_rad``, ``gimbal_pitch_deg``, ``gimbal_yaw_deg`` : (...) float -> (..., 3) float.
    The gimbal yaw (clockwise positive, relative to the nose) turns the axis from the
    vehicle heading (planning frame, CCW), then the pitch tilts it up (+) or down (-).
    """
    psi = np.asarray(yaw_rad, dtype=np.float64) - np.radians(np.asarray(gimbal_yaw_deg, dtype=np.float64))
    th = np.radians(np.asarray(gimbal_pitch_deg, dtype=np.float64))
    psi, th = np.broadcast_arrays(psi, th)
    return np.stack([np.cos(th) * np.cos(psi), np.cos(th) * np.sin(psi), np.sin(th)], axis=-1)


@dataclass(frozen=True)
class DroneAim:
    """Each drone's vehicle heading and gimbal angles at each waypoint (u drones, s points).

    yaw_rad : (u, s) float, vehicle heading (planning frame, CCW from +x).
    gimbal_pitch_deg : (u, s) float, commanded pitch (clamped to the gimbal's range).
    gimbal_yaw_deg : (u, s) float, gimbal yaw relative to the nose, clockwise positive.
    clamped : (u, s) bool, the wanted pitch was outside the gimbal's range.
    wanted_pitch_deg : (u, s) float, the camera elevation asked for.
    """

    yaw_rad: np.ndarray
    gimbal_pitch_deg: np.ndarray
    gimbal_yaw_deg: np.ndarray
    clamped: np.ndarray
    wanted_pitch_deg: np.ndarray


def split_aim(
    camera_yaw_rad: np.ndarray,
    camera_pitch_deg: np.ndarray,
    formation_yaw_rad: np.ndarray,
    *,
    pitch_min_deg: float = -90.0,
    pitch_max_deg: float = 0.0,
    gimbal_yaw: bool = False,
    yaw_min_deg: float = -180.0,
    yaw_max_deg: float = 180.0,
) -> DroneAim:
    """Vehicle heading and gimbal angles for each camera's wanted direction (module docstring).

    camera_yaw_rad, camera_pitch_deg : (u, s) float, the camera's azimuth (planning frame,
        CCW) and elevation at each point. formation_yaw_rad : (s,) float, the formation's
        heading (kept by a vehicle whose gimbal has yaw).
    pitch_min_deg, pitch_max_deg : the gimbal's pitch range. gimbal_yaw : the gimbal has
        a yaw axis, with the range yaw_min_deg .. yaw_max_deg (clockwise positive).
    """
    cam = np.asarray(camera_yaw_rad, dtype=np.float64)
    wanted = np.asarray(camera_pitch_deg, dtype=np.float64)
    form = np.broadcast_to(np.asarray(formation_yaw_rad, dtype=np.float64), cam.shape)
    if gimbal_yaw:
        gy = (np.degrees(form - cam) + 180.0) % 360.0 - 180.0
        gy = np.clip(gy, yaw_min_deg, yaw_max_deg)
        yaw = cam + np.radians(gy)
    else:
        gy = np.zeros_like(cam)
        yaw = cam.copy()
    yaw = np.arctan2(np.sin(yaw), np.cos(yaw))
    pitch = np.clip(wanted, pitch_min_deg, pitch_max_deg)
    return DroneAim(yaw_rad=yaw, gimbal_pitch_deg=pitch, gimbal_yaw_deg=gy + 0.0,
                    clamped=np.abs(pitch - wanted) > 1e-9, wanted_pitch_deg=wanted)


__all__ = ["VERTICAL_EPS", "Aim", "DroneAim", "headings_from_look", "look_pitch_deg", "aim_along", "camera_axis",
           "split_aim"]

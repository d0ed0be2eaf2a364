"""Camera aiming: vehicle heading and gimbal pitch/yaw from a look vector.

The camera must look along the viewpoint's look vector (perpendicular to the surface,
paper section II). We split that direction into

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

    ``yaw_rad``, ``gimbal_pitch_deg``, ``gimbal_yaw_deg`` : (n,) float -> (n, 3) float.
    Gimbal yaw is added to the vehicle heading (counter-clockwise positive in the
    planning frame), then the pitch tilts the axis up (+) or down (-).
    """
    psi = np.asarray(yaw_rad, dtype=np.float64) + np.radians(np.asarray(gimbal_yaw_deg, dtype=np.float64))
    th = np.radians(np.asarray(gimbal_pitch_deg, dtype=np.float64))
    psi, th = np.broadcast_arrays(psi, th)
    return np.stack([np.cos(th) * np.cos(psi), np.cos(th) * np.sin(psi), np.sin(th)], axis=-1)


__all__ = ["VERTICAL_EPS", "Aim", "headings_from_look", "look_pitch_deg", "aim_along", "camera_axis"]

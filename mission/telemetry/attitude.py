"""The attitude conventions of the flight log, and the conversions between them.

Three conventions meet in the log:

* **MAVLink** (ATTITUDE, ATTITUDE_QUATERNION, CAMERA_IMAGE_CAPTURED.q): a quaternion
  ``(w, x, y, z)`` rotating the body frame FRD (x forward, y right, z down) into the
  earth frame NED (north, east, down); zero rotation (1, 0, 0, 0) is level, nose north.
  Euler angles are roll, pitch, yaw applied in ZYX order (yaw about down, clockwise
  from north seen from above; pitch nose up positive; roll right wing down positive).
  For a camera (CAMERA_IMAGE_CAPTURED.q) the body x axis is the optical axis.
* **Foxglove** (``/uavN/pose``, ``foxglove.PoseInFrame``): the body frame FLU (x
  forward, y left, z up) into ENU (east, north, up): ``q_enu_flu = q_enu_ned *
  q_ned_frd * q_frd_flu`` (:func:`enu_from_ned`).
* **Colony's figures**: compass ``heading_deg`` in [0, 360) (the yaw), ``pitch_deg``
  negative looking down, ``roll_deg``.

Quaternions are ``(..., 4)`` arrays or 4-tuples ``(w, x, y, z)``; every function
works on one quaternion or an array of them. A non-finite or all-zero quaternion
(MAVLink's "unknown") has no attitude: :func:`valid_quat` tells it.
"""

from __future__ import annotations

import math

import numpy as np

_R = math.sqrt(0.5)
#: ENU <- NED and FRD <- FLU, as (w, x, y, z).
Q_ENU_NED = np.array([0.0, _R, _R, 0.0])
Q_FRD_FLU = np.array([0.0, 1.0, 0.0, 0.0])


def valid_quat(q) -> bool:
    """Whether ``q`` (4 numbers) is a usable attitude: finite and of nonzero norm."""
    try:
        v = [float(c) for c in q]
    except (TypeError, ValueError):
        return False
    return len(v) == 4 and all(math.isfinite(c) for c in v) and sum(c * c for c in v) > 1e-6


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product ``a * b`` of (..., 4) quaternions (w, x, y, z)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def normalized(q) -> np.ndarray:
    """``q`` scaled to unit norm, (..., 4)."""
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_from_euler_deg(roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    """The body -> earth quaternion of roll, pitch, yaw in degrees (ZYX), (..., 4)."""
    r, p, y = (np.radians(np.asarray(a, float)) / 2 for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def euler_deg_from_quat(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch, yaw in degrees (ZYX; yaw in (-180, 180]) of body -> earth
    quaternions (..., 4). Looking straight up or down (pitch +-90) the split between
    roll and yaw is arbitrary; pitch is exact."""
    w, x, y, z = np.moveaxis(normalized(q), -1, 0)
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))
    yaw = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return roll, pitch, yaw


def rotate(q, v) -> np.ndarray:
    """The vectors ``v`` (..., 3) rotated by the quaternions ``q`` (..., 4)."""
    q = normalized(q)
    w = q[..., :1]
    u = q[..., 1:]
    v = np.asarray(v, float)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def enu_from_ned(q) -> np.ndarray:
    """Body FRD -> NED quaternions (MAVLink) to body FLU -> ENU (Foxglove), (..., 4)."""
    return quat_mul(quat_mul(Q_ENU_NED, np.asarray(q, float)), Q_FRD_FLU)


def ned_from_enu(q) -> np.ndarray:
    """Inverse of :func:`enu_from_ned`."""
    conj = np.array([1.0, -1.0, -1.0, -1.0])
    return quat_mul(quat_mul(Q_ENU_NED * conj, np.asarray(q, float)), Q_FRD_FLU * conj)


def ned_to_enu_vectors(v) -> np.ndarray:
    """NED vectors (..., 3) in ENU (east, north, up)."""
    v = np.asarray(v, float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def heading_pitch_roll_deg(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compass heading in [0, 360), pitch (negative down) and roll in degrees of body
    FRD -> NED quaternions (..., 4); for a camera, of its optical axis."""
    roll, pitch, yaw = euler_deg_from_quat(q)
    return compass_deg(yaw), pitch, roll


def camera_attitude_deg(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heading in [0, 360), pitch (negative down) and roll in degrees of camera FRD ->
    NED quaternions (..., 4), robust looking straight down.

    ``pitch`` is the elevation of the optical axis. ``heading`` is the compass bearing
    of the optical axis seen from above or, within 0.06 deg of straight up or down
    (where the axis has no bearing and ZYX Euler angles lose the yaw), the bearing of
    the image's top edge (the camera's up axis), which is the same bearing for a camera
    without roll. ``roll`` is the ZYX roll, 0 within that cone (yaw carries it there).
    """
    fwd, _, up = camera_axes_enu(q)
    horiz = np.hypot(fwd[..., 0], fwd[..., 1])
    pitch = np.degrees(np.arctan2(fwd[..., 2], horiz))
    steep = horiz < 1e-3
    he = np.where(steep, up[..., 0] * -np.sign(fwd[..., 2] + 1e-300), fwd[..., 0])
    hn = np.where(steep, up[..., 1] * -np.sign(fwd[..., 2] + 1e-300), fwd[..., 1])
    heading = compass_deg(np.degrees(np.arctan2(he, hn)))
    right_ned = rotate(q, np.array([0.0, 1.0, 0.0]))
    down_ned = rotate(q, np.array([0.0, 0.0, 1.0]))
    roll = np.where(steep, 0.0, np.degrees(np.arctan2(right_ned[..., 2], down_ned[..., 2])))
    return heading, pitch, roll


def heading_deg_from_enu(q) -> np.ndarray:
    """Compass heading in [0, 360) of the body x axis of FLU -> ENU quaternions (...,
    4) (a ``/uavN/pose`` orientation)."""
    f = rotate(q, np.array([1.0, 0.0, 0.0]))
    return compass_deg(np.degrees(np.arctan2(f[..., 0], f[..., 1])))


def camera_axes_enu(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera frame of CAMERA_IMAGE_CAPTURED.q quaternions (..., 4) in ENU:
    ``forward`` (the optical axis), ``left`` and ``up`` (the image's horizontal and
    vertical axes), each (..., 3) unit vectors."""
    q = np.asarray(q, float)
    fwd = rotate(q, np.array([1.0, 0.0, 0.0]))
    right = rotate(q, np.array([0.0, 1.0, 0.0]))
    down = rotate(q, np.array([0.0, 0.0, 1.0]))
    return ned_to_enu_vectors(fwd), -ned_to_enu_vectors(right), -ned_to_enu_vectors(down)


def compass_deg(a):
    """Angles (degrees) into [0, 360): ``a % 360`` can round a tiny negative to 360."""
    m = np.mod(np.asarray(a, float), 360.0)
    m = np.where(m >= 360.0, 0.0, m)
    return float(m) if m.ndim == 0 else m


def wrap180(a):
    """Angles (degrees) into [-180, 180)."""
    return (np.asarray(a, float) + 180.0) % 360.0 - 180.0


__all__ = [
    "Q_ENU_NED", "Q_FRD_FLU", "camera_attitude_deg", "camera_axes_enu", "compass_deg", "enu_from_ned",
    "euler_deg_from_quat", "heading_deg_from_enu", "heading_pitch_roll_deg", "ned_from_enu",
    "ned_to_enu_vectors", "normalized", "quat_from_euler_deg", "quat_mul", "rotate", "valid_quat", "wrap180",
]

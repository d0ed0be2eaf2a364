"""Camera footprint and the virtual-leader formation (paper eqs. 1-4).

Conventions
-----------
* One camera's footprint at working distance d (eq. 1)::

      h = 2 d tan(alpha / 2)      (height, along z for a wall)
      w = 2 d tan(beta / 2)       (width, horizontal)

* ``rows x cols`` followers on a grid facing the surface. Neighbours in a row share
  ``w_ij = overlap_w * w`` horizontally, neighbours in a column share
  ``h_ij = overlap_h * h`` vertically, so (eq. 2) ``delta_ij = [0, sgn * (w - w_ij),
  sgn * (h - h_ij)]`` and (eq. 3) ``Delta_j = Delta_i + delta_ij``, started from the
  virtual leader at the centre of the grid.
* The formation footprint is ``w_f = cols * w - (cols - 1) * w_ij`` and
  ``h_f = rows * h - (rows - 1) * h_ij``.
* Offsets are in the leader's body frame: x forward along the (horizontal) look
  direction, y to the left, z up. Followers are numbered row-major starting at the
  top-left one as seen from behind the cameras (row 0 is the top row, column 0 the
  left-most, i.e. largest y).

The paper's setup (alpha 49.4 deg, beta 63 deg, d 20 m, 2 x 2) states w_f = 48 m and
h_f = 34 m without the overlaps. Solving eq. 4 for them gives overlap_w = 0.04178 and
overlap_h = 0.15197 (of one footprint); the defaults 0.0418 and 0.1520 give
w_f = 47.999 m and h_f = 33.999 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.validation import check_number


@dataclass(frozen=True)
class Camera:
    """Camera field of view and working distance d (paper eq. 1: h from alpha, w from beta)."""

    alpha_deg: float = 49.4
    beta_deg: float = 63.0
    distance_m: float = 20.0

    def __post_init__(self) -> None:
        check_number("alpha_deg", self.alpha_deg, lo=0, hi=180, lo_open=True, hi_open=True)
        check_number("beta_deg", self.beta_deg, lo=0, hi=180, lo_open=True, hi_open=True)
        check_number("distance_m", self.distance_m, lo=0, lo_open=True)


@dataclass(frozen=True)
class FormationSpec:
    """rows x cols followers; overlaps are fractions of one footprint shared by neighbours.

    Defaults reproduce the paper's w_f = 48 m, h_f = 34 m (see the module docstring).
    """

    rows: int = 2
    cols: int = 2
    overlap_w: float = 0.0418
    overlap_h: float = 0.1520

    def __post_init__(self) -> None:
        check_number("rows", self.rows, lo=1, hi=10, integer=True)
        check_number("cols", self.cols, lo=1, hi=10, integer=True)
        check_number("overlap_w", self.overlap_w, lo=0, hi=1, hi_open=True)
        check_number("overlap_h", self.overlap_h, lo=0, hi=1, hi_open=True)


@dataclass(frozen=True)
class Formation:
    """The computed formation (paper eqs. 1-4).

    footprint_h_m, footprint_w_m : one camera's footprint at distance d (eq. 1).
    h_f_m, w_f_m : the whole formation's footprint (height along z, width horizontal).
    offsets_m : (n_uav, 3) float, Delta_i of each follower from the virtual leader, in the
        leader's body frame: x forward along the (horizontal) look direction, y to the
        left, z up. The paper's Delta has x = 0 (all drones at the same distance d).
    """

    footprint_h_m: float
    footprint_w_m: float
    h_f_m: float
    w_f_m: float
    offsets_m: "np.ndarray"

    @property
    def n_uav(self) -> int:
        return int(len(self.offsets_m))


def footprint(camera: Camera) -> tuple[float, float]:
    """One camera's footprint ``(h_m, w_m)`` at the working distance (paper eq. 1)."""
    d = camera.distance_m
    h = 2.0 * d * math.tan(math.radians(camera.alpha_deg) / 2.0)
    w = 2.0 * d * math.tan(math.radians(camera.beta_deg) / 2.0)
    return h, w


def pair_offset(step_w_m: float, step_h_m: float, gamma_rad: float) -> np.ndarray:
    """delta_ij of paper eq. 2: the body-frame vector between neighbouring footprints.

    ``gamma_rad`` is the angle between B_iB_j and the footprint's z axis; only its
    sign pattern matters for a grid (0: straight up, pi/2: to the left, ...).
    """
    sy = float(np.sign(np.round(math.sin(gamma_rad), 12)))
    sz = float(np.sign(np.round(math.cos(gamma_rad), 12)))
    return np.array([0.0, sy * step_w_m, sz * step_h_m])


def make_formation(camera: Camera, spec: FormationSpec) -> Formation:
    """Compute the footprints, the formation footprint and each follower's offset.

    Offsets are built with eq. 3 by walking the grid from the top-left follower with
    the eq. 2 steps, then shifted so that the virtual leader sits at the grid centre.
    """
    h, w = footprint(camera)
    step_w = w - spec.overlap_w * w  # distance between neighbouring centres, along y
    step_h = h - spec.overlap_h * h  # along z
    offsets = np.zeros((spec.rows * spec.cols, 3))
    # Delta_0 (top-left) relative to an arbitrary origin, then eq. 3 along the grid.
    for r in range(spec.rows):
        for c in range(spec.cols):
            i = r * spec.cols + c
            if c > 0:  # neighbour to the right of i-1: gamma = -pi/2 (towards -y)
                offsets[i] = offsets[i - 1] + pair_offset(step_w, step_h, -math.pi / 2)
            elif r > 0:  # neighbour below the first of the previous row: gamma = pi
                offsets[i] = offsets[i - spec.cols] + pair_offset(step_w, step_h, math.pi)
    offsets -= offsets.mean(axis=0)  # the virtual leader at the formation centre
    w_f = spec.cols * w - (spec.cols - 1) * spec.overlap_w * w
    h_f = spec.rows * h - (spec.rows - 1) * spec.overlap_h * h
    return Formation(
        footprint_h_m=h, footprint_w_m=w, h_f_m=h_f, w_f_m=w_f, offsets_m=offsets
    )


def heading_frame(look: np.ndarray) -> np.ndarray:
    """Rotation matrices from the body frame to the planning frame for each look vector.

    look : (n, 3) float, unit look vectors. The body x axis is the horizontal part of
    the look (heading), z stays up. A look straight down (roof viewpoints) has no
    heading: it uses heading 0 (body x = planning +x).

    Returns
    -------
    (n, 3, 3) float, columns are body x, y, z in planning coordinates.
    """
    look = np.atleast_2d(np.asarray(look, dtype=float))
    fx = look[:, :2].copy()
    norm = np.linalg.norm(fx, axis=1)
    flat = norm < 1e-6
    fx[flat] = (1.0, 0.0)
    fx[~flat] /= norm[~flat, None]
    R = np.zeros((len(look), 3, 3))
    R[:, 0, 0], R[:, 1, 0] = fx[:, 0], fx[:, 1]
    R[:, 0, 1], R[:, 1, 1] = -fx[:, 1], fx[:, 0]  # left = z x forward
    R[:, 2, 2] = 1.0
    return R


def follower_positions(leader_m: np.ndarray, look: np.ndarray, formation: Formation) -> np.ndarray:
    """Follower positions around each leader position (eq. 3 in the planning frame).

    leader_m : (n, 3) float; look : (n, 3) float.

    Returns
    -------
    (n, n_uav, 3) float.
    """
    R = heading_frame(look)
    return np.asarray(leader_m, float)[:, None, :] + np.einsum("nij,kj->nki", R, formation.offsets_m)

"""Camera footprint and the virtual-leader formation (paper eqs. 1-3).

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
* The formation footprint (the paper's "largest width w_f and height h_f", given
  without a formula after eq. 3) is ``w_f = cols * w - (cols - 1) * w_ij`` and
  ``h_f = rows * h - (rows - 1) * h_ij``.
* Offsets are in the leader's body frame: x forward along the (horizontal) look
  direction, y to the left, z up. Followers are numbered row-major starting at the
  top-left one as seen from behind the cameras (row 0 is the top row, column 0 the
  left-most, i.e. largest y).
* One formation frame for planning and flying (:func:`formation_frames`): heading =
  the look's horizontal direction (a roof keeps the previous heading snapped to 0 or
  pi, the roof tiles' axis, :func:`formation_headings`), and the formation plane tilted
  with the look's elevation (``tilt``, the mission's default ``formation_tilt``: over a
  roof it lies flat at d). The coverage estimate, the viewpoints' follower clearance
  and the per-drone missions all place followers with it.

The paper's setup (alpha 49.4 deg, beta 63 deg, d 20 m, 2 x 2) states w_f = 48 m and
h_f = 34 m without the overlaps. Solving the formation footprint above for them gives
overlap_w = 0.04178 and overlap_h = 0.15197 (of one footprint); the defaults 0.0418 and
0.1520 give w_f = 47.999 m and h_f = 33.999 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import ParamError, PlannerError
from planner.validation import check_choice, check_number


@dataclass(frozen=True)
class Camera:
    """Camera field of view and working distance d (paper eq. 1: h from alpha, w from beta).

    The sensor (optional; the paper gives none): ``sensor_width_mm``, ``image_width_px``
    and ``focal_length_mm`` give the ground sampling distance of a photo taken at
    distance D, ``GSD = sensor_width_mm * D / (focal_length_mm * image_width_px)`` (m
    per pixel across the image's width, the beta direction); give all three or none.
    """

    alpha_deg: float = 49.4
    beta_deg: float = 63.0
    distance_m: float = 20.0
    sensor_width_mm: float | None = None
    image_width_px: int | None = None
    focal_length_mm: float | None = None

    def __post_init__(self) -> None:
        check_number("alpha_deg", self.alpha_deg, lo=0, hi=180, lo_open=True, hi_open=True)
        check_number("beta_deg", self.beta_deg, lo=0, hi=180, lo_open=True, hi_open=True)
        check_number("distance_m", self.distance_m, lo=0, lo_open=True)
        sensor = {"sensor_width_mm": self.sensor_width_mm, "image_width_px": self.image_width_px,
                  "focal_length_mm": self.focal_length_mm}
        for name, v in sensor.items():
            if v is not None:
                check_number(name, v, lo=0, lo_open=True, integer=name == "image_width_px")
        given = [k for k, v in sensor.items() if v is not None]
        if given and len(given) < 3:
            missing = sorted(set(sensor) - set(given))[0]
            raise ParamError(missing, f"must be given with {', '.join(given)} (all three or none), got None")

    def gsd_m(self, distance_m):
        """Ground sampling distance (m per pixel) at ``distance_m`` (array or float), or
        None without the sensor fields."""
        if self.sensor_width_mm is None:
            return None
        return self.sensor_width_mm * np.asarray(distance_m, float) / (self.focal_length_mm * self.image_width_px)


#: ``formation.spacing``: the paper's (eqs. 1-3) or chosen for the structure (:mod:`planner.spacing`).
SPACINGS = ("paper", "auto")


@dataclass(frozen=True)
class FormationSpec:
    """rows x cols followers; overlaps are fractions of one footprint shared by neighbours.

    Defaults reproduce the paper's w_f = 48 m, h_f = 34 m (see the module docstring).

    spacing : 'paper' (default: neighbours ``(1 - overlap) * w`` and ``(1 - overlap) * h``
        apart, eqs. 2-3) | 'auto': a tighter spacing chosen for the structure
        (:func:`planner.spacing.choose_spacing`); the overlaps above are then minimums
        (a smaller spacing only adds overlap).
    """

    rows: int = 2
    cols: int = 2
    overlap_w: float = 0.0418
    overlap_h: float = 0.1520
    spacing: str = "paper"

    def __post_init__(self) -> None:
        check_number("rows", self.rows, lo=1, hi=10, integer=True)
        check_number("cols", self.cols, lo=1, hi=10, integer=True)
        check_number("overlap_w", self.overlap_w, lo=0, hi=1, hi_open=True)
        check_number("overlap_h", self.overlap_h, lo=0, hi=1, hi_open=True)
        check_choice("spacing", self.spacing, SPACINGS)


@dataclass(frozen=True)
class Formation:
    """The computed formation (paper eqs. 1-3) and the camera it was computed for.

    footprint_h_m, footprint_w_m : one camera's footprint at distance d (eq. 1).
    h_f_m, w_f_m : the whole formation's footprint (height along z, width horizontal).
    offsets_m : (n_uav, 3) float, Delta_i of each follower from the virtual leader, in the
        leader's body frame: x forward along the (horizontal) look direction, y to the
        left, z up. The paper's Delta has x = 0 (all drones at the same distance d).
    camera : the :class:`Camera` whose footprints these are (:func:`make_formation` sets
        it); the viewpoints and the coverage estimate take d and the field of view from
        it, so they cannot disagree with the footprints. None only for a formation built
        by hand from its figures, which then has no :attr:`distance_m`.
    scale_w, scale_h : the neighbour spacing as a fraction of the paper's (eq. 2) across
        and up the formation (1: the paper's; ``formation.spacing: auto`` may shrink it).
    """

    footprint_h_m: float
    footprint_w_m: float
    h_f_m: float
    w_f_m: float
    offsets_m: "np.ndarray"
    camera: Camera | None = None
    scale_w: float = 1.0
    scale_h: float = 1.0

    @property
    def n_uav(self) -> int:
        return int(len(self.offsets_m))

    @property
    def distance_m(self) -> float:
        """The working distance d of :attr:`camera` (the d of the footprints)."""
        return self.require_camera().distance_m

    def require_camera(self) -> Camera:
        """:attr:`camera`, or a :class:`planner.errors.PlannerError` if the formation has none."""
        if self.camera is None:
            raise PlannerError("the formation has no camera (d, field of view): build it with make_formation(camera, spec)")
        return self.camera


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


def paper_steps(camera: Camera, spec: FormationSpec) -> tuple[float, float]:
    """The paper's distances between neighbouring cameras ``(step_w_m, step_h_m)`` (eq. 2)."""
    h, w = footprint(camera)
    return w - spec.overlap_w * w, h - spec.overlap_h * h


def make_formation(camera: Camera, spec: FormationSpec, *, scale_w: float = 1.0, scale_h: float = 1.0) -> Formation:
    """Compute the footprints, the formation footprint and each follower's offset.

    Offsets are built with eq. 3 by walking the grid from the top-left follower with
    the eq. 2 steps, then shifted so that the virtual leader sits at the grid centre.
    ``scale_w``, ``scale_h`` (in (0, 1]) shrink the steps (``formation.spacing: auto``,
    :mod:`planner.spacing`): neighbours then share more than ``overlap_w`` / ``overlap_h``.
    """
    check_number("scale_w", scale_w, lo=0, hi=1, lo_open=True)
    check_number("scale_h", scale_h, lo=0, hi=1, lo_open=True)
    h, w = footprint(camera)
    step_w, step_h = paper_steps(camera, spec)
    step_w *= scale_w  # distance between neighbouring centres, along y
    step_h *= scale_h  # along z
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
    w_f = w + (spec.cols - 1) * step_w  # = cols w - (cols - 1) w_ij at the paper's spacing
    h_f = h + (spec.rows - 1) * step_h
    return Formation(
        footprint_h_m=h, footprint_w_m=w, h_f_m=h_f, w_f_m=w_f, offsets_m=offsets, camera=camera,
        scale_w=float(scale_w), scale_h=float(scale_h),
    )


#: A look whose horizontal part is shorter than this (relative) is "straight down/up".
VERTICAL_EPS = 1e-6


def formation_headings(look: np.ndarray, *, initial_yaw_rad: float | None = None) -> np.ndarray:
    """The formation's heading at each viewpoint (radians, CCW from +x).

    look : (n, 3) float, look vectors in flying order (need not be unit).
    initial_yaw_rad : the "previous" heading of the first viewpoint; None: the first
        non-vertical look's heading (0 if every look is vertical).

    A horizontal (or sloped) look faces its horizontal direction. A look straight down
    (a roof) or up has no heading of its own: it keeps the previous heading *snapped to
    the roof tiles' axis*, i.e. to whichever of 0 and pi is nearer (a turn of at most
    90 degrees, ties to 0). The roof viewpoints are tiled along the planning x and y
    axes with the formation's width w_f across y (:mod:`planner.viewpoints`), so only
    these two headings cover the tiles; and since every centred grid is symmetric under
    a half turn, both give the same camera footprints, so the coverage estimate does
    not depend on the order the roofs are flown in. (Keeping the previous heading
    unsnapped would leave gaps of w_f - h_f between roof tiles after a north or south
    wall.)

    Returns
    -------
    (n,) float
    """
    v = np.asarray(look, dtype=np.float64).reshape(-1, 3)
    horiz = np.hypot(v[:, 0], v[:, 1])
    ok = horiz > VERTICAL_EPS * np.maximum(np.linalg.norm(v, axis=1), 1e-300)
    yaw = np.arctan2(v[:, 1], v[:, 0])
    if initial_yaw_rad is None:
        first = np.flatnonzero(ok)
        initial_yaw_rad = float(yaw[first[0]]) if len(first) else 0.0
    out = np.empty(len(v))
    prev = float(initial_yaw_rad)
    for i in range(len(v)):
        if ok[i]:
            prev = float(yaw[i])
            out[i] = prev
        else:
            out[i] = 0.0 if math.cos(prev) >= -1e-12 else math.pi
    return out


def look_elevation_deg(look: np.ndarray) -> np.ndarray:
    """Elevation of each look vector above the horizon: (n, 3) -> (n,) degrees in [-90, 90]."""
    v = np.asarray(look, dtype=np.float64).reshape(-1, 3)
    return np.degrees(np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1])))


def body_frames(yaw_rad: np.ndarray, pitch_deg: np.ndarray) -> np.ndarray:
    """Rotation matrices from the formation body frame to the planning frame.

    yaw_rad : (n,) float, heading, CCW from +x. pitch_deg : (n,) float, elevation of the
    forward axis (0 horizontal, -90 straight down): ``R = Rz(yaw) @ Ry(-pitch)``.

    Returns
    -------
    (n, 3, 3) float, columns are the body x (forward), y (left) and z (up) axes.
    """
    psi = np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
    th = np.radians(np.asarray(pitch_deg, dtype=np.float64).reshape(-1))
    c, s = np.cos(psi), np.sin(psi)
    ct, st = np.cos(th), np.sin(th)
    fwd = np.stack([ct * c, ct * s, st], axis=-1)
    left = np.stack([-s, c, np.zeros_like(c)], axis=-1)
    up = np.stack([-st * c, -st * s, ct], axis=-1)
    return np.stack([fwd, left, up], axis=-1)


@dataclass(frozen=True)
class FormationFrames:
    """The formation's orientation at each viewpoint (the one layout planned and flown).

    yaw_rad : (n,) float, heading (:func:`formation_headings`).
    pitch_deg : (n,) float, the look vectors' elevation (the wanted gimbal pitch).
    frames : (n, 3, 3) float, body-to-planning rotations applied to the offsets; with
        ``tilt`` the body x axis is the look vector itself, so the cameras' image axes
        are the body y (left) and z (up) axes.
    """

    yaw_rad: np.ndarray
    pitch_deg: np.ndarray
    frames: np.ndarray


def formation_frames(look: np.ndarray, *, tilt: bool = True, initial_yaw_rad: float | None = None) -> FormationFrames:
    """Orientation of the formation at each viewpoint; shared by coverage and missions.

    look : (n, 3) float, look vectors in flying order.
    tilt : tilt the formation plane with the look's elevation (``R = Rz(yaw) Ry(-pitch)``):
        over a sloped or horizontal surface the formation stays parallel to it, every
        drone at the working distance d and the footprints keep their overlaps (over a
        roof the offsets' "up" axis lies along the heading). False: the offsets' z stays
        vertical (the paper's figures, walls only); the same for vertical walls.
    initial_yaw_rad : see :func:`formation_headings`.
    """
    yaw = formation_headings(look, initial_yaw_rad=initial_yaw_rad)
    pitch = look_elevation_deg(look)
    return FormationFrames(yaw_rad=yaw, pitch_deg=pitch,
                           frames=body_frames(yaw, pitch if tilt else np.zeros_like(pitch)))


def heading_frame(look: np.ndarray) -> np.ndarray:
    """The untilted frames of :func:`formation_frames` (body z stays up).

    look : (n, 3) float. Returns (n, 3, 3) float, columns body x, y, z.
    """
    return formation_frames(look, tilt=False).frames


def follower_positions(
    leader_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    *,
    tilt: bool = True,
    initial_yaw_rad: float | None = None,
) -> np.ndarray:
    """Follower positions around each leader position (eq. 3 in the planning frame).

    leader_m : (n, 3) float; look : (n, 3) float, in flying order. The frames are
    :func:`formation_frames` (the mission's: tilted with the camera by default).

    Returns
    -------
    (n, n_uav, 3) float.
    """
    R = formation_frames(look, tilt=tilt, initial_yaw_rad=initial_yaw_rad).frames
    return np.asarray(leader_m, float).reshape(-1, 3)[:, None, :] + np.einsum("nij,kj->nki", R, formation.offsets_m)

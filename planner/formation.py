"""Camera footprint and the virtual-leader formation (paper eqs. 1-4).

STUB: owned by the planner-core work.
"""

from __future__ import annotations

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
    """rows x cols followers; overlaps are fractions of one footprint shared by neighbours."""

    rows: int = 2
    cols: int = 2
    overlap_w: float = 0.0419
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

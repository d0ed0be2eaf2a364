"""Viewpoint generation (paper eqs. 5-9). STUB: owned by the planner-core work."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.validation import check_number


@dataclass(frozen=True)
class ViewpointParams:
    """Overlaps between consecutive formation footprints (fractions), DBSCAN settings, mode."""

    overlap_w: float = 0.0
    overlap_h: float = 0.0

    def __post_init__(self) -> None:
        check_number("overlap_w", self.overlap_w, lo=0, hi=1, hi_open=True)
        check_number("overlap_h", self.overlap_h, lo=0, hi=1, hi_open=True)


@dataclass(frozen=True)
class Viewpoints:
    """Viewpoints of the virtual leader, in the planning frame (metres, z up).

    positions_m : (n, 3) float, where the leader is.
    look : (n, 3) float, unit vector the cameras look along (towards the surface).
    layer : (n,) int, slice index from the bottom (roof layers come after the slices).
    cluster : (n,) int, DBSCAN cluster id within the layer (several blocks -> several ids).
    """

    positions_m: "np.ndarray"
    look: "np.ndarray"
    layer: "np.ndarray"
    cluster: "np.ndarray"

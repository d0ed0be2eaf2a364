"""Scenario section ``routing:`` and the leader's clearance that keeps the whole formation clear.

Clearance of the whole formation: the default clearance is the mission's safety margin
(5 m) plus the largest follower offset from the leader (|Delta_i|, 14.1 m for the paper's
2 x 2). Each follower flies straight between its own waypoints (leader point + an offset
of norm <= |Delta|_max), so by convexity every follower stays within |Delta|_max of the
leader's leg at all times: a leader leg clear by margin + |Delta|_max keeps every
follower clear by the margin. This bound is conservative (a formation parallel to a wall
is as far from it as its leader), and it does not hold where a leg's required distance is
relaxed to a viewpoint's own distance (:func:`planner.routing.field.leg_required_m`): at
viewpoints closer than the clearance (concave corners, pockets) followers can come nearer
than the margin, as they already do at the viewpoint itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.validation import check_choice, check_number

ROUTING_MODES = ("detour", "straight")


@dataclass(frozen=True)
class RoutingParams:
    """Scenario section ``routing:``: how consecutive viewpoints are joined.

    mode : 'detour' (default: blocked legs go around the structure) | 'straight' (the
        paper's straight legs, faithful).
    margin_m : least distance between any drone and the structure along the legs.
    clearance_m : least distance between the *leader's* legs and the structure; None:
        ``margin_m`` + the largest follower offset |Delta_i| (clears the whole
        formation, see the module docstring).
    voxel_m : distance-field voxel; None: ``clearance / 12`` clipped to [0.25, 2] m.
    max_voxels : the voxel is enlarged until the grid has at most this many voxels.
    transit_spacing_m : lattice spacing of the transit nodes; None: clearance / 2.
    neighbours : roadmap edges per node (k nearest).
    """

    mode: str = "detour"
    margin_m: float = 5.0
    clearance_m: float | None = None
    voxel_m: float | None = None
    max_voxels: int = 12_000_000
    transit_spacing_m: float | None = None
    neighbours: int = 16

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, ROUTING_MODES)
        check_number("margin_m", self.margin_m, lo=0, hi=1000)
        if self.clearance_m is not None:
            check_number("clearance_m", self.clearance_m, lo=0, hi=1000, lo_open=True)
        if self.voxel_m is not None:
            check_number("voxel_m", self.voxel_m, lo=0.05, hi=50)
        check_number("max_voxels", self.max_voxels, lo=1000, hi=500_000_000, integer=True)
        if self.transit_spacing_m is not None:
            check_number("transit_spacing_m", self.transit_spacing_m, lo=0.1, hi=1000)
        check_number("neighbours", self.neighbours, lo=2, hi=100, integer=True)


def vertical_reach_m(offsets_m: np.ndarray | None) -> float:
    """How far above or below the leader a drone of the formation can be, in any frame
    the formation flies (:func:`planner.formation.formation_frames`: heading about z,
    tilt about the body y axis, which is horizontal): max over the offsets of
    ``hypot(Delta_x, Delta_z)``; 0 without offsets."""
    if offsets_m is None or len(offsets_m) == 0:
        return 0.0
    o = np.asarray(offsets_m, dtype=np.float64).reshape(-1, 3)
    return float(np.hypot(o[:, 0], o[:, 2]).max())


def leader_z_range_m(drone_z_range_m: tuple[float, float], offsets_m: np.ndarray | None) -> tuple[float, float] | None:
    """The band of heights of the virtual leader that keeps every drone inside
    ``drone_z_range_m`` (lowest, highest z of any drone), or None if it is empty."""
    r = vertical_reach_m(offsets_m)
    lo, hi = float(drone_z_range_m[0]) + r, float(drone_z_range_m[1]) - r
    return (lo, hi) if lo <= hi else None


def formation_clearance_m(params: RoutingParams, offsets_m: np.ndarray | None) -> float:
    """The leader's clearance: ``params.clearance_m`` or margin + max |Delta_i|."""
    if params.clearance_m is not None:
        return float(params.clearance_m)
    reach = 0.0 if offsets_m is None or len(offsets_m) == 0 else float(np.linalg.norm(offsets_m, axis=1).max())
    return float(params.margin_m) + reach


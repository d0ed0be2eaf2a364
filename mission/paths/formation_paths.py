"""From the virtual leader's path to every follower's waypoints (paper eqs. 2-3).

At viewpoint k the formation faces the surface: its heading psi_k is the horizontal
direction of the look vector (a look straight down keeps the previous heading, snapped
to the roof tiles' axis, see :func:`planner.formation.formation_headings`). The
planner gives each follower's offset Delta_i from the leader in the leader's body frame
(x forward along the look direction, y left, z up; paper eqs. 2-3, delta_ij and
Delta_j = Delta_i + delta_ij). Follower i is at

    p_ik = leader_k + R_k @ Delta_i,    R_k = Rz(psi_k) @ Ry(-theta_k)

where theta_k is the look vector's elevation. For a vertical wall theta = 0 and this is
exactly the paper's offset rotated into the heading. For a sloped or horizontal surface
(``tilt=True``, the default) the whole formation plane tilts with the camera so that it
stays parallel to the surface: every drone keeps the working distance d and the
footprints keep their overlaps (over a roof the formation's "height" axis lies along
the heading). ``tilt=False`` keeps the offsets' z vertical, as the paper's figures do
for walls only.

The frames are :func:`planner.formation.formation_frames` and the positions
:func:`planner.formation.follower_positions`, the functions the planner's coverage
estimate and viewpoint clearance use, so the layout that is estimated is the layout
that is flown (with ``mission.formation_tilt`` at its default). Every mission caller
places followers through :func:`follower_waypoints`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission.errors import MissionError
from planner.formation import (
    Formation,
    body_frames,
    follower_positions,
    formation_frames,
)


@dataclass(frozen=True)
class FormationWaypoints:
    """Every drone's inspection waypoints.

    points_m : (n_uav, n, 3) float, positions in the planning frame.
    yaw_rad : (n,) float, the formation heading at each viewpoint (CCW from +x).
    pitch_deg : (n,) float, the look vectors' elevation (the wanted gimbal pitch).
    frames : (n, 3, 3) float, body-to-planning rotations used for the offsets.
    """

    points_m: np.ndarray
    yaw_rad: np.ndarray
    pitch_deg: np.ndarray
    frames: np.ndarray


def follower_waypoints(
    leader_points_m: np.ndarray,
    leader_look: np.ndarray,
    formation: Formation,
    *,
    tilt: bool = True,
    initial_yaw_rad: float | None = None,
) -> FormationWaypoints:
    """Place every follower around the leader at each viewpoint (paper eqs. 2-3).

    Parameters
    ----------
    leader_points_m : (n, 3) float
        The virtual leader's viewpoints (or any points along its path) in visiting order.
    leader_look : (n, 3) float
        Look vectors (towards the surface) in the same order; a point between
        viewpoints takes the look of the viewpoint it leaves.
    formation : planner.formation.Formation
        Its ``offsets_m`` ((n_uav, 3) float) are Delta_i in the leader body frame
        (x forward, y left, z up).
    tilt : bool
        Tilt the formation plane with the look vector's elevation (see module doc).
    initial_yaw_rad : float or None
        Heading for vertical looks before the first non-vertical one.

    Returns
    -------
    FormationWaypoints
        ``points_m`` is :func:`planner.formation.follower_positions` (the one place of
        ``leader + R @ Delta_i``), drones first.

    Raises
    ------
    MissionError
        ``leader_points_m`` and ``leader_look`` differ in length.
    """
    lead = np.asarray(leader_points_m, dtype=np.float64).reshape(-1, 3)
    look = np.asarray(leader_look, dtype=np.float64).reshape(-1, 3)
    if len(lead) != len(look):
        raise MissionError(f"leader points and look vectors differ in length: {len(lead)} != {len(look)}")
    ff = formation_frames(look, tilt=tilt, initial_yaw_rad=initial_yaw_rad)
    pts = follower_positions(lead, look, formation, tilt=tilt, initial_yaw_rad=initial_yaw_rad).transpose(1, 0, 2)
    return FormationWaypoints(points_m=pts, yaw_rad=ff.yaw_rad, pitch_deg=ff.pitch_deg, frames=ff.frames)


def assign_slots(slots_m: np.ndarray, start_m: np.ndarray | None = None) -> np.ndarray:
    """Which drone takes which formation slot at each viewpoint, so that paths do not cross.

    When the formation turns (a corner, the far side of a building) a rigid formation
    would make drones swap sides and cross each other's straight legs. Since all drones
    are alike, any drone may fill any slot. Per leg we choose the assignment that
    minimises the sum of squared leg lengths (scipy's ``linear_sum_assignment``): with
    synchronised straight-line legs this is the CAPT assignment (Turpin, Michael and
    Kumar, 2014), whose trajectories do not collide when the formation's slots are far
    enough apart at both ends of the leg.

    Parameters
    ----------
    slots_m : (n_uav, n, 3) float
        Slot positions per viewpoint (slot i = offset i of the formation).
    start_m : (n_uav, 3) float or None
        Where the drones are before the first viewpoint (None: drone i takes slot i first).

    Returns
    -------
    (n, n_uav) int
        ``slot[k, d]``: the slot drone d occupies at viewpoint k.
    """
    from scipy.optimize import linear_sum_assignment

    p = np.asarray(slots_m, dtype=np.float64)
    n_uav, n = p.shape[:2]
    out = np.empty((n, n_uav), dtype=np.int64)
    prev = None if start_m is None else np.asarray(start_m, dtype=np.float64)
    for k in range(n):
        if prev is None:
            out[k] = np.arange(n_uav)
        else:
            cost = ((prev[:, None, :] - p[None, :, k, :]) ** 2).sum(axis=2)
            rows, cols = linear_sum_assignment(cost)
            out[k, rows] = cols
        prev = p[out[k], k]
    return out


def apply_slots(slots_m: np.ndarray, slot: np.ndarray) -> np.ndarray:
    """Each drone's waypoints from slot positions and an assignment.

    ``slots_m`` : (n_uav, n, 3); ``slot`` : (n, n_uav) -> (n_uav, n, 3).
    """
    p = np.asarray(slots_m, dtype=np.float64)
    k = np.arange(p.shape[1])
    return p[np.asarray(slot).T, k[None, :]]


__all__ = ["FormationWaypoints", "apply_slots", "assign_slots", "body_frames", "follower_waypoints"]

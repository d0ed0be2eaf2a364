"""The safety checks of candidate viewpoints: the leader's clearance, the followers' and the
minimum height of every drone (:mod:`planner.viewpoints`, steps 5, 7 and 8).

Leader (:func:`leader_clear`): outside the structure and at least ``clearance_frac * d``
from every surface sample. "Outside" is the closed voxel occupancy of
:mod:`planner.occupancy` (an :class:`InsideTest`), which needs no watertight mesh: a
mesh with holes and a point cloud (whose raw points are among the samples) have an
inside too.

Followers (``follower_clearance_m``, default 5 m, the mission's safety margin): the
leader's filter keeps only the leader at ``clearance_frac * d``; at concave corners
or beside a taller part a follower at its offset (up to |Delta_i| = 14 m from the
leader for the paper's 2 x 2) can be much closer. So every candidate's followers
(in the frame the mission flies, :func:`planner.formation.follower_positions`, tilted
with the camera) must also be outside the structure and at least
``follower_clearance_m`` (+ half the surface-sample spacing, the KD distance's error)
from the surface. A wall candidate that fails only because of its followers is first
pushed outward along its normal by 10 % then 20 % of d (a little farther, a slightly
larger footprint); otherwise it is dropped and the contour down-sampling picks its
clear neighbours instead (a shift along the contour). A roof tile that fails moves
to another clear point of the tile (as for a tile beside a taller part), or up by
10 % / 20 % of d. ``Viewpoints.follower_report`` counts what happened.

Minimum height (``min_drone_height_m``, default 3 m, above the mission's default
``min_alt_m`` of 2 m): every drone of the formation, at its offset in the flown frame,
must be at least this high above the model's base (its lowest point, the ground
when ``model.ground``) at every viewpoint. A viewpoint whose lowest drone would be
lower is lifted straight up until it is not (before the clearance filter, so a lifted
viewpoint is checked where it is flown). The look stays horizontal: the virtual
leader of a 2 x 2 carries no camera, and the lower followers' cameras still see the
base as long as the lift is below half a footprint height. This matters for
structures lower than h_f (the paper's 2 x 2 at d = 20 m has h_f = 34 m and its lower
row 7.8 m below the leader: a low building's mid-height plane at 4 m would put them
under the ground) and for short working distances. ``Viewpoints.height_report``
counts the lifted viewpoints. Roof viewpoints (d above the roof, formation flat) are
checked the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.spatial import cKDTree

from planner.formation import Formation, follower_positions


class InsideTest(Protocol):
    """Anything that tells points inside the structure: :class:`planner.occupancy.Occupancy`
    (the default, robust to holes) or :class:`planner.raycast.SegmentIndex` (ray parity)."""

    def inside(self, points: np.ndarray) -> np.ndarray: ...


def lift_to_floor(cand: np.ndarray, look: np.ndarray, formation: Formation, floor_z_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Lift viewpoints so that no drone of the formation is below ``floor_z_m``.

    cand, look : (m, 3) float. The followers are placed as flown
    (:func:`planner.formation.follower_positions`, tilted with the look); a vertical
    lift does not change the frame, so one pass is exact.

    Returns ``(lifted (m, 3) float, lift_m (m,) float >= 0)``.
    """
    cand = np.asarray(cand, float)
    if len(cand) == 0:
        return cand.copy(), np.zeros(0)
    if formation.n_uav > 0:
        low = follower_positions(cand, look, formation)[:, :, 2].min(axis=1)
        low = np.minimum(low, cand[:, 2])
    else:
        low = cand[:, 2]
    lift = np.maximum(floor_z_m - low, 0.0)
    out = cand.copy()
    out[:, 2] += lift
    return out, lift


def leader_clear(cand: np.ndarray, tree: cKDTree, index: InsideTest, min_clear: float) -> np.ndarray:
    """Mask of candidates far enough from the surface and outside the structure."""
    if len(cand) == 0:
        return np.zeros(0, dtype=bool)
    dist, _ = tree.query(cand)
    ok = dist >= min_clear
    if ok.any():
        ok[np.nonzero(ok)[0][index.inside(cand[ok])]] = False
    return ok


@dataclass(frozen=True)
class FollowerCheck:
    """Follower clearance (the module docstring): formation, threshold (m).

    ``need_inside``: whether a follower can be inside the structure at all. It cannot
    when the leader's clearance (less 3 sample spacings, the KD error) exceeds the largest offset
    |Delta_i|: the segment leader -> follower would have to cross the surface within
    |Delta_i| of a leader that is farther than that from it. Then the ray-cast inside
    test of the followers is skipped.

    ``mesh``, ``exact_min_m``, ``kd_error_m``: with a mesh, a follower whose KD distance
    is below ``exact_min_m + kd_error_m`` (the KD distance overestimates the true one by up
    to about the sample spacing) is judged by its exact distance to the triangles
    (``trimesh.proximity.closest_point``) against ``exact_min_m`` instead: the export
    measures exact distances, so a follower the samples call clear must be clear.
    """

    formation: Formation
    min_m: float
    need_inside: bool = True
    mesh: Any = None
    exact_min_m: float | None = None
    kd_error_m: float = 0.0

    def ok(self, cand: np.ndarray, look: np.ndarray, tree: cKDTree, index: InsideTest) -> np.ndarray:
        """(m,) bool: every follower of each candidate (look (m, 3)) is outside and clear."""
        if len(cand) == 0:
            return np.zeros(0, dtype=bool)
        fol = follower_positions(cand, look, self.formation)  # (m, n_uav, 3)
        flat = fol.reshape(-1, 3)
        dist, _ = tree.query(flat)
        good = dist >= self.min_m
        if self.mesh is not None and self.exact_min_m is not None:
            near = np.flatnonzero(dist < self.exact_min_m + self.kd_error_m)
            if len(near):
                import trimesh

                _, exact, _ = trimesh.proximity.closest_point(self.mesh, flat[near])
                good[near] = np.minimum(np.asarray(exact), dist[near]) >= self.exact_min_m
        if self.need_inside and good.any():
            good[np.nonzero(good)[0][index.inside(flat[good])]] = False
        return good.reshape(fol.shape[:2]).all(axis=1)


def filter_with_followers(
    cand: np.ndarray, normal: np.ndarray, look: np.ndarray, tree: cKDTree, index: InsideTest,
    min_clear: float, followers: "FollowerCheck | None", push_m: tuple[float, ...],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Leader and follower filter, pushing follower failures outward along ``normal``.

    Returns ``(ok, cand, moved, leader_ok)``: the mask, the (possibly moved) candidates,
    which ones were pushed, and the leader-only mask.
    """
    lead_ok = leader_clear(cand, tree, index, min_clear)
    moved = np.zeros(len(cand), dtype=bool)
    if followers is None or not lead_ok.any():
        return lead_ok, cand, moved, lead_ok
    cand = cand.copy()
    ok = lead_ok.copy()
    idx = np.flatnonzero(lead_ok)
    ok[idx] = followers.ok(cand[idx], look[idx], tree, index)
    for push in push_m:
        bad = np.flatnonzero(lead_ok & ~ok)
        if len(bad) == 0:
            break
        c2 = cand[bad] + push * normal[bad]
        good = leader_clear(c2, tree, index, min_clear)
        if good.any():
            g = np.flatnonzero(good)
            good[g] = followers.ok(c2[g], look[bad[g]], tree, index)
        cand[bad[good]] = c2[good]
        ok[bad[good]] = True
        moved[bad[good]] = True
    return ok, cand, moved, lead_ok

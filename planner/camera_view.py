"""What a set of cameras sees, each at its own position and attitude.

The rule is the coverage estimate's (:mod:`planner.coverage`, steps 3-4), applied to
cameras given one by one instead of a formation at viewpoints, so that a flight's
photos and the plan's estimate are counted alike:

* :func:`seen_samples` (:func:`planner.coverage.seen_samples`, the estimate's own
  test, re-exported here): a surface sample is seen by a camera when it is in front of it,
  inside the vertical field of view alpha (about the camera's ``up`` axis) and the
  horizontal beta (about its ``left`` axis), at most ``max_range_m`` away, facing the
  camera (the angle between the ray and the sample's normal below
  ``max_incidence_deg``) and the segment camera -> sample crosses no triangle (the ray
  caster :class:`planner.raycast.SegmentIndex`; hits closer than ``tolerance_m`` to
  the sample do not occlude it).
* :func:`surface_fractions`: the fractions of the sampled area seen, overall, on
  vertical faces (|n_z| < 0.3), upward and downward faces, downward faces on the ground
  (within 0.5 m of the model's lowest point) left out, as the estimate does.
* :func:`axis_hits`: where each camera's optical axis first meets the surface within a
  range, the distance to it and the incidence there (0 deg: the camera looks straight
  at the face; above 90 deg the axis met a face from behind).

Arrays: positions and axes ``(m, 3)`` float (unit axes, one row per camera), samples
``(n, 3)`` float with unit normals ``(n, 3)``; all in one metric frame (the planning
frame of ``model.ply``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.coverage import VERTICAL_NZ, seen_samples  # seen_samples: the estimate's own test
from planner.raycast import SegmentIndex

#: Downward faces this close (m) above the model's lowest point are its footprint on the
#: ground: no camera can see them, and no fraction counts them (planner.coverage).
GROUND_HEIGHT_M = 0.5


def ground_samples(points: np.ndarray, normals: np.ndarray, zmin: float) -> np.ndarray:
    """(n,) bool: downward samples on the ground (the model's footprint), never seen."""
    return (np.asarray(normals)[:, 2] < -0.9) & (np.asarray(points)[:, 2] < zmin + GROUND_HEIGHT_M)


def surface_fractions(covered: np.ndarray, normals: np.ndarray, ground: np.ndarray) -> dict[str, Any]:
    """Fractions of the (area-uniform) samples seen: ``overall``, ``vertical``,
    ``upward``, ``downward`` (None where the model has no such surface) and the
    ``samples`` counted (ground left out)."""
    valid = ~np.asarray(ground, bool)
    nz = np.asarray(normals)[:, 2]

    def frac(mask: np.ndarray) -> float | None:
        m = mask & valid
        return float(covered[m].mean()) if m.any() else None

    return {
        "overall": frac(np.ones(len(nz), bool)),
        "vertical": frac(np.abs(nz) < VERTICAL_NZ),
        "upward": frac(nz >= VERTICAL_NZ),
        "downward": frac(nz <= -VERTICAL_NZ),
        "samples": int(valid.sum()),
    }


def axis_hits(cam_pos: np.ndarray, forward: np.ndarray, index: SegmentIndex, *,
              max_range_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each camera's optical axis first meets a triangle within ``max_range_m``.

    Returns ``hit`` (m,) bool, ``distance_m`` (m,) float (NaN without a hit) and
    ``incidence_deg`` (m,) float: the angle between the reversed axis and the normal
    of the face met (0 straight on, 90 grazing, above 90 from behind; NaN without a
    hit; the normal is the triangle's winding normal, outward on a cleaned model).
    """
    cams = np.asarray(cam_pos, float).reshape(-1, 3)
    f = np.asarray(forward, float).reshape(-1, 3)
    if not len(cams):
        empty = np.zeros(0)
        return empty.astype(bool), empty, empty
    t, tri = index.first_hits(cams, cams + max_range_m * f)
    hit = tri >= 0
    dist = np.where(hit, t * max_range_m, np.nan)
    inc = np.full(len(cams), np.nan)
    if hit.any():
        n = np.cross(index.e1[tri[hit]], index.e2[tri[hit]])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        cos = np.clip(-np.einsum("ij,ij->i", f[hit], n), -1.0, 1.0)
        inc[hit] = np.degrees(np.arccos(cos))
    return hit, dist, inc


__all__ = ["GROUND_HEIGHT_M", "axis_hits", "ground_samples", "seen_samples", "surface_fractions"]

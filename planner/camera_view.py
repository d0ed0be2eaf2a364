"""What a set of cameras sees, each at its own position and attitude.

The rule is the coverage estimate's (:mod:`planner.coverage`, steps 3-4), applied to
cameras given one by one instead of a formation at viewpoints, so that a flight's
photos and the plan's estimate are counted alike:

* :func:`seen_samples`: a surface sample is seen by a camera when it is in front of it,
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

import math
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from planner.coverage import VERTICAL_NZ
from planner.raycast import SegmentIndex

#: Downward faces this close (m) above the model's lowest point are its footprint on the
#: ground: no camera can see them, and no fraction counts them (planner.coverage).
GROUND_HEIGHT_M = 0.5


def seen_samples(
    points: np.ndarray,
    normals: np.ndarray,
    cam_pos: np.ndarray,
    forward: np.ndarray,
    left: np.ndarray,
    up: np.ndarray,
    *,
    alpha_deg: float,
    beta_deg: float,
    max_range_m: float,
    max_incidence_deg: float,
    index: SegmentIndex,
    tolerance_m: float = 0.05,
    skip: np.ndarray | None = None,
    batch: int = 64,
) -> np.ndarray:
    """Which samples (n,) some camera sees, by the rule of the module docstring.

    ``skip`` : (n,) bool, samples not to test (e.g. ground faces). Returns (n,) bool.
    """
    pts = np.asarray(points, float).reshape(-1, 3)
    nrm = np.asarray(normals, float).reshape(-1, 3)
    cams = np.asarray(cam_pos, float).reshape(-1, 3)
    f, lf, uu = (np.asarray(a, float).reshape(-1, 3) for a in (forward, left, up))
    covered = np.zeros(len(pts), dtype=bool)
    if not len(cams) or not len(pts):
        return covered
    skip = np.zeros(len(pts), dtype=bool) if skip is None else np.asarray(skip, bool)
    tan_a = math.tan(math.radians(alpha_deg) / 2)
    tan_b = math.tan(math.radians(beta_deg) / 2)
    cos_inc = math.cos(math.radians(max_incidence_deg))
    tree = cKDTree(pts)
    for s in range(0, len(cams), batch):
        sl = slice(s, min(s + batch, len(cams)))
        lists = tree.query_ball_point(cams[sl], max_range_m, return_sorted=False)
        lens = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
        if lens.sum() == 0:
            continue
        cam = np.repeat(np.arange(sl.start, sl.stop), lens)
        smp = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
        keep = ~covered[smp] & ~skip[smp]
        cam, smp = cam[keep], smp[keep]
        v = pts[smp] - cams[cam]
        depth = np.einsum("ij,ij->i", v, f[cam])
        dist = np.linalg.norm(v, axis=1)
        ok = (
            (depth > 1e-3)
            & (np.abs(np.einsum("ij,ij->i", v, lf[cam])) <= depth * tan_b)
            & (np.abs(np.einsum("ij,ij->i", v, uu[cam])) <= depth * tan_a)
            & (-np.einsum("ij,ij->i", v, nrm[smp]) >= cos_inc * dist)
        )
        cam, smp, dist = cam[ok], smp[ok], dist[ok]
        # one unoccluded ray per sample is enough: try the nearest camera first
        order = np.lexsort((dist, smp))
        cam, smp, dist = cam[order], smp[order], dist[order]
        while len(smp):
            first = np.ones(len(smp), dtype=bool)
            first[1:] = smp[1:] != smp[:-1]
            c1, s1, d1 = cam[first], smp[first], dist[first]
            blocked = index.segment_hits(
                cams[c1], pts[s1], t_hi=np.maximum(1.0 - tolerance_m / np.maximum(d1, 1e-9), 1e-6)
            )
            covered[s1[~blocked]] = True
            rest = ~first & ~covered[smp]
            cam, smp, dist = cam[rest], smp[rest], dist[rest]
    return covered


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

"""What one camera sees: the surface in its footprint, with occlusion, and its optical axis' hit.

A camera is a position and a frame (columns: optical axis, image left, image up, the
frames of :func:`planner.formation.body_frames`) with the formation camera's field of
view: alpha (vertical, along image up) x beta (horizontal, along image left), the
angles of paper eq. 1.

* **The patch** (:func:`visible_patches`): the surface is sampled uniformly by area
  (:func:`surface_samples`, seeded); a sample belongs to a camera's patch when it lies
  inside the camera's alpha x beta pyramid, within the range, on a face turned towards
  the camera, and the ray from the camera to it crosses no other triangle (occlusion:
  the same test as the coverage estimate). Each sample stands for the same area, so
  sums over the patch are area-weighted: its area, its mean outward normal and its mean
  offset from the camera (:class:`Patches`). Samples rather than a fan of rays from the
  camera: a fan of a few dozen rays puts two or three rays on a 10 m column seen from
  25 m, and the mean normal of those jumps as the axis turns (an edge ray seen grazing
  stands for a large area), while area samples keep the estimate smooth.
* **The axis hit** (:func:`axis_hits`): one ray along the optical axis, its first hit
  within the range and the incidence there (the angle between the axis and the face
  normal), the issue's measure of a photo.

Pure functions on arrays: the ray caster is a :class:`planner.raycast.SegmentIndex`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from planner.coverage import sample_surface
from planner.formation import Camera, body_frames
from planner.raycast import SegmentIndex

#: About this many samples fall on one camera footprint at d (w x h of eq. 1).
SAMPLES_PER_FOOTPRINT = 300
#: Bounds of the sample count, whatever the model's area.
MIN_SAMPLES, MAX_SAMPLES = 2000, 100_000


@dataclass(frozen=True)
class SurfaceSamples:
    """Uniform area samples of the surface: points_m (s, 3), normals (s, 3) float
    (outward), area_m2 (the area each sample stands for) and a KD-tree of the points."""

    points_m: np.ndarray
    normals: np.ndarray
    area_m2: float
    tree: Any


def surface_samples(mesh: Any, camera: Camera, rng: np.random.Generator, *,
                    per_footprint: int = SAMPLES_PER_FOOTPRINT) -> SurfaceSamples:
    """About ``per_footprint`` samples per camera footprint at d, between
    :data:`MIN_SAMPLES` and :data:`MAX_SAMPLES` in all (mesh: trimesh.Trimesh)."""
    h = 2.0 * camera.distance_m * math.tan(math.radians(camera.alpha_deg) / 2.0)
    w = 2.0 * camera.distance_m * math.tan(math.radians(camera.beta_deg) / 2.0)
    n = int(np.clip(float(mesh.area) * per_footprint / (w * h), MIN_SAMPLES, MAX_SAMPLES))
    pts, normals, _ = sample_surface(mesh, n, rng)
    return SurfaceSamples(pts, normals, float(mesh.area) / n, cKDTree(pts))


@dataclass(frozen=True)
class Patches:
    """Each camera's patch: the surface it sees in its footprint (see the module docstring).

    sees : (k,) bool, some sample of the footprint is visible: it holds structure.
    target_m : (k, 3) float, the patch's head-on point (NaN where none): of the visible
        samples whose score (incidence, more for a far sample: :func:`visible_patches`) is
        within ``head_on_tol_deg`` of the least, the one nearest to their centroid.
    target_incidence_deg : (k,) float, the incidence of the ray from the camera to it
        (the angle between that ray and the face normal there; NaN where none).
    target_normal : (k, 3) float, the mean inward normal of those samples (the
        area-weighted normal of the head-on part of the patch; NaN where none).
    candidates : (k,) int, samples in the footprint on faces turned towards the camera
        (before the occlusion test).
    """

    sees: np.ndarray
    target_m: np.ndarray
    target_incidence_deg: np.ndarray
    target_normal: np.ndarray
    candidates: np.ndarray

    def subset(self, idx: np.ndarray) -> "Patches":
        """The patches of cameras ``idx``."""
        return Patches(self.sees[idx], self.target_m[idx], self.target_incidence_deg[idx], self.target_normal[idx],
                       self.candidates[idx])


def visible_patches(
    samples: SurfaceSamples,
    index: SegmentIndex,
    positions_m: np.ndarray,
    frames: np.ndarray,
    camera: Camera,
    *,
    range_m: float,
    tolerance_m: float = 0.05,
    head_on_tol_deg: float = 5.0,
    elevation_deg: tuple[float, float] = (-90.0, 90.0),
    distance_m: float | None = None,
    far_penalty_deg: float = 30.0,
    batch: int = 16,
    chunk: int = 64,
) -> Patches:
    """Each camera's patch (:class:`Patches`).

    positions_m : (k, 3) float; frames : (k, 3, 3) float (columns axis, left, up).
    tolerance_m : hits closer than this to a sample do not occlude it (the caster's
    deviation when ``index`` is a proxy).
    head_on_tol_deg : the samples that make the head-on point (:attr:`Patches.target_m`).
    elevation_deg : (lo, hi), the head-on point is one the camera can point at (its
    direction's elevation within the camera's pitch range).
    distance_m, far_penalty_deg : a sample farther than ``distance_m`` (d) counts as if
    seen ``far_penalty_deg`` more obliquely per d beyond it, so a camera prefers the
    near surface seen nearly head-on to a far one seen exactly head-on (a lower roof
    behind the edge of the one it was placed over); None: no penalty.

    Only what the head-on point needs is tested for occlusion: each camera's samples in
    order of decreasing cosine of incidence, ``batch`` at a time, until one is visible,
    then every sample within ``head_on_tol_deg`` of it (a footprint with no visible
    sample is tested whole).
    """
    cams = np.asarray(positions_m, dtype=np.float64).reshape(-1, 3)
    R = np.asarray(frames, dtype=np.float64).reshape(-1, 3, 3)
    k = len(cams)
    sees = np.zeros(k, dtype=bool)
    target = np.full((k, 3), np.nan)
    target_inc = np.full(k, np.nan)
    target_n = np.full((k, 3), np.nan)
    candidates = np.zeros(k, dtype=np.int64)
    tan_a = math.tan(math.radians(camera.alpha_deg) / 2.0)
    tan_b = math.tan(math.radians(camera.beta_deg) / 2.0)
    pts, nrm = samples.points_m, samples.normals
    tol_deg = float(head_on_tol_deg)
    for s in range(0, k, chunk):
        sl = slice(s, min(s + chunk, k))
        lists = samples.tree.query_ball_point(cams[sl], range_m, return_sorted=False)
        lens = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
        if lens.sum() == 0:
            continue
        cam = np.repeat(np.arange(sl.start, sl.stop), lens)
        smp = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
        v = pts[smp] - cams[cam]
        depth = np.einsum("ij,ij->i", v, R[cam, :, 0])
        ok = (
            (depth > 1e-3)
            & (np.abs(np.einsum("ij,ij->i", v, R[cam, :, 1])) <= depth * tan_b)
            & (np.abs(np.einsum("ij,ij->i", v, R[cam, :, 2])) <= depth * tan_a)
            & (np.einsum("ij,ij->i", v, nrm[smp]) < 0.0)
        )
        cam, smp, v = cam[ok], smp[ok], v[ok]
        if not len(cam):
            continue
        candidates += np.bincount(cam, minlength=k)
        dist = np.linalg.norm(v, axis=1)
        cos = -np.einsum("ij,ij->i", v, nrm[smp]) / np.maximum(dist, 1e-9)
        elev = np.degrees(np.arcsin(np.clip(v[:, 2] / np.maximum(dist, 1e-9), -1.0, 1.0)))
        aimable = (elev >= elevation_deg[0] - 1e-9) & (elev <= elevation_deg[1] + 1e-9)
        score = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        if distance_m is not None:
            score = score + far_penalty_deg * np.maximum(dist / distance_m - 1.0, 0.0)
        # per camera, aimable samples first, then by increasing score
        order = np.lexsort((score, ~aimable, cam))
        cam, smp, dist, cos, aimable, score = (cam[order], smp[order], dist[order], cos[order], aimable[order],
                                               score[order])
        starts = np.flatnonzero(np.r_[True, cam[1:] != cam[:-1]])
        run = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(cam)]))
        rank = np.arange(len(cam)) - starts[run]
        tested = np.zeros(len(cam), dtype=bool)
        visible = np.zeros(len(cam), dtype=bool)
        best = np.full(len(starts), np.nan)  # score of the best visible aimable sample
        for r in range(0, int(rank.max()) + 1, batch):
            found = np.isfinite(best)
            need = ~tested & np.where(found[run], aimable & (score <= np.nan_to_num(best)[run] + tol_deg + 1e-9),
                                      rank < r + batch)
            if not need.any():
                if found.all() or not (~tested).any():
                    break
                continue
            idx = np.flatnonzero(need)
            hid = index.segment_hits(cams[cam[idx]], pts[smp[idx]],
                                     t_hi=np.maximum(1.0 - tolerance_m / np.maximum(dist[idx], 1e-9), 1e-6))
            tested[idx] = True
            visible[idx[~hid]] = True
            vis_aim = visible & aimable
            first_vis = np.full(len(starts), -1)
            hit_runs = run[vis_aim]
            if len(hit_runs):
                # sorted by decreasing cosine within a run: the first visible is the best
                pos = np.flatnonzero(vis_aim)
                u_runs, first = np.unique(hit_runs, return_index=True)
                first_vis[u_runs] = pos[first]
            best = np.where(first_vis >= 0, score[np.maximum(first_vis, 0)], np.nan)
        ids = cam[starts]
        sees[ids] |= np.bincount(run[visible], minlength=len(starts)) > 0
        sel = visible & aimable & np.isfinite(best)[run] & (score <= np.nan_to_num(best)[run] + tol_deg + 1e-9)
        if not sel.any():
            continue
        w = np.bincount(run[sel], minlength=len(starts))
        cen = np.stack([np.bincount(run[sel], weights=pts[smp[sel], c], minlength=len(starts)) for c in range(3)], 1)
        cen /= np.maximum(w, 1)[:, None]
        inw = -np.stack([np.bincount(run[sel], weights=nrm[smp[sel], c], minlength=len(starts)) for c in range(3)], 1)
        inw /= np.maximum(np.linalg.norm(inw, axis=1, keepdims=True), 1e-12)
        gap = np.where(sel, np.linalg.norm(pts[smp] - cen[run], axis=1), np.inf)
        o2 = np.lexsort((gap, run))
        first = o2[np.flatnonzero(np.r_[True, run[o2][1:] != run[o2][:-1]])]
        got = sel[first]
        target[ids[run[first[got]]]] = pts[smp[first[got]]]
        target_inc[ids[run[first[got]]]] = np.degrees(np.arccos(np.clip(cos[first[got]], -1.0, 1.0)))
        target_n[ids[run[first[got]]]] = inw[run[first[got]]]
    return Patches(sees=sees, target_m=target, target_incidence_deg=target_inc, target_normal=target_n,
                   candidates=candidates)


def triangle_normals(index: SegmentIndex) -> np.ndarray:
    """(F, 3) float, the unit normal of each of the caster's triangles (their winding:
    outward for a cleaned mesh and its proxy); zero for a degenerate triangle."""
    n = np.cross(index.e1, index.e2)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def axis_hits(index: SegmentIndex, face_normals: np.ndarray, positions_m: np.ndarray, axes: np.ndarray, *,
              range_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each optical axis first meets the structure within ``range_m``.

    face_normals : (F, 3) float, the caster's triangle normals (:func:`triangle_normals`).
    positions_m, axes : (k, 3) float. Returns ``hit`` (k,) bool (a face turned towards the
    camera), ``incidence_deg`` (k,) float (NaN without a hit) and ``distance_m`` (k,)
    float (inf without).
    """
    p = np.asarray(positions_m, dtype=np.float64).reshape(-1, 3)
    a = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    if not len(p):
        return np.zeros(0, bool), np.zeros(0), np.zeros(0)
    t, tri = index.first_hits(p, p + range_m * a)
    got = tri >= 0
    n = np.zeros_like(a)
    n[got] = np.asarray(face_normals, dtype=np.float64)[tri[got]]
    cos = -np.einsum("ki,ki->k", a, n)
    hit = got & (cos > 1e-9)
    inc = np.where(hit, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), np.nan)
    return hit, inc, np.where(hit, t * range_m, np.inf)


def axis_frames(axes: np.ndarray, heading_rad: np.ndarray, *, nadir_tol_deg: float,
                pitch_min_deg: float = -90.0, pitch_max_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera frame (no roll) that points along each axis, within a pitch range.

    axes : (k, 3) float; heading_rad : (k,) float, the heading kept for an axis within
    ``nadir_tol_deg`` of straight down or up (it has no azimuth of its own; such an axis
    is flown exactly vertical). The elevation is clipped to [pitch_min_deg, pitch_max_deg].

    Returns ``yaw_rad`` (k,), ``pitch_deg`` (k,) and ``frames`` (k, 3, 3) (columns
    forward = the axis flown, left, up: :func:`planner.formation.body_frames`).
    """
    v = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    horiz = np.hypot(v[:, 0], v[:, 1])
    elev = np.degrees(np.arctan2(v[:, 2], horiz))
    vertical = np.abs(elev) >= 90.0 - nadir_tol_deg
    yaw = np.where(vertical, np.asarray(heading_rad, dtype=np.float64).reshape(-1), np.arctan2(v[:, 1], v[:, 0]))
    pitch = np.where(vertical, np.sign(elev) * 90.0, elev)
    pitch = np.clip(pitch, pitch_min_deg, pitch_max_deg)
    return yaw, pitch, body_frames(yaw, pitch)


__all__ = ["MAX_SAMPLES", "MIN_SAMPLES", "SAMPLES_PER_FOOTPRINT", "Patches", "SurfaceSamples", "axis_frames",
           "axis_hits", "surface_samples", "triangle_normals", "visible_patches"]

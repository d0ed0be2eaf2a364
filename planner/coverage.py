"""Coverage estimate with occlusion, and the uniform surface samples the planner shares.

The paper claims its viewpoints "cover all surfaces" without measuring it; this
measures it:

1. Sample the surface uniformly by area (``samples`` points, the given
   ``numpy.random.Generator``), each with its face normal.
2. The cameras (:func:`camera_coverage`): each a position and a frame (optical axis,
   image left, image up), with the vertical field of view alpha (along the frame's up
   axis) and the horizontal beta (along its left axis), the angles of eq. 1. The plan's
   are each drone's own camera at each viewpoint where it takes a photo, as flown
   (:class:`planner.aim.CameraAim`: per-drone aim, each along its own axis from its own
   position; or the paper's parallel cameras). :func:`estimate_coverage` places the
   paper's parallel cameras itself: every follower at every viewpoint in the layout
   the mission flies (leader + offset in :func:`planner.formation.formation_frames`:
   turned to the heading of the look vector and tilted with it, so over a roof the
   formation lies flat at d), looking along the leader's look vector. The same
   function measures a flown camera (a photo's position and attitude from a flight
   log), so a flown coverage and the plan's estimate are counted alike.
3. A sample is covered when for some camera it is in front of it, inside both angles,
   at most ``max_range_factor * d`` away, facing the camera (incidence below
   ``max_incidence_deg``) and the segment camera -> sample hits no triangle (ray cast
   against the mesh, or against a vertex-clustered proxy for huge meshes).
4. Fractions are of the sampled area: overall, vertical faces (|n_z| < 0.3), upward
   (n_z >= 0.3) and downward (n_z <= -0.3) faces. Downward faces on the ground (the
   footprint of the structure, within 0.5 m of its lowest point) cannot be seen and are
   left out of every fraction.

The cost is set by the sample and camera counts, not by the face count: only the ray
caster's grid (:class:`planner.raycast.SegmentIndex`) grows with the faces (one sort),
which keeps a 10^6-face mesh fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from planner.formation import Camera, Formation, formation_frames
from planner.raycast import SegmentIndex
from planner.validation import check_number

#: |n_z| below this: a vertical (wall) surface.
VERTICAL_NZ = 0.3


@dataclass(frozen=True)
class CoverageParams:
    """Settings of the coverage estimate (see the module docstring)."""

    enabled: bool = True
    samples: int = 30000
    max_range_factor: float = 1.5
    max_incidence_deg: float = 80.0
    proxy_max_faces: int = 200000

    def __post_init__(self) -> None:
        check_number("samples", self.samples, lo=100, hi=2_000_000, integer=True)
        check_number("max_range_factor", self.max_range_factor, lo=1, hi=10)
        check_number("max_incidence_deg", self.max_incidence_deg, lo=0, hi=90, lo_open=True)
        check_number("proxy_max_faces", self.proxy_max_faces, lo=1000, integer=True)


def sample_surface(mesh: Any, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform area-weighted samples on a mesh.

    Returns
    -------
    points : (n, 3) float, normals : (n, 3) float, face : (n,) int.
    """
    area = mesh.area_faces
    face = rng.choice(len(area), size=n, p=area / area.sum())
    r = rng.random((n, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    tri = mesh.triangles[face]
    pts = tri[:, 0] + r[:, :1] * (tri[:, 1] - tri[:, 0]) + r[:, 1:] * (tri[:, 2] - tri[:, 0])
    return pts, mesh.face_normals[face], face


def estimate_coverage(
    mesh: Any,
    leader_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    params: CoverageParams,
    *,
    rng: np.random.Generator,
    index: SegmentIndex | None = None,
    tolerance_m: float = 0.05,
    clearance_frac: float | None = None,
) -> dict[str, Any]:
    """Coverage of the paper's parallel cameras: every follower along the leader's look.

    mesh : trimesh.Trimesh in the planning frame. leader_m, look : (n, 3) float.
    formation : the offsets of the cameras and, through its camera, the field of view
        (alpha, beta) and the working distance d. The other arguments and the result are
        :func:`camera_coverage`'s.
    """
    leader_m = np.asarray(leader_m, float).reshape(-1, 3)
    look = np.asarray(look, float).reshape(-1, 3)
    # the flown layout: the mission's frames (tilted with the camera, roofs at the
    # snapped previous heading), every follower's camera along the leader's look
    frames = formation_frames(look, tilt=True).frames
    cams = (leader_m[:, None, :] + np.einsum("nij,kj->nki", frames, formation.offsets_m)).reshape(-1, 3)
    axes = np.repeat(frames, formation.n_uav, axis=0)
    return camera_coverage(mesh, cams, axes, formation.require_camera(), params, rng=rng, index=index,
                           tolerance_m=tolerance_m, clearance_frac=clearance_frac)


def camera_coverage(
    mesh: Any,
    positions_m: np.ndarray,
    frames: np.ndarray,
    camera: Camera,
    params: CoverageParams,
    *,
    rng: np.random.Generator,
    index: SegmentIndex | None = None,
    tolerance_m: float = 0.05,
    clearance_frac: float | None = None,
) -> dict[str, Any]:
    """Fraction of the surface area seen by at least one camera, with occlusion.

    mesh : trimesh.Trimesh in the planning frame.
    positions_m : (k, 3) float, the cameras; frames : (k, 3, 3) float, their frames
        (columns: optical axis, image left, image up; :func:`planner.formation.body_frames`).
    camera : the field of view (alpha, beta) and the working distance d (the range).
    index : ray caster to use (e.g. over a simplified proxy); built from ``mesh`` if None.
    tolerance_m : hits closer than this to the sample do not occlude it (set it to the
        proxy's deviation when ``index`` is a proxy).
    clearance_frac : if given, also report ``reachable``: the fraction of the area whose
        straight-on viewpoint (d along the normal) is outside the structure and at least
        ``clearance_frac * d`` from every other sample; an upper bound of sorts for
        what viewpoints at d with that clearance can see head-on (inner courtyards,
        arcades and ceilings are not reachable).

    Returns a JSON-able dict: ``overall``, ``vertical``, ``upward``, ``downward``
    fractions (None where the model has no such surface), ``samples``, ``cameras``.
    """
    pts, normals, _ = sample_surface(mesh, params.samples, rng)
    zmin = mesh.bounds[0, 2]
    ground = (normals[:, 2] < -0.9) & (pts[:, 2] < zmin + 0.5)
    cams = np.asarray(positions_m, float).reshape(-1, 3)
    axes = np.asarray(frames, float).reshape(-1, 3, 3)
    covered = np.zeros(len(pts), dtype=bool)
    n_cam = len(cams)
    if n_cam:
        if index is None:
            index = SegmentIndex(mesh.triangles)
        f, left, up = axes[:, :, 0], axes[:, :, 1], axes[:, :, 2]
        tan_a = math.tan(math.radians(camera.alpha_deg) / 2)
        tan_b = math.tan(math.radians(camera.beta_deg) / 2)
        cos_inc = math.cos(math.radians(params.max_incidence_deg))
        r_max = params.max_range_factor * camera.distance_m
        tree = cKDTree(pts)
        for s in range(0, n_cam, 64):
            sl = slice(s, min(s + 64, n_cam))
            lists = tree.query_ball_point(cams[sl], r_max, return_sorted=False)
            lens = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
            if lens.sum() == 0:
                continue
            cam = np.repeat(np.arange(sl.start, sl.stop), lens)
            smp = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
            keep = ~covered[smp] & ~ground[smp]
            cam, smp = cam[keep], smp[keep]
            v = pts[smp] - cams[cam]
            depth = np.einsum("ij,ij->i", v, f[cam])
            dist = np.linalg.norm(v, axis=1)
            ok = (
                (depth > 1e-3)
                & (np.abs(np.einsum("ij,ij->i", v, left[cam])) <= depth * tan_b)
                & (np.abs(np.einsum("ij,ij->i", v, up[cam])) <= depth * tan_a)
                & (-np.einsum("ij,ij->i", v, normals[smp]) >= cos_inc * dist)
            )
            cam, smp, dist = cam[ok], smp[ok], dist[ok]
            if not len(cam):
                continue
            # one ray per still-uncovered sample is enough: try the nearest camera first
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
    valid = ~ground
    nz = normals[:, 2]
    reachable = None
    if clearance_frac is not None:
        if index is None:
            index = SegmentIndex(mesh.triangles)
        d = camera.distance_m
        spacing = math.sqrt(mesh.area / len(pts))
        head_on = pts + d * normals
        gap, _ = cKDTree(pts).query(head_on)
        ok = gap >= clearance_frac * d - spacing
        ok[ok] = ~index.inside(head_on[ok])
        reachable = float(ok[valid].mean()) if valid.any() else None

    def frac(mask):
        m = mask & valid
        return float(covered[m].mean()) if m.any() else None

    return {
        "overall": frac(np.ones(len(pts), bool)),
        "vertical": frac(np.abs(nz) < VERTICAL_NZ),
        "upward": frac(nz >= VERTICAL_NZ),
        "downward": frac(nz <= -VERTICAL_NZ),
        "reachable": reachable,
        "samples": int(valid.sum()),
        "cameras": int(n_cam),
        "max_range_m": params.max_range_factor * camera.distance_m,
    }

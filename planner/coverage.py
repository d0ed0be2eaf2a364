"""Coverage estimate with occlusion, and the segment ray caster the planner shares.

The paper claims its viewpoints "cover all surfaces" without measuring it; this
measures it:

1. Sample the surface uniformly by area (``samples`` points, the given
   ``numpy.random.Generator``), each with its face normal.
2. Place every follower at every viewpoint in the layout the mission flies (leader +
   offset in :func:`planner.formation.formation_frames`: turned to the heading of the
   look vector and tilted with it, so over a roof the formation lies flat at d); its
   camera looks along the leader's look vector, with the vertical field of view alpha
   (along the frame's up axis) and the horizontal beta (along its left axis), the
   angles of eq. 1.
3. A sample is covered when for some camera it is in front of it, inside both angles,
   at most ``max_range_factor * d`` away, facing the camera (incidence below
   ``max_incidence_deg``) and the segment camera -> sample hits no triangle (ray cast
   against the mesh, or against a vertex-clustered proxy for huge meshes).
4. Fractions are of the sampled area: overall, vertical faces (|n_z| < 0.3), upward
   (n_z >= 0.3) and downward (n_z <= -0.3) faces. Downward faces on the ground (the
   footprint of the structure, within 0.5 m of its lowest point) cannot be seen and are
   left out of every fraction.

The cost is set by the sample and camera counts, not by the face count: only the ray
caster's grid grows with the faces (one sort), which keeps a 10^6-face mesh fast.
Ray casting: embree is not available, and trimesh's rtree caster queries a box per ray
in Python, so :class:`SegmentIndex` is a uniform grid over the triangles, queried for
all segments at once with numpy, plus a vectorised Moller-Trumbore test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from planner.formation import Camera, Formation, formation_frames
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


class SegmentIndex:
    """Uniform grid over triangles to test many segments against them at once.

    triangles : (n, 3, 3) float.
    labels : (n,) int or None, a part id per triangle (used by :meth:`inside`).
    """

    def __init__(self, triangles: np.ndarray, labels: np.ndarray | None = None, *,
                 max_entries: int = 20_000_000):
        tri = np.asarray(triangles, dtype=float)
        self.tri = tri
        self.labels = labels
        self.v0 = tri[:, 0]
        self.e1 = tri[:, 1] - tri[:, 0]
        self.e2 = tri[:, 2] - tri[:, 0]
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        self.origin = lo.min(axis=0) - 1e-6
        span = hi.max(axis=0) - self.origin + 1e-6
        size = np.median((hi - lo).max(axis=1))
        # about two triangles across a cell, but no coarser than 1/32 of the model
        # (big flat faces) and no finer than 1/256 of it
        cell = max(min(float(size) * 2.0, float(span.max()) / 32.0), float(span.max()) / 256.0, 1e-3)
        while True:
            pad = 0.5 * cell  # conservative against the c/2 sampling of segments
            i0 = np.floor((lo - pad - self.origin) / cell).astype(np.int64)
            i1 = np.floor((hi + pad - self.origin) / cell).astype(np.int64)
            i0 = np.maximum(i0, 0)
            dims = np.ceil(span / cell).astype(np.int64) + 1
            i1 = np.minimum(i1, dims - 1)
            ext = i1 - i0 + 1
            counts = ext.prod(axis=1)
            if counts.sum() <= max_entries:
                break
            cell *= 1.5
        self.cell = cell
        self.dims = dims
        # expand every triangle to the cells of its (padded) box
        tri_id = np.repeat(np.arange(len(tri)), counts)
        start = np.cumsum(counts) - counts
        local = np.arange(counts.sum()) - np.repeat(start, counts)
        ex = ext[tri_id]
        kz = local % ex[:, 2]
        ky = (local // ex[:, 2]) % ex[:, 1]
        kx = local // (ex[:, 2] * ex[:, 1])
        c = i0[tri_id] + np.column_stack([kx, ky, kz])
        keys = self._key(c)
        order = np.argsort(keys, kind="stable")
        keys, self.cell_tris = keys[order], tri_id[order]
        self.keys, first = np.unique(keys, return_index=True)
        self.starts = first
        self.ends = np.append(first[1:], len(keys))

    def _key(self, c: np.ndarray) -> np.ndarray:
        return (c[:, 0] * self.dims[1] + c[:, 1]) * self.dims[2] + c[:, 2]

    def _pairs(self, a: np.ndarray, b: np.ndarray, *, unique: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Candidate (segment, triangle) pairs for segments a -> b (``unique``: no repeats)."""
        length = np.linalg.norm(b - a, axis=1)
        steps = np.maximum(np.ceil(length / (0.5 * self.cell)).astype(np.int64), 1) + 1
        seg = np.repeat(np.arange(len(a)), steps)
        start = np.cumsum(steps) - steps
        k = np.arange(steps.sum()) - np.repeat(start, steps)
        t = k / (steps[seg] - 1)
        p = a[seg] + (b - a)[seg] * t[:, None]
        c = np.floor((p - self.origin) / self.cell).astype(np.int64)
        ok = ((c >= 0) & (c < self.dims)).all(axis=1)
        seg, c = seg[ok], c[ok]
        keys = self._key(c)
        pos = np.searchsorted(self.keys, keys)
        pos = np.minimum(pos, len(self.keys) - 1)
        hit = self.keys[pos] == keys
        seg, pos = seg[hit], pos[hit]
        if len(seg) == 0:
            return seg, seg
        sk = np.unique(seg.astype(np.int64) * (len(self.keys) + 1) + pos)
        seg, pos = sk // (len(self.keys) + 1), sk % (len(self.keys) + 1)
        n = self.ends[pos] - self.starts[pos]
        seg = np.repeat(seg, n)
        st = np.repeat(self.starts[pos], n)
        off = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        tri = self.cell_tris[st + off]
        if not unique:
            return seg, tri
        pair = np.unique(seg * len(self.tri) + tri)
        return pair // len(self.tri), pair % len(self.tri)

    def _intersect(self, a, b, seg, tri, t_lo, t_hi):
        """Moller-Trumbore on pairs: True where segment seg hits triangle tri at t in (t_lo, t_hi)."""
        d = (b - a)[seg]
        e1, e2 = self.e1[tri], self.e2[tri]
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = a[seg] - self.v0[tri]
        u = np.einsum("ij,ij->i", tv, p) * inv
        q = np.cross(tv, e1)
        v = np.einsum("ij,ij->i", d, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > t_lo[seg]) & (t < t_hi[seg])

    def segment_hits(self, a: np.ndarray, b: np.ndarray, *, t_lo: np.ndarray | float = 1e-9,
                     t_hi: np.ndarray | float = 1.0 - 1e-9, chunk: int = 20000) -> np.ndarray:
        """Whether each segment a[i] -> b[i] crosses a triangle at a parameter in (t_lo, t_hi).

        a, b : (m, 3) float. Returns (m,) bool.
        """
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        m = len(a)
        t_lo = np.broadcast_to(np.asarray(t_lo, float), (m,))
        t_hi = np.broadcast_to(np.asarray(t_hi, float), (m,))
        out = np.zeros(m, dtype=bool)
        for s in range(0, m, chunk):
            sl = slice(s, s + chunk)
            seg, tri = self._pairs(a[sl], b[sl], unique=False)
            if len(seg):
                h = self._intersect(a[sl], b[sl], seg, tri, t_lo[sl], t_hi[sl])
                out[s + np.unique(seg[h])] = True
        return out

    def crossing_parity(self, a: np.ndarray, b: np.ndarray, *, chunk: int = 20000) -> np.ndarray:
        """Whether, for some part label, a -> b crosses that part an odd number of times.

        a, b : (m, 3) float. Returns (m,) bool.
        """
        labels = self.labels if self.labels is not None else np.zeros(len(self.tri), np.int64)
        nl = int(labels.max()) + 1
        out = np.zeros(len(a), dtype=bool)
        for s in range(0, len(a), chunk):
            sl = slice(s, s + chunk)
            aa, bb = a[sl], b[sl]
            seg, tri = self._pairs(aa, bb)
            if not len(seg):
                continue
            h = self._intersect(aa, bb, seg, tri, np.zeros(len(aa)), np.ones(len(aa)))
            key = seg[h] * nl + labels[tri[h]]
            cnt = np.bincount(key, minlength=len(aa) * nl).reshape(len(aa), nl)
            out[s:s + len(aa)] = (cnt % 2 == 1).any(axis=1)
        return out

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Whether points are inside a closed part: odd crossings along two rays.

        The rays leave along the two axis directions (of +-x, +-y, +-z) that exit the
        model's bounding box soonest, so a tall tower is tested sideways. Open parts (a
        tube without roof or floor) can count as outside. points : (m, 3). Returns (m,) bool.
        """
        p = np.asarray(points, float) + np.array([1.234e-4, 2.345e-4, 3.456e-4])
        lo = self.tri.min(axis=(0, 1)) - 1.0
        hi = self.tri.max(axis=(0, 1)) + 1.0
        exits = np.concatenate([p - lo, hi - p], axis=1)  # -x, -y, -z, +x, +y, +z
        best2 = np.argsort(exits, axis=1)[:, :2]
        out = np.ones(len(p), dtype=bool)
        for k in range(2):
            d = best2[:, k]
            end = p.copy()
            axis = d % 3
            rows = np.arange(len(p))
            end[rows, axis] = np.where(d < 3, lo[axis], hi[axis])
            out &= self.crossing_parity(p, end)
        return out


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


def camera_axes(look: np.ndarray, *, initial_yaw_rad: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, left and up unit vectors of cameras looking along ``look`` ((n, 3) each).

    The axes of the formation frame (:func:`planner.formation.formation_frames`, tilted):
    forward is the look, up is world z made orthogonal to it, and for a look straight
    down up is the heading (the previous one snapped to 0 or pi,
    :func:`planner.formation.formation_headings`), as on the flown gimbal.
    """
    R = formation_frames(look, tilt=True, initial_yaw_rad=initial_yaw_rad).frames
    return R[:, :, 0], R[:, :, 1], R[:, :, 2]


def estimate_coverage(
    mesh: Any,
    leader_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    camera: Camera,
    params: CoverageParams,
    *,
    rng: np.random.Generator,
    index: SegmentIndex | None = None,
    tolerance_m: float = 0.05,
    clearance_frac: float | None = None,
) -> dict[str, Any]:
    """Fraction of the surface area seen by at least one follower camera, with occlusion.

    mesh : trimesh.Trimesh in the planning frame. leader_m, look : (n, 3) float.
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
    leader_m = np.asarray(leader_m, float).reshape(-1, 3)
    look = np.asarray(look, float).reshape(-1, 3)
    covered = np.zeros(len(pts), dtype=bool)
    n_cam = 0
    if len(leader_m):
        if index is None:
            index = SegmentIndex(mesh.triangles)
        # the flown layout: the mission's frames (tilted with the camera, roofs at the
        # snapped previous heading), every follower's camera along the leader's look
        frames = formation_frames(look, tilt=True).frames
        cams = (leader_m[:, None, :] + np.einsum("nij,kj->nki", frames, formation.offsets_m)).reshape(-1, 3)
        axes = np.repeat(frames, formation.n_uav, axis=0)
        n_cam = len(cams)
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

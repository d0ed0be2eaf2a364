"""The segment ray caster the planner shares (viewpoints' inside test, coverage's occlusion).

Embree is not available, and trimesh's rtree caster queries a box per ray in Python, so
:class:`SegmentIndex` is a uniform grid over the triangles, queried for all segments at
once with numpy, plus a vectorised Moller-Trumbore test. Huge meshes: above
``max_faces`` faces :func:`ray_index` casts against a vertex-clustered proxy
(:func:`planner.mesh.vertex_cluster_proxy`, deviation about one cell), so the time grows
with the face count only through linear passes and one sort.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.mesh import face_components, vertex_cluster_proxy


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
        return self._intersect_t(a, b, seg, tri, t_lo, t_hi)[0]

    def _intersect_t(self, a, b, seg, tri, t_lo, t_hi):
        """:meth:`_intersect` and the segment parameter t of each pair's crossing."""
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
        return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > t_lo[seg]) & (t < t_hi[seg]), t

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

    def first_hits(self, a: np.ndarray, b: np.ndarray, *, chunk: int = 20000) -> tuple[np.ndarray, np.ndarray]:
        """The first triangle each segment a[i] -> b[i] crosses, and where.

        a, b : (m, 3) float. Returns ``t`` (m,) float, the segment parameter of the first
        crossing in (0, 1] (``inf`` where none), and ``tri`` (m,) int, its triangle (-1).
        """
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        m = len(a)
        t_out = np.full(m, np.inf)
        tri_out = np.full(m, -1, dtype=np.int64)
        for s in range(0, m, chunk):
            aa, bb = a[s:s + chunk], b[s:s + chunk]
            seg, tri = self._pairs(aa, bb)
            if not len(seg):
                continue
            h, t = self._intersect_t(aa, bb, seg, tri, np.full(len(aa), 1e-9), np.full(len(aa), 1.0 + 1e-9))
            seg, tri, t = seg[h], tri[h], t[h]
            if not len(seg):
                continue
            order = np.lexsort((tri, t, seg))  # per segment the nearest crossing first (ties: lowest id)
            seg, tri, t = seg[order], tri[order], t[order]
            first = np.ones(len(seg), dtype=bool)
            first[1:] = seg[1:] != seg[:-1]
            t_out[s + seg[first]] = t[first]
            tri_out[s + seg[first]] = tri[first]
        return t_out, tri_out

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


def ray_index(mesh: Any, max_faces: int) -> tuple[SegmentIndex, float]:
    """The ray caster for ``mesh`` (over a proxy above ``max_faces``) and its tolerance (m)."""
    if len(mesh.faces) <= max_faces:
        return SegmentIndex(mesh.triangles, face_components(mesh)), 0.05
    cell = math.sqrt(2.0 * mesh.area / max_faces)
    proxy = vertex_cluster_proxy(mesh, cell)
    return SegmentIndex(proxy.triangles, face_components(proxy)), 1.5 * cell

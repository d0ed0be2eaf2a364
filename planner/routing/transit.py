"""Routes of legs that are not between viewpoints: take-off, transit and return.

:func:`route_segment` gives the straight segment if clear, else the roadmap route between
both ends joined by their clear edges; a :class:`RouteCache` keeps one Dijkstra per
distinct end point, so the mission's legs that share the form-up point run one search
(251 calls -> 38 searches on the twin tower export).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from planner.cost import pair_cost
from planner.errors import PlannerError
from planner.routing.field import segments_clear
from planner.routing.polyline import shortcut_many, smooth_many
from planner.routing.roadmap import Router, node_path


class RouteCache:
    """Reusable searches for :func:`route_segment` (take-off, transit and return legs).

    Holds the KD-tree of the roadmap's nodes and, per end point (rounded to 1 mm), its
    clear edges to the roadmap and one Dijkstra from it (distances and predecessors over
    the roadmap), for the last ``max_sources`` end points. A route a -> b searches from
    whichever end already has a Dijkstra, else from the end seen more often (ties: a),
    and joins the other end through its own clear edges: the route is the same as one
    search over the roadmap plus both ends. Mission legs share one end (the form-up point
    above the launch row), so a whole export runs a handful of searches.
    """

    def __init__(self, router: Router, *, max_sources: int = 64):
        from collections import Counter, OrderedDict

        self.router = router
        self.max_sources = int(max_sources)
        self.tree = cKDTree(router.nodes_m) if len(router.nodes_m) else None
        self._attach: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._search: OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._seen: Counter = Counter()
        self.searches = 0

    @staticmethod
    def key(p_m: np.ndarray) -> bytes:
        return np.round(np.asarray(p_m, dtype=np.float64).reshape(3), 3).tobytes()

    def attach(self, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roadmap nodes joined to ``p_m`` by a clear segment ((m,) int) and their F ((m,) float)."""
        k = self.key(p_m)
        if k not in self._attach:
            r = self.router
            p = np.asarray(p_m, dtype=np.float64).reshape(1, 3)
            kk = min(r.neighbours * 2, len(r.nodes_m))
            if kk == 0:
                self._attach[k] = (np.zeros(0, np.int64), np.zeros(0))
            else:
                _, nb = self.tree.query(p, k=kk)
                j = np.asarray(nb).reshape(-1)
                j = j[j < len(r.nodes_m)]
                ok = segments_clear(r.field, np.repeat(p, len(j), axis=0), r.nodes_m[j])
                j = j[ok]
                w = np.maximum(pair_cost(p, r.nodes_m[j], w1=r.w1, w2=r.w2), 1e-9)
                self._attach[k] = (j, w)
        return self._attach[k]

    def search(self, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dijkstra from ``p_m`` over the roadmap: distances ((k + 1,) float, index k is
        ``p_m`` itself) and predecessors ((k + 1,) int)."""
        key = self.key(p_m)
        if key in self._search:
            self._search.move_to_end(key)
            return self._search[key]
        r = self.router
        k = len(r.nodes_m)
        j, w = self.attach(p_m)
        extra = scipy.sparse.coo_matrix((np.concatenate([w, w]), (np.concatenate([np.full(len(j), k), j]),
                                                                  np.concatenate([j, np.full(len(j), k)]))),
                                        shape=(k + 1, k + 1)).tocsr()
        g = scipy.sparse.block_diag([r.graph, scipy.sparse.csr_matrix((1, 1))]).tocsr() + extra
        dist, pred = dijkstra(g, directed=False, indices=k, return_predecessors=True)
        self.searches += 1
        self._search[key] = (dist, pred)
        while len(self._search) > self.max_sources:
            self._search.popitem(last=False)
        return dist, pred

    def route(self, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
        """:func:`route_segment` with this cache."""
        return self.route_many(np.asarray(a_m, float).reshape(1, 3), np.asarray(b_m, float).reshape(1, 3))[0]

    def route_many(self, starts_m: np.ndarray, ends_m: np.ndarray) -> list[np.ndarray]:
        """:func:`route_segment` of each ``starts_m[i] -> ends_m[i]`` ((m, 3) float each):
        one clear test for all, one Dijkstra per source end point, and the routes
        string-pulled and smoothed together (:func:`shortcut_many`, :func:`smooth_many`)."""
        r = self.router
        f = r.field
        a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
        out = [np.zeros((0, 3)) for _ in range(len(a))]
        if len(a) == 0:
            return out
        ka, kb = [self.key(x) for x in a], [self.key(x) for x in b]
        for k in ka + kb:
            self._seen[k] += 1
        if len(r.nodes_m) == 0:
            return out
        clear = segments_clear(f, a, b)
        k_nodes = len(r.nodes_m)
        raw: list[tuple[int, bool, np.ndarray]] = []
        for i in np.flatnonzero(~clear).tolist():
            from_b = kb[i] in self._search and ka[i] not in self._search
            if ka[i] not in self._search and kb[i] not in self._search:
                from_b = self._seen[kb[i]] > self._seen[ka[i]]
            s, t = (b[i], a[i]) if from_b else (a[i], b[i])
            dist, pred = self.search(s)
            j, w = self.attach(t)
            if len(j) == 0:
                continue
            tot = dist[j] + w
            best = int(np.argmin(tot))
            if not np.isfinite(tot[best]):
                continue
            path = node_path(pred, k_nodes, int(j[best]))
            if not path:
                continue
            raw.append((i, from_b, np.vstack([s, r.nodes_m[path[1:]], t])))
        if raw:
            sm = smooth_many(f, shortcut_many(f, [q for _, _, q in raw]), r.w1, r.w2)
            for (i, from_b, _), q in zip(raw, sm):
                q = q[1:-1]
                out[i] = (q[::-1] if from_b else q).copy()
        return out


def route_segment(router: Router, a_m: np.ndarray, b_m: np.ndarray, *,
                  cache: RouteCache | None = None) -> np.ndarray:
    """Intermediate points ((k, 3) float) of a clear route from ``a_m`` to ``b_m``.

    For legs that are not between viewpoints (take-off, transit to the first viewpoint,
    return). k = 0 if the straight segment is clear or if no route exists (check with
    :func:`segments_clear`). ``cache``: a :class:`RouteCache` of ``router`` reused
    between calls (one Dijkstra per distinct end point instead of one per call).
    """
    return (cache if cache is not None else RouteCache(router)).route(a_m, b_m)


def route_segments(router: Router, starts_m: np.ndarray, ends_m: np.ndarray, *,
                   cache: RouteCache | None = None) -> list[np.ndarray]:
    """:func:`route_segment` of each ``starts_m[i] -> ends_m[i]`` ((m, 3) float each),
    searching once from each shared end point. Returns m arrays (k_i, 3)."""
    a = np.asarray(starts_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(ends_m, dtype=np.float64).reshape(-1, 3)
    if len(a) != len(b):
        raise PlannerError(f"{len(a)} starts for {len(b)} ends")
    return (cache if cache is not None else RouteCache(router)).route_many(a, b)



"""Detours of the legs between consecutive viewpoints, and the leader's path as flown.

**Detours** (:func:`route_legs`): for each blocked leg, Dijkstra
(``scipy.sparse.csgraph.dijkstra``) on the roadmap, then shortcutting and smoothing
(:mod:`planner.routing.polyline`). A leg with no clear route (a viewpoint in a pocket
narrower than the clearance) takes the widest route (largest least distance) if its
straight leg breaks the margin and the route gains at least ``tol_m`` (``relaxed``);
otherwise it stays straight (``unroutable``). Both are reported.

**Pockets** (viewpoints in a pocket narrower than the clearance, e.g. a concave corner
or a slot): no roadmap route reaches them at the full clearance. A blocked leg to such a
viewpoint is *relaxed* (the widest route, keeping the largest least distance tau, if the
straight leg comes closer than the margin and the route gains ``tol_m``) or stays
*unroutable* (flown straight). On both the leader comes closer than the clearance (never
closer than the nearer viewpoint allows on relaxed routes) and followers can come closer
than the margin. The pipeline lists every such leg in ``routing.tight_legs``
(report.json) with its least distance, the straight one, and the distances of its two
viewpoints; the mission's clearance check reports each drone's leg that breaks the
margin.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.sparse.csgraph import dijkstra

from planner.cost import pair_cost
from planner.errors import PlannerError
from planner.routing.field import segments_clear, segments_min_distance
from planner.routing.polyline import (
    polyline_cost,
    shortcut,
    shortcut_many,
    smooth,
    smooth_many,
)
from planner.routing.roadmap import Router, edges_csr, node_path


def _route(router: Router, graph: Any, nodes: np.ndarray, src: int, dst: int,
           floor_m: float | None = None) -> np.ndarray | None:
    """Intermediate points ((k, 3) float) of the cheapest clear route src -> dst, None if none."""
    dist, pred = dijkstra(graph, directed=False, indices=src, return_predecessors=True)
    if not np.isfinite(dist[dst]):
        return None
    path = node_path(pred, src, dst)
    if not path:
        return None
    pts = smooth(router.field, shortcut(router.field, nodes[path], floor_m), router.w1, router.w2, floor_m)
    return pts[1:-1].copy()


def _relaxed_graph(router: Router, src: int, dst: int, above_m: float) -> tuple[Any, float] | None:
    """The roadmap plus the candidate edges keeping >= tau, for the largest tau > ``above_m``
    that joins ``src`` and ``dst`` (the widest detour); None if no tau does."""
    from scipy.sparse.csgraph import connected_components

    extra = ~router.pair_clear & (router.pair_min_m > max(above_m, 0.0))
    taus = np.unique(router.pair_min_m[extra])[::-1]  # descending
    if len(taus) == 0:
        return None
    k = len(router.nodes_m)
    pairs, mins = router.pairs, router.pair_min_m

    def graph_for(tau: float):
        sel = extra & (mins >= tau)
        g = edges_csr(router.nodes_m, pairs[sel, 0], pairs[sel, 1], router.w1, router.w2, k)
        return (router.graph + g).tocsr()

    def joined(tau: float) -> bool:
        lab = connected_components(graph_for(tau), directed=False)[1]
        return bool(lab[src] == lab[dst])

    if not joined(float(taus[-1])):
        return None
    lo, hi = 0, len(taus) - 1  # find the first (largest) tau that joins
    while lo < hi:
        mid = (lo + hi) // 2
        if joined(float(taus[mid])):
            hi = mid
        else:
            lo = mid + 1
    tau = float(taus[lo])
    return graph_for(tau), tau


def route_legs(router: Router, order: np.ndarray, *, relax_below_m: float = 5.0) -> dict[str, Any]:
    """Detours of the legs ``order[i] -> order[i+1]`` of the viewpoints of ``router``.

    A blocked leg goes along the cheapest clear roadmap route; if there is none (e.g. a
    viewpoint in a pocket narrower than the clearance), along the cheapest of the widest
    routes (largest least distance tau), but only for a straight leg that comes closer
    than ``relax_below_m`` (the safety margin: the leader itself would break it) and if
    it keeps ``tol_m`` more: counted in ``relaxed``; else the leg stays straight
    (``unroutable``: a roadmap detour for a leg that only grazes the formation clearance
    can cost ten times the leg).

    Returns a dict: ``detours`` (tuple of (k, 3) float per leg, k = 0 for straight legs),
    ``blocked``, ``relaxed``, ``unroutable`` ((n-1,) bool), ``leg_cost`` ((n-1,) float:
    F of the leg as flown), ``straight_cost`` ((n-1,) float), ``straight_min_m`` and
    ``flown_min_m`` ((n-1,) float: least field distance of the straight and of the flown
    leg; -1 means through the structure).
    """
    o = np.asarray(order, dtype=np.int64)
    p = router.nodes_m[: router.n_fixed]
    f = router.field
    a, b = p[o[:-1]], p[o[1:]]
    straight = pair_cost(a, b, w1=router.w1, w2=router.w2)
    blocked = ~segments_clear(f, a, b)
    straight_min = segments_min_distance(f, a, b)
    flown_min = straight_min.copy()
    detours: list[np.ndarray] = [np.zeros((0, 3)) for _ in range(len(a))]
    unroutable = np.zeros(len(a), dtype=bool)
    relaxed = np.zeros(len(a), dtype=bool)
    cost = straight.copy()
    legs = np.flatnonzero(blocked)
    srcs = np.unique(o[legs])
    if len(srcs):
        dist_all, pred_all = dijkstra(router.graph, directed=False, indices=srcs, return_predecessors=True)
    # the roadmap routes of every blocked leg, string-pulled and smoothed together
    found: dict[int, np.ndarray] = {}
    raw = []
    for leg in legs:
        src, dst = int(o[leg]), int(o[leg + 1])
        row = int(np.searchsorted(srcs, src))
        if np.isfinite(dist_all[row, dst]):
            path = node_path(pred_all[row], src, dst)
            if path:
                raw.append((int(leg), router.nodes_m[path]))
    if raw:
        sm = smooth_many(f, shortcut_many(f, [q for _, q in raw]), router.w1, router.w2)
        found = {leg: q[1:-1].copy() for (leg, _), q in zip(raw, sm)}
    for leg in legs:
        src, dst = int(o[leg]), int(o[leg + 1])
        pts = found.get(int(leg))
        if pts is None and straight_min[leg] < relax_below_m:
            rg = _relaxed_graph(router, src, dst, float(straight_min[leg]))
            if rg is not None:
                pts = _route(router, rg[0], router.nodes_m, src, dst, floor_m=rg[1])
                relaxed[leg] = pts is not None
        if pts is None:
            unroutable[leg] = True
            continue
        poly = np.vstack([a[leg], pts, b[leg]])
        m = float(segments_min_distance(f, poly[:-1], poly[1:]).min())
        if relaxed[leg] and m < straight_min[leg] + f.tol_m:  # not worth it: keep the paper's
            unroutable[leg] = True
            relaxed[leg] = False
            continue
        detours[leg] = pts
        flown_min[leg] = m
        cost[leg] = polyline_cost(poly, router.w1, router.w2)
    return {"detours": tuple(detours), "blocked": blocked, "relaxed": relaxed, "unroutable": unroutable,
            "leg_cost": cost, "straight_cost": straight, "straight_min_m": straight_min,
            "flown_min_m": flown_min}


def flown_path(points_m: np.ndarray, detours: tuple[np.ndarray, ...] | list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The leader's path as flown: viewpoints with the detour points inserted.

    points_m : (n, 3) float in visiting order; detours : n - 1 arrays (k_i, 3).

    Returns
    -------
    path : (n + sum k_i, 3) float; is_viewpoint : (n + sum k_i,) bool (False for transit points).
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if len(detours) not in (0, max(len(p) - 1, 0)):
        raise PlannerError(f"{len(detours)} detours for {len(p)} points (need {max(len(p) - 1, 0)})")
    parts, flags = [], []
    for i in range(len(p)):
        parts.append(p[i:i + 1])
        flags.append(np.ones(1, bool))
        if i < len(detours) and len(detours[i]):
            d = np.asarray(detours[i], dtype=np.float64).reshape(-1, 3)
            parts.append(d)
            flags.append(np.zeros(len(d), bool))
    if not parts:
        return np.zeros((0, 3)), np.zeros(0, bool)
    return np.vstack(parts), np.concatenate(flags)



"""The solver's cost matrix of the legs as flown (``routing: mode: detour``).

**Solver costs** (:func:`routed_costs`): F of the straight leg where clear; for each
viewpoint's ``refine_k`` nearest blocked pairs the Dijkstra route string-pulled and
smoothed exactly as the flown legs are (batched, :func:`planner.routing.polyline.
shortcut_many`, :func:`planner.routing.polyline.smooth_many`): estimate / flown median
1.00 (Turtle Tower 0.83-1.04, twin tower 0.88-1.13; the raw Dijkstra F was +8 % median,
up to +70 %); other blocked pairs Dijkstra x the median ratio; unroutable pairs a bounded
search penalty (5 F + the costliest flyable pair), never reported as a J.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse.csgraph import dijkstra

from planner.cost import cost_matrix
from planner.routing.field import (
    DistanceField,
    field_distance,
    leg_required_m,
    segments_clear,
)
from planner.routing.polyline import polyline_cost, shortcut_many, smooth_many
from planner.routing.roadmap import Router, node_path


def blocked_matrix(field: DistanceField, points_m: np.ndarray) -> np.ndarray:
    """(n, n) bool: the straight leg between viewpoints i and j is blocked (symmetric)."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    i, j = np.triu_indices(n, 1)
    d = field_distance(field, p)
    ok = segments_clear(field, p[i], p[j], required_m=leg_required_m(field, d[i], d[j]))
    out = np.zeros((n, n), dtype=bool)
    out[i[~ok], j[~ok]] = True
    return out | out.T


#: Bytes of Dijkstra rows (float64 distances + int32 predecessors) held at once by
#: :func:`routed_costs`.
ROUTED_ROWS_BYTES = 256 * 2**20


@dataclass(frozen=True)
class RoutedCosts:
    """The solver's cost matrix of the legs as flown, and how it was estimated.

    cost_m : (n, n) float, symmetric, zero diagonal (see :func:`routed_costs`).
    blocked : (n, n) bool, the straight leg is blocked.
    refined : (n, n) bool, blocked pairs whose roadmap route was shortcut (string-pulled)
        as the flown legs are.
    unroutable : (n, n) bool, blocked pairs with no clear roadmap route (pockets): their
        entry is the search penalty ``penalty_factor * F + penalty_m``, not a cost.
    ratio : median (shortcut F / Dijkstra F) over the refined pairs, applied to the other
        blocked pairs (1.0 without refined pairs).
    penalty_factor, penalty_m : the penalty of unroutable pairs.
    """

    cost_m: np.ndarray
    blocked: np.ndarray
    refined: np.ndarray
    unroutable: np.ndarray
    ratio: float
    penalty_factor: float
    penalty_m: float

    def summary(self) -> dict[str, Any]:
        """JSON-able counts and parameters of the estimate."""
        up = np.triu(np.ones(self.blocked.shape, bool), 1)
        return {
            "blocked_pairs": int((self.blocked & up).sum()),
            "refined_pairs": int((self.refined & up).sum()),
            "unroutable_pairs": int((self.unroutable & up).sum()),
            "dijkstra_ratio": float(self.ratio),
            "unroutable_penalty": f"{self.penalty_factor:g} * F + {self.penalty_m:.1f}",
        }


def routed_costs(
    router: Router,
    *,
    blocked: np.ndarray | None = None,
    refine_k: int = 10,
    penalty_factor: float = 5.0,
    max_bytes: int = ROUTED_ROWS_BYTES,
) -> RoutedCosts:
    """The solver's estimate of F of every viewpoint pair's leg as flown.

    * clear straight leg: its F (exact, the leg is flown straight);
    * blocked leg, among each viewpoint's ``refine_k`` nearest blocked pairs (by F, the
      pairs a tour actually uses): Dijkstra's roadmap route, string-pulled
      (:func:`shortcut_many`, the flown legs' first step; the flown legs are also
      smoothed, so this is a slight upper bound of their F);
    * other blocked legs: Dijkstra's F times the median shortcut/Dijkstra ratio of the
      refined pairs (never below the straight F);
    * no clear roadmap route (``unroutable``: a viewpoint in a pocket narrower than the
      clearance): ``penalty_factor * F + penalty_m`` with ``penalty_m`` the largest
      estimate of a flyable pair, so that a tour takes no more such legs than it must,
      and the shortest ones. A bounded search penalty, not a cost: such legs are flown
      relaxed or straight (:func:`route_legs`) and their F as flown is reported from the
      final polylines. (Turtle Tower, 5 seeds, J as flown: 4403 with this penalty, 4553
      with ``10 F + a typical leg``, 4420 with the former ``10 F + max F`` and Dijkstra
      estimates; 5 tight legs against 6 with the typical-leg penalty.)

    Dijkstra rows are computed in blocks of at most ``max_bytes``.
    """
    p = router.nodes_m[: router.n_fixed]
    n = len(p)
    f = cost_matrix(p, w1=router.w1, w2=router.w2)
    if blocked is None:
        blocked = blocked_matrix(router.field, p)
    blocked = np.asarray(blocked, dtype=bool)
    est = f.copy()
    refined = np.zeros((n, n), dtype=bool)
    rows = np.flatnonzero(blocked.any(axis=1))
    sel = np.zeros((n, n), dtype=bool)
    if refine_k > 0 and len(rows):
        fb = np.where(blocked, f, np.inf)
        kk = min(int(refine_k), n)
        nb = np.argpartition(fb, kk - 1, axis=1)[:, :kk]
        ri = np.repeat(np.arange(n), kk)
        rj = nb.ravel()
        okp = np.isfinite(fb[ri, rj])
        sel[ri[okp], rj[okp]] = True
        sel |= sel.T
        sel = np.triu(sel, 1)
    per = max(1, int(max_bytes // (12 * max(len(router.nodes_m), 1))))
    paths: list[np.ndarray] = []
    pi: list[int] = []
    pj: list[int] = []
    dij: list[float] = []
    for r0 in range(0, len(rows), per):
        rr = rows[r0 : r0 + per]
        dist, pred = dijkstra(router.graph, directed=False, indices=rr, return_predecessors=True)
        dv = dist[:, :n]
        est[rr] = np.where(blocked[rr], dv, f[rr])
        for t, i in enumerate(rr.tolist()):
            for j in np.flatnonzero(sel[i] & np.isfinite(dv[t])).tolist():
                path = node_path(pred[t], i, j)
                if len(path) > 2:
                    paths.append(router.nodes_m[path])
                    pi.append(i)
                    pj.append(j)
                    dij.append(float(dv[t, j]))
        del dist, pred
    ratio = 1.0
    if paths:
        short = smooth_many(router.field, shortcut_many(router.field, paths), router.w1, router.w2)
        sc = np.array([polyline_cost(s, router.w1, router.w2) for s in short])
        d = np.array(dij)
        sc = np.minimum(sc, d)
        ii, jj = np.array(pi), np.array(pj)
        v = np.maximum(sc, f[ii, jj])
        est[ii, jj] = v
        est[jj, ii] = v
        refined[ii, jj] = refined[jj, ii] = True
        ratio = float(np.median(sc / np.maximum(d, 1e-12)))
    other = blocked & ~refined & np.isfinite(est)
    est[other] = np.maximum(f[other], est[other] * ratio)
    unroutable = blocked & ~np.isfinite(est)
    fin = est[np.isfinite(est)]
    penalty_m = float(fin.max()) if fin.size else 0.0
    est[unroutable] = penalty_factor * f[unroutable] + penalty_m
    est = 0.5 * (est + est.T)  # exactly symmetric (Dijkstra rows agree up to rounding)
    np.fill_diagonal(est, 0.0)
    return RoutedCosts(est, blocked, refined, unroutable, ratio, float(penalty_factor), penalty_m)


def routed_cost_matrix(router: Router, *, blocked: np.ndarray | None = None, **kw: Any) -> np.ndarray:
    """(n, n) float: :attr:`RoutedCosts.cost_m` of :func:`routed_costs` (the solver's
    estimate of F of each leg as flown; a bounded penalty for unroutable pairs)."""
    return routed_costs(router, blocked=blocked, **kw).cost_m


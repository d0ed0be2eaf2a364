"""Shortening a roadmap route: greedy string pulling, then smoothing towards the chords.

A Dijkstra route runs through lattice points, which are not where the cheapest detour
turns: from each kept point the route jumps to the farthest clear later point (F is a
norm, so a shortcut never costs more), then a few rounds pull each remaining point
towards the chord of its neighbours while its segments stay clear and F does not grow.
The batched variants (:func:`shortcut_many`, :func:`smooth_many`) make the same moves for
many routes at once, one :func:`planner.routing.field.segments_clear` call per round.
"""

from __future__ import annotations

import numpy as np

from planner.cost import pair_cost
from planner.routing.field import (
    DistanceField,
    field_distance,
    leg_required_m,
    segments_clear,
)


def shortcut(field: DistanceField, pts: np.ndarray, floor_m: float | None = None) -> np.ndarray:
    """Greedy string pulling: from each kept point, jump to the farthest clear later point.

    ``floor_m`` lowers the required distance (relaxed routes) to at most this value.
    """
    keep = [0]
    i = 0
    n = len(pts)
    while i < n - 1:
        cand = np.arange(n - 1, i, -1)
        req = leg_required_m(field, field_distance(field, pts[[i]]).repeat(len(cand)),
                             field_distance(field, pts[cand]))
        if floor_m is not None:
            req = np.minimum(req, floor_m)
        ok = segments_clear(field, np.repeat(pts[[i]], len(cand), axis=0), pts[cand], required_m=req)
        j = int(cand[np.argmax(ok)]) if ok.any() else i + 1
        keep.append(j)
        i = j
    return pts[keep]


def smooth(field: DistanceField, poly: np.ndarray, w1: float, w2: float, floor_m: float | None = None,
            *, rounds: int = 6) -> np.ndarray:
    """Pull each intermediate point towards the chord of its neighbours while both of its
    segments stay clear and F does not grow (the roadmap's points lie on a lattice)."""
    p = poly.copy()
    lams = np.array([1.0, 0.5, 0.25, 0.125])
    # the relaxation of leg_required_m holds at the two ends (viewpoints) only: a moved
    # point must keep the full clearance
    end_allow = field_distance(field, p[[0, -1]]) - 0.5 * field.voxel_m
    full = field.required_m

    def allow(i: int) -> float:
        return float(end_allow[0]) if i == 0 else float(end_allow[1]) if i == len(p) - 1 else full
    for _ in range(rounds):
        moved = False
        for i in range(1, len(p) - 1):
            a, b, c = p[i - 1], p[i], p[i + 1]
            ac = c - a
            t = np.clip(np.dot(b - a, ac) / max(np.dot(ac, ac), 1e-12), 0.0, 1.0)
            target = a + t * ac
            cand = b + lams[:, None] * (target - b)
            base = pair_cost(a, b, w1=w1, w2=w2) + pair_cost(b, c, w1=w1, w2=w2)
            gain = base - pair_cost(a, cand, w1=w1, w2=w2) - pair_cost(cand, c, w1=w1, w2=w2)
            if not np.any(gain > 1e-6):
                continue
            k = len(cand)
            ends = np.vstack([np.repeat(a[None], k, 0), cand])
            others = np.vstack([cand, np.repeat(c[None], k, 0)])
            req = np.concatenate([np.full(k, min(full, allow(i - 1))), np.full(k, min(full, allow(i + 1)))])
            if floor_m is not None:
                req = np.minimum(req, floor_m)
            ok = segments_clear(field, ends, others, required_m=req)
            ok = ok[:k] & ok[k:] & (gain > 1e-6)
            if ok.any():
                p[i] = cand[int(np.argmax(ok))]
                moved = True
        if not moved:
            break
    return p



def polyline_cost(poly: np.ndarray, w1: float, w2: float) -> float:
    return float(pair_cost(poly[:-1], poly[1:], w1=w1, w2=w2).sum())



def shortcut_many(field: DistanceField, paths: list[np.ndarray]) -> list[np.ndarray]:
    """:func:`shortcut` of many polylines at once (all paths advance together, one
    :func:`segments_clear` call per round): from each kept point, the farthest clear later
    point. paths : list of (L_i, 3) float. Returns the kept points of each path."""
    if not paths:
        return []
    lens = np.array([len(p) for p in paths], dtype=np.int64)
    start = np.cumsum(lens) - lens
    pts = np.vstack(paths)
    d = field_distance(field, pts)
    cur = np.zeros(len(paths), dtype=np.int64)
    kept = [[0] for _ in paths]
    active = np.flatnonzero(lens > 1)
    while len(active):
        c = cur[active]
        cnt = lens[active] - 1 - c  # candidates: every later point
        owner = np.repeat(np.arange(len(active)), cnt)
        off = np.cumsum(cnt) - cnt
        j = c[owner] + 1 + (np.arange(len(owner)) - off[owner])
        ia = start[active][owner] + c[owner]
        ib = start[active][owner] + j
        ok = segments_clear(field, pts[ia], pts[ib], required_m=leg_required_m(field, d[ia], d[ib]))
        nxt = c + 1
        np.maximum.at(nxt, owner[ok], j[ok])
        cur[active] = nxt
        for k, v in zip(active.tolist(), nxt.tolist()):
            kept[k].append(v)
        active = active[nxt < lens[active] - 1]
    return [p[np.asarray(k)] for p, k in zip(paths, kept)]


def smooth_many(field: DistanceField, polys: list[np.ndarray], w1: float, w2: float, *,
                 rounds: int = 6) -> list[np.ndarray]:
    """:func:`smooth` (without ``floor_m``) of many polylines at once: the same moves in
    the same order within each polyline, one :func:`segments_clear` call per position and
    round for all of them."""
    if not polys:
        return []
    lens = np.array([len(q) for q in polys], dtype=np.int64)
    P, L = len(polys), int(lens.max())
    p = np.zeros((P, L, 3))
    for k, q in enumerate(polys):
        p[k, : len(q)] = q
    rows = np.arange(P)
    first = p[:, 0]
    last = p[rows, lens - 1]
    full = field.required_m
    end0 = np.minimum(field_distance(field, first) - 0.5 * field.voxel_m, full)
    end1 = np.minimum(field_distance(field, last) - 0.5 * field.voxel_m, full)
    lams = np.array([1.0, 0.5, 0.25, 0.125])
    nl = len(lams)
    done = lens < 3
    for _ in range(rounds):
        moved = np.zeros(P, dtype=bool)
        for i in range(1, L - 1):
            act = np.flatnonzero(~done & (lens > i + 1))
            if len(act) == 0:
                continue
            a, b, c = p[act, i - 1], p[act, i], p[act, i + 1]
            ac = c - a
            t = np.clip(np.einsum("ij,ij->i", b - a, ac) / np.maximum(np.einsum("ij,ij->i", ac, ac), 1e-12), 0.0, 1.0)
            target = a + t[:, None] * ac
            cand = b[:, None, :] + lams[None, :, None] * (target - b)[:, None, :]  # (m, nl, 3)
            base = pair_cost(a, b, w1=w1, w2=w2) + pair_cost(b, c, w1=w1, w2=w2)
            gain = base[:, None] - pair_cost(a[:, None], cand, w1=w1, w2=w2) - pair_cost(cand, c[:, None], w1=w1, w2=w2)
            good = np.flatnonzero((gain > 1e-6).any(axis=1))
            if len(good) == 0:
                continue
            req_a = np.where(i - 1 == 0, end0[act[good]], full)
            req_c = np.where(i + 1 == lens[act[good]] - 1, end1[act[good]], full)
            cg = cand[good].reshape(-1, 3)
            ag = np.repeat(a[good], nl, axis=0)
            cc = np.repeat(c[good], nl, axis=0)
            ok1 = segments_clear(field, ag, cg, required_m=np.repeat(req_a, nl))
            ok2 = segments_clear(field, cg, cc, required_m=np.repeat(req_c, nl))
            ok = (ok1 & ok2).reshape(-1, nl) & (gain[good] > 1e-6)
            hit = ok.any(axis=1)
            sel = good[hit]
            p[act[sel], i] = cand[sel, np.argmax(ok[hit], axis=1)]
            moved[act[sel]] = True
        done |= ~moved
        if done.all():
            break
    return [p[k, : lens[k]].copy() for k in range(P)]

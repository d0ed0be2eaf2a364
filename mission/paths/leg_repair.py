"""Exact repair of legs that graze the structure: a point pushed away from it.

The planner routes on a voxel distance field (error up to 1.5 voxels, 2.4 m on the
Turtle Tower), and relaxes a leg's required distance near its viewpoints; so a drone's
leg can still pass a little closer than ``mission.safety_margin_m`` (4.5 - 5 m for a
5 m margin) at a convex corner between two viewpoints. :func:`repair_legs` measures
every leg exactly (:func:`leg_clearance`: samples every ``step_m``, the exact distance
to the triangles and to a point cloud's raw points near the minimum,
:class:`mission.paths.checks.SurfaceIndex`) and splits each leg that comes closer
than the margin at its closest point, moved away from the structure (along the
direction from the closest surface point to the leg) until it is ``target_m`` away:

1. the whole formation moves (every drone's point at the same fraction of its own leg,
   translated by the same vector): the drones' relative positions along the two new
   legs are those of the straight leg, so their separation does not change; the
   vector is the push away from the structure, then the same tilted 45 degrees up,
   then straight up, each once, twice and three times as long;
2. failing that (another drone would come too close), only the grazing drone moves,
   if the drones stay ``min_separation_m`` apart on the new legs (synchronised, as
   flown).

A candidate may make no drone closer than it was (or than the margin); one that clears
the margin is taken at once, else the one that gains the most (at least 0.25 m), and
the new legs are measured again (up to ``passes`` rounds). A transit point (no photo)
whose own drones are too close is first moved away itself, the whole formation alike.
A leg that cannot be repaired (it goes through the structure, or every push hits
another part: a pocket narrower than the formation) is left as it is: the export's
clearance check reports it and drops the viewpoint it serves
(:mod:`mission.formats.safe_export`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Legs this much closer than the margin or more are repaired (metres): the exported
#: positions are rounded to ~1 cm (1e-7 deg) and 1 mm in altitude.
TRIGGER_M = 0.1


@dataclass(frozen=True)
class LegClearance:
    """Exact least distance of each segment to the structure.

    min_m : (k,) float (0 for a segment with a sample inside the structure);
    at_m : (k, 3) float, the sample where it is reached; away : (k, 3) float, the unit
    direction from the closest structure point to ``at_m`` (NaN where inside);
    t : (k,) float, the fraction of the segment at ``at_m``.
    """

    min_m: np.ndarray
    at_m: np.ndarray
    away: np.ndarray
    t: np.ndarray


def leg_clearance(surface, a_m: np.ndarray, b_m: np.ndarray, *, step_m: float, refine_below_m: float) -> LegClearance:
    """:class:`LegClearance` of the segments ``a_m[i] -> b_m[i]`` ((k, 3) float each).

    surface : :class:`mission.paths.checks.SurfaceIndex`. Samples whose KD distance is
    below ``refine_below_m`` + the surface spacing get the exact distance (and so does
    each such segment's KD-closest sample); a segment with none has ``min_m`` inf.
    """
    a = np.asarray(a_m, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b_m, dtype=np.float64).reshape(-1, 3)
    k = len(a)
    if k == 0:
        z = np.zeros((0, 3))
        return LegClearance(np.zeros(0), z, z, np.zeros(0))
    length = np.linalg.norm(b - a, axis=1)
    counts = np.maximum(2, np.ceil(length / step_m).astype(np.int64) + 1)
    seg = np.repeat(np.arange(k), counts)
    start = np.cumsum(counts) - counts
    t = (np.arange(len(seg)) - start[seg]) / (counts[seg] - 1)
    q = a[seg] + (b - a)[seg] * t[:, None]
    kd = surface.kd_distance(q, upper_m=refine_below_m + surface.spacing_m)
    refine = np.isfinite(kd)
    dist = kd.copy()
    closest = np.full((len(q), 3), np.nan)
    idx = np.flatnonzero(refine)
    if len(idx):
        d, c = surface.exact(q[idx])
        better = d <= dist[idx]
        dist[idx] = np.minimum(d, dist[idx])
        closest[idx[better]] = c[better]
    inside = surface.inside(q)
    dist[inside] = 0.0
    o2 = np.lexsort((dist, seg))
    best = o2[np.concatenate([[0], np.flatnonzero(np.diff(seg[o2])) + 1])]
    at = q[best]
    c = closest[best]
    need = np.isnan(c[:, 0]) & ~inside[best] & np.isfinite(dist[best])
    if need.any():  # the minimum is a KD sample: its exact closest point
        _, cc = surface.exact(at[need])
        c[need] = cc
    away = at - c
    norm = np.linalg.norm(away, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        good = (norm > 1e-9) & ~inside[best] & np.isfinite(norm)
        away = np.where(good[:, None], away / np.where(good, norm, 1.0)[:, None], np.nan)
    return LegClearance(min_m=dist[best], at_m=at, away=away, t=t[best])


def _separation_ok(a: np.ndarray, extra: np.ndarray, b: np.ndarray, min_sep: float | None) -> bool:
    if min_sep is None:
        return True
    from mission.paths.drone_legs import leg_separation

    return leg_separation(a, extra, b) >= min_sep


def _legs_min(surface, starts: np.ndarray, ends: np.ndarray, *, step_m: float, ok_m: float) -> float:
    """Least exact distance over the segments ``starts[i] -> ends[i]`` (inf if all far)."""
    c = leg_clearance(surface, starts, ends, step_m=step_m, refine_below_m=ok_m + 1.0)
    return float(c.min_m.min()) if len(c.min_m) else np.inf


def _in_band(x: np.ndarray, z_range_m: tuple[float, float] | None) -> bool:
    return z_range_m is None or bool(np.all((x[..., 2] >= z_range_m[0] - 1e-6) & (x[..., 2] <= z_range_m[1] + 1e-6)))


def _try_leg(surface, a: np.ndarray, b: np.ndarray, i: int, lc: LegClearance, before_m: np.ndarray, *,
             margin_m: float, target_m: float, step_m: float, min_separation_m: float | None,
             z_range_m: tuple[float, float] | None = None) -> np.ndarray | None:
    """The point (n_uav, 3) to insert into the leg ``a -> b`` ((n_uav, 3) each) whose
    drone ``i`` grazes (``before_m`` (n_uav,): each drone's least distance on it; see the
    module docstring): no drone may end up closer than before (or than the margin), and
    drone ``i`` must clear the margin, or else gain at least 0.25 m (the next pass goes
    on from there). None if no candidate does."""
    u = lc.away
    if not np.all(np.isfinite(u)):
        return None
    n = len(a)
    base = a + (b - a) * lc.t
    push = max(target_m - float(lc.min_m), 0.05)
    ok_m = margin_m + TRIGGER_M
    floor = np.minimum(before_m, ok_m) - 1e-6
    best, gain = None, 0.25
    up = np.array([0.0, 0.0, 1.0])
    dirs = [u]
    for w in (u + up, up):
        nw = float(np.linalg.norm(w))
        if nw > 1e-6:
            dirs.append(w / nw)
    cands = [base + scale * push * w[None, :] for w in dirs for scale in (1.0, 2.0, 3.0)]
    single = base.copy()
    single[i] = base[i] + push * u
    cands.append(single)
    for k, mid in enumerate(cands):
        if not _in_band(mid, z_range_m):
            continue
        if k == len(cands) - 1 and not _separation_ok(a, mid[:, None, :], b, min_separation_m):
            continue
        c = leg_clearance(surface, np.vstack([a, mid]), np.vstack([mid, b]), step_m=step_m,
                          refine_below_m=ok_m + 1.0)
        m = np.minimum(c.min_m[:n], c.min_m[n:])
        if np.any(m < floor):
            continue
        if m[i] >= ok_m:
            return mid
        if m[i] - float(before_m[i]) > gain:
            best, gain = mid, float(m[i] - before_m[i])
    return best


def _move_column(surface, prev: np.ndarray | None, col: np.ndarray, nxt: np.ndarray | None, *, margin_m: float,
                 target_m: float, step_m: float, z_range_m: tuple[float, float] | None = None) -> np.ndarray | None:
    """A movable column (n_uav, 3) (a transit point) one of whose drones is closer than
    the margin, translated (every drone alike) away from the structure until it is
    ``target_m`` away, if its legs then lose nothing; None."""
    d, c = surface.exact(col)
    d = np.where(surface.inside(col), 0.0, d)
    i = int(np.argmin(d))
    away = col[i] - c[i]
    norm = float(np.linalg.norm(away))
    if d[i] <= 0 or norm < 1e-9:
        return None
    u = away / norm
    ok_m = margin_m + TRIGGER_M

    def legs(x: np.ndarray) -> float:
        starts = [p for p in (prev, x) if p is not None]
        ends = [p for p in (x, nxt) if p is not None]
        if not starts:
            return np.inf
        return _legs_min(surface, np.vstack(starts), np.vstack(ends), step_m=step_m, ok_m=ok_m)

    before = legs(col)
    for scale in (1.0, 2.0):
        moved = col + scale * (target_m - float(d[i])) * u[None, :]
        if not _in_band(moved, z_range_m):
            continue
        dm, _ = surface.exact(moved)
        if float(dm.min()) >= ok_m and not surface.inside(moved).any() and legs(moved) >= min(before, ok_m):
            return moved
    return None


def repair_legs(points_m: np.ndarray, surface, *, margin_m: float, step_m: float, target_extra_m: float = 1.0,
                min_separation_m: float | None = None, passes: int = 4,
                movable: np.ndarray | None = None,
                z_range_m: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Repair every leg of ``points_m`` ((n_uav, s, 3) float: the drones' polylines, the
    same index is the same moment) that comes closer than ``margin_m`` (see the module
    docstring); pushed points are ``margin_m + target_extra_m`` from the structure.

    movable : (s,) bool, columns that are transit points (no photo, not an end): one
        whose drones are too close is itself moved away first (the whole formation
        alike). Inserted points are movable. Default: none of the given columns.
    z_range_m : (lowest, highest) z a drone may take (the mission's ``min_alt_m`` and
        ``max_alt_m`` above its launch point): no point is pushed outside it.

    Returns ``(points (n_uav, s2, 3), source (s2,) int, inserted (s2,) bool, report)``:
    ``source`` is, for each new column, the index of the original column it comes from
    (an inserted point: the leg's start), ``report`` counts the legs found close, the
    ones repaired, the points moved and inserted.
    """
    p = np.asarray(points_m, dtype=np.float64).copy()
    n_uav, s = p.shape[:2]
    src = np.arange(s)
    ins = np.zeros(s, dtype=bool)
    mov = np.zeros(s, dtype=bool) if movable is None else np.asarray(movable, dtype=bool).copy()
    report = {"legs_close": 0, "legs_repaired": 0, "points_inserted": 0, "points_moved": 0, "legs_left": 0,
              "margin_m": float(margin_m)}
    ok_m = margin_m + TRIGGER_M
    target = margin_m + target_extra_m
    tried: set[bytes] = set()
    left: set[bytes] = set()
    for _ in range(max(1, int(passes))):
        if p.shape[1] < 2:
            break
        a = p[:, :-1].reshape(-1, 3)
        b = p[:, 1:].reshape(-1, 3)
        lc = leg_clearance(surface, a, b, step_m=step_m, refine_below_m=ok_m)
        dmin = lc.min_m.reshape(n_uav, -1)
        bad_legs = np.flatnonzero((dmin < ok_m).any(axis=0))
        if len(bad_legs) == 0:
            break
        changed = False
        # 1. transit points too close: move them (and so both of their legs)
        cols_bad = sorted({int(j) for j in bad_legs} | {int(j) + 1 for j in bad_legs})
        for j in cols_bad:
            if not mov[j] or j == 0 or j == p.shape[1] - 1:
                continue
            d, _ = surface.exact(p[:, j])
            if float(d.min()) >= ok_m and not surface.inside(p[:, j]).any():
                continue
            moved = _move_column(surface, p[:, j - 1], p[:, j], p[:, j + 1], margin_m=margin_m, target_m=target,
                                 step_m=step_m, z_range_m=z_range_m)
            if moved is not None:
                p[:, j] = moved
                report["points_moved"] += 1
                changed = True
        if changed:
            continue
        # 2. legs still too close: split them at their closest point, pushed away
        cols: list[np.ndarray] = []
        new_src: list[int] = []
        new_ins: list[bool] = []
        new_mov: list[bool] = []
        bad = set(bad_legs.tolist())
        for j in range(p.shape[1]):
            cols.append(p[:, j])
            new_src.append(int(src[j]))
            new_ins.append(bool(ins[j]))
            new_mov.append(bool(mov[j]))
            if j not in bad:
                continue
            key = np.round(np.stack([p[:, j], p[:, j + 1]]), 3).tobytes()
            if key in tried:
                continue
            tried.add(key)
            report["legs_close"] += 1
            i = int(np.argmin(dmin[:, j]))
            k = i * (p.shape[1] - 1) + j
            one = LegClearance(lc.min_m[k], lc.at_m[k], lc.away[k], lc.t[k])
            mid = _try_leg(surface, p[:, j], p[:, j + 1], i, one, dmin[:, j], margin_m=margin_m, target_m=target,
                           step_m=step_m, min_separation_m=min_separation_m, z_range_m=z_range_m)
            if mid is None:
                left.add(key)
                continue
            cols.append(mid)
            new_src.append(int(src[j]))
            new_ins.append(True)
            new_mov.append(True)
            report["legs_repaired"] += 1
            report["points_inserted"] += 1
            changed = True
        p = np.stack(cols, axis=1)
        src = np.asarray(new_src, dtype=np.int64)
        ins = np.asarray(new_ins, dtype=bool)
        mov = np.asarray(new_mov, dtype=bool)
        if not changed:
            break
    report["legs_left"] = len(left)
    return p, src, ins, report


__all__ = ["TRIGGER_M", "LegClearance", "leg_clearance", "repair_legs"]

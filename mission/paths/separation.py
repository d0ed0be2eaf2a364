"""Separation between the drones of a sortie: on the planned clock, under a skew of
that clock, and where a drone may be made to wait.

On the clock (:func:`check_separation`)
    Every drone's trajectory is piecewise linear in time (:mod:`mission.paths.timeline`:
    straight along each leg from its departure to its arrival, still in between), so
    between the union of two drones' knot times both move linearly and their smallest
    distance has a closed form on each piece: the figure is exact for the timing model.
    Without a schedule the legacy one is used: every drone leaves waypoint j when leg
    j - 1's common time is up and stops on arrival (:mod:`mission.paths.sync`).
Under skew (``skew_s``, :func:`tolerated_skew_s`)
    In flight the drones are never exactly on the plan's clock. With drone j's
    trajectory shifted by every offset s in [-skew, skew] (steps of at most
    :data:`SKEW_STEP_S`) against drone i's, the smallest distance is the separation a
    fleet keeps while its skew stays within ``skew_s``; :func:`tolerated_skew_s` is the
    largest skew (to :data:`SKEW_STEP_S`) at which it still meets the requirement, the
    figure the in-flight fleet clock must hold (:mod:`mission.flight.fleet_clock`).
    Measured on the shipped plans: 6.0 m at every skew up to 1 s on the built-in
    scenario and the Turtle Tower, 4.9 m at 2 s, 0.1 m at 5 s (the 3-9 s of the
    open-loop flights), because the drones of one row fly one line 24 m apart.
Where a drone may wait (:func:`hold_clearance`)
    A drone stopped at waypoint w for as long as it takes (a hold the flight adds, a
    wait for a drone that fell behind) must keep the separation from every other
    drone's *whole* legs it may fly meanwhile, not only from its same-index position:
    here the legs from ``legs_before`` waypoints before w to ``legs_after`` after it.
    The point-to-segment distance is exact. A waypoint that passes is *hold-safe*
    for that drone (missions.json ``hold_safe``); the exporter moves the plan's own
    sync waits off the others (:func:`mission.paths.sorties.place_waits`), and the
    flight holds a drone only at hold-safe waypoints.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from mission.paths.timeline import Schedule, knots

#: Largest step between two tried clock offsets under skew (s).
SKEW_STEP_S = 0.1
#: Largest skew :func:`tolerated_skew_s` searches (s).
MAX_SKEW_S = 5.0


def _min_dist_linear(r0: np.ndarray, r1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min over s in [0, 1] of |r0 + (r1 - r0) s| for (k, 3) arrays -> (dist, s)."""
    dr = r1 - r0
    den = np.einsum("ij,ij->i", dr, dr)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-18, -np.einsum("ij,ij->i", r0, dr) / den, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(r0 + dr * s[:, None], axis=1), s


def _legacy_schedule(leg_time_s: np.ndarray, arrival_s: np.ndarray) -> Schedule:
    """Every drone leaves waypoint j at the end of leg j - 1's common time and arrives
    after its own time (at most the common one)."""
    T = np.asarray(leg_time_s, dtype=np.float64)
    arr = np.minimum(np.asarray(arrival_s, dtype=np.float64), T[None, :])
    n = arr.shape[0]
    d = np.concatenate([[0.0], np.cumsum(T)])
    depart = np.broadcast_to(d, (n, len(d))).copy()
    arrive = depart.copy()
    arrive[:, 1:] = d[None, :-1] + arr
    return Schedule(depart, arrive)


def pair_distance(ti: np.ndarray, pi: np.ndarray, tj: np.ndarray, pj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact smallest distance between two piecewise-linear trajectories on each piece
    between their merged knot times: ``(t, d)``, the piece's start time (k,) and its
    minimum (k,). ``ti`` (a,) with ``pi`` (a, 3); ``tj`` (b,) with ``pj`` (b, 3)."""
    t = np.union1d(ti, tj)
    a = np.stack([np.interp(t, ti, pi[:, c]) for c in range(3)], 1)
    b = np.stack([np.interp(t, tj, pj[:, c]) for c in range(3)], 1)
    r = a - b
    if len(t) < 2:
        return t, np.linalg.norm(r, axis=1)
    d, _ = _min_dist_linear(r[:-1], r[1:])
    return t[:-1], d


def _shifts(skew_s: float) -> np.ndarray:
    if skew_s <= 0:
        return np.zeros(1)
    k = math.ceil(skew_s / SKEW_STEP_S)
    return np.linspace(-skew_s, skew_s, 2 * k + 1)


def check_separation(
    paths_m: np.ndarray,
    leg_time_s: np.ndarray | None = None,
    arrival_s: np.ndarray | None = None,
    *,
    min_separation_m: float,
    schedule: Schedule | None = None,
    skew_s: float = 0.0,
    kinds: tuple[str, ...] | None = None,
    drone_ids: np.ndarray | None = None,
    sortie: int = 1,
) -> dict:
    """Smallest distance between any two drones over time (module docstring).

    Parameters
    ----------
    paths_m : (n_uav, m, 3) float
    leg_time_s, arrival_s : (m-1,) and (n_uav, m-1) float
        The legacy timing (without ``schedule``).
    min_separation_m : float
    schedule : Schedule or None
        The sortie's planned clock (:func:`mission.paths.timeline.fleet_schedule`).
    skew_s : float
        Also report the separation with the drones up to this far off each other's
        clock (``min_separation_skewed_m``).
    kinds, drone_ids, sortie : labels for the report.

    Returns
    -------
    dict
        ``min_separation_m`` (on the clock), ``required_m``, ``pair`` and ``leg`` of
        the minimum (``leg`` j: drone ``pair[0]`` flying to, or standing at, waypoint
        j + 1), ``violations`` (per leg and pair, on the clock), ``pass``, and with
        ``skew_s > 0`` ``skew_s`` and ``min_separation_skewed_m``.
    """
    p = np.asarray(paths_m, dtype=np.float64)
    n_uav, m = p.shape[:2]
    ids = np.arange(1, n_uav + 1) if drone_ids is None else np.asarray(drone_ids)
    sch = schedule if schedule is not None else _legacy_schedule(leg_time_s, arrival_s)
    tr = [knots(p[i], sch.depart_s[i], sch.arrive_s[i]) for i in range(n_uav)]
    best = (math.inf, None, None)
    violations = []
    skewed = math.inf
    for i, j in itertools.combinations(range(n_uav), 2):
        (ti, pi), (tj, pj) = tr[i], tr[j]
        t0, d = pair_distance(ti, pi, tj, pj)
        if m > 1 and len(d):
            # the leg of drone i at each piece: the waypoint it flies to or stands at
            leg = np.clip(np.searchsorted(sch.depart_s[i], t0, side="right") - 1, 0, m - 2)
            leg_min = np.full(m - 1, np.inf)
            np.minimum.at(leg_min, leg, d)
            k = int(np.argmin(leg_min))
            if leg_min[k] < best[0]:
                best = (float(leg_min[k]), (int(ids[i]), int(ids[j])), k)
            for lg in np.flatnonzero(leg_min < min_separation_m):
                violations.append({
                    "drones": [int(ids[i]), int(ids[j])], "sortie": int(sortie), "leg": int(lg),
                    "to": kinds[lg + 1] if kinds else None, "min_distance_m": round(float(leg_min[lg]), 3),
                })
        for s in _shifts(skew_s)[1:] if skew_s > 0 else ():
            _, ds = pair_distance(ti, pi, tj + s, pj)
            if len(ds):
                skewed = min(skewed, float(ds.min()))
    out = {
        "required_m": float(min_separation_m),
        "min_separation_m": None if best[1] is None else best[0],
        "pair": None if best[1] is None else list(best[1]),
        "leg": best[2],
        "violations": violations,
        "pass": not violations,
    }
    if skew_s > 0:
        out["skew_s"] = float(skew_s)
        out["min_separation_skewed_m"] = None if best[1] is None else min(best[0], skewed)
    return out


def tolerated_skew_s(paths_m: np.ndarray, schedule: Schedule, *, min_separation_m: float,
                     max_skew_s: float = MAX_SKEW_S) -> float:
    """The largest clock skew (to :data:`SKEW_STEP_S`, at most ``max_skew_s``) at which
    every pair keeps ``min_separation_m``; 0 when the plan misses it on the clock."""
    p = np.asarray(paths_m, dtype=np.float64)
    n = p.shape[0]
    tr = [knots(p[i], schedule.depart_s[i], schedule.arrive_s[i]) for i in range(n)]
    shifts = np.round(np.arange(0.0, max_skew_s + 1e-9, SKEW_STEP_S), 6)
    # worst distance at |shift| = s for every pair, then the running minimum over s
    worst = np.full(len(shifts), np.inf)
    for i, j in itertools.combinations(range(n), 2):
        (ti, pi), (tj, pj) = tr[i], tr[j]
        for k, s in enumerate(shifts):
            for sg in ((0.0,) if s == 0 else (s, -s)):
                _, d = pair_distance(ti, pi, tj + sg, pj)
                if len(d):
                    worst[k] = min(worst[k], float(d.min()))
    ok = np.minimum.accumulate(worst) >= min_separation_m
    if not ok[0]:
        return 0.0
    bad = np.flatnonzero(~ok)
    return float(shifts[-1] if not len(bad) else shifts[bad[0] - 1])


def hold_clearance(paths_m: np.ndarray, *, legs_before: int = 2, legs_after: int = 1) -> np.ndarray:
    """(n_uav, m) float: for drone i standing at waypoint w, the smallest distance to
    any other drone's legs from waypoint ``w - legs_before`` to ``w + legs_after``
    (whole segments, exact); inf at the launch and landing points and with one drone."""
    p = np.asarray(paths_m, dtype=np.float64)
    n, m = p.shape[:2]
    out = np.full((n, m), np.inf)
    if n < 2 or m < 3:
        return out
    a, b = p[:, :-1], p[:, 1:]  # (n, m-1, 3): leg l from waypoint l to l + 1
    ab = b - a
    L2 = np.maximum((ab * ab).sum(-1), 1e-12)
    for w in range(1, m - 1):
        lo, hi = max(0, w - legs_before), min(m - 1, w + legs_after)
        q = p[:, w]  # (n, 3)
        sa, sab, sl = a[:, lo:hi], ab[:, lo:hi], L2[:, lo:hi]  # (n, k, 3)
        diff = q[:, None, None, :] - sa[None]  # (n_i, n_j, k, 3)
        t = np.clip(np.einsum("ijkc,jkc->ijk", diff, sab) / sl[None], 0.0, 1.0)
        d = np.linalg.norm(diff - t[..., None] * sab[None], axis=-1).min(axis=2)  # (n_i, n_j)
        d[np.arange(n), np.arange(n)] = np.inf
        out[:, w] = d.min(axis=1)
    return out


__all__ = ["MAX_SKEW_S", "SKEW_STEP_S", "check_separation", "hold_clearance", "pair_distance", "tolerated_skew_s"]

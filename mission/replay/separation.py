"""The smallest separation between two drones in the air, measured on the logged tracks
over the whole flight (:func:`fleet_separation`).

Between two position samples of one drone its position is taken on the straight chord,
across gaps up to ``max_gap_s`` (:data:`SEPARATION_MAX_GAP_S`, 2 s of flight); across a
longer one the chord says nothing (in the simulator's stalls, chords across 4 s gaps
gave 4.7 m where the sampled tracks never came closer than 5.9 m) and that time is
left out. With its acceleration bounded by ``accel_m_s2`` (the vehicle envelope's,
missions.json ``vehicle.accel_m_s2``) a true path leaves the chord of a gap of ``g``
seconds by at most ``accel g^2 / 8`` (``accel (t - t0)(t1 - t) / 2`` at time t): 1.25 m
over a 2 s gap at 2.5 m/s^2, 0.1 m over the usual 0.4-0.6 s. The report gives both the
separation on the chords (``min_m``) and the separation less both drones' bounds
(``lower_bound_m``: what the log proves, exact at the samples).

For a pair, the minimum is exact between the union of both drones' sample times (both
move linearly in between: the closed form of :func:`mission.paths.separation.pair_distance`),
and the bound is each drone's largest on that piece. The fleet figure is the smallest
over the pairs, with the pair. ``measured_fraction`` is the share of the *airborne*
time (two or more drones in the air) during which every pair in the air had both drones
within ``max_gap_s`` of a sample on each side: the share of the flight over which the
figure holds (counted on a ``grid_dt_s`` grid).
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from collections.abc import Mapping, Sequence

import numpy as np

from mission.paths.separation import pair_distance

log = logging.getLogger(__name__)

#: Longest interval between two position samples of a drone across which its position
#: is interpolated for the separation figure (seconds of log time).
SEPARATION_MAX_GAP_S = 2.0
#: The acceleration bounding how far a drone leaves the chord between two samples
#: (the 3DR Solo's WPNAV_ACCEL, the profile's default).
SEPARATION_ACCEL_M_S2 = 2.5


@dataclass(frozen=True)
class Separation:
    """The fleet's separation flown: ``min_m`` on the chords and ``pair`` (None when no
    two drones were in the air together), ``lower_bound_m``, the airborne time (two or
    more drones in the air) and the share of it measured, the flight time left out (s)."""

    min_m: float | None
    pair: tuple[int, int] | None
    airborne_s: float
    measured_fraction: float
    excluded_s: float
    lower_bound_m: float | None = None


def _gap_info(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For query times ``q`` inside the samples ``t``: the bracketing sample times and
    whether ``q`` is a sample."""
    j = np.clip(np.searchsorted(t, q, side="right"), 1, len(t) - 1)
    t0, t1 = t[j - 1], t[j]
    return t0, t1, t0 == q


def _bound(t0: np.ndarray, t1: np.ndarray, a: np.ndarray, b: np.ndarray, accel: float) -> np.ndarray:
    """Largest chord bound ``accel (t - t0)(t1 - t) / 2`` over [a, b] within the gap
    [t0, t1] (seconds)."""
    mid = np.clip((t0 + t1) / 2, a, b)
    return 0.5 * accel * (mid - t0) * (t1 - mid)


def _in_air_at(tr: Mapping[str, np.ndarray], q: np.ndarray) -> np.ndarray:
    tt = tr["t"]
    inside = (q >= tt[0]) & (q <= tt[-1])
    return inside & (np.interp(q, tt, tr["in_air"].astype(float)) > 0.99)


def pair_separation(ta: Mapping[str, np.ndarray], tb: Mapping[str, np.ndarray], *, max_gap_s: float,
                    accel_m_s2: float) -> tuple[float, float] | None:
    """Smallest separation of two tracks while both are in the air and their gaps are at
    most ``max_gap_s``: (on the chords, less the bounds) in m; None when never."""
    ti, tj = ta["t"] / 1e9, tb["t"] / 1e9
    lo, hi = max(ti[0], tj[0]), min(ti[-1], tj[-1])
    if hi <= lo:
        return None
    t0, d = pair_distance(ti, ta["enu"], tj, tb["enu"])
    if len(t0) < 1:
        return None
    t1 = np.append(t0[1:], max(ti[-1], tj[-1]))
    keep = (t0 >= lo) & (t1 <= hi) & (t1 > t0)
    if not keep.any():
        return None
    a, b = t0[keep], t1[keep]
    mid = (a + b) / 2
    ok = _in_air_at(ta, a * 1e9) & _in_air_at(ta, b * 1e9) & _in_air_at(tb, a * 1e9) & _in_air_at(tb, b * 1e9)
    bounds = np.zeros(len(a))
    for tr, tt in ((ta, ti), (tb, tj)):
        g0, g1, _ = _gap_info(tt, mid)
        ok &= (g1 - g0) <= max_gap_s + 1e-9
        bounds += _bound(g0, g1, a, b, accel_m_s2)
    if not ok.any():
        return None
    dk = d[keep][ok]
    return float(dk.min()), float(np.maximum(dk - bounds[ok], 0.0).min())


def fleet_separation(
    tracks: Mapping[int, Mapping[str, np.ndarray]],
    ids: Sequence[int],
    *,
    grid_dt_s: float = 0.1,
    max_gap_s: float = SEPARATION_MAX_GAP_S,
    accel_m_s2: float = SEPARATION_ACCEL_M_S2,
) -> Separation:
    """The separation flown by the drones ``ids`` (module docstring); ``tracks[d]``
    holds ``t`` (m,) int64 ns, ``enu`` (m, 3) float and ``in_air`` (m,) bool."""
    usable = [d for d in ids if len(tracks[d]["t"]) >= 2]
    if len(usable) < 2:
        return Separation(None, None, 0.0, 0.0, 0.0)
    best, pair, lower = None, None, None
    for a, b in itertools.combinations(usable, 2):
        d = pair_separation(tracks[a], tracks[b], max_gap_s=max_gap_s, accel_m_s2=accel_m_s2)
        if d is None:
            continue
        if best is None or d[0] < best:
            best, pair = d[0], (a, b)
        lower = d[1] if lower is None else min(lower, d[1])
    # the share of the airborne time that is measured, on a grid
    lo = min(int(tracks[d]["t"][0]) for d in usable)
    hi = max(int(tracks[d]["t"][-1]) for d in usable)
    g = np.arange(lo, hi + 1, int(grid_dt_s * 1e9), dtype=np.int64)
    air, known = {}, {}
    for d in usable:
        tt = tracks[d]["t"]
        air[d] = _in_air_at(tracks[d], g)
        g0, g1, on = _gap_info(tt, g)
        known[d] = on | (g1 - g0 <= max_gap_s * 1e9 + 1)
    n_air = np.sum([air[d] for d in usable], axis=0)
    airborne = n_air >= 2
    unknown = np.zeros(len(g), bool)
    for a, b in itertools.combinations(usable, 2):
        both = air[a] & air[b]
        unknown |= both & ~(known[a] & known[b])
    airborne_s = float(airborne.sum()) * grid_dt_s
    excluded_s = float((airborne & unknown).sum()) * grid_dt_s
    fraction = 1.0 - excluded_s / airborne_s if airborne_s > 0 else 0.0
    if excluded_s > 0:
        log.info("separation: %.1f s of %.1f s airborne left out (telemetry gaps > %.1f s)",
                 excluded_s, airborne_s, max_gap_s)
    return Separation(best, pair, airborne_s, fraction, excluded_s, lower)


__all__ = ["SEPARATION_ACCEL_M_S2", "SEPARATION_MAX_GAP_S", "Separation", "fleet_separation", "pair_separation"]

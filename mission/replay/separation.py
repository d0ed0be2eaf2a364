"""The smallest separation between two drones both in the air (:func:`fleet_separation`).

The tracks are interpolated on one time grid for the whole fleet (``grid_dt_s``), and a
grid time counts for a pair only if each of the two drones has position samples on both
sides of it at most ``max_gap_s`` (:data:`SEPARATION_MAX_GAP_S`, 1 s) apart. Across a
longer gap a straight chord says nothing about where the drone was (in the simulator's
stalls, chords across 4 s gaps gave 4.7 m where the sampled tracks never came closer
than 5.9 m), so those times are left out and the flight time they cover is reported
(time with two or more drones in the air where some pair's separation is unknown). The
logger asks for 10 Hz of position, so a 1 s gap is ten missed samples.
"""

from __future__ import annotations

import logging
from typing import Mapping, Sequence

import numpy as np

log = logging.getLogger(__name__)

#: Longest interval between two position samples of a drone across which its position
#: is interpolated for the separation figure (seconds of log time). Longer gaps are left
#: out of the separation and counted in ``FlightReport.separation_excluded_s``.
SEPARATION_MAX_GAP_S = 1.0


def fleet_separation(
    tracks: Mapping[int, Mapping[str, np.ndarray]],
    ids: Sequence[int],
    *,
    grid_dt_s: float,
    max_gap_s: float = SEPARATION_MAX_GAP_S,
) -> tuple[float | None, tuple[int, int] | None, float]:
    """(smallest separation in m, the pair, flight seconds left out) over the drones
    ``ids``; ``tracks[d]`` holds ``t`` (m,) int64 ns, ``enu`` (m, 3) float and
    ``in_air`` (m,) bool. None, None when no pair was in the air together."""
    min_sep, pair = None, None
    grid_ns = int(grid_dt_s * 1e9)
    gap_ns = int(max_gap_s * 1e9)
    usable = [d for d in ids if len(tracks[d]["t"]) >= 2]
    excluded_s = 0.0
    if len(usable) < 2:
        return min_sep, pair, excluded_s
    lo = min(int(tracks[d]["t"][0]) for d in usable)
    hi = max(int(tracks[d]["t"][-1]) for d in usable)
    g = np.arange(lo, hi + 1, grid_ns, dtype=np.int64)
    pos, air, known = {}, {}, {}
    for d in usable:
        tr = tracks[d]
        tt = tr["t"]
        pos[d] = np.stack([np.interp(g, tt, tr["enu"][:, c]) for c in range(3)], 1)
        inside = (g >= tt[0]) & (g <= tt[-1])
        air[d] = inside & (np.interp(g, tt, tr["in_air"].astype(float)) > 0.99)
        # the sample interval around each grid time (a grid time on a sample is known)
        j = np.clip(np.searchsorted(tt, g, side="right"), 1, len(tt) - 1)
        on_sample = tt[j - 1] == g
        known[d] = inside & (on_sample | (tt[j] - tt[j - 1] <= gap_ns))
    unknown_any = np.zeros(len(g), bool)
    for i, a in enumerate(usable):
        for b in usable[i + 1:]:
            both = air[a] & air[b]
            ok = both & known[a] & known[b]
            unknown_any |= both & ~ok
            if not ok.any():
                continue
            dmin = float(np.linalg.norm(pos[a] - pos[b], axis=1)[ok].min())
            if min_sep is None or dmin < min_sep:
                min_sep, pair = dmin, (a, b)
    excluded_s = float(unknown_any.sum()) * grid_dt_s
    if excluded_s > 0:
        log.info("separation: %.1f s of flight left out (telemetry gaps > %.1f s)", excluded_s, max_gap_s)
    return min_sep, pair, excluded_s

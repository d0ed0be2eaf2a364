"""How closely the fleet flew in step: the drones' departures from each viewpoint, from
the logged tracks (:func:`departure_skew`).

A drone's departure from waypoint k is found on its track, not in its autopilot's
mission progress (which the simulator reports once per tick, 0.4-0.6 s of flight at a
20-30x time warp): its positions are projected onto its own planned polyline
(:func:`mission.paths.timeline.along_path_m`); from the first sample past
``DEPART_FAR_M`` (at most half the next leg) and still on that leg, within
``OFF_PATH_MAX_M`` of the path, back to where the track last crossed ``DEPART_MIN_M`` past it (interpolated
between the two samples around it: an overshoot of the waypoint on arrival crosses it
too, a hold earlier), the departure is that moment less the time the plan's speed
profile needs from rest to ``DEPART_MIN_M`` (:func:`mission.paths.timeline.leg_time_fraction`: the drone
accelerates at the envelope's rate whatever its leg speed, so the first metre takes
about as long on every leg; without the correction a slow leg would look late).

The *skew* at a viewpoint is the spread over the drones of (departure - the drone's
planned departure; every drone leaves a viewpoint at the same planned time, so this is
the spread of the departures), over the viewpoints where every drone of the sortie has
a departure; ``max_departure_skew_s`` is the largest. Viewpoints are the formation's
(missions.json ``viewpoint``: every drone holds there, with its own photo or without one;
the photo waypoints of a plan without that field) other than a sortie's last one before the return (where the formation breaks up to fly
home, each at its own time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.paths.sync import leg_time_s
from mission.paths.timeline import along_path_m, leg_time_fraction
from mission.replay.planned import PlannedDrone, PlannedSortie
from mission.replay.tracks import DroneTrack

#: A departure is read from the first sample at least this far past the waypoint (m).
DEPART_MIN_M = 0.3
#: ... and within this distance of the planned path (m).
OFF_PATH_MAX_M = 3.0
#: The drone has left when it is this far along the next leg (m): from there back to
#: where it crossed DEPART_MIN_M (an overshoot on arrival crosses DEPART_MIN_M too).
DEPART_FAR_M = 1.5


@dataclass(frozen=True)
class Skew:
    """``max_s`` (None: nothing measured), the viewpoints measured of planned, and the
    (sortie, waypoint index) of the largest."""

    max_s: float | None
    viewpoints_measured: int
    viewpoints_planned: int
    worst: tuple[int, int] | None


def _viewpoints(s: PlannedSortie) -> list[bool]:
    """Per waypoint: a viewpoint of the formation (module docstring)."""
    return s.viewpoint if len(s.viewpoint) == len(s.enu) else s.photo


def departures(tr: DroneTrack, p: PlannedDrone) -> dict[tuple[int, int], float]:
    """``{(sortie, k): departure less planned departure (s)}`` for each viewpoint k of
    each sortie the track shows the drone leave (module docstring)."""
    out: dict[tuple[int, int], float] = {}
    for s in p.sorties:
        n = len(s.enu)
        if n < 2 or len(_viewpoints(s)) != n or len(s.depart_s) != n:
            continue
        m = tr.in_air & (tr.sortie == s.index) if len(p.sorties) > 1 else tr.in_air.copy()
        if m.sum() < 2:
            continue
        start = p.launch_enu + np.array([0.0, 0.0, s.takeoff_alt_m])
        poly = np.vstack([start, s.enu])
        t = tr.t[m] / 1e9
        along, off = along_path_m(tr.enu[m], poly)
        seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
        at = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at each polyline point
        for k in range(n - 1):
            if not _viewpoints(s)[k] or not math.isfinite(s.depart_s[k]):
                continue
            j = k + 1  # polyline index of waypoint k
            nxt = s.enu[k + 1] - s.enu[k]
            length = float(np.linalg.norm(nxt))
            lo, hi = at[j] + DEPART_MIN_M, at[j] + max(DEPART_MIN_M, 0.5 * length)
            # anywhere on the next leg (a sparse or gappy track may skip a narrow window)
            end = at[j] + length
            far = min(hi, at[j] + max(DEPART_MIN_M, DEPART_FAR_M), end)
            idx = np.flatnonzero((along >= far) & (along <= end) & (off <= OFF_PATH_MAX_M))
            if not len(idx) or length <= DEPART_MIN_M:
                continue
            # the drone gone for good (past DEPART_FAR_M), back to where it crossed
            # DEPART_MIN_M (an overshoot on arrival crosses it too, a hold earlier)
            i = int(idx[0])
            while i > 0 and along[i - 1] >= lo:
                i -= 1
            t_cross = float(t[i])
            if i > 0 and along[i] > along[i - 1]:
                w = (lo - along[i - 1]) / (along[i] - along[i - 1])
                t_cross = float(t[i - 1] + min(max(w, 0.0), 1.0) * (t[i] - t[i - 1]))
            horiz, dz = float(np.hypot(nxt[0], nxt[1])), float(nxt[2])
            v = s.speed_m_s[k + 1] if len(s.speed_m_s) == n and math.isfinite(s.speed_m_s[k + 1]) else 5.0
            kw = {"accel_m_s2": p.accel_m_s2, "climb_rate_m_s": p.climb_rate_m_s,
                  "descent_rate_m_s": p.descent_rate_m_s}
            share = float(leg_time_fraction(DEPART_MIN_M / length, horiz, dz, v, **kw))
            since = share * float(leg_time_s(horiz, dz, v, **kw))
            out[(s.index, k)] = t_cross - since - s.depart_s[k]
    return out


def last_viewpoints(planned: list[PlannedDrone]) -> set[tuple[int, int]]:
    """(sortie, k) of each sortie's last photo waypoint (left to fly home)."""
    last = set()
    for p in planned:
        for s in p.sorties:
            ks = [k for k, ph in enumerate(_viewpoints(s)) if ph]
            if ks:
                last.add((s.index, ks[-1]))
    return last


def departure_skew(tracks: dict[int, DroneTrack], planned: list[PlannedDrone]) -> Skew:
    """The fleet's departure skew at its viewpoints (module docstring)."""
    per = {p.drone_id: departures(tracks[p.drone_id], p) for p in planned if p.drone_id in tracks}
    last = last_viewpoints(planned)
    keys: set[tuple[int, int]] = set()
    for p in planned:
        for s in p.sorties:
            keys |= {(s.index, k) for k, ph in enumerate(_viewpoints(s)) if ph and (s.index, k) not in last}
    by_sortie: dict[int, list[int]] = {}
    for p in planned:
        for s in p.sorties:
            by_sortie.setdefault(s.index, []).append(p.drone_id)
    best, worst, measured = None, None, 0
    for key in sorted(keys):
        ids = by_sortie.get(key[0], [])
        vals = [per.get(d, {}).get(key) for d in ids]
        if len(ids) < 2 or any(v is None for v in vals):
            continue
        measured += 1
        spread = max(vals) - min(vals)
        if best is None or spread > best:
            best, worst = spread, key
    return Skew(best, measured, len(keys), worst)


__all__ = ["DEPART_MIN_M", "OFF_PATH_MAX_M", "Skew", "departure_skew", "departures", "last_viewpoints"]

"""Coverage-driven top-up: viewpoints where the coverage estimate finds reachable surface unseen.

After the paper's slices, the roofs and the tilted faces (``viewpoints.mode: full``),
:func:`topup_viewpoints` adds viewpoints until ``viewpoints.target_coverage`` of the
*reachable* surface is seen or ``viewpoints.topup_max_viewpoints`` are added:

1. surface samples (``viewpoints.topup_samples``, their own seed: the coverage report
   draws other samples, so the top-up is not graded on the samples it was fitted to)
   are classified (:func:`planner.coverage.surface_classes`): occluded, facing down,
   too narrow for the formation (exposed, but no viewpoint at d fits), reachable;
2. the samples the viewpoints so far see are marked (:func:`planner.coverage.covered_samples`);
3. a round: up to 128 unseen reachable samples are drawn; each gives a candidate
   viewpoint d along its free probe direction (head-on where it is free, else tilted
   up to 70 degrees, never looking up), looking back at it; the candidate is lifted to
   the minimum height, must keep every drone under the ceiling (the mission's
   ``max_alt_m``, when the caller gives it) and must pass the viewpoints' own safety filters (the leader at
   ``clearance_frac * d`` from every surface and outside the structure, every follower
   at ``follower_clearance_m``, :mod:`planner.viewpoint_clearance`);
4. greedy set cover: the candidate whose formation sees the most unseen reachable
   samples (same camera test as the estimate; scored on at most 3,000 of them drawn at
   random, :data:`SCORED_PER_ROUND`) is taken, its samples marked, and so on
   while a candidate still adds at least 0.2 % of the reachable surface (and 2
   samples); samples whose candidates all fail are not drawn again;
5. rounds repeat until the target, the budget or 30 rounds.

What remains unseen is reported by cause (``Viewpoints.topup_report``): occluded,
facing down, too narrow for the formation, and reachable but not covered (the budget,
or no safe candidate).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.coverage import (
    CoverageParams,
    ExposureSamples,
    covered_samples,
    formation_cameras,
    visible_pairs,
)
from planner.formation import Formation, follower_positions
from planner.raycast import SegmentIndex
from planner.viewpoint_clearance import (
    FollowerCheck,
    InsideTest,
    leader_clear,
    lift_to_floor,
)

#: Candidates drawn per round.
CANDIDATES_PER_ROUND = 128
#: Unseen samples the candidates of a round are scored on (a random subset of them).
SCORED_PER_ROUND = 3000
#: Most rounds.
MAX_ROUNDS = 30
#: A viewpoint must add at least this fraction of the reachable surface.
MIN_GAIN_FRAC = 0.002


@dataclass(frozen=True)
class Topup:
    """Viewpoints added by :func:`topup_viewpoints`.

    positions_m, look : (k, 3) float; report : JSON-able figures (target, reachable
    fraction, covered before and after, added, budget, rounds, unseen by cause).
    """

    positions_m: np.ndarray
    look: np.ndarray
    report: dict


def _top_z(cand: np.ndarray, look: np.ndarray, formation: Formation) -> np.ndarray:
    """(m,) float: the highest drone of each candidate's formation (as flown)."""
    if len(cand) == 0:
        return np.zeros(0)
    return np.maximum(follower_positions(cand, look, formation)[:, :, 2].max(axis=1), cand[:, 2])


def topup_viewpoints(
    samples: ExposureSamples,
    positions_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    params: Any,
    coverage: CoverageParams,
    *,
    index: SegmentIndex,
    tolerance_m: float,
    tree: Any,
    inside: InsideTest,
    followers: FollowerCheck | None,
    floor_z_m: float,
    rng: np.random.Generator,
    ceiling_z_m: float = np.inf,
) -> Topup:
    """Top-up viewpoints for the viewpoints ``positions_m``, ``look`` ((n, 3) float each)
    (see the module docstring). ``params`` : :class:`planner.viewpoints.ViewpointParams`
    (``target_coverage``, ``topup_max_viewpoints``, ``clearance_frac``); ``tree`` : KD
    tree over the structure's samples (the viewpoints' clearance test); ``ceiling_z_m``:
    no drone of an added viewpoint above it (the mission's ``max_alt_m``)."""
    from planner.coverage import class_fractions

    d = float(formation.distance_m)
    camera = formation.require_camera()
    cl = samples.classes
    reach = cl["reachable"]
    n_reach = int(reach.sum())
    covered = covered_samples(samples, positions_m, look, formation, coverage, index=index, tolerance_m=tolerance_m)
    before = float(covered[reach].mean()) if n_reach else None
    budget = int(params.topup_max_viewpoints)
    target = float(params.target_coverage)
    min_gain = max(2, int(np.ceil(MIN_GAIN_FRAC * n_reach)))
    min_clear = params.clearance_frac * d
    failed = np.zeros(len(covered), bool)
    add_p: list[np.ndarray] = []
    add_l: list[np.ndarray] = []
    rounds = 0
    while n_reach and len(add_p) < budget and rounds < MAX_ROUNDS:
        if covered[reach].mean() >= target:
            break
        pool = np.flatnonzero(reach & ~covered & ~failed)
        if len(pool) < min_gain:
            break
        rounds += 1
        pick = rng.choice(pool, size=min(CANDIDATES_PER_ROUND, len(pool)), replace=False)
        probe = cl["probe"][pick]
        cand = samples.points[pick] + d * probe
        cl_look = -probe
        cand, _ = lift_to_floor(cand, cl_look, formation, floor_z_m)
        ok = leader_clear(cand, tree, inside, min_clear) & (_top_z(cand, cl_look, formation) <= ceiling_z_m)
        if followers is not None and ok.any():
            i = np.flatnonzero(ok)
            ok[i] = followers.ok(cand[i], cl_look[i], tree, inside)
        if not ok.any():
            failed[pick] = True
            continue
        cand, cl_look = cand[ok], cl_look[ok]
        todo_all = np.flatnonzero(reach & ~covered)
        todo = todo_all
        if len(todo) > SCORED_PER_ROUND:
            todo = np.sort(rng.choice(todo, size=SCORED_PER_ROUND, replace=False))
        scale = len(todo) / len(todo_all)
        cams, axes, owner = formation_cameras(cand, cl_look, formation)
        cam, smp = visible_pairs(samples.points[todo], samples.normals[todo], cams, axes, camera, coverage,
                                 index=index, tolerance_m=tolerance_m)
        sets = [np.unique(todo[smp[owner[cam] == k]]) for k in range(len(cand))]
        seen = covered.copy()  # on the scored subset
        chosen: list[int] = []
        n_seen = int(covered[reach].sum())
        while len(add_p) + len(chosen) < budget:
            gains = np.array([0 if k in chosen else int((~seen[s]).sum()) for k, s in enumerate(sets)])
            k = int(np.argmax(gains))
            if gains[k] < min_gain * scale:
                break
            chosen.append(k)
            seen[sets[k]] = True
            n_seen += gains[k] / scale
            if n_seen >= target * n_reach:
                break
        picked_any = bool(chosen)
        if chosen:  # what the chosen ones see of every unseen sample
            sel = np.asarray(chosen)
            c2, a2, _ = formation_cameras(cand[sel], cl_look[sel], formation)
            _, smp2 = visible_pairs(samples.points[todo_all], samples.normals[todo_all], c2, a2, camera, coverage,
                                    index=index, tolerance_m=tolerance_m)
            covered[todo_all[smp2]] = True
            add_p.extend(cand[sel])
            add_l.extend(cl_look[sel])
        if not picked_any:
            failed[pick] = True
    after = float(covered[reach].mean()) if n_reach else None
    fr = class_fractions(covered, samples.normals, cl)
    report = {
        "target_coverage": target, "budget": budget, "added": len(add_p), "rounds": rounds,
        "samples": int(cl["valid"].sum()), "reachable_fraction": fr["reachable_fraction"],
        "exposed_fraction": fr["exposed_fraction"], "of_reachable_before": before, "of_reachable_after": after,
        "unseen": fr["unseen"],
        "note": "fractions of the top-up's own samples; report.json coverage.exposed grades the plan on others",
    }
    pos = np.asarray(add_p, dtype=np.float64).reshape(-1, 3)
    lk = np.asarray(add_l, dtype=np.float64).reshape(-1, 3)
    return Topup(pos, lk, report)


__all__ = ["CANDIDATES_PER_ROUND", "MAX_ROUNDS", "MIN_GAIN_FRAC", "SCORED_PER_ROUND", "Topup", "topup_viewpoints"]

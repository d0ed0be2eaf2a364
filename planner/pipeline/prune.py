"""Dropping viewpoints from a planned path: what the export does with a viewpoint that
cannot be reached safely.

:func:`drop_viewpoints` removes some visiting-order positions from a
:class:`planner.pipeline.PlanResult`: the remaining viewpoints keep their order (a good
tour minus a few points is still a good tour), the legs between two kept neighbours
keep their detours, and each new leg (over a removed viewpoint) is joined again: with
the plan's router (``routing: mode: detour``) by :func:`planner.routing.route_segment`
(straight where clear, else the roadmap route), straight in the paper's ``mode:
straight``. The solver's figures (J per run) describe the path before the removal and
are left as they are; :func:`coverage_lost` measures what the removal costs.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.coverage import (
    CoverageParams,
    camera_coverage,
    estimate_coverage,
    exposed_coverage,
    exposure_samples,
)
from planner.errors import PlannerError
from planner.pipeline.aim_stage import photo_cameras
from planner.pipeline.result import PlanResult
from planner.viewpoints import Viewpoints


def _subset(vps: Viewpoints, rows: np.ndarray) -> Viewpoints:
    """The viewpoints ``rows`` ((k,) int, increasing) of ``vps``, reports unchanged."""
    def take(a):
        return None if a is None else np.asarray(a)[rows]

    return dataclasses.replace(vps, positions_m=vps.positions_m[rows], look=vps.look[rows], layer=vps.layer[rows],
                               cluster=vps.cluster[rows], roof=take(vps.roof))


def drop_viewpoints(result: PlanResult, positions: Sequence[int], *, cache: Any = None) -> PlanResult:
    """``result`` without the viewpoints at visiting-order ``positions`` (see the module
    docstring). ``cache`` : a :class:`planner.routing.RouteCache` of ``result.router``,
    reused between calls. Raises :class:`PlannerError` if nothing would be left.
    """
    n = len(result.order)
    drop = {int(p) for p in positions}
    if any(p < 0 or p >= n for p in drop):
        raise PlannerError(f"viewpoint positions must be in [0, {n}), got {sorted(drop)}")
    keep = np.array([p for p in range(n) if p not in drop], dtype=np.int64)
    if len(keep) == 0:
        raise PlannerError("dropping these viewpoints leaves none")
    lead = np.asarray(result.leader_points_m, dtype=np.float64)
    old = list(result.leader_detours) if len(result.leader_detours) == n - 1 else [np.zeros((0, 3))] * (n - 1)
    routed = result.router is not None and (result.routing or {}).get("mode", "detour") == "detour"
    if routed and cache is None:
        from planner.routing import RouteCache

        cache = RouteCache(result.router)
    detours = []
    for a, b in itertools.pairwise(keep):
        if b == a + 1:
            detours.append(np.asarray(old[a], dtype=np.float64).reshape(-1, 3))
        elif routed:
            detours.append(np.asarray(cache.route(lead[a], lead[b]), dtype=np.float64).reshape(-1, 3))
        else:
            detours.append(np.zeros((0, 3)))
    order = np.asarray(result.order, dtype=np.int64)
    rows = np.sort(order[keep])
    new_index = np.full(len(result.viewpoints), -1, dtype=np.int64)
    new_index[rows] = np.arange(len(rows))
    aim = None if result.aim is None else result.aim.subset(keep)
    return dataclasses.replace(
        result,
        viewpoints=_subset(result.viewpoints, rows),
        order=new_index[order[keep]],
        leader_points_m=lead[keep],
        leader_look=np.asarray(result.leader_look)[keep],
        leader_detours=tuple(detours),
        aim=aim,
        aim_report=None if aim is None else aim.report(),
    )


def coverage_lost(before: PlanResult, after: PlanResult, *, params: CoverageParams | None = None,
                  seed: int = 0, exposed_samples: int = 12000) -> dict[str, Any]:
    """Coverage of ``before`` and ``after`` on the same samples, and the difference: a
    JSON-able dict ``{"before": {...}, "after": {...}, "overall_lost": float,
    "exposed_lost": float}``, each side with :func:`planner.coverage.estimate_coverage`'s
    fractions and ``exposed`` (:func:`planner.coverage.exposed_coverage` on
    ``exposed_samples`` samples: overall, walls, tilted, upward, of the reachable)."""
    from planner.raycast import ray_index
    from planner.viewpoints import ViewpointParams, viewpoint_occupancy

    p = params or CoverageParams()
    keys = ("overall", "vertical", "upward", "downward")
    mesh, formation = before.mesh, before.formation
    index, tol = ray_index(mesh, p.proxy_max_faces)
    samples = exposure_samples(mesh, min(int(exposed_samples), p.samples), np.random.default_rng([seed, 2]),
                               distance_m=formation.distance_m, index=index,
                               inside=viewpoint_occupancy(mesh, formation, ViewpointParams()))

    def cov(r: PlanResult) -> dict[str, Any]:
        if r.aim is not None:  # the photo cameras as aimed, as the plan's own estimate counts them
            cams = photo_cameras(r.aim)
            c = camera_coverage(r.mesh, cams[0], cams[1], r.formation.require_camera(), p,
                                rng=np.random.default_rng(seed), index=index, tolerance_m=tol)
        else:
            cams = None
            c = estimate_coverage(r.mesh, r.leader_points_m, r.leader_look, r.formation, p,
                                  rng=np.random.default_rng(seed), index=index, tolerance_m=tol)
        e = exposed_coverage(r.mesh, r.leader_points_m, r.leader_look, r.formation, p, index=index, tolerance_m=tol,
                             samples=samples, cameras=cams)
        ex = {k: e[k] for k in ("overall", "walls", "tilted", "upward", "of_reachable")}
        return {k: c[k] for k in keys} | {"viewpoints": len(r.leader_points_m), "exposed": ex}

    b, a = cov(before), cov(after)
    return {"before": b, "after": a, "overall_lost": float(b["overall"] - a["overall"]),
            "exposed_lost": float(b["exposed"]["overall"] - a["exposed"]["overall"])}


__all__ = ["coverage_lost", "drop_viewpoints"]

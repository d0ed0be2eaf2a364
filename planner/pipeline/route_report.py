"""The JSON-able summary of the routed leader path (report.json ``routing``).

Both routing modes are summarised the same way, so they can be compared: blocked legs
with the paper's straight legs and after routing, the J straight vs routed for the same
order, the extra length, the legs in pockets narrower than the clearance
(``tight_legs``), every blocked leg with its detour (``blocked_legs``), and wall times.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.routing import DistanceField, RoutingParams, field_distance


def route_summary(
    points_m: np.ndarray,
    order: np.ndarray,
    legs: dict[str, Any],
    detours: tuple[np.ndarray, ...],
    *,
    field_: DistanceField,
    router: Any,
    clearance_m: float,
    params: RoutingParams,
    wall_s: dict[str, float],
) -> dict[str, Any]:
    """Summary of the legs ``points_m[order[i]] -> points_m[order[i + 1]]``.

    points_m : (n, 3) float viewpoints; order : (n,) int; legs : the dict of
    :func:`planner.routing.route_legs` (or the same figures of the straight legs);
    detours : n - 1 arrays (k_i, 3) float. field_, router : the routing's distance field
    and roadmap; clearance_m : the leader's clearance; wall_s : ``field``, ``roadmap``
    and ``legs`` seconds (``total`` is their sum).
    """
    o = np.asarray(order, dtype=np.int64)
    p = np.asarray(points_m, dtype=np.float64)
    n_legs = max(len(o) - 1, 0)
    routed = np.array([len(d) > 0 for d in detours], dtype=bool)
    a, b = p[o[:-1]], p[o[1:]]
    straight_len = np.linalg.norm(b - a, axis=1)
    flown_len = np.array([
        float(np.linalg.norm(np.diff(np.vstack([a[i], d, b[i]]), axis=0), axis=1).sum()) for i, d in enumerate(detours)
    ]) if n_legs else np.zeros(0)
    j_s, j_r = float(legs["straight_cost"].sum()), float(legs["leg_cost"].sum())
    still = legs["blocked"] & ~routed

    end_d = field_distance(field_, p[o]) if len(o) else np.zeros(0)

    def fmin(x):
        return None if len(x) == 0 else float(np.min(x))

    summary: dict[str, Any] = {
        "mode": params.mode,
        "clearance_m": clearance_m,
        "margin_m": float(params.margin_m),
        "formation_reach_m": clearance_m - float(params.margin_m) if params.clearance_m is None else None,
        "voxel_m": field_.voxel_m,
        "tol_m": field_.tol_m,
        "grid_shape": [int(x) for x in field_.dist_m.shape],
        "transit_nodes": int(len(router.nodes_m) - router.n_fixed),
        "roadmap_edges": int(router.graph.nnz // 2),
        "legs": n_legs,
        "blocked_straight": int(legs["blocked"].sum()),
        "through_structure_straight": int((legs["straight_min_m"] < 0).sum()),
        "detoured": int(routed.sum()),
        "relaxed": int(legs["relaxed"].sum()),
        "blocked_after": int(still.sum()),
        "through_structure_after": int((legs["flown_min_m"] < 0).sum()),
        "J_straight": j_s,
        "J_routed": j_r,
        "J_increase_pct": 100.0 * (j_r - j_s) / j_s if j_s > 0 else 0.0,
        "length_straight_m": float(straight_len.sum()),
        "length_routed_m": float(flown_len.sum()),
        "extra_length_m": float(flown_len.sum() - straight_len.sum()),
        "min_distance_straight_m": fmin(legs["straight_min_m"]),
        "min_distance_flown_m": fmin(legs["flown_min_m"]),
        "transit_points": int(sum(len(d) for d in detours)),
        "wall_s": {"field": wall_s["field"], "roadmap": wall_s["roadmap"], "legs": wall_s["legs"],
                   "total": wall_s["field"] + wall_s["roadmap"] + wall_s["legs"]},
        "tight_legs": [
            {"leg": int(i), "from": int(o[i]), "to": int(o[i + 1]),
             "kind": "relaxed" if legs["relaxed"][i] else "unroutable",
             "min_distance_m": float(legs["flown_min_m"][i]),
             "straight_min_m": float(legs["straight_min_m"][i]),
             "from_distance_m": float(end_d[i]), "to_distance_m": float(end_d[i + 1]),
             "clearance_m": clearance_m}
            for i in np.flatnonzero(legs["relaxed"] | legs["unroutable"] | (legs["blocked"] & ~routed))
        ],
        "blocked_legs": [
            {"leg": int(i), "from": int(o[i]), "to": int(o[i + 1]),
             "straight_min_m": float(legs["straight_min_m"][i]), "flown_min_m": float(legs["flown_min_m"][i]),
             "transit_points": int(len(detours[i])), "relaxed": bool(legs["relaxed"][i]),
             "unroutable": bool(legs["unroutable"][i]),
             "points_m": np.round(detours[i], 3).tolist(),
             "F_straight": float(legs["straight_cost"][i]), "F_flown": float(legs["leg_cost"][i])}
            for i in np.flatnonzero(legs["blocked"])
        ],
    }
    return summary

"""Summaries of solver runs: the paper's J, the J as flown, the objective, the improvement vs BAF.

Every run is scored two ways: the paper's J (eq. 7 on straight legs, Table I: ``J_*``)
and the J as flown (``J_flown_*``: each run's own order, BAF's too, routed by
:func:`planner.routing.route_legs` and F summed along the final polylines), each with its
improvement over BAF (``improvement_vs_baf_pct``, ``improvement_vs_baf_flown_pct``). The
search objective stays in ``objective_*`` (``objective_note``: an internal estimate, not
a J). Choosing the path among runs: the run with the least J as flown (with both straight
home legs for ``endpoints: home``), not the least paper J nor the least estimate.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from planner.cost import matlab_path_cost
from planner.solve import SolveResult


def _stats(x: np.ndarray, prefix: str) -> dict[str, float]:
    return {
        f"{prefix}_mean": float(x.mean()),
        f"{prefix}_std": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
        f"{prefix}_min": float(x.min()),
        f"{prefix}_max": float(x.max()),
    }


def best_run_index(runs: Sequence[SolveResult]) -> int:
    """Index of the run with the least objective actually minimised (first on ties)."""
    return int(np.argmin([r.objective_j for r in runs]))


def summarize_runs(
    runs: Sequence[SolveResult], seeds: Sequence[int], *, points_m: np.ndarray | None = None
) -> dict[str, Any]:
    """JSON-able summary of several runs of one solver.

    With ``points_m`` ((n, 3) float, the viewpoints the orders index) the summary also has
    ``J_matlab_*``: the authors' MATLAB cost of the same orders (:func:`planner.cost.
    matlab_path_cost`), the scale on which the paper's Table I is printed.

    ``J_*``: the paper's J (eq. 7 on straight legs, Table I) over the runs;
    ``objective`` names what the solver minimised ('J', 'J_with_home', 'J_routed',
    'J_routed_with_home') and ``objective_mean/std/min/max`` are its statistics;
    ``J_with_home_*`` and ``J_routed_*`` are given when they exist. ``best_run`` (and
    ``length_m_best``) is the run with the least objective. Standard deviations are sample
    ones (ddof 1), 0 for a single run.
    """
    j = np.array([r.cost_j for r in runs])
    length = np.array([r.length_m for r in runs])
    obj = np.array([r.objective_j for r in runs])
    best = best_run_index(runs)
    out = {
        "runs": len(runs),
        "J_mean": float(j.mean()),
        "J_std": float(j.std(ddof=1)) if len(j) > 1 else 0.0,
        "J_min": float(j.min()),
        "J_max": float(j.max()),
        "length_m_mean": float(length.mean()),
        "length_m_best": float(length[best]),
        "wall_s_mean": float(np.mean([r.wall_s for r in runs])),
        "objective": runs[0].objective,
        **_stats(obj, "objective"),
        "best_run": best,
        "per_run": [
            {
                "seed": r_seed,
                "J": float(r.cost_j),
                "J_with_home": None if r.cost_with_home_j is None else float(r.cost_with_home_j),
                "J_routed": None if r.cost_routed_j is None else float(r.cost_routed_j),
                "J_routed_with_home": None if r.cost_routed_with_home_j is None else float(r.cost_routed_with_home_j),
                "objective_J": float(r.objective_j),
                "length_m": float(r.length_m),
                "iterations": int(r.iterations),
                "stop_reason": r.stop_reason,
                "wall_s": float(r.wall_s),
            }
            for r_seed, r in zip(seeds, runs)
        ],
    }
    if all(r.cost_with_home_j is not None for r in runs):
        out.update(_stats(np.array([r.cost_with_home_j for r in runs]), "J_with_home"))
    if all(r.cost_routed_j is not None for r in runs):
        out.update(_stats(np.array([r.cost_routed_j for r in runs]), "J_routed"))
    if points_m is not None:
        out.update(_stats(np.array([matlab_path_cost(points_m, r.order) for r in runs]), "J_matlab"))
    return out


def add_flown(summary: dict[str, Any], flown_j: Sequence[float], runs: Sequence[SolveResult] | None = None) -> None:
    """Add the J as flown of each run (``flown_j``, same order as ``per_run``) to a
    :func:`summarize_runs` summary: ``J_flown_mean/std/min/max`` and
    ``per_run[i]['J_flown']``. ``best_run`` becomes the run with the least J as flown
    (plus both straight home legs for ``endpoints: home``, as the objective has them; the
    objective's choice stays in ``best_run_objective``), with ``J_flown_best`` and
    ``length_m_best``; ``objective_note`` says that the objective is the search's
    internal estimate."""
    x = np.asarray(flown_j, dtype=np.float64)
    summary.update(_stats(x, "J_flown"))
    for r, v in zip(summary["per_run"], x):
        r["J_flown"] = float(v)
    summary["best_run_objective"] = summary["best_run"]
    if runs is not None:
        home = np.array([0.0 if r.cost_with_home_j is None else r.cost_with_home_j - r.cost_j for r in runs])
        best = int(np.argmin(x + home))
        summary["best_run"] = best
        summary["length_m_best"] = float(runs[best].length_m)
    summary["J_flown_best"] = float(x[summary["best_run"]])
    if summary.get("objective", "J").startswith("J_routed"):
        summary["objective_note"] = (
            "internal estimate minimised by the search (routed cost matrix: shortcut roadmap routes, a bounded "
            "penalty for unroutable pairs); not a J: see J_flown_* for the legs as flown")



def add_improvements_vs_baf(summaries: dict[str, dict[str, Any]]) -> None:
    """Add each solver's improvement over BAF (paper J, objective, J as flown; percent of
    BAF's mean) to the :func:`summarize_runs` summaries, if BAF was run."""
    if "baf" not in summaries:
        return
    baf = summaries["baf"]
    for s in summaries.values():
        for key, ref in (("improvement_vs_baf_pct", "J_mean"), ("improvement_vs_baf_objective_pct", "objective_mean"),
                         ("improvement_vs_baf_flown_pct", "J_flown_mean")):
            b = baf[ref]
            s[key] = 100.0 * (b - s[ref]) / b if b > 0 else 0.0

"""Choosing and running a path solver (paper section IV; issue 3's improved ACO).

:func:`solve` is the one entry point: it takes the viewpoints, a validated
:class:`SolverParams` (scenario section ``solver:``) and a ``numpy.random.Generator``,
and returns a :class:`SolveResult` scored with the paper's J (eqs. 7-8).

Solvers
-------
``aco`` (default)
    MAX-MIN Ant System with candidate lists and 2-opt + Or-opt local search
    (:mod:`planner.aco`); stops on stagnation, on a work budget that depends only on the
    number of viewpoints and the parameters (:func:`planner.aco.work_budget_iterations`,
    scaled by ``aco_effort``), or after ``aco_iterations``: the same seed gives the same
    path on any machine, under any load. ``time_limit_s`` is an opt-in wall-time limit
    (a run it stops is not reproducible: ``stop_reason == 'time_limit'`` and a logged
    warning).
``aco-paper``
    Algorithm 1 of the paper as written (:mod:`planner.aco_paper`).
``baf``
    The back-and-forth baseline of Table I (:mod:`planner.baf`).

Path ends
---------
``endpoints: free`` is the paper's open Hamiltonian path. ``endpoints: home`` flies
home -> viewpoints -> home: the solvers minimise J including both home legs
(``cost_with_home_j``); ``cost_j`` is always the paper's J of the open path through the
viewpoints in the chosen order, so both variants can be compared with Table I.

Cost of the legs as flown
-------------------------
``cost_m`` (n x n) replaces eq. (8)'s F between viewpoints in the search of ``aco`` and
``aco-paper`` (e.g. :func:`planner.routing.routed_cost_matrix`: the F of the detour
where the straight leg is blocked); the home legs keep the straight F. ``baf`` ignores
it (the paper's baseline). ``cost_j`` stays the paper's J (eq. 7 on straight legs, for
Table I); ``cost_routed_j`` / ``cost_routed_with_home_j`` are the J on ``cost_m``;
:attr:`SolveResult.objective_j` is what the solver minimised.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from planner.cost import cost_matrix, pair_cost, path_cost, path_cost_from_matrix, path_length_m
from planner.errors import ParamError, PlannerError
from planner.validation import check_choice, check_number, check_vector

SOLVERS = ("aco", "aco-paper", "baf")
ENDPOINTS = ("free", "home")

Progress = Callable[[int, int, float], None]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SolverParams:
    """Which solver, its parameters, and the path ends (paper section IV, Table I setup).

    Common
        name : 'aco' | 'aco-paper' | 'baf'; w1, w2 : weights of eq. (8);
        endpoints : 'free' | 'home'; seed : base seed; runs : seeds run by the pipeline
        (seed, seed+1, ...).
    Paper's Algorithm 1 (``aco-paper``), defaults = the paper's setup
        ants (l), iterations, alpha (a), beta (b), rho, q (Q).
    Improved ant colony (``aco``), its own knobs
        aco_ants : ants per iteration; aco_iterations : at most this many iterations;
        aco_alpha, aco_beta : exponents of tau and eta; aco_rho : evaporation;
        aco_candidates : nearest neighbours (by F) per node in the candidate lists;
        aco_ls_ants : how many of each iteration's best ants get the local search;
        aco_window : above 700 viewpoints, ants rebuild windows of this many consecutive
        nodes of the best path instead of whole paths (0: always whole paths);
        aco_effort : multiplier of the default work budget
        (:func:`planner.aco.work_budget_iterations`, a number of iterations from n and the
        parameters: deterministic);
        stagnation_iterations : stop after this many iterations without improvement (0
        disables).
    Both ant colonies
        time_limit_s : opt-in wall-time limit (None, the default: none). A run stopped by
        it depends on the machine's speed and load (``stop_reason 'time_limit'``, logged
        as a warning): not reproducible.
    """

    name: str = "aco"
    w1: float = 1.0
    w2: float = 2.0
    endpoints: str = "free"
    seed: int = 0
    runs: int = 1
    # --- the paper's ACO (Algorithm 1, Table I set-up)
    ants: int = 100
    iterations: int = 500
    alpha: float = 1.0
    beta: float = 1.0
    rho: float = 0.05
    q: float = 1.0
    # --- the improved ACO (MAX-MIN Ant System + local search)
    aco_ants: int = 5
    aco_iterations: int = 5000
    aco_alpha: float = 1.0
    aco_beta: float = 2.0
    aco_rho: float = 0.2
    aco_candidates: int = 12
    aco_ls_ants: int = 2
    aco_window: int = 50
    aco_effort: float = 1.0
    time_limit_s: float | None = None
    stagnation_iterations: int = 200

    def __post_init__(self) -> None:
        check_choice("name", self.name, SOLVERS)
        check_number("w1", self.w1, lo=0, lo_open=True)
        check_number("w2", self.w2, lo=0, lo_open=True)
        check_choice("endpoints", self.endpoints, ENDPOINTS)
        check_number("seed", self.seed, lo=0, integer=True)
        check_number("runs", self.runs, lo=1, hi=1000, integer=True)
        check_number("ants", self.ants, lo=1, hi=100_000, integer=True)
        check_number("iterations", self.iterations, lo=1, hi=1_000_000, integer=True)
        check_number("alpha", self.alpha, lo=0)
        check_number("beta", self.beta, lo=0)
        check_number("rho", self.rho, lo=0, hi=1, lo_open=True)
        check_number("q", self.q, lo=0, lo_open=True)
        check_number("aco_ants", self.aco_ants, lo=1, hi=10_000, integer=True)
        check_number("aco_iterations", self.aco_iterations, lo=1, hi=1_000_000, integer=True)
        check_number("aco_alpha", self.aco_alpha, lo=0)
        check_number("aco_beta", self.aco_beta, lo=0)
        check_number("aco_rho", self.aco_rho, lo=0, hi=1, lo_open=True, hi_open=True)
        check_number("aco_candidates", self.aco_candidates, lo=2, hi=200, integer=True)
        check_number("aco_ls_ants", self.aco_ls_ants, lo=0, integer=True)
        check_number("aco_window", self.aco_window, lo=0, integer=True)
        check_number("aco_effort", self.aco_effort, lo=0, hi=1000, lo_open=True)
        if self.time_limit_s is not None:
            check_number("time_limit_s", self.time_limit_s, lo=0, lo_open=True)
        check_number("stagnation_iterations", self.stagnation_iterations, lo=0, integer=True)
        if self.aco_ls_ants > self.aco_ants:
            raise ParamError("aco_ls_ants", f"must be in [0, aco_ants={self.aco_ants}], got {self.aco_ls_ants!r}")


@dataclass(frozen=True)
class SolveResult:
    """The outcome of one solver run.

    solver : the solver's name.
    order : (n,) int, permutation of range(n): the visiting order of the viewpoints
        (for ``endpoints: home`` the flight is home -> order -> home).
    cost_j : J (eq. 7, straight legs) of the open path through the viewpoints in
        ``order``: the paper's J, for Table I.
    cost_with_home_j : J including both home legs, or None for free ends.
    cost_routed_j : J of the open path on the caller's ``cost_m`` (the legs as flown,
        with detours), or None without ``cost_m``.
    cost_routed_with_home_j : the same with both (straight) home legs, or None.
    length_m : Euclidean 3D length of the flown path (with home legs for 'home').
    history : (k,) float, the best value of the minimised objective per iteration
        (:attr:`objective_j`'s kind); one entry for BAF.
    iterations : iterations run; stop_reason : why it stopped; wall_s : wall time.
    endpoints : 'free' or 'home'.
    """

    solver: str
    order: np.ndarray
    cost_j: float
    cost_with_home_j: float | None
    length_m: float
    history: np.ndarray
    iterations: int
    stop_reason: str
    wall_s: float
    endpoints: str = "free"
    cost_routed_j: float | None = None
    cost_routed_with_home_j: float | None = None

    @property
    def objective(self) -> str:
        """Name of the objective the solver minimised: 'J', 'J_with_home', 'J_routed' or
        'J_routed_with_home' (BAF minimises nothing; it is scored the same way)."""
        routed = self.cost_routed_j is not None
        home = self.cost_with_home_j is not None
        return ("J_routed" if routed else "J") + ("_with_home" if home else "")

    @property
    def objective_j(self) -> float:
        """The value of :attr:`objective` (what the pipeline compares runs by)."""
        return {
            "J": self.cost_j,
            "J_with_home": self.cost_with_home_j,
            "J_routed": self.cost_routed_j,
            "J_routed_with_home": self.cost_routed_with_home_j,
        }[self.objective]


def _check_cost_m(cost_m, n: int) -> np.ndarray | None:
    if cost_m is None:
        return None
    c = np.asarray(cost_m, dtype=np.float64)
    if c.shape != (n, n):
        raise PlannerError(f"cost_m must be an ({n}, {n}) array, got shape {c.shape}")
    if not np.all(np.isfinite(c)) or np.any(c < 0):
        raise PlannerError("cost_m must be finite and non-negative")
    scale = float(np.abs(c).max()) if c.size else 0.0
    if not np.allclose(c, c.T, rtol=1e-9, atol=1e-9 * max(scale, 1.0)):
        raise PlannerError("cost_m must be symmetric (the solvers search undirected tours)")
    c = 0.5 * (c + c.T)  # exactly symmetric for the local search
    np.fill_diagonal(c, 0.0)
    return c


def _check_inputs(points_m, layers, clusters, home_m, params) -> tuple[np.ndarray, np.ndarray | None]:
    p = np.asarray(points_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise PlannerError(f"points must be an (n, 3) array, got shape {p.shape}")
    if len(p) == 0:
        raise PlannerError("no viewpoints to order")
    if not np.all(np.isfinite(p)):
        raise PlannerError("viewpoints contain NaN or infinite coordinates")
    for name, arr in (("layers", layers), ("clusters", clusters)):
        if arr is not None and np.shape(arr) != (len(p),):
            raise PlannerError(f"{name} must have shape ({len(p)},), got {np.shape(arr)}")
    home = None
    if params.endpoints == "home":
        if home_m is None:
            raise PlannerError("endpoints 'home' needs a launch point (home_m)")
        check_vector("home_m", home_m, 3)
        home = np.asarray(home_m, dtype=np.float64)
    return p, home


def solve(
    points_m: np.ndarray,
    params: SolverParams,
    *,
    rng: np.random.Generator,
    layers: np.ndarray | None = None,
    clusters: np.ndarray | None = None,
    home_m: np.ndarray | None = None,
    progress: Progress | None = None,
    cost_m: np.ndarray | None = None,
) -> SolveResult:
    """Order the viewpoints with the solver ``params.name``.

    Parameters
    ----------
    points_m : (n, 3) float
        Viewpoints in the planning frame (metres, z up).
    params : SolverParams
    rng : numpy.random.Generator
        The only source of randomness (same state -> same order).
    layers : (n,) int or None
        Slice index from the bottom (used by BAF; grouped by height if None).
    clusters : (n,) int or None
        DBSCAN block id within a layer (used by BAF).
    home_m : (3,) float or None
        Launch point, required for ``endpoints: home``.
    progress : callable(iteration, total, best_cost) or None
        Called once per iteration (``total``: the iteration cap in force).
    cost_m : (n, n) float or None
        Symmetric edge costs between viewpoints that ``aco`` and ``aco-paper`` minimise
        instead of eq. (8)'s F (e.g. the routed legs of
        :func:`planner.routing.routed_cost_matrix`); ``baf`` ignores it. Home legs keep
        the straight F.

    Returns
    -------
    SolveResult
    """
    p, home = _check_inputs(points_m, layers, clusters, home_m, params)
    n = len(p)
    cm = _check_cost_m(cost_m, n)
    t0 = time.perf_counter()
    if n == 1:
        order, hist, its, stop = np.zeros(1, dtype=np.int64), None, 0, "trivial"
    elif params.name == "baf":
        from planner.baf import baf_order

        order = baf_order(p, layers=layers, clusters=clusters, home_m=home, w1=params.w1, w2=params.w2)
        hist, its, stop = None, 1, "done"
        if progress is not None:
            progress(1, 1, _objective(p, order, home, cm, params))
    elif params.name == "aco-paper":
        from planner.aco_paper import solve_paper

        cost = _cost_with_depot(p, home, params, cm)
        out = solve_paper(
            cost,
            rng=rng,
            ants=params.ants,
            iterations=params.iterations,
            alpha=params.alpha,
            beta=params.beta,
            rho=params.rho,
            q=params.q,
            progress=progress,
            depot=None if home is None else n,
            time_limit_s=params.time_limit_s,
        )
        order = out.order if home is None else _drop_depot(out.order, n)
        hist, its, stop = out.history, out.iterations, out.stop_reason
    else:
        from planner.aco import solve_mmas

        out = solve_mmas(
            p,
            rng=rng,
            home_m=home,
            w1=params.w1,
            w2=params.w2,
            ants=params.aco_ants,
            iterations=params.aco_iterations,
            alpha=params.aco_alpha,
            beta=params.aco_beta,
            rho=params.aco_rho,
            candidates=params.aco_candidates,
            ls_ants=params.aco_ls_ants,
            window=params.aco_window,
            time_limit_s=params.time_limit_s,
            effort=params.aco_effort,
            stagnation_iterations=params.stagnation_iterations,
            progress=progress,
            cost_m=cm,
        )
        order, hist, its, stop = out.order, out.history, out.iterations, out.stop_reason
    wall = time.perf_counter() - t0
    order = np.asarray(order, dtype=np.int64)
    j = path_cost(p, order, w1=params.w1, w2=params.w2)
    jh = None if home is None else path_cost(p, order, w1=params.w1, w2=params.w2, home_m=home)
    jr = jrh = None
    if cm is not None:
        jr = path_cost_from_matrix(cm, order)
        jrh = None if home is None else jr + _home_legs(p, order, home, params)
    if hist is None:
        hist = np.array([_objective(p, order, home, cm, params)])
    if stop == "time_limit" and params.name == "aco-paper":
        log.warning("aco-paper stopped by its time limit (%.3g s) after %d iterations: the path depends on "
                    "the machine's speed and load, not only on the seed (not reproducible)",
                    params.time_limit_s, its)
    return SolveResult(
        solver=params.name,
        order=order,
        cost_j=j,
        cost_with_home_j=jh,
        length_m=path_length_m(p, order, home_m=home),
        history=np.asarray(hist, dtype=np.float64),
        iterations=int(its),
        stop_reason=stop,
        wall_s=wall,
        endpoints=params.endpoints,
        cost_routed_j=jr,
        cost_routed_with_home_j=jrh,
    )


def _home_legs(p: np.ndarray, order: np.ndarray, home: np.ndarray, params: SolverParams) -> float:
    """F of the two straight home legs home -> first and last -> home."""
    ends = p[[order[0], order[-1]]]
    return float(pair_cost(ends, home[None, :], w1=params.w1, w2=params.w2).sum())


def _objective(p, order, home, cm, params) -> float:
    """The objective the ant colonies minimise: J on ``cm`` (or F), with home legs if any."""
    if cm is None:
        return path_cost(p, order, w1=params.w1, w2=params.w2, home_m=home)
    j = path_cost_from_matrix(cm, np.asarray(order, dtype=np.int64))
    return j if home is None else j + _home_legs(p, order, home, params)


def _cost_with_depot(p: np.ndarray, home: np.ndarray | None, params: SolverParams,
                     cm: np.ndarray | None = None) -> np.ndarray:
    """F of eq. (8) (or ``cm``); with a home point, one more row/column (index n) for it."""
    if home is None:
        return cost_matrix(p, w1=params.w1, w2=params.w2) if cm is None else cm.copy()
    q = np.vstack([p, home[None, :]])
    c = cost_matrix(q, w1=params.w1, w2=params.w2)
    if cm is not None:
        c[: len(p), : len(p)] = cm
    return c


def _drop_depot(tour: np.ndarray, depot: int) -> np.ndarray:
    """A closed tour over n + 1 nodes -> the viewpoint order starting after the depot."""
    tour = np.asarray(tour, dtype=np.int64)
    k = int(np.flatnonzero(tour == depot)[0])
    rolled = np.roll(tour, -k)
    return rolled[1:]


__all__ = ["SOLVERS", "ENDPOINTS", "SolverParams", "SolveResult", "solve"]

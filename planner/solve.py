"""Choosing and running a path solver (paper section IV; issue 3's improved ACO).

:func:`solve` is the one entry point: it takes the viewpoints, a validated
:class:`SolverParams` (scenario section ``solver:``) and a ``numpy.random.Generator``,
and returns a :class:`SolveResult` scored with the paper's J (eqs. 10-11).

Solvers
-------
``aco`` (default)
    MAX-MIN Ant System with candidate lists and 2-opt + Or-opt local search
    (:mod:`planner.aco`); stops on a time limit, on stagnation, or after
    ``aco_iterations``.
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
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from planner.cost import cost_matrix, path_cost, path_length_m
from planner.errors import ParamError, PlannerError
from planner.validation import check_choice, check_number, check_vector

SOLVERS = ("aco", "aco-paper", "baf")
ENDPOINTS = ("free", "home")

Progress = Callable[[int, int, float], None]


@dataclass(frozen=True)
class SolverParams:
    """Which solver, its parameters, and the path ends (paper section IV, Table I setup).

    Common
        name : 'aco' | 'aco-paper' | 'baf'; w1, w2 : weights of eq. (11);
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
        time_limit_s : wall-time limit of the search (None: ``auto_time_limit_s(n)``,
        1.8 s up to 396 viewpoints, then n / 220 s); stagnation_iterations : stop after
        this many iterations without improvement (0 disables).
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
        if self.time_limit_s is not None:
            check_number("time_limit_s", self.time_limit_s, lo=0, lo_open=True)
        check_number("stagnation_iterations", self.stagnation_iterations, lo=0, integer=True)
        if self.aco_ls_ants > self.aco_ants:
            raise ParamError("aco_ls_ants", f"must be in [0, aco_ants={self.aco_ants}], got {self.aco_ls_ants!r}")


def auto_time_limit_s(n: int) -> float:
    """Default wall-time limit of ``aco`` for ``n`` viewpoints: max(1.8, n / 220) seconds.

    Chosen so that the whole solve stays within the targets of 2 s up to 600 viewpoints
    and 10 s for 2,000 (most runs up to ~600 viewpoints stop earlier, on stagnation).
    """
    return max(1.8, n / 220.0)


@dataclass(frozen=True)
class SolveResult:
    """The outcome of one solver run.

    solver : the solver's name.
    order : (n,) int, permutation of range(n): the visiting order of the viewpoints
        (for ``endpoints: home`` the flight is home -> order -> home).
    cost_j : J (eq. 10) of the open path through the viewpoints in ``order``.
    cost_with_home_j : J including both home legs, or None for free ends.
    length_m : Euclidean 3D length of the flown path (with home legs for 'home').
    history : (k,) float, the best value of the minimised objective per iteration
        (J, or J with home legs for 'home'); one entry for BAF.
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
        Called once per iteration.

    Returns
    -------
    SolveResult
    """
    p, home = _check_inputs(points_m, layers, clusters, home_m, params)
    n = len(p)
    t0 = time.perf_counter()
    if n == 1:
        order, hist, its, stop = np.zeros(1, dtype=np.int64), None, 0, "trivial"
    elif params.name == "baf":
        from planner.baf import baf_order

        order = baf_order(p, layers=layers, clusters=clusters, home_m=home, w1=params.w1, w2=params.w2)
        hist, its, stop = None, 1, "done"
        if progress is not None:
            progress(1, 1, path_cost(p, order, w1=params.w1, w2=params.w2, home_m=home))
    elif params.name == "aco-paper":
        from planner.aco_paper import solve_paper

        cost = _cost_with_depot(p, home, params)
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
            time_limit_s=auto_time_limit_s(n) if params.time_limit_s is None else params.time_limit_s,
            stagnation_iterations=params.stagnation_iterations,
            progress=progress,
        )
        order, hist, its, stop = out.order, out.history, out.iterations, out.stop_reason
    wall = time.perf_counter() - t0
    order = np.asarray(order, dtype=np.int64)
    j = path_cost(p, order, w1=params.w1, w2=params.w2)
    jh = None if home is None else path_cost(p, order, w1=params.w1, w2=params.w2, home_m=home)
    if hist is None:
        hist = np.array([j if jh is None else jh])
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
    )


def _cost_with_depot(p: np.ndarray, home: np.ndarray | None, params: SolverParams) -> np.ndarray:
    """F of eq. (11); with a home point, one more row/column (index n) for it."""
    if home is None:
        return cost_matrix(p, w1=params.w1, w2=params.w2)
    q = np.vstack([p, home[None, :]])
    return cost_matrix(q, w1=params.w1, w2=params.w2)


def _drop_depot(tour: np.ndarray, depot: int) -> np.ndarray:
    """A closed tour over n + 1 nodes -> the viewpoint order starting after the depot."""
    tour = np.asarray(tour, dtype=np.int64)
    k = int(np.flatnonzero(tour == depot)[0])
    rolled = np.roll(tour, -k)
    return rolled[1:]


__all__ = ["SOLVERS", "ENDPOINTS", "SolverParams", "SolveResult", "auto_time_limit_s", "solve"]

"""The default solver ``aco``: a MAX-MIN Ant System with candidate lists and local search.

Still an ant colony (Stützle & Hoos' MMAS, as in Dorigo & Stützle's ACOTSP), with the
standard improvements the paper's Algorithm 1 lacks:

- **Depot node**: the open path (free ends) is a closed tour over ``n + 1`` nodes, node
  ``n`` being a dummy at cost 0 from every viewpoint; with a launch point node ``n`` is the
  home point (a fixed depot). Every ant starts at node ``n``; in the free case its first
  step is drawn on pheromone alone (the colony learns where paths should start).
- **Candidate lists**: an ant at ``i`` chooses among the ``candidates`` cheapest (by F)
  unvisited neighbours of ``i`` with probability ∝ tau^alpha eta^beta; only when all are
  visited does it take the unvisited node of largest tau^alpha eta^beta.
- **Local search**: 2-opt, Or-opt (segments of 1-3), a pure 3-opt segment exchange and a
  Lin-Kernighan-style chain of 2-opt moves (depth ``lk_depth``), with neighbour lists and
  don't-look bits (:mod:`planner.local_search`), on the ``ls_ants`` best ants of each
  iteration. Once a best tour exists, only nodes whose tour neighbours differ from the
  best tour's start active (the rest is the best tour's, already locally optimal).
- **Window construction on large sets** (more than ``window_threshold`` nodes): an ant
  copies the best tour and rebuilds one random window of ``window`` consecutive nodes by
  the same rule (candidates inside the window, pheromone and heuristic), then the local
  search starts from that window's nodes; every ant of the iteration is searched. This
  keeps an iteration O(window) instead of O(N) and is what lets 2,000 viewpoints reach
  ~0.5 % of LKH in 10 s. Evaporation is then restricted to candidate-list and depot
  edges (ACOTSP's choice with local search), pheromone is reset after 40 iterations
  without improvement, and stagnation is counted in rebuilt nodes (the threshold is
  multiplied by ``N // (ants * window)``).
- **MAX-MIN pheromone**: ``tau_max = 1 / (rho J_best)``, ``tau_min = tau_max / (2 N)``,
  initialised at ``tau_max`` of a nearest-neighbour tour; one ant deposits ``1 / J`` per
  iteration: the iteration best, or the best-so-far every ``u`` iterations (``u`` from 25
  down to 1 as the search ages, ACOTSP's schedule); pheromone is reset to ``tau_max``
  after ``restart_after`` iterations without improvement.
- **Stopping** (deterministic by default): ``stagnation_iterations`` without improvement,
  a work budget (:func:`work_budget_iterations`: a number of iterations that depends only
  on ``n`` and the parameters, scaled by ``effort``), or at most ``iterations``, whichever
  first (:mod:`planner.stopping`). So the same Generator state gives the same path on any
  machine and under any load. A wall-time limit (``time_limit_s``) is an explicit opt-in:
  a search it stops depends on the machine's speed and load, so it is reported
  (``stop_reason == 'time_limit'``) and logged as a warning.
- **Cost matrix** (``cost_m``): by default F of eq. (8) between the viewpoints; a caller
  may give its own (n, n) symmetric matrix instead (e.g. the cost of the legs as flown
  around the structure, :func:`planner.routing.routed_cost_matrix`). The depot's edges
  stay F of eq. (8) (home legs) or 0 (dummy).

Memory: the (N, N) cost, pheromone and eta^beta matrices (about 100 MB for 2,000
viewpoints), (ants, N) tours and (N, k) lists; never an (N, N, ants) array.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable

import numba
import numpy as np

from planner.cost import cost_matrix
from planner.local_search import local_search, neighbour_lists, tour_cost
from planner.stopping import FirstOf, MaxIterations, MaxRuntime, NoImprovement, WorkBudget

log = logging.getLogger(__name__)

#: Work budget of whole-path iterations (up to ``window_threshold`` nodes), in nodes
#: placed by the ants: ``FULL_NODE_BUDGET / (ants * (n + 1))`` iterations.
FULL_NODE_BUDGET = 1.8e6
#: Work budget of window iterations (large sets), in nodes rebuilt per node of the set:
#: ``WINDOW_NODES_PER_NODE * (n + 1) / (ants * window)`` iterations.
WINDOW_NODES_PER_NODE = 280.0


@dataclass(frozen=True)
class AcoOutput:
    """order : (n,) int viewpoint order; cost : best objective (J, with home legs for home)."""

    order: np.ndarray
    cost: float
    history: np.ndarray
    iterations: int
    stop_reason: str


def depot_cost_matrix(
    points_m: np.ndarray, home_m: np.ndarray | None, *, w1: float, w2: float, cost_m: np.ndarray | None = None
) -> np.ndarray:
    """(n + 1, n + 1) F of eq. (8) with node n = home, or a dummy at cost 0 if ``home_m`` is None.

    cost_m : (n, n) float or None
        If given, it replaces F between the viewpoints (the depot's edges stay F of
        eq. (8) to the home point, or 0 for the dummy).
    """
    p = np.asarray(points_m, dtype=np.float64)
    if home_m is None:
        q = np.vstack([p, p[:1]])
        c = cost_matrix(q, w1=w1, w2=w2)
        c[-1, :] = 0.0
        c[:, -1] = 0.0
    else:
        c = cost_matrix(np.vstack([p, np.asarray(home_m, dtype=np.float64)[None, :]]), w1=w1, w2=w2)
    if cost_m is not None:
        n = len(p)
        c[:n, :n] = cost_m
    return c


def uses_window(n: int, *, window: int = 50, window_threshold: int | None = 700) -> bool:
    """Whether ``n`` viewpoints are searched by window construction (see the module docstring)."""
    return window_threshold is not None and n + 1 > window_threshold and window > 0 and n >= 3


def work_budget_iterations(
    n: int, *, ants: int = 5, window: int = 50, window_threshold: int | None = 700, effort: float = 1.0
) -> int:
    """The default iteration budget of ``aco`` for ``n`` viewpoints: a function of ``n`` and
    the parameters only, never of the clock (so a run is reproducible).

    Whole-path iterations place ``ants * (n + 1)`` nodes each: the budget is
    ``effort * FULL_NODE_BUDGET / (ants * (n + 1))`` iterations (741 for 485 viewpoints,
    600 for 600). Window iterations (more than ``window_threshold`` nodes) rebuild
    ``ants * window`` nodes each: ``effort * WINDOW_NODES_PER_NODE * (n + 1) / (ants *
    window)`` iterations (1,122 for 1,000 viewpoints, 2,242 for 2,000). At least 50.
    Calibrated on this project's 2-core machine (bench/planner.py) so that, with the
    default parameters, a run stays within about 2 s up to 600 viewpoints and 10 s for
    2,000; most runs below ~500 viewpoints stop earlier, on stagnation.
    """
    big_n = n + 1
    if uses_window(n, window=window, window_threshold=window_threshold):
        its = effort * WINDOW_NODES_PER_NODE * big_n / (ants * min(window, big_n - 2))
    else:
        its = effort * FULL_NODE_BUDGET / (ants * big_n)
    return max(50, int(math.ceil(its)))


@numba.njit(cache=True)
def _weight(tau, eta_b, i, j, alpha):
    """The ant rule's weight tau_ij^alpha * eta_ij^beta (``eta_b`` holds eta^beta)."""
    t = tau[i, j]
    return eta_b[i, j] * (t ** alpha if alpha != 1.0 else t)


@numba.njit(cache=True)
def _pick_candidate(tau, eta_b, cand, cur, mask, want, alpha, w, r_u):
    """Roulette over ``cur``'s candidate list, restricted to nodes with ``mask[c] == want``.

    ``w`` : (k,) scratch; ``r_u`` : a uniform in [0, 1). Returns -1 if no candidate is allowed.
    """
    total = 0.0
    for t in range(cand.shape[1]):
        c = cand[cur, t]
        if mask[c] == want:
            x = _weight(tau, eta_b, cur, c, alpha)
            w[t] = x
            total += x
        else:
            w[t] = 0.0
    nxt = -1
    if total > 0.0:
        r = r_u * total
        acc = 0.0
        for t in range(cand.shape[1]):
            if w[t] > 0.0:
                acc += w[t]
                nxt = cand[cur, t]
                if acc > r:
                    break
    return nxt


@numba.njit(cache=True)
def _pick_roulette(tau, eta_b, cur, pool, m, alpha, r_u):
    """Roulette over the nodes ``pool[:m]``."""
    total = 0.0
    for q in range(m):
        total += _weight(tau, eta_b, cur, pool[q], alpha)
    r = r_u * total
    acc = 0.0
    nxt = -1
    for q in range(m):
        c = pool[q]
        acc += _weight(tau, eta_b, cur, c, alpha)
        nxt = c
        if acc > r:
            break
    return nxt


@numba.njit(cache=True)
def _pick_best(tau, eta_b, cur, pool, m, alpha):
    """The node of ``pool[:m]`` with the largest weight (first on ties)."""
    best = -1.0
    nxt = -1
    for q in range(m):
        c = pool[q]
        x = _weight(tau, eta_b, cur, c, alpha)
        if x > best:
            best = x
            nxt = c
    return nxt


@numba.njit(cache=True)
def _construct(tau, eta_b, cost, cand, alpha, u, tours):
    """One closed tour per ant, all starting at the depot (last node).

    tau : (N, N); eta_b : (N, N) eta^beta; cand : (N, k) candidate lists over viewpoints;
    u : (ants, N) uniforms; tours : (ants, N) output.
    """
    ants, n = tours.shape
    depot = n - 1
    k = cand.shape[1]
    unvisited = np.empty(n - 1, dtype=np.int64)
    where = np.empty(n, dtype=np.int64)
    visited = np.zeros(n, dtype=np.bool_)
    w = np.empty(max(k, 1))
    for a in range(ants):
        for j in range(n - 1):
            unvisited[j] = j
            where[j] = j
        m = n - 1
        visited[:] = False
        visited[depot] = True
        tours[a, 0] = depot
        cur = depot
        for step in range(1, n):
            nxt = -1
            if cur != depot:
                nxt = _pick_candidate(tau, eta_b, cand, cur, visited, False, alpha, w, u[a, step])
            if nxt < 0:
                if cur == depot:  # first step: roulette over all viewpoints
                    nxt = _pick_roulette(tau, eta_b, cur, unvisited, m, alpha, u[a, step])
                else:  # all candidates visited: best unvisited by tau^a eta^b
                    nxt = _pick_best(tau, eta_b, cur, unvisited, m, alpha)
            # remove nxt from the unvisited list (swap with the last)
            q = where[nxt]
            last = unvisited[m - 1]
            unvisited[q] = last
            where[last] = q
            m -= 1
            visited[nxt] = True
            tours[a, step] = nxt
            cur = nxt


@numba.njit(cache=True)
def _construct_window(tau, eta_b, cand, alpha, best, starts, window, u, tours, active):
    """Partial construction: each ant copies the best tour and rebuilds one window of it.

    best : (N,) the best tour, rotated so that the depot is at position 0;
    starts : (ants,) window starts in [0, N - window - 1]: the ant keeps positions
    0..start and start+window+1..N-1 and rebuilds positions start+1..start+window by the
    ant rule (candidates inside the window first, else the best by tau^a eta^b);
    active : (ants, N) bool output, the window's nodes and its two boundary nodes.
    """
    ants, n = tours.shape
    depot = n - 1
    k = cand.shape[1]
    inwin = np.zeros(n, dtype=np.bool_)
    free = np.empty(window, dtype=np.int64)
    where = np.empty(n, dtype=np.int64)
    w = np.empty(max(k, 1))
    for a in range(ants):
        s0 = starts[a]
        for j in range(n):
            tours[a, j] = best[j]
            active[a, j] = False
        m = window
        for q in range(window):
            v = best[s0 + 1 + q]
            free[q] = v
            where[v] = q
            inwin[v] = True
            active[a, v] = True
        cur = best[s0]
        active[a, cur] = True
        if s0 + window + 1 < n:
            active[a, best[s0 + window + 1]] = True
        else:
            active[a, best[0]] = True
        for step in range(window):
            nxt = -1
            if cur != depot:
                nxt = _pick_candidate(tau, eta_b, cand, cur, inwin, True, alpha, w, u[a, step])
            if nxt < 0:
                if cur == depot:
                    nxt = _pick_roulette(tau, eta_b, cur, free, m, alpha, u[a, step])
                else:
                    nxt = _pick_best(tau, eta_b, cur, free, m, alpha)
            q = where[nxt]
            last = free[m - 1]
            free[q] = last
            where[last] = q
            m -= 1
            inwin[nxt] = False
            tours[a, s0 + 1 + step] = nxt
            cur = nxt


@numba.njit(cache=True)
def _deposit(tau, tour, amount, tau_max):
    """Deposit ``amount`` on the closed tour's edges (both directions), capped at ``tau_max``."""
    n = tour.shape[0]
    for s in range(n):
        i = tour[s]
        j = tour[(s + 1) % n]
        v = tau[i, j] + amount
        if v > tau_max:
            v = tau_max
        tau[i, j] = v
        tau[j, i] = v


@numba.njit(cache=True)
def _update(tau, tour, amount, rho, tau_min, tau_max):
    """Evaporate everywhere, deposit ``amount`` on the tour's edges, clamp to the bounds."""
    n = tau.shape[0]
    for i in range(n):
        for j in range(n):
            v = tau[i, j] * (1.0 - rho)
            if v < tau_min:
                v = tau_min
            tau[i, j] = v
    _deposit(tau, tour, amount, tau_max)


@numba.njit(cache=True)
def _update_lists(tau, cand, tour, amount, rho, tau_min, tau_max):
    """As :func:`_update`, but evaporating only candidate-list edges and the depot's.

    ACOTSP does the same when local search is on (``mmas_evaporation_nn_list``): the
    other edges are only read by the fallback choice. O(N k) instead of O(N^2).
    """
    n = tau.shape[0]
    k = cand.shape[1]
    depot = n - 1
    f = 1.0 - rho
    for i in range(n - 1):
        for t in range(k):
            j = cand[i, t]
            v = tau[i, j] * f
            tau[i, j] = v if v > tau_min else tau_min
        v = tau[i, depot] * f
        tau[i, depot] = v if v > tau_min else tau_min
    for j in range(n):
        v = tau[depot, j] * f
        tau[depot, j] = v if v > tau_min else tau_min
    _deposit(tau, tour, amount, tau_max)


@numba.njit(cache=True)
def _differs(tour, best_pos, best, active):
    """Mark the nodes whose two tour neighbours are not both their neighbours in ``best``."""
    n = tour.shape[0]
    count = 0
    for s in range(n):
        v = tour[s]
        a = tour[(s - 1 + n) % n]
        b = tour[(s + 1) % n]
        p = best_pos[v]
        ba = best[(p - 1 + n) % n]
        bb = best[(p + 1) % n]
        same = (a == ba and b == bb) or (a == bb and b == ba)
        active[v] = not same
        if not same:
            count += 1
    return count


def _nearest_neighbour_tour(cost: np.ndarray) -> np.ndarray:
    """A greedy tour from the depot (last node), for tau's first value."""
    n = len(cost)
    visited = np.zeros(n, dtype=bool)
    tour = np.empty(n, dtype=np.int64)
    cur = n - 1
    visited[cur] = True
    tour[0] = cur
    for s in range(1, n):
        row = np.where(visited, np.inf, cost[cur])
        nxt = int(np.argmin(row))
        tour[s] = nxt
        visited[nxt] = True
        cur = nxt
    return tour


def solve_mmas(
    points_m: np.ndarray,
    *,
    rng: np.random.Generator,
    home_m: np.ndarray | None = None,
    w1: float = 1.0,
    w2: float = 2.0,
    ants: int = 5,
    iterations: int = 5000,
    alpha: float = 1.0,
    beta: float = 2.0,
    rho: float = 0.2,
    candidates: int = 12,
    ls_ants: int = 2,
    time_limit_s: float | None = None,
    effort: float | None = 1.0,
    stagnation_iterations: int = 200,
    restart_after: int | None = None,
    max_segment: int = 3,
    full_ls: bool = False,
    use_or3: bool = True,
    lk_depth: int = 12,
    lk_breadth: int = 3,
    window: int = 50,
    window_threshold: int | None = 700,
    progress: Callable[[int, int, float], None] | None = None,
    cost_m: np.ndarray | None = None,
) -> AcoOutput:
    """Run the MAX-MIN Ant System on the viewpoints (see the module docstring).

    Parameters
    ----------
    points_m : (n, 3) float
    home_m : (3,) float or None (free ends)
    iterations : hard cap on the iterations.
    time_limit_s : wall-time limit (None: none, the default; opt-in, not reproducible).
    effort : multiplier of :func:`work_budget_iterations` (None: no work budget).
    stagnation_iterations : stop after this many iterations without improvement (0: off).
    progress : ``progress(iteration, total, best)`` once per iteration; ``total`` is the
        iteration cap in force (``min(iterations, work budget)``).
    cost_m : (n, n) float or None, the edge costs between viewpoints to minimise
        (default F of eq. 8), symmetric.

    Returns
    -------
    AcoOutput whose ``order`` is the viewpoint order (depot removed) and ``cost`` the
    minimised objective: J (free) or J with both home legs (home), on ``cost_m`` if given.
    """
    # the time limit counts the set-up (matrices, lists, first local search) too
    timer = MaxRuntime(time_limit_s) if time_limit_s is not None else None
    p = np.asarray(points_m, dtype=np.float64)
    n = len(p)
    windowed = uses_window(n, window=window, window_threshold=window_threshold)
    rules: list = []
    if stagnation_iterations:
        # a window iteration rebuilds ants * window nodes, not ants * N: count stagnation in
        # the same number of rebuilt nodes
        scale = max(1, (n + 1) // (ants * min(window, n - 1))) if windowed else 1
        rules.append(NoImprovement(stagnation_iterations * scale))
    total = iterations
    if effort is not None:
        budget = work_budget_iterations(n, ants=ants, window=window, window_threshold=window_threshold,
                                        effort=effort)
        if budget < iterations:
            rules.append(WorkBudget(budget))
            total = budget
    rules.append(MaxIterations(iterations))
    if timer is not None:
        rules.append(timer)
    stop = FirstOf(*rules)
    cost = depot_cost_matrix(p, home_m, w1=w1, w2=w2, cost_m=cost_m)
    big_n = n + 1
    depot = n
    k = max(1, min(candidates, n - 1))
    # candidate lists over viewpoints only (construction) and over all nodes (local search)
    cand = neighbour_lists(cost[:n, :n], k) if n > 1 else np.zeros((n, 1), dtype=np.int64)
    cand = np.vstack([cand, np.zeros((1, cand.shape[1]), dtype=np.int64)])
    neigh = neighbour_lists(cost, min(candidates, big_n - 1))
    pos_vals = cost[cost > 0]
    floor = (pos_vals.min() if pos_vals.size else 1.0) * 1e-3
    eps = 1e-9 * (float(pos_vals.mean()) if pos_vals.size else 1.0)
    with np.errstate(divide="ignore"):
        eta_b = np.power(1.0 / np.maximum(cost, floor), beta)
    if home_m is None:
        eta_b[depot, :] = 1.0  # the dummy's edges: pheromone alone decides the start
        eta_b[:, depot] = 1.0
    np.fill_diagonal(eta_b, 0.0)

    best = _nearest_neighbour_tour(cost)
    local_search(best, cost, neigh, np.ones(big_n, dtype=np.bool_), eps, max_segment, use_or3, lk_depth, lk_breadth)
    best_cost = float(tour_cost(best, cost))
    tau_max = 1.0 / (rho * max(best_cost, floor))
    tau_min = tau_max / (2.0 * big_n)
    tau = np.full((big_n, big_n), tau_max)


    tours = np.empty((ants, big_n), dtype=np.int64)
    use_window = windowed
    window = min(window, big_n - 2)
    if restart_after is None:
        if use_window:
            restart_after = 40
        else:
            restart_after = max(10, stagnation_iterations // 2) if stagnation_iterations else 50
    win_active = np.zeros((ants, big_n), dtype=np.bool_)
    active = np.empty(big_n, dtype=np.bool_)
    best_pos = np.empty(big_n, dtype=np.int64)
    history: list[float] = []
    since_improve = 0
    since_restart = 0
    it = 0
    while True:
        it += 1
        since_restart += 1
        if use_window:
            k0 = int(np.flatnonzero(best == depot)[0])
            rot = np.ascontiguousarray(np.roll(best, -k0))  # depot at position 0
            starts = rng.integers(0, big_n - window, size=ants)
            u = rng.random((ants, window))
            _construct_window(tau, eta_b, cand, alpha, rot, starts, window, u, tours, win_active)
            for a in range(ants):
                local_search(tours[a], cost, neigh, win_active[a], eps, max_segment, use_or3, lk_depth, lk_breadth)
            costs = np.array([tour_cost(tours[a], cost) for a in range(ants)])
        else:
            u = rng.random((ants, big_n))
            _construct(tau, eta_b, cost, cand, alpha, u, tours)
            costs = np.array([tour_cost(tours[a], cost) for a in range(ants)])
            chosen = np.argsort(costs, kind="stable")[:ls_ants]
            best_pos[best] = np.arange(big_n)
            for a in chosen:
                if full_ls:
                    active[:] = True
                else:
                    _differs(tours[a], best_pos, best, active)
                local_search(tours[a], cost, neigh, active, eps, max_segment, use_or3, lk_depth, lk_breadth)
                costs[a] = tour_cost(tours[a], cost)
        ib = int(np.argmin(costs))
        improved = costs[ib] < best_cost - eps
        if improved:
            best = tours[ib].copy()
            best_cost = float(costs[ib])
            tau_max = 1.0 / (rho * best_cost)
            tau_min = tau_max / (2.0 * big_n)
            since_improve = 0
        else:
            since_improve += 1
        # ACOTSP's schedule for depositing with the best-so-far tour
        u_gb = 25 if since_restart < 25 else 5 if since_restart < 75 else 3 if since_restart < 125 else 2 if since_restart < 250 else 1
        dep_tour, dep_cost = (best, best_cost) if it % u_gb == 0 else (tours[ib], float(costs[ib]))
        if use_window:
            _update_lists(tau, cand, dep_tour, 1.0 / dep_cost, rho, tau_min, tau_max)
        else:
            _update(tau, dep_tour, 1.0 / dep_cost, rho, tau_min, tau_max)
        if since_improve and since_improve % restart_after == 0:
            tau.fill(tau_max)
            since_restart = 0
        history.append(best_cost)
        if progress is not None:
            progress(it, total, best_cost)
        if stop(best_cost):
            break
    if stop.reason == "time_limit":
        log.warning(
            "aco stopped by its time limit (%.3g s) after %d iterations: the path depends on the "
            "machine's speed and load, not only on the seed (not reproducible)", time_limit_s, it)
    k0 = int(np.flatnonzero(best == depot)[0])
    order = np.roll(best, -k0)[1:]
    return AcoOutput(order.astype(np.int64), best_cost, np.asarray(history), it, stop.reason)

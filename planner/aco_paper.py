"""The paper's ant colony (Algorithm 1, eqs. 9-11), as written. ``--solver aco-paper``.

It reproduces the paper's Table I set-up (100 ants, 500 iterations, alpha = beta = 1,
rho = 0.05, Q = 1). Choices where the paper is silent, documented here:

- **Start node**: each ant starts at a viewpoint drawn uniformly at random (the paper does
  not say; the authors' MATLAB code starts every ant at viewpoint 1, which biases the path
  to begin there).
- **Initial pheromone**: "set equally" (paper); the value is the authors' MATLAB
  ``tau0 = 10 Q / (m * mean(F))`` (mean over all entries of F, diagonal included).
- **Edges are undirected** (F is symmetric, the paper's E is a set of pairs (i, j) and
  (j, i)): a deposit on (i, j) is also made on (j, i).
- **Pheromone update** (eqs. 9-10) once per iteration after all ants moved:
  ``tau = (1 - rho) tau + sum_k chi_ij^k Q / F_ij`` over the edges of each ant's open path
  (no closing edge: the problem is an open Hamiltonian path).
- **Zero-cost edges** (coincident viewpoints): F is floored at ``F_FLOOR_FRACTION`` times
  the smallest positive off-diagonal F wherever it enters ``eta = 1 / F`` and the deposit
  ``Q / F``, so both stay finite.
- **Roulette selection** draws one uniform number per step from the caller's
  ``numpy.random.Generator`` (drawn in blocks per iteration and handed to the compiled
  kernel, so results depend only on the Generator's state).
- The best-so-far path is kept (the paper's "store the best solution").
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numba
import numpy as np

#: Zero F entries are raised to this fraction of the smallest positive off-diagonal F.
F_FLOOR_FRACTION = 1e-3


@dataclass(frozen=True)
class PaperAcoOutput:
    """order : (n,) int; cost_j : float; history : (k,) float best J per iteration."""

    order: np.ndarray
    cost_j: float
    history: np.ndarray
    iterations: int
    stop_reason: str


def floored_cost(cost: np.ndarray) -> np.ndarray:
    """F with zero off-diagonal entries raised (see module docstring); diagonal kept 0."""
    n = len(cost)
    off = ~np.eye(n, dtype=bool)
    pos = cost[off & (cost > 0)]
    floor = (pos.min() if pos.size else 1.0) * F_FLOOR_FRACTION
    f = np.where(off, np.maximum(cost, floor), 0.0)
    return f


def initial_pheromone(cost: np.ndarray, q: float) -> float:
    """The authors' ``tau0 = 10 Q / (m mean(F))``."""
    n = len(cost)
    mean = float(cost.mean()) if n > 1 else 1.0
    if mean <= 0:
        mean = 1.0
    return 10.0 * q / (n * mean)


@numba.njit(cache=True)
def _construct(choice: np.ndarray, starts: np.ndarray, u: np.ndarray, paths: np.ndarray) -> None:
    """Build one open path per ant by roulette on ``choice`` = tau^a eta^b.

    choice : (n, n); starts : (ants,) int; u : (ants, n-1) uniforms in [0, 1);
    paths : (ants, n) int, output.
    """
    ants, n = paths.shape
    visited = np.zeros(n, dtype=np.bool_)
    for k in range(ants):
        visited[:] = False
        cur = starts[k]
        paths[k, 0] = cur
        visited[cur] = True
        for step in range(1, n):
            total = 0.0
            row = choice[cur]
            for j in range(n):
                if not visited[j]:
                    total += row[j]
            r = u[k, step - 1] * total
            nxt = -1
            acc = 0.0
            last = -1
            for j in range(n):
                if not visited[j]:
                    last = j
                    acc += row[j]
                    if acc > r:
                        nxt = j
                        break
            if nxt < 0:  # rounding (or all weights 0): take the last unvisited one
                nxt = last
            paths[k, step] = nxt
            visited[nxt] = True
            cur = nxt


@numba.njit(cache=True)
def _deposit_and_cost(
    tau: np.ndarray, f: np.ndarray, paths: np.ndarray, rho: float, q: float, costs: np.ndarray, closed: bool
) -> None:
    """tau = (1 - rho) tau + sum_k chi_ij Q / F_ij (both directions); J of each path.

    ``closed`` adds the edge from the last node back to the first (home variant).
    """
    ants, n = paths.shape
    tau *= 1.0 - rho
    m = n if closed else n - 1
    for k in range(ants):
        total = 0.0
        for s in range(m):
            i = paths[k, s]
            j = paths[k, (s + 1) % n]
            total += f[i, j]
            d = q / f[i, j]
            tau[i, j] += d
            tau[j, i] += d
        costs[k] = total


def choice_matrix(tau: np.ndarray, eta: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """tau^a eta^b with a fast path for the paper's a = b = 1."""
    if alpha == 1.0 and beta == 1.0:
        return tau * eta
    return np.power(tau, alpha) * np.power(eta, beta)


def update_pheromone(
    tau: np.ndarray, cost: np.ndarray, paths: np.ndarray, *, rho: float, q: float, closed: bool = False
) -> np.ndarray:
    """Eqs. (9)-(10) on a copy of ``tau``; returns the new matrix (for tests and callers).

    tau : (n, n); cost : (n, n) floored F; paths : (ants, n) int open paths.
    """
    new = np.array(tau, dtype=np.float64, copy=True)
    costs = np.empty(len(paths))
    _deposit_and_cost(new, np.asarray(cost, dtype=np.float64), np.ascontiguousarray(paths, dtype=np.int64), rho, q, costs, closed)
    return new


def solve_paper(
    cost: np.ndarray,
    *,
    rng: np.random.Generator,
    ants: int = 100,
    iterations: int = 500,
    alpha: float = 1.0,
    beta: float = 1.0,
    rho: float = 0.05,
    q: float = 1.0,
    progress: Callable[[int, int, float], None] | None = None,
    time_limit_s: float | None = None,
    depot: int | None = None,
) -> PaperAcoOutput:
    """Algorithm 1 of the paper on the cost matrix ``cost`` : (n, n) float (F, eq. 8).

    Returns the best open path found (best-so-far over all iterations) and its J computed
    with the unfloored ``cost``. ``time_limit_s`` (None: no limit) is a safety net for
    callers, not part of the paper.

    ``depot`` (home variant, not in the paper): every ant starts at node ``depot`` and its
    tour closes back to it; J and the deposits include the closing edge. The returned
    order then starts with ``depot``.
    """
    cost = np.asarray(cost, dtype=np.float64)
    n = len(cost)
    if n <= 2:
        order = np.arange(n, dtype=np.int64)
        j = float(cost[0, 1]) if n == 2 else 0.0
        return PaperAcoOutput(order, j, np.full(1, j), 0, "trivial")
    f = floored_cost(cost)
    with np.errstate(divide="ignore"):
        eta = np.where(f > 0, 1.0 / np.where(f > 0, f, 1.0), 0.0)
    tau = np.full((n, n), initial_pheromone(cost, q))
    paths = np.empty((ants, n), dtype=np.int64)
    costs = np.empty(ants)
    best_order = None
    best_j = np.inf
    history = np.empty(iterations)
    t0 = time.perf_counter()
    stop = "max_iterations"
    it = 0
    for it in range(1, iterations + 1):
        starts = rng.integers(0, n, size=ants) if depot is None else np.full(ants, depot, dtype=np.int64)
        u = rng.random((ants, n - 1))
        _construct(choice_matrix(tau, eta, alpha, beta), starts, u, paths)
        _deposit_and_cost(tau, f, paths, rho, q, costs, depot is not None)
        k = int(np.argmin(costs))
        pk = paths[k] if depot is None else np.append(paths[k], paths[k, 0])
        jk = float(cost[pk[:-1], pk[1:]].sum())  # J with the true (unfloored) F
        if jk < best_j:
            best_j, best_order = jk, paths[k].copy()
        history[it - 1] = best_j
        if progress is not None:
            progress(it, iterations, best_j)
        if time_limit_s is not None and time.perf_counter() - t0 >= time_limit_s:
            stop = "time_limit"
            break
    return PaperAcoOutput(best_order, best_j, history[:it].copy(), it, stop)

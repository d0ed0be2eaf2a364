"""Stopping rules for the iterative solvers: small callables, PyVRP style.

Each rule is called once per iteration with the best cost so far and returns ``True``
when the search should stop; ``reason`` names the rule (reported as the stop reason).
The clock is injected (``clock``, default :func:`time.perf_counter`) so tests can drive
time-limit rules without sleeping. Only :class:`MaxRuntime` reads it; every other rule
depends on the search alone, so a search stopped by them is reproducible.
"""

from __future__ import annotations

import time
from typing import Callable, Protocol

from planner.validation import check_number


class StoppingCriterion(Protocol):
    reason: str

    def __call__(self, best_cost: float) -> bool: ...


class MaxIterations:
    """Stop after ``max_iterations`` calls."""

    reason = "max_iterations"

    def __init__(self, max_iterations: int):
        check_number("max_iterations", max_iterations, lo=1, integer=True)
        self.max_iterations = int(max_iterations)
        self._done = 0

    def __call__(self, best_cost: float) -> bool:
        self._done += 1
        return self._done >= self.max_iterations


class WorkBudget(MaxIterations):
    """Stop after ``max_iterations`` calls: the solver's default work budget.

    The same count as :class:`MaxIterations`, reported as ``'work_budget'`` so that a run
    stopped by the budget derived from the instance size (deterministic) can be told from
    one stopped by a user's explicit iteration cap.
    """

    reason = "work_budget"


class MaxRuntime:
    """Stop once ``max_runtime_s`` seconds have passed since the rule was made.

    The only rule that reads a clock: a search it stops depends on the machine's speed and
    load, not only on the seed. Solvers use it only when a caller asks for a time limit.
    """

    reason = "time_limit"

    def __init__(self, max_runtime_s: float, *, clock: Callable[[], float] = time.perf_counter):
        check_number("max_runtime_s", max_runtime_s, lo=0, lo_open=True)
        self.max_runtime_s = float(max_runtime_s)
        self._clock = clock
        self._start = clock()

    def __call__(self, best_cost: float) -> bool:
        return self._clock() - self._start >= self.max_runtime_s


class NoImprovement:
    """Stop after ``max_iterations`` consecutive calls without a strictly better cost.

    Improvements smaller than ``rel_tol`` times the best cost do not count.
    """

    reason = "stagnation"

    def __init__(self, max_iterations: int, *, rel_tol: float = 1e-12):
        check_number("stagnation_iterations", max_iterations, lo=1, integer=True)
        self.max_iterations = int(max_iterations)
        self.rel_tol = float(rel_tol)
        self._best = float("inf")
        self._since = 0

    def __call__(self, best_cost: float) -> bool:
        if best_cost < self._best - self.rel_tol * abs(self._best if self._best != float("inf") else 0.0):
            self._best = best_cost
            self._since = 0
        else:
            self._since += 1
        return self._since >= self.max_iterations


class FirstOf:
    """Stop when any of ``criteria`` says so; ``reason`` is the first one that fired.

    Every rule is called each time (so counters and clocks stay in step).
    """

    def __init__(self, *criteria: StoppingCriterion):
        self.criteria = criteria
        self.reason = ""

    def __call__(self, best_cost: float) -> bool:
        fired = [c for c in self.criteria if c(best_cost)]
        if fired:
            self.reason = fired[0].reason
            return True
        return False

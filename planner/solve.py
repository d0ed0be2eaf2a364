"""Choosing and running a path solver. STUB: owned by the path-optimisation work."""

from __future__ import annotations

from dataclasses import dataclass

from planner.validation import check_choice, check_number

SOLVERS = ("aco", "aco-paper", "baf")


@dataclass(frozen=True)
class SolverParams:
    """Which solver, its parameters, and the path ends (paper section IV, Table I setup)."""

    name: str = "aco"
    w1: float = 1.0
    w2: float = 2.0
    seed: int = 0
    runs: int = 1
    endpoints: str = "free"

    def __post_init__(self) -> None:
        check_choice("name", self.name, SOLVERS)
        check_number("w1", self.w1, lo=0, lo_open=True)
        check_number("w2", self.w2, lo=0, lo_open=True)
        check_number("seed", self.seed, lo=0, integer=True)
        check_number("runs", self.runs, lo=1, hi=1000, integer=True)
        check_choice("endpoints", self.endpoints, ("free", "home"))

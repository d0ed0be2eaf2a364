"""The paper's Algorithm 1, piece by piece (eqs. 9-11) and as a whole."""

from __future__ import annotations

import numpy as np
import pytest

from planner.aco_paper import (
    F_FLOOR_FRACTION,
    _construct,
    choice_matrix,
    floored_cost,
    initial_pheromone,
    solve_paper,
    update_pheromone,
)
from planner.cost import cost_matrix


def test_pheromone_update_by_hand():
    # 3 viewpoints on a line, F = |dx|: F01 = 1, F12 = 2, F02 = 3
    f = np.array([[0.0, 1.0, 3.0], [1.0, 0.0, 2.0], [3.0, 2.0, 0.0]])
    tau = np.full((3, 3), 0.5)
    paths = np.array([[0, 1, 2], [1, 0, 2]])
    new = update_pheromone(tau, f, paths, rho=0.1, q=2.0)
    # tau = 0.9 * 0.5 + deposits Q/F on each (undirected) edge of each open path
    exp = np.full((3, 3), 0.45)
    exp[0, 1] = exp[1, 0] = 0.45 + 2 * (2.0 / 1.0)  # edge 0-1 used by both ants
    exp[1, 2] = exp[2, 1] = 0.45 + 2.0 / 2.0  # ant 1 only
    exp[0, 2] = exp[2, 0] = 0.45 + 2.0 / 3.0  # ant 2 only
    assert np.allclose(new, exp)
    assert np.allclose(tau, 0.5), "the input is not modified"


def test_initial_pheromone_is_equal_authors_value():
    f = np.array([[0.0, 1.0], [1.0, 0.0]])
    assert initial_pheromone(f, 1.0) == pytest.approx(10.0 / (2 * 0.5))


def test_roulette_follows_probabilities():
    # from node 0, weights tau*eta: node 1 -> 3, node 2 -> 1 (p = 0.75 / 0.25)
    choice = np.array([[0.0, 3.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
    paths = np.empty((2, 3), dtype=np.int64)
    u = np.array([[0.74, 0.5], [0.76, 0.5]])
    _construct(choice, np.array([0, 0]), u, paths)
    assert list(paths[0]) == [0, 1, 2]
    assert list(paths[1]) == [0, 2, 1]


def test_choice_matrix_exponents():
    tau = np.array([[0.0, 2.0], [2.0, 0.0]])
    eta = np.array([[0.0, 3.0], [3.0, 0.0]])
    assert choice_matrix(tau, eta, 2.0, 1.0)[0, 1] == pytest.approx(12.0)
    assert choice_matrix(tau, eta, 1.0, 1.0)[0, 1] == pytest.approx(6.0)


def test_zero_cost_edges_are_guarded():
    pts = np.array([[0.0, 0, 0], [0.0, 0, 0], [10.0, 0, 0], [20.0, 0, 0]])
    f = cost_matrix(pts)
    ff = floored_cost(f)
    assert ff[0, 1] == pytest.approx(10.0 * F_FLOOR_FRACTION)
    out = solve_paper(f, rng=np.random.default_rng(0), ants=5, iterations=5)
    assert np.isfinite(out.cost_j)
    assert out.cost_j == pytest.approx(20.0)


def test_visits_each_once_and_best_so_far_history():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 100, (30, 3))
    out = solve_paper(cost_matrix(pts), rng=np.random.default_rng(0), ants=10, iterations=20)
    assert sorted(out.order) == list(range(30))
    assert len(out.history) == 20 and np.all(np.diff(out.history) <= 0)
    assert out.cost_j == pytest.approx(out.history[-1])


def test_same_seed_same_path():
    pts = np.random.default_rng(2).uniform(0, 100, (25, 3))
    f = cost_matrix(pts)
    a = solve_paper(f, rng=np.random.default_rng(7), ants=8, iterations=10)
    b = solve_paper(f, rng=np.random.default_rng(7), ants=8, iterations=10)
    assert np.array_equal(a.order, b.order)

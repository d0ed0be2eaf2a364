"""Cost of eqs. (7)-(8) and the authors' MATLAB cost, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from planner.cost import (
    cost_matrix,
    matlab_cost_matrix,
    matlab_path_cost,
    pair_cost,
    path_cost,
    path_cost_from_matrix,
    path_length_m,
)
from planner.errors import PlannerError

PTS = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 10.0], [63.0, 84.0, 10.0]])


def test_pair_cost_by_hand():
    # |dxy| = 5, |dz| = 10 -> 1*5 + 2*10 = 25
    assert pair_cost(PTS[0], PTS[2]) == pytest.approx(25.0)
    assert pair_cost(PTS[0], PTS[2], w1=2.0, w2=0.5) == pytest.approx(15.0)


def test_cost_matrix_symmetric_zero_diagonal_matches_pairs():
    f = cost_matrix(PTS, w1=1.0, w2=2.0)
    assert f.shape == (4, 4)
    assert np.allclose(f, f.T)
    assert np.allclose(np.diag(f), 0.0)
    for i in range(4):
        for j in range(4):
            assert f[i, j] == pytest.approx(float(pair_cost(PTS[i], PTS[j])))


def test_path_cost_open_and_home():
    order = np.array([0, 1, 2, 3])
    # edges: 5 (xy), 20 (z 10 -> 2*10), 100 (xy 60, 80)
    assert path_cost(PTS, order) == pytest.approx(5 + 20 + 100)
    f = cost_matrix(PTS)
    assert path_cost_from_matrix(f, order) == pytest.approx(125.0)
    home = np.array([0.0, 0.0, 0.0])
    # + home->0 (0) + 3->home (105 xy + 20 z)
    assert path_cost(PTS, order, home_m=home) == pytest.approx(125 + 0 + 105 + 20)


def test_path_length_is_euclidean_3d():
    order = np.array([0, 2, 1, 3])
    expected = np.sqrt(125) + 10 + np.sqrt(60**2 + 80**2 + 10**2)
    assert path_length_m(PTS, order) == pytest.approx(expected)


def test_matlab_cost_by_hand():
    # 0 -> 1: |d| = 5, |dxy| = 5 < 50, dz = 0: 1.2*5 + 5 + 0 = 11, same z -> not doubled
    # 1 -> 2: |d| = 10, dxy = 0, dz = 10: 1.2*10 + 0 + 20 = 32, z differs -> doubled: 64
    # 2 -> 3: |d| = 100, dxy = 100 >= 50 -> 4*100, dz = 0: 120 + 400 = 520
    m = matlab_cost_matrix(PTS)
    assert m[0, 1] == pytest.approx(11.0)
    assert m[1, 2] == pytest.approx(32.0)
    assert m[2, 3] == pytest.approx(520.0)
    assert matlab_path_cost(PTS, np.array([0, 1, 2, 3])) == pytest.approx(11 + 64 + 520)


@pytest.mark.parametrize(
    "points, order",
    [
        (np.zeros((3, 2)), np.array([0, 1, 2])),
        (np.array([[0, 0, np.nan], [1, 1, 1]]), np.array([0, 1])),
        (PTS, np.array([0, 1, 1, 3])),
        (PTS, np.array([0, 1, 2])),
    ],
    ids=["not-3d", "nan", "repeat", "short"],
)
def test_bad_inputs(points, order):
    with pytest.raises(PlannerError):
        path_cost(points, order)

"""The improved ant colony: exact optimum on small instances, local search, stopping."""

from __future__ import annotations

import logging
import subprocess
import sys
import time

import numpy as np
import pytest

from planner.aco import depot_cost_matrix, solve_mmas, work_budget_iterations
from planner.cost import cost_matrix, pair_cost, path_cost
from planner.local_search import local_search, neighbour_lists, tour_cost
from planner.solve import SolverParams, solve
from planner.stopping import FirstOf, MaxIterations, MaxRuntime, NoImprovement, WorkBudget



def held_karp(cost: np.ndarray, *, depot_cost: np.ndarray | None = None) -> float:
    """Least J over all visiting orders.

    cost : (n, n) float, F between viewpoints.
    depot_cost : (n,) float or None. None: open path with free ends. Given: the closed
    route home -> path -> home, ``depot_cost[j]`` being F between home and viewpoint j.
    """
    n = len(cost)
    full = 1 << n
    dp = np.full((full, n), np.inf)
    for j in range(n):
        dp[1 << j, j] = 0.0 if depot_cost is None else depot_cost[j]
    for mask in range(1, full):
        row = dp[mask]
        for j in range(n):
            if not (mask >> j) & 1 or not np.isfinite(row[j]):
                continue
            for k in range(n):
                if (mask >> k) & 1:
                    continue
                m2 = mask | (1 << k)
                v = row[j] + cost[j, k]
                if v < dp[m2, k]:
                    dp[m2, k] = v
    last = dp[full - 1]
    if depot_cost is not None:
        last = last + depot_cost
    return float(last.min())


def instance(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform([0, 0, 0], [100, 80, 60], (n, 3))


# iteration caps, no clock: the same result under any load
FAST = dict(ants=5, iterations=200, stagnation_iterations=20)


@pytest.mark.parametrize("seed, n", [(0, 6), (1, 8), (2, 9), (3, 10), (4, 10)])
def test_free_ends_exact_optimum(seed, n):
    pts = instance(seed, n)
    best = held_karp(cost_matrix(pts))
    out = solve_mmas(pts, rng=np.random.default_rng(seed), **FAST)
    assert sorted(out.order) == list(range(n))
    assert path_cost(pts, out.order) == pytest.approx(best, rel=1e-9)


@pytest.mark.parametrize("seed, n", [(5, 6), (6, 9), (7, 10)])
def test_home_depot_exact_optimum(seed, n):
    pts = instance(seed, n)
    home = np.array([-30.0, -30.0, 0.0])
    best = held_karp(cost_matrix(pts), depot_cost=pair_cost(pts, home))
    out = solve_mmas(pts, rng=np.random.default_rng(seed), home_m=home, **FAST)
    assert path_cost(pts, out.order, home_m=home) == pytest.approx(best, rel=1e-9)
    assert out.cost == pytest.approx(best, rel=1e-9)


def test_same_seed_same_order_and_different_seeds_run():
    pts = instance(11, 120)
    kw = dict(ants=5, iterations=40, stagnation_iterations=0)
    a = solve_mmas(pts, rng=np.random.default_rng(3), **kw)
    b = solve_mmas(pts, rng=np.random.default_rng(3), **kw)
    c = solve_mmas(pts, rng=np.random.default_rng(4), **kw)
    assert np.array_equal(a.order, b.order) and a.cost == b.cost
    assert sorted(c.order) == list(range(120))


def test_stagnation_stops_early():
    pts = instance(12, 8)
    out = solve_mmas(pts, rng=np.random.default_rng(0), ants=3, iterations=10_000, stagnation_iterations=7)
    assert out.stop_reason == "stagnation"
    # the first iteration sets the best (over "no tour yet"); then 7 without improvement
    assert out.iterations == 8
    assert len(out.history) == out.iterations


def test_time_limit_respected():
    pts = instance(13, 400)
    solve_mmas(instance(1, 50), rng=np.random.default_rng(0), iterations=2)  # compile outside the clock
    t0 = time.perf_counter()
    out = solve_mmas(pts, rng=np.random.default_rng(0), iterations=1_000_000, time_limit_s=0.3,
                     stagnation_iterations=0)
    wall = time.perf_counter() - t0
    assert out.stop_reason == "time_limit"
    assert wall < 0.3 + 1.5  # set-up (matrices, first local search) + one iteration


def test_progress_called_each_iteration():
    calls = []
    out = solve_mmas(instance(14, 30), rng=np.random.default_rng(0), ants=3, iterations=12,
                     stagnation_iterations=0, progress=lambda i, t, c: calls.append((i, t, c)))
    assert [c[0] for c in calls] == list(range(1, 13)) and all(c[1] == 12 for c in calls)
    assert calls[-1][2] == pytest.approx(out.cost)
    assert np.all(np.diff([c[2] for c in calls]) <= 0)


@pytest.mark.parametrize("home", [None, np.array([0.0, 0.0, 0.0])])
def test_local_search_keeps_permutation_and_never_worsens(home):
    pts = instance(15, 200)
    cost = depot_cost_matrix(pts, home, w1=1.0, w2=2.0)
    neigh = neighbour_lists(cost, 10)
    rng = np.random.default_rng(0)
    for lk in (0, 20):
        tour = rng.permutation(len(cost))
        before = tour_cost(tour, cost)
        moves = local_search(tour, cost, neigh, np.ones(len(cost), dtype=bool), 1e-9, 3, True, lk, 5)
        assert moves > 0
        assert sorted(tour) == list(range(len(cost)))
        assert tour_cost(tour, cost) < before
        # a second pass from the result may find a little more (don't-look bits are a
        # heuristic), but never makes it worse
        again = tour.copy()
        local_search(again, cost, neigh, np.ones(len(cost), dtype=bool), 1e-9, 3, True, lk, 5)
        assert sorted(again) == list(range(len(cost)))
        assert tour_cost(again, cost) <= tour_cost(tour, cost) + 1e-9


def test_neighbour_lists_sorted_without_self():
    cost = cost_matrix(instance(16, 40))
    nb = neighbour_lists(cost, 6)
    assert nb.shape == (40, 6)
    for i in range(40):
        assert i not in nb[i]
        assert np.all(np.diff(cost[i, nb[i]]) >= 0)
        assert cost[i, nb[i, -1]] <= np.sort(cost[i])[7] + 1e-12


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_stopping_rules():
    clock = FakeClock()
    rt = MaxRuntime(2.0, clock=clock)
    assert not rt(1.0)
    clock.t = 2.0
    assert rt(1.0)
    ni = NoImprovement(2)
    assert [ni(5.0), ni(4.0), ni(4.0), ni(4.0)] == [False, False, False, True]
    mi = MaxIterations(3)
    assert [mi(0), mi(0), mi(0)] == [False, False, True]
    both = FirstOf(MaxIterations(10), NoImprovement(1))
    assert not both(3.0) and both(3.0) and both.reason == "stagnation"
    wb = FirstOf(NoImprovement(5), WorkBudget(2), MaxIterations(2))
    assert not wb(1.0) and wb(1.0) and wb.reason == "work_budget"


def test_window_construction_on_large_sets_is_valid_and_seeded():
    pts = instance(17, 760)
    kw = dict(ants=3, iterations=25, stagnation_iterations=0, window_threshold=700)
    a = solve_mmas(pts, rng=np.random.default_rng(1), **kw)
    b = solve_mmas(pts, rng=np.random.default_rng(1), **kw)
    assert sorted(a.order) == list(range(760))
    assert np.array_equal(a.order, b.order)
    assert a.cost == pytest.approx(path_cost(pts, a.order))
    assert np.all(np.diff(a.history) <= 0)


def test_window_construction_with_home():
    pts = instance(18, 720)
    home = np.array([-50.0, -50.0, 0.0])
    out = solve_mmas(pts, rng=np.random.default_rng(0), home_m=home, ants=3, iterations=20,
                     stagnation_iterations=0, window_threshold=700)
    assert sorted(out.order) == list(range(720))
    assert out.cost == pytest.approx(path_cost(pts, out.order, home_m=home))


def test_work_budget_depends_only_on_n_and_params():
    kw = dict(ants=5, window=50, window_threshold=700)
    small, mid, big = (work_budget_iterations(n, **kw) for n in (100, 600, 2000))
    assert small > mid  # whole-path iterations cost ~ n each: fewer for more viewpoints
    assert big > work_budget_iterations(1000, **kw)  # window iterations cost ~ window: more for more
    assert work_budget_iterations(600, **kw, effort=2.0) >= 2 * mid - 1
    assert work_budget_iterations(100, **kw, effort=1e-6) == 50
    # hand-computed: whole paths, ceil(1.8e6 / (5 ants * (n + 1) nodes)); windows (n + 1 > 700),
    # ceil(280 * (n + 1) / (5 ants * 50 nodes))
    assert work_budget_iterations(485, **kw) == 741  # 740.74
    assert work_budget_iterations(600, **kw) == 600  # 599.0017
    assert work_budget_iterations(699, **kw) == 515  # 514.29, n + 1 = 700: still whole paths
    assert work_budget_iterations(1000, **kw) == 1122  # 1121.12, windows
    assert work_budget_iterations(2000, **kw) == 2242  # 2241.12


def test_work_budget_stops_the_search_and_sets_the_progress_total():
    pts = instance(20, 100)
    calls = []
    out = solve_mmas(pts, rng=np.random.default_rng(0), effort=1e-6, stagnation_iterations=0,
                     progress=lambda i, t, c: calls.append(t))
    assert out.stop_reason == "work_budget" and out.iterations == 50
    assert set(calls) == {50}
    capped = solve_mmas(pts, rng=np.random.default_rng(0), effort=1e-6, iterations=30, stagnation_iterations=0)
    assert capped.stop_reason == "max_iterations" and capped.iterations == 30


def _hog() -> subprocess.Popen:
    """A CPU-bound process competing with the solver for the cores."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def test_default_stop_has_no_clock_same_seed_same_path_under_load():
    """The default aco (no time limit) gives the same path with and without a CPU hog."""
    pts = instance(21, 380)
    params = SolverParams()
    assert params.time_limit_s is None
    quiet = solve(pts, params, rng=np.random.default_rng(7))
    hogs = [_hog(), _hog()]
    try:
        loaded = solve(pts, params, rng=np.random.default_rng(7))
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    for r in (quiet, loaded):
        assert r.stop_reason in ("stagnation", "work_budget")
    assert np.array_equal(quiet.order, loaded.order)
    np.testing.assert_array_equal(quiet.history, loaded.history)
    assert quiet.iterations == loaded.iterations


@pytest.mark.parametrize("name", ["aco", "aco-paper"])
def test_time_limit_is_opt_in_reported_and_warned(name, caplog):
    pts = instance(22, 300)
    params = SolverParams(name=name, time_limit_s=1e-3, stagnation_iterations=0, ants=20, iterations=10_000)
    with caplog.at_level(logging.WARNING, logger="planner"):
        res = solve(pts, params, rng=np.random.default_rng(0))
    assert res.stop_reason == "time_limit"
    assert any("not reproducible" in rec.getMessage() for rec in caplog.records)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="planner"):
        res = solve(instance(22, 30), SolverParams(name=name, iterations=20), rng=np.random.default_rng(0))
    assert res.stop_reason != "time_limit" and not caplog.records


@pytest.mark.parametrize("home", [None, np.array([50.0, -20.0, 0.0])])
def test_cost_matrix_given_is_the_one_minimised(home):
    pts = instance(23, 9)
    f = cost_matrix(pts)
    rng = np.random.default_rng(1)
    factor = rng.uniform(1.0, 4.0, f.shape)
    routed = f * np.sqrt(factor * factor.T)  # symmetric, not a metric of the points
    dc = None if home is None else pair_cost(pts, home[None, :])
    out = solve_mmas(pts, rng=np.random.default_rng(0), home_m=home, cost_m=routed, **FAST)
    assert out.cost == pytest.approx(held_karp(routed, depot_cost=dc), rel=1e-9)
    # and not the optimum of the straight F (the two differ on this instance)
    assert held_karp(f, depot_cost=dc) < held_karp(routed, depot_cost=dc) - 1e-6

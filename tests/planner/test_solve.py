"""solve(): the contract the pipeline calls, for every solver and both path ends."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from planner.cost import cost_matrix, pair_cost, path_cost, path_length_m
from planner.errors import ParamError, PlannerError
from planner.solve import SolveResult, SolverParams, solve



def brute_force(pts: np.ndarray, home: np.ndarray | None) -> float:
    """Least J over every visiting order (n <= 8)."""
    best = np.inf
    for perm in itertools.permutations(range(len(pts))):
        best = min(best, path_cost(pts, np.array(perm), home_m=home))
    return best

SMALL = dict(ants=10, iterations=30, aco_ants=5, aco_iterations=100, stagnation_iterations=15)


def layered(n_layers=4, per=10, r=30.0, dz=15.0):
    a = np.linspace(0, 2 * np.pi, per, endpoint=False)
    pts = [np.column_stack([r * np.cos(a + l), r * np.sin(a + l), np.full(per, l * dz)]) for l in range(n_layers)]
    return np.vstack(pts), np.repeat(np.arange(n_layers), per)


@pytest.mark.parametrize("name", ["aco", "aco-paper", "baf"])
@pytest.mark.parametrize("endpoints", ["free", "home"])
def test_every_solver_visits_every_viewpoint_once(name, endpoints):
    pts, layers = layered()
    home = np.array([60.0, 0.0, 0.0])
    params = SolverParams(name=name, endpoints=endpoints, **SMALL)
    calls = []
    res = solve(pts, params, rng=np.random.default_rng(0), layers=layers, home_m=home,
                progress=lambda i, t, c: calls.append(i))
    assert isinstance(res, SolveResult)
    assert res.solver == name and res.endpoints == endpoints
    assert sorted(res.order) == list(range(len(pts)))
    assert res.cost_j == pytest.approx(path_cost(pts, res.order))
    assert res.length_m == pytest.approx(path_length_m(pts, res.order, home_m=home if endpoints == "home" else None))
    if endpoints == "home":
        assert res.cost_with_home_j == pytest.approx(path_cost(pts, res.order, home_m=home))
        assert res.history[-1] == pytest.approx(res.cost_with_home_j)
    else:
        assert res.cost_with_home_j is None
        assert res.history[-1] == pytest.approx(res.cost_j)
    assert calls and calls[-1] == res.iterations


def test_aco_beats_or_equals_baf_and_paper_on_rings():
    pts, layers = layered(6, 16)
    res = {n: solve(pts, SolverParams(name=n, **SMALL), rng=np.random.default_rng(1), layers=layers)
           for n in ("aco", "aco-paper", "baf")}
    assert res["aco"].cost_j <= res["baf"].cost_j + 1e-9
    assert res["aco"].cost_j <= res["aco-paper"].cost_j + 1e-9


@pytest.mark.parametrize("endpoints", ["free", "home"])
def test_default_aco_exact_on_small(endpoints):
    pts = np.random.default_rng(8).uniform(0, 100, (7, 3))
    home = np.array([0.0, 0.0, 0.0])
    best = brute_force(pts, home if endpoints == "home" else None)
    res = solve(pts, SolverParams(endpoints=endpoints), rng=np.random.default_rng(0), home_m=home)
    got = res.cost_with_home_j if endpoints == "home" else res.cost_j
    assert got == pytest.approx(best, rel=1e-9)


@pytest.mark.parametrize("name", ["aco", "aco-paper"])
def test_same_seed_same_order(name):
    pts = np.random.default_rng(9).uniform(0, 100, (40, 3))
    p = SolverParams(name=name, **{**SMALL, "stagnation_iterations": 0, "aco_iterations": 20})
    a = solve(pts, p, rng=np.random.default_rng(5))
    b = solve(pts, p, rng=np.random.default_rng(5))
    assert np.array_equal(a.order, b.order)


def test_single_and_two_viewpoints():
    for n in (1, 2):
        pts = np.arange(3 * n, dtype=float).reshape(n, 3)
        for name in ("aco", "aco-paper", "baf"):
            res = solve(pts, SolverParams(name=name), rng=np.random.default_rng(0))
            assert sorted(res.order) == list(range(n))


def test_coincident_viewpoints():
    pts = np.array([[0.0, 0, 0]] * 4 + [[10.0, 0, 0]] * 3)
    for name in ("aco", "aco-paper", "baf"):
        res = solve(pts, SolverParams(name=name, **SMALL), rng=np.random.default_rng(0))
        assert res.cost_j == pytest.approx(10.0)


@pytest.mark.parametrize(
    "field, value",
    [
        ("name", "tabu"),
        ("w1", 0),
        ("w2", -1.0),
        ("endpoints", "loop"),
        ("seed", -1),
        ("seed", 1.5),
        ("runs", 0),
        ("ants", 0),
        ("iterations", 0),
        ("alpha", -0.1),
        ("beta", float("nan")),
        ("rho", 0.0),
        ("rho", 1.5),
        ("q", 0.0),
        ("aco_ants", 0),
        ("aco_iterations", 0),
        ("aco_rho", 1.0),
        ("aco_candidates", 1),
        ("aco_ls_ants", 11),
        ("aco_window", -1),
        ("aco_effort", 0.0),
        ("aco_effort", float("inf")),
        ("time_limit_s", -2.0),
        ("time_limit_s", 0.0),
        ("stagnation_iterations", -1),
        ("ants", True),
    ],
)
def test_invalid_params(field, value):
    with pytest.raises(ParamError) as e:
        SolverParams(**{field: value})
    assert e.value.field == field


def test_params_replace_keeps_validation():
    p = SolverParams()
    assert dataclasses.replace(p, name="baf").name == "baf"
    with pytest.raises(ParamError):
        dataclasses.replace(p, rho=2.0)


@pytest.mark.parametrize(
    "points, kw",
    [
        (np.zeros((0, 3)), {}),
        (np.zeros((3, 2)), {}),
        (np.array([[0.0, 0, np.nan], [1, 1, 1]]), {}),
        (np.zeros((3, 3)), {"layers": np.zeros(2)}),
    ],
    ids=["empty", "2d", "nan", "layers-shape"],
)
def test_bad_inputs(points, kw):
    with pytest.raises(PlannerError):
        solve(points, SolverParams(), rng=np.random.default_rng(0), **kw)


def test_home_needs_a_launch_point():
    with pytest.raises(PlannerError):
        solve(np.zeros((3, 3)), SolverParams(endpoints="home"), rng=np.random.default_rng(0))


def _routed(pts: np.ndarray, seed: int = 3) -> np.ndarray:
    """A symmetric stand-in for routed costs: F with some legs made up to 4x dearer."""
    f = cost_matrix(pts)
    g = np.random.default_rng(seed).uniform(1.0, 4.0, f.shape)
    return f * np.sqrt(g * g.T)


def brute_force_matrix(cost: np.ndarray, pts: np.ndarray, home: np.ndarray | None) -> float:
    best = np.inf
    for perm in itertools.permutations(range(len(pts))):
        o = np.array(perm)
        j = cost[o[:-1], o[1:]].sum()
        if home is not None:  # home -> first ... last -> home, straight
            j += float(pair_cost(pts[o[[0, -1]]], home[None, :]).sum())
        best = min(best, j)
    return best


@pytest.mark.parametrize("endpoints", ["free", "home"])
def test_cost_m_is_the_objective_and_cost_j_stays_the_papers(endpoints):
    pts = np.random.default_rng(11).uniform(0, 100, (7, 3))
    home = np.array([0.0, 0.0, 0.0])
    h = home if endpoints == "home" else None
    cm = _routed(pts)
    res = solve(pts, SolverParams(endpoints=endpoints), rng=np.random.default_rng(0), home_m=home, cost_m=cm)
    assert res.objective == ("J_routed_with_home" if h is not None else "J_routed")
    assert res.objective_j == pytest.approx(brute_force_matrix(cm, pts, h), rel=1e-9)
    assert res.history[-1] == pytest.approx(res.objective_j)
    assert res.cost_j == pytest.approx(path_cost(pts, res.order))  # the paper's J, straight legs
    assert res.cost_routed_j == pytest.approx(float(cm[res.order[:-1], res.order[1:]].sum()))
    assert (res.cost_with_home_j is None) == (h is None)
    # without cost_m the objective is the paper's J and nothing routed is reported
    plain = solve(pts, SolverParams(endpoints=endpoints), rng=np.random.default_rng(0), home_m=home)
    assert plain.cost_routed_j is None and plain.objective == ("J_with_home" if h is not None else "J")
    assert plain.cost_j <= res.cost_j + 1e-9


def test_aco_paper_searches_on_cost_m():
    pts, layers = layered(2, 6)
    free = solve(pts, SolverParams(name="aco-paper", **SMALL), rng=np.random.default_rng(0))
    a, b = int(free.order[0]), int(free.order[1])
    cm = cost_matrix(pts)
    cm[a, b] = cm[b, a] = 100.0 * cm.max()  # that leg is now blocked and its detour dear
    res = solve(pts, SolverParams(name="aco-paper", **SMALL), rng=np.random.default_rng(0), cost_m=cm)
    legs = {frozenset(e) for e in zip(res.order[:-1].tolist(), res.order[1:].tolist())}
    assert frozenset((a, b)) not in legs
    assert res.objective == "J_routed" and res.history[-1] == pytest.approx(res.cost_routed_j)


def test_baf_ignores_cost_m_but_is_scored_on_it():
    pts, layers = layered()
    cm = _routed(pts)
    a = solve(pts, SolverParams(name="baf"), rng=np.random.default_rng(0), layers=layers)
    b = solve(pts, SolverParams(name="baf"), rng=np.random.default_rng(0), layers=layers, cost_m=cm)
    assert np.array_equal(a.order, b.order) and a.cost_j == b.cost_j
    assert b.cost_routed_j == pytest.approx(float(cm[b.order[:-1], b.order[1:]].sum()))


def _asym(n):
    m = np.ones((n, n))
    m[0, 1] = 5.0
    return m


@pytest.mark.parametrize(
    "cost_m",
    [np.ones((3, 3)), _asym(4), -np.ones((4, 4)), np.full((4, 4), np.nan)],
    ids=["shape", "asymmetric", "negative", "nan"],
)
def test_bad_cost_m(cost_m):
    with pytest.raises(PlannerError, match="cost_m"):
        solve(np.random.default_rng(0).uniform(0, 9, (4, 3)), SolverParams(), rng=np.random.default_rng(0),
              cost_m=cost_m)

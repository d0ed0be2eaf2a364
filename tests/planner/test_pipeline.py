"""The whole planning pipeline on procedural models and the real Turtle Tower."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from planner.coverage import CoverageParams
from planner.model_io import ModelSpec, load_model
from planner.pipeline import PlanResult, PlanSettings, best_run_index, plan, summarize_runs
from planner.routing import RoutingParams
from planner.solve import SolveResult, SolverParams
from planner.viewpoints import ViewpointParams

from _launch import west_home

FAST_ACO = SolverParams(name="aco", aco_iterations=100, runs=2)


def _plan(mesh, solver=FAST_ACO, *, seed=0, solvers=None, samples=5000, **kw):
    settings = PlanSettings(viewpoints=ViewpointParams(**kw), coverage=CoverageParams(samples=samples), solver=solver)
    return plan(mesh, settings, home_m=west_home(mesh), rng=np.random.default_rng(seed), solvers=solvers)


@pytest.fixture(scope="module")
def small():
    return load_model(ModelSpec(procedural="small_tower"))


def test_small_tower_plan(small):
    r = _plan(small, solvers=["aco", "baf"])
    assert isinstance(r, PlanResult)
    n = len(r.viewpoints)
    assert n >= 8
    for name, runs in r.results.items():  # every solver visits every viewpoint once
        for run in runs:
            assert sorted(run.order.tolist()) == list(range(n)), name
    np.testing.assert_allclose(r.leader_points_m, r.viewpoints.positions_m[r.order])
    np.testing.assert_allclose(r.leader_look, r.viewpoints.look[r.order])
    assert r.solver_runs["aco"]["runs"] == 2 and r.solver_runs["baf"]["runs"] == 1
    assert r.solver_runs["aco"]["J_mean"] <= r.solver_runs["baf"]["J_mean"] + 1e-9
    c = r.coverage
    assert 0.5 < c["overall"] <= 1.0
    # the roof viewpoints of mode full see roofs that the paper's slices miss
    assert c["by_mode"]["full"]["upward"] > c["by_mode"]["paper"]["upward"]
    assert set(r.timings_s) >= {"viewpoints", "coverage", "solve_aco", "solve_baf"}


def test_same_seed_same_plan(small):
    a = _plan(small, seed=3)
    b = _plan(small, seed=3)
    np.testing.assert_array_equal(a.order, b.order)
    np.testing.assert_array_equal(a.viewpoints.positions_m, b.viewpoints.positions_m)
    assert a.coverage == b.coverage


def test_turtle_tower_plan(shared_dir):
    spec = ModelSpec(path=str(shared_dir / "models" / "turtle_tower_raw.stl"), up_axis="y", scale=3.0,
                     rotate_z_deg=180.0)
    mesh = load_model(spec)
    np.testing.assert_allclose(mesh.extents, [150, 210, 231], atol=0.05)
    r = _plan(mesh, dataclasses.replace(FAST_ACO, runs=1), solvers=["aco", "baf"])
    assert len(r.viewpoints) > 50
    assert sorted(r.order.tolist()) == list(range(len(r.viewpoints)))
    assert r.coverage["overall"] > 0.1
    assert 0 < r.coverage["reachable"] < 1
    # every viewpoint looks at the tower from d, with nothing closer than 0.9 d (a
    # tilted-face viewpoint, the formation tilted to its face: 0.5 d, planner.roofs)
    ray = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
    vp = r.viewpoints
    loc, idx, _ = ray.intersects_location(vp.positions_m, vp.look, multiple_hits=False)
    assert len(idx) == len(vp)
    hit = np.linalg.norm(loc - vp.positions_m[idx], axis=1)
    assert np.median(np.abs(hit - 20.0)) < 0.5 and hit.min() > 0.9 * 20.0 - 1.0
    closest, _, _ = trimesh.proximity.closest_point(mesh, vp.positions_m)
    gap = np.linalg.norm(closest - vp.positions_m, axis=1)
    tilted = vp.roof & (vp.look[:, 2] > -0.999)
    assert tilted.any() and gap[tilted].min() > 0.5 * 20.0 - 1.0
    assert gap[~tilted].min() > 0.9 * 20.0 - 1.0
    assert r.coverage["by_mode"]["paper"]["viewpoints"] < len(r.viewpoints)
    # the tower's pockets: every relaxed or unroutable leg is listed with its least distance
    routing = r.routing
    tight = {t["leg"]: t for t in routing["tight_legs"]}
    assert len(tight) == routing["relaxed"] + routing["blocked_after"] > 0
    for b in routing["blocked_legs"]:
        if b["relaxed"] or b["unroutable"]:
            t = tight[b["leg"]]
            assert t["min_distance_m"] == pytest.approx(b["flown_min_m"])
            assert t["min_distance_m"] < t["clearance_m"] + routing["tol_m"]
    assert r.solver_runs["baf"]["J_flown_mean"] > r.solver_runs["aco"]["J_flown_mean"]


def test_point_cloud_without_normals_plans(tmp_path, small):
    pts, _ = trimesh.sample.sample_surface(small, 40000, seed=0)
    pts = pts[pts[:, 2] > 0.01]  # a scan sees no floor
    pts += np.random.default_rng(0).normal(0.0, 0.03, pts.shape)
    path = tmp_path / "scan.ply"
    trimesh.PointCloud(pts).export(path)
    cloud = load_model(ModelSpec(path=str(path)))
    r = _plan(cloud, dataclasses.replace(FAST_ACO, name="baf", runs=1))
    mesh_plan = _plan(small, dataclasses.replace(FAST_ACO, name="baf", runs=1))
    assert abs(len(r.viewpoints) - len(mesh_plan.viewpoints)) <= 0.3 * len(mesh_plan.viewpoints)
    assert r.coverage["vertical"] > 0.8


def test_detour_mode_solves_on_routed_costs_and_straight_mode_on_the_papers(small):
    settings = PlanSettings(coverage=CoverageParams(enabled=False), solver=FAST_ACO)
    routed = plan(small, settings, home_m=west_home(small), rng=np.random.default_rng(0), solvers=["aco", "baf"],
                  compare_modes=False)
    straight = plan(small, dataclasses.replace(settings, routing=RoutingParams(mode="straight")),
                    home_m=west_home(small), rng=np.random.default_rng(0), solvers=["aco", "baf"], compare_modes=False)
    s = routed.solver_runs["aco"]
    assert s["objective"] == "J_routed" and routed.routing["solver_cost"] == "routed"
    assert straight.solver_runs["aco"]["objective"] == "J" and straight.routing["solver_cost"] == "straight"
    # the paper's J is still reported for every run, beside the objective minimised
    assert s["J_mean"] == pytest.approx(np.mean([r["J"] for r in s["per_run"]]))
    assert s["objective_mean"] == pytest.approx(np.mean([r["J_routed"] for r in s["per_run"]]))
    assert all(r["J_routed"] >= r["J"] - 1e-6 for r in s["per_run"])  # detours never cost less
    # the path is the run with the least J as flown; the objective (the search's estimate) is kept
    assert routed.results["aco"][s["best_run_objective"]].cost_routed_j == pytest.approx(s["objective_min"])
    flown = [r["J_flown"] for r in s["per_run"]]
    assert s["best_run"] == int(np.argmin(flown)) and s["J_flown_best"] == pytest.approx(min(flown))
    best = routed.results["aco"][s["best_run"]]
    np.testing.assert_array_equal(routed.order, best.order)
    assert routed.routing["J_routed_matrix"] == pytest.approx(best.cost_routed_j)
    # the J as flown: F along the final polylines of each run's own order (BAF's too)
    assert s["per_run"][s["best_run"]]["J_flown"] == pytest.approx(routed.routing["J_routed"])
    assert s["J_flown_mean"] == pytest.approx(np.mean([r["J_flown"] for r in s["per_run"]]))
    assert all(r["J_flown"] >= r["J"] - 1e-6 for r in s["per_run"])
    b = routed.solver_runs["baf"]
    assert b["J_flown_mean"] >= b["J_mean"] - 1e-6
    assert s["improvement_vs_baf_flown_pct"] == pytest.approx(
        100 * (b["J_flown_mean"] - s["J_flown_mean"]) / b["J_flown_mean"])
    assert "internal estimate" in s["objective_note"]
    assert straight.solver_runs["aco"]["J_flown_mean"] == pytest.approx(straight.solver_runs["aco"]["J_mean"])
    for t in routed.routing["tight_legs"]:
        assert t["kind"] in ("relaxed", "unroutable") and t["min_distance_m"] < t["clearance_m"]


def _result(j, jh=None, jr=None, jrh=None):
    return SolveResult(solver="aco", order=np.arange(3), cost_j=j, cost_with_home_j=jh, length_m=j,
                       history=np.array([j]), iterations=1, stop_reason="stagnation", wall_s=0.0,
                       cost_routed_j=jr, cost_routed_with_home_j=jrh)


def test_best_run_is_the_least_objective_minimised():
    # home: run 1 has the larger open J but the smaller J with home legs (what was minimised)
    runs = [_result(10.0, jh=30.0), _result(11.0, jh=25.0)]
    assert best_run_index(runs) == 1
    s = summarize_runs(runs, [0, 1])
    assert s["objective"] == "J_with_home" and s["best_run"] == 1 and s["length_m_best"] == 11.0
    assert s["objective_mean"] == pytest.approx(27.5) and s["objective_std"] == pytest.approx(np.std([30, 25], ddof=1))
    assert s["J_mean"] == pytest.approx(10.5) and s["J_with_home_mean"] == pytest.approx(27.5)
    routed = [_result(10.0, jh=30.0, jr=19.0, jrh=40.0), _result(11.0, jh=25.0, jr=18.0, jrh=41.0)]
    assert best_run_index(routed) == 0
    s = summarize_runs(routed, [0, 1])
    assert s["objective"] == "J_routed_with_home" and s["J_routed_mean"] == pytest.approx(18.5)


def test_summary_gives_the_authors_matlab_cost_of_the_same_orders():
    # Table I is printed on the authors' MATLAB cost: 1.2|d| + |dxy| + 2|dz|, doubled
    # between different heights (../shared/models/README.md). Points 0-1 on one level
    # 10 m apart, point 2 30 m above point 1: 1.2*10 + 10 = 22, then 2*(1.2*30 + 2*30) = 192.
    from planner.cost import matlab_path_cost

    pts = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 30.0]])
    s = summarize_runs([_result(10.0)], [0], points_m=pts)
    assert s["J_matlab_mean"] == pytest.approx(matlab_path_cost(pts, np.arange(3)))
    assert s["J_matlab_mean"] == pytest.approx(22.0 + 192.0)
    assert "J_matlab_mean" not in summarize_runs([_result(10.0)], [0])


def test_the_other_mode_shown_side_by_side_is_the_mode_planned_on_its_own(small):
    # report.json's coverage.by_mode compares both viewpoint modes: the one not planned
    # must be exactly what planning in that mode gives (same samples, same seed).
    solver = SolverParams(name="baf")
    full = _plan(small, solver, mode="full")
    paper = _plan(small, solver, mode="paper")
    assert full.coverage["by_mode"]["paper"]["viewpoints"] == len(paper.viewpoints)
    assert paper.coverage["by_mode"]["full"]["viewpoints"] == len(full.viewpoints)
    assert full.coverage["by_mode"]["paper"]["overall"] == pytest.approx(paper.coverage["overall"])

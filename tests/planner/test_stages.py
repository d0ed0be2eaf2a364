"""Each stage of the planning pipeline alone, on the small procedural tower, and plan() as
their sequence."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from _launch import west_home

from planner.cost import pair_cost, path_cost
from planner.coverage import CoverageParams
from planner.errors import ParamError, PlannerError
from planner.formation import Camera, FormationSpec, footprint
from planner.aim import AimLimits, AimParams
from planner.pipeline import (
    PlanSettings,
    aim_stage,
    build_formation,
    choose_formation_spacing,
    estimate_plan_coverage,
    leg_costs,
    make_viewpoints,
    order_viewpoints,
    plan,
    prepare_model,
    route_path,
)
from planner.procedural import small_tower
from planner.raycast import SegmentIndex
from planner.routing import RoutingParams, blocked_matrix, flown_path
from planner.solve import SolverParams
from planner.viewpoints import ViewpointParams, generate_viewpoints

SOLVER = SolverParams(name="aco", aco_iterations=60, runs=2)
CAMERA = Camera(distance_m=18.0)


@pytest.fixture(scope="module")
def mesh():
    return small_tower()


@pytest.fixture(scope="module")
def stages(mesh):
    """Every stage once, in order, with the default routing (detours)."""
    rng = np.random.default_rng(4)
    model = prepare_model(mesh, proxy_max_faces=CoverageParams().proxy_max_faces)
    formation = build_formation(CAMERA, FormationSpec())
    vps = make_viewpoints(model, formation, ViewpointParams(), rng=rng)
    home = west_home(mesh, CAMERA.distance_m)
    spacing = choose_formation_spacing(model, formation, vps, FormationSpec(), aim=AimParams(), limits=AimLimits(),
                                       remake=lambda f: make_viewpoints(model, f, ViewpointParams(),
                                                                        seed=vps.samples_seed))
    costs = leg_costs(model, formation, vps, RoutingParams(), w1=SOLVER.w1, w2=SOLVER.w2, home_m=home)
    order = order_viewpoints(vps, costs, SOLVER, solvers=["aco", "baf"])
    path = route_path(vps, costs, order)
    aim = aim_stage(model, formation, vps, costs, order, AimParams(), limits=AimLimits())
    cov = estimate_plan_coverage(model, formation, vps, CoverageParams(samples=3000), rng=rng, aim=aim.aim,
                                 aim_params=AimParams(), aim_limits=AimLimits(), field=costs.field)
    return dict(model=model, formation=formation, vps=vps, home=home, costs=costs, order=order, path=path, cov=cov,
                spacing=spacing, aim=aim)


def _look_hits(mesh, vps):
    """Distance along each look vector to the first surface hit (inf if none)."""
    loc, idx, _ = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        vps.positions_m, vps.look, multiple_hits=False)
    dist = np.full(len(vps), np.inf)
    dist[idx] = np.linalg.norm(loc - vps.positions_m[idx], axis=1)
    return dist


def test_prepare_model_casts_on_the_mesh_or_on_a_proxy(mesh):
    model = prepare_model(mesh, proxy_max_faces=1000)
    assert isinstance(model.index, SegmentIndex) and len(model.index.tri) == len(mesh.faces)
    assert model.tolerance_m == 0.05 and set(model.timings_s) == {"ray_index"}
    fine = small_tower(subdivide_m=2.0)
    proxied = prepare_model(fine, proxy_max_faces=len(fine.faces) // 4)
    assert len(proxied.index.tri) < len(fine.faces)
    assert proxied.tolerance_m == pytest.approx(1.5 * math.sqrt(2.0 * fine.area / (len(fine.faces) // 4)))


def test_build_formation_keeps_its_camera():
    f = build_formation(CAMERA, FormationSpec())
    assert f.camera == CAMERA and f.distance_m == 18.0
    h, w = footprint(CAMERA)
    assert (f.footprint_h_m, f.footprint_w_m) == (h, w)
    # 2 x 2 with the paper's overlaps: w_f = 2 w - w_ij, h_f = 2 h - h_ij
    assert f.w_f_m == pytest.approx(w * (2 - 0.0418)) and f.h_f_m == pytest.approx(h * (2 - 0.1520))


def test_make_viewpoints_at_the_formations_d(mesh, stages):
    vps = stages["vps"]
    v = vps.viewpoints
    assert len(v) >= 8 and vps.params == ViewpointParams()
    # the seed of the surface samples is the first draw of the caller's generator
    assert vps.samples_seed == int(np.random.default_rng(4).integers(2**63))
    hit = _look_hits(mesh, v)
    assert v.roof.any() and (~v.roof).any()
    for part in (v.roof, ~v.roof):  # d of the formation's camera (18 m, not the default 20 m)
        assert np.median(np.abs(hit[part] - 18.0)) < 0.5
    assert set(vps.timings_s) == {"viewpoints"}
    again = make_viewpoints(stages["model"], stages["formation"], ViewpointParams(), rng=np.random.default_rng(4))
    np.testing.assert_array_equal(again.viewpoints.positions_m, v.positions_m)


def test_make_viewpoints_without_any_clear_viewpoint_is_a_planner_error(stages):
    # no follower of a 2 x 2 can be 1 km from the building: every candidate is dropped
    params = ViewpointParams(follower_clearance_m=1000.0)
    with pytest.raises(PlannerError, match="no viewpoint is at least 16.2 m from the model"):
        make_viewpoints(stages["model"], stages["formation"], params, rng=np.random.default_rng(0))


def test_leg_costs_floor_clearance_and_routed_matrix(stages):
    costs, vps, formation = stages["costs"], stages["vps"].viewpoints, stages["formation"]
    assert costs.clearance_m == pytest.approx(5.0 + np.linalg.norm(formation.offsets_m, axis=1).max())
    assert costs.field.floor_z_m == pytest.approx(min(vps.positions_m[:, 2].min(), costs.home_m[2]))
    np.testing.assert_array_equal(costs.home_m, stages["home"])
    n = len(vps)
    assert costs.router.n_fixed == n and costs.cost_m.shape == (n, n)
    blocked = blocked_matrix(costs.field, vps.positions_m)
    assert costs.blocked_pairs == int(np.triu(blocked, 1).sum()) > 0
    f = pair_cost(vps.positions_m[:, None, :], vps.positions_m[None, :, :])
    np.testing.assert_allclose(costs.cost_m[~blocked], f[~blocked])  # clear legs: the paper's F
    assert np.all(costs.cost_m[blocked] > f[blocked])  # blocked legs: dearer detours
    assert set(costs.timings_s) == {"routed_cost_matrix"} and set(costs.wall_s) == {"field", "roadmap", "cost_matrix"}


def test_leg_costs_straight_mode_keeps_the_papers_F(stages):
    s = stages
    low_home = s["home"] - [0.0, 0.0, 7.0]
    straight = leg_costs(s["model"], s["formation"], s["vps"], RoutingParams(mode="straight"), w1=1.0, w2=2.0,
                         home_m=low_home)
    assert straight.cost_m is None and straight.blocked_pairs is None and straight.timings_s == {}
    assert straight.field.floor_z_m == pytest.approx(low_home[2])  # the launch point is the lower floor


def test_order_viewpoints_chooses_the_least_J_flown_run(stages):
    order, vps = stages["order"], stages["vps"].viewpoints
    n = len(vps)
    assert sorted(order.order.tolist()) == list(range(n)) and order.chosen == "aco"
    s = order.summaries["aco"]
    assert s["runs"] == 2 and order.summaries["baf"]["runs"] == 1
    assert s["best_run"] == int(np.argmin([r["J_flown"] for r in s["per_run"]]))
    np.testing.assert_array_equal(order.order, order.results["aco"][s["best_run"]].order)
    assert order.best_run is order.results["aco"][s["best_run"]]
    b = order.summaries["baf"]
    gain = 100 * (b["J_flown_mean"] - s["J_flown_mean"]) / b["J_flown_mean"]
    assert s["improvement_vs_baf_flown_pct"] == pytest.approx(gain)
    assert set(order.timings_s) == {"solve_aco", "solve_baf", "flown_J"}


def test_order_viewpoints_refuses_weights_other_than_the_leg_costs(stages):
    with pytest.raises(PlannerError, match="w1, w2"):
        order_viewpoints(stages["vps"], stages["costs"], dataclasses.replace(SOLVER, w2=3.0))


def test_route_path_detours_cost_what_the_summary_says(stages):
    path, order, costs = stages["path"], stages["order"], stages["costs"]
    p = stages["vps"].viewpoints.positions_m[order.order]
    assert len(path.detours) == len(p) - 1
    flown, _ = flown_path(p, path.detours)
    j_flown = float(pair_cost(flown[:-1], flown[1:]).sum())  # F along the polyline, recomputed here
    r = path.summary
    assert r["J_routed"] == pytest.approx(j_flown)
    assert r["J_straight"] == pytest.approx(path_cost(p, np.arange(len(p))))
    assert r["detoured"] == sum(len(d) > 0 for d in path.detours) > 0
    assert r["J_routed"] == pytest.approx(order.summaries["aco"]["J_flown_best"])
    assert r["solver_cost"] == "routed" and r["blocked_pairs"] == costs.blocked_pairs
    assert path.timings_s["routing"] >= costs.setup_s


def test_estimate_plan_coverage_compares_both_modes_on_the_same_samples(stages):
    s, cov = stages, stages["cov"].coverage
    assert 0.5 < cov["overall"] <= 1.0 and cov["mode"] == "full" and cov["viewpoints"] == len(s["vps"].viewpoints)
    paper = generate_viewpoints(s["model"].mesh, s["formation"], ViewpointParams(mode="paper"),
                                rng=np.random.default_rng(s["vps"].samples_seed), index=s["model"].index)
    assert cov["by_mode"]["paper"]["viewpoints"] == len(paper)
    assert cov["by_mode"]["full"]["upward"] > cov["by_mode"]["paper"]["upward"]  # the roofs
    off = estimate_plan_coverage(s["model"], s["formation"], s["vps"], CoverageParams(enabled=False),
                                 rng=np.random.default_rng(0))
    assert off.coverage is None and off.timings_s == {}


def test_plan_is_the_stages_in_order(mesh, stages):
    settings = PlanSettings(camera=CAMERA, coverage=CoverageParams(samples=3000), solver=SOLVER)
    r = plan(mesh, settings, home_m=stages["home"], rng=np.random.default_rng(4), solvers=["aco", "baf"])
    np.testing.assert_array_equal(r.order, stages["order"].order)
    np.testing.assert_array_equal(r.viewpoints.positions_m, stages["vps"].viewpoints.positions_m)
    assert r.coverage == stages["cov"].coverage
    assert r.formation.camera == r.camera == CAMERA
    np.testing.assert_array_equal(r.home_m, stages["home"])

    def no_wall(x):  # every figure but the wall times
        if isinstance(x, dict):
            return {k: no_wall(v) for k, v in x.items() if k not in ("wall_s", "wall_s_mean")}
        return [no_wall(v) for v in x] if isinstance(x, list) else x

    assert no_wall(r.routing) == no_wall(stages["path"].summary)
    assert no_wall(r.solver_runs) == no_wall(stages["order"].summaries)
    assert set(r.timings_s) == {"formation", "ray_index", "viewpoints", "spacing", "routed_cost_matrix", "solve_aco",
                                "solve_baf", "flown_J", "routing", "aim", "coverage", "coverage_other_mode",
                                "coverage_other_aim"}
    np.testing.assert_array_equal(r.aim.positions_m, stages["aim"].aim.positions_m)
    assert r.aim_report == stages["aim"].report and r.spacing == stages["spacing"].report(stages["aim"].aim)


def test_plan_needs_the_launch_point_from_its_caller(mesh):
    settings = PlanSettings(coverage=CoverageParams(enabled=False), solver=SolverParams(name="baf"))
    with pytest.raises(TypeError, match="home_m"):
        plan(mesh, settings, rng=np.random.default_rng(0))
    with pytest.raises(ParamError) as e:
        plan(mesh, settings, home_m=[0.0, 0.0], rng=np.random.default_rng(0))
    assert e.value.field == "home_m"


@pytest.mark.parametrize("section", ["camera", "formation", "viewpoints", "coverage", "solver", "routing"])
def test_plan_settings_check_each_section(section):
    with pytest.raises(ParamError) as e:
        PlanSettings(**{section: {"distance_m": 20.0}})
    assert e.value.field == section and "must be a planner." in e.value.reason


def test_spacing_stage_keeps_the_paper_formation_unless_asked(stages):
    sp = stages["spacing"]
    assert sp.formation is stages["formation"] and sp.viewpoints is stages["vps"]  # spacing: paper
    rep = sp.report()
    assert rep["spacing"] == "paper" and rep["paper"]["w_f_m"] == pytest.approx(stages["formation"].w_f_m, abs=1e-3)
    assert 0.0 <= rep["auto"]["axes_on_structure"] <= 1.0


def test_aim_stage_aims_every_camera_along_the_visiting_order(stages):
    a, vps, o = stages["aim"].aim, stages["vps"].viewpoints, stages["order"].order
    np.testing.assert_allclose(a.look, vps.look[o])
    assert a.positions_m.shape == (len(o), stages["formation"].n_uav, 3) and a.mode == "per_drone"
    # the moved cameras keep the routing field's clearance (less its error bound) from the structure
    f = stages["costs"].field
    from planner.routing import field_distance
    moved = a.moved_m.reshape(-1) > 0.1
    assert (field_distance(f, a.positions_m.reshape(-1, 3)[moved]) - f.tol_m >= AimLimits().clearance_m - 1e-9).all()


def test_coverage_counts_each_drone_own_camera(stages):
    cov, a = stages["cov"].coverage, stages["aim"].aim
    assert cov["aim"] == "per_drone" and cov["cameras"] == int(a.photo.sum())
    assert set(cov["by_aim"]) == {"per_drone", "parallel"}
    assert cov["by_aim"]["parallel"]["cameras"] == a.photo.size

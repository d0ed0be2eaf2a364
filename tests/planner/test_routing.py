"""Obstacle-aware legs: distance field, clear segments, detours, the pipeline's two modes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from mission.errors import ScenarioError
from mission.config.scenario import scenario_from_dict
from planner.cost import cost_matrix, pair_cost
from planner.coverage import CoverageParams
from planner.errors import ParamError
from planner.formation import Camera, FormationSpec, make_formation
from planner.model_io import ModelSpec, load_model
from planner.pipeline import PlanSettings, plan
from planner.routing import (
    RoutingParams,
    blocked_matrix,
    build_field,
    build_router,
    field_distance,
    formation_clearance_m,
    route_legs,
    route_segment,
    routed_cost_matrix,
    segments_clear,
)
from planner.solve import SolverParams

from _launch import west_home

CLEAR_M = 5.0
A = np.array([-30.0, 0.0, 10.0])
B = np.array([30.0, 0.0, 10.0])


def _box(centre=(0.0, 0.0, 10.0), extents=(10.0, 10.0, 20.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(centre))


def _true_min_distance(mesh: trimesh.Trimesh, poly: np.ndarray, step_m: float = 0.2) -> float:
    """Least exact distance from the polyline to the mesh (dense samples, trimesh)."""
    pts = []
    for p, q in zip(poly[:-1], poly[1:]):
        k = max(int(np.ceil(np.linalg.norm(q - p) / step_m)), 1)
        pts.append(p + np.linspace(0.0, 1.0, k + 1)[:, None] * (q - p))
    pts = np.vstack(pts)
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    inside = mesh.contains(pts) if mesh.is_watertight else np.zeros(len(pts), bool)
    return float(np.where(inside, -dist, dist).min())


def _router(mesh, points, *, floor_z_m=0.0):
    field = build_field(mesh, CLEAR_M, voxel_m=0.5, floor_z_m=floor_z_m)
    return build_router(field, np.asarray(points, float), transit_spacing_m=2.5)


def _detour(router, i=0, j=1):
    out = route_legs(router, np.array([i, j]))
    return out, np.vstack([router.nodes_m[i], out["detours"][0], router.nodes_m[j]])


# --------------------------------------------------------------------------- the field
def test_field_distance_matches_trimesh_outside_and_blocks_inside():
    mesh = _box()
    field = build_field(mesh, CLEAR_M, voxel_m=0.5, floor_z_m=0.0)
    rng = np.random.default_rng(1)
    pts = rng.uniform([-20, -20, 0.5], [20, 20, 35], size=(400, 3))
    d = field_distance(field, pts)
    _, exact, _ = trimesh.proximity.closest_point(mesh, pts)
    inside = mesh.contains(pts)
    assert inside.any() and (~inside).any()
    assert np.all(d[inside] < field.tol_m)  # never a clear place for any clearance > tol_m
    deep = inside & (exact > field.tol_m)
    assert deep.any()
    np.testing.assert_array_equal(d[deep], -1.0)
    err = d[~inside] - exact[~inside]
    assert np.all(err <= field.tol_m) and np.all(err >= -field.tol_m)
    assert field_distance(field, np.array([[0.0, 0.0, -1.0]]))[0] == -1.0  # below the ground


def test_open_bottom_building_is_closed_by_the_ground():
    mesh = _box(centre=(0.0, 0.0, 10.0))
    keep = mesh.face_normals[:, 2] > -0.5  # no floor: an open mesh
    open_mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)
    assert not open_mesh.is_watertight
    field = build_field(open_mesh, CLEAR_M, voxel_m=0.5, floor_z_m=0.0)
    assert field_distance(field, np.array([[0.0, 0.0, 10.0]]))[0] == -1.0
    router = _router(open_mesh, [A, B])
    out, poly = _detour(router)
    assert out["blocked"][0] and len(out["detours"][0]) > 0
    assert _true_min_distance(open_mesh, poly) >= CLEAR_M


# --------------------------------------------------------------------------- detours
def test_box_between_viewpoints_is_routed_around_with_clearance():
    mesh = _box()
    router = _router(mesh, [A, B])
    assert not segments_clear(router.field, A[None], B[None])[0]
    out, poly = _detour(router)
    assert out["blocked"][0] and not out["unroutable"][0]
    assert len(out["detours"][0]) >= 1
    assert _true_min_distance(mesh, np.vstack([A, B])) < 0  # the paper's leg goes through
    assert _true_min_distance(mesh, poly) >= CLEAR_M  # the detour clears it (exact check)
    f = pair_cost(poly[:-1], poly[1:]).sum()
    assert out["leg_cost"][0] == pytest.approx(f)
    assert out["leg_cost"][0] > out["straight_cost"][0]


def test_unobstructed_leg_is_unchanged():
    mesh = _box()
    a, b = np.array([-30.0, -30.0, 10.0]), np.array([30.0, -30.0, 12.0])
    router = _router(mesh, [a, b])
    out, poly = _detour(router)
    assert not out["blocked"][0] and len(out["detours"][0]) == 0
    assert out["leg_cost"][0] == out["straight_cost"][0]
    assert len(route_segment(router, a, b)) == 0


def test_disjoint_parts_are_all_avoided():
    parts = trimesh.util.concatenate([_box(centre=(-12.0, 0.0, 10.0)), _box(centre=(12.0, 0.0, 10.0))])
    a, b = np.array([-45.0, 0.0, 10.0]), np.array([45.0, 0.0, 10.0])
    router = _router(parts, [a, b])
    out, poly = _detour(router)
    assert out["blocked"][0]
    assert _true_min_distance(parts, poly) >= CLEAR_M
    # both boxes are closed volumes in the field
    d = field_distance(router.field, np.array([[-12.0, 0.0, 10.0], [12.0, 0.0, 10.0], [0.0, 0.0, 10.0]]))
    assert d[0] == -1.0 and d[1] == -1.0 and d[2] > 0


def test_route_segment_for_take_off_legs():
    mesh = _box()
    router = _router(mesh, [A, B])
    home = np.array([30.0, 0.0, 0.0])
    pts = route_segment(router, home, A)
    assert pts.shape[1] == 3 and len(pts) >= 1
    assert _true_min_distance(mesh, np.vstack([home, pts, A])) >= min(CLEAR_M, 0.5)  # leaves the ground


def test_routing_is_deterministic():
    mesh = _box()
    pts = [A, B, np.array([0.0, 30.0, 25.0])]
    o = np.array([0, 1, 2])
    r1, r2 = route_legs(_router(mesh, pts), o), route_legs(_router(mesh, pts), o)
    for d1, d2 in zip(r1["detours"], r2["detours"]):
        np.testing.assert_array_equal(d1, d2)


def test_routed_cost_matrix_is_F_where_clear_and_more_where_blocked():
    mesh = _box()
    pts = np.array([A, B, [0.0, 30.0, 10.0], [0.0, -30.0, 10.0]])
    router = _router(mesh, pts)
    blocked = blocked_matrix(router.field, pts)
    assert blocked[0, 1] and blocked[1, 0] and not blocked[0, 2]
    m = routed_cost_matrix(router, blocked=blocked)
    f = cost_matrix(pts)
    np.testing.assert_allclose(m, m.T)
    np.testing.assert_allclose(m[~blocked], f[~blocked])
    assert np.all(m[blocked] > f[blocked])


def test_routed_costs_estimate_the_flown_legs():
    from planner.routing import RouteCache, route_segments, routed_costs

    mesh = _box()
    ring = [[30 * np.cos(t), 30 * np.sin(t), 10.0] for t in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
    pts = np.array(ring + [[0.0, 0.0, 34.0]])
    router = _router(mesh, pts)
    rc = routed_costs(router, refine_k=8)
    f = cost_matrix(pts)
    assert rc.refined.any() and not rc.unroutable.any()
    np.testing.assert_allclose(rc.cost_m, rc.cost_m.T)
    for i, j in zip(*np.nonzero(np.triu(rc.refined, 1))):
        flown = route_legs(router, np.array([i, j]))["leg_cost"][0]
        assert flown > f[i, j]
        assert rc.cost_m[i, j] == pytest.approx(flown, rel=0.1), (i, j)  # the old Dijkstra estimate was +8..70 %
    assert rc.summary()["refined_pairs"] == int(np.triu(rc.refined, 1).sum())
    # one search per shared end point, same routes as one search per call
    home = np.array([45.0, 0.0, 0.0])
    cache = RouteCache(router)
    batch = route_segments(router, np.repeat(home[None], len(ring), 0), np.array(ring), cache=cache)
    for q, b in zip(batch, ring):
        single = route_segment(router, home, np.array(b))
        np.testing.assert_allclose(q, single, atol=1e-9)
    assert any(len(q) for q in batch) and cache.searches == 1


def test_unroutable_pairs_get_a_bounded_penalty():
    from planner.routing import routed_costs

    # a viewpoint deep in a slot narrower than the clearance: no clear route reaches it
    slot = trimesh.util.concatenate([_box(centre=(0.0, -5.0, 10.0), extents=(40.0, 6.0, 20.0)),
                                     _box(centre=(0.0, 5.0, 10.0), extents=(40.0, 6.0, 20.0))])
    pts = np.array([[0.0, -20.0, 10.0], [0.0, 0.0, 10.0], [0.0, 20.0, 10.0]])
    router = _router(slot, pts)
    rc = routed_costs(router)
    f = cost_matrix(pts)
    assert rc.unroutable[0, 1] and rc.unroutable[1, 2] and not rc.unroutable[0, 2]  # 0 -> 2 goes over
    u = rc.unroutable
    np.testing.assert_allclose(rc.cost_m[u], rc.penalty_factor * f[u] + rc.penalty_m)
    # bounded: the costliest flyable pair plus a multiple of F; above every flyable pair
    flyable = ~u & ~np.eye(len(pts), dtype=bool)
    assert rc.penalty_m == pytest.approx(rc.cost_m[flyable].max())
    assert np.all(np.isfinite(rc.cost_m)) and rc.cost_m[u].min() > rc.cost_m[flyable].max()


def test_formation_clearance_covers_the_followers():
    form = make_formation(Camera(), FormationSpec())
    c = formation_clearance_m(RoutingParams(), form.offsets_m)
    assert c == pytest.approx(5.0 + np.linalg.norm(form.offsets_m, axis=1).max())
    assert formation_clearance_m(RoutingParams(clearance_m=7.0), form.offsets_m) == 7.0


# --------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "kw, field",
    [({"mode": "curvy"}, "mode"), ({"margin_m": -1}, "margin_m"), ({"clearance_m": 0}, "clearance_m"),
     ({"voxel_m": 0.0}, "voxel_m"), ({"neighbours": 1}, "neighbours"), ({"max_voxels": 10}, "max_voxels")],
    ids=["mode", "margin", "clearance", "voxel", "neighbours", "max_voxels"],
)
def test_invalid_params(kw, field):
    with pytest.raises(ParamError) as e:
        RoutingParams(**kw)
    assert e.value.field == field


def test_scenario_routing_section():
    s = scenario_from_dict({"model": {"procedural": "small_tower"}, "routing": {"mode": "straight"}}, source="x.yaml")
    assert s.routing.mode == "straight"
    with pytest.raises(ScenarioError, match=r"x.yaml: routing.voxel_m"):
        scenario_from_dict({"model": {"procedural": "small_tower"}, "routing": {"voxel_m": -2}}, source="x.yaml")


# --------------------------------------------------------------------------- the pipeline
@pytest.fixture(scope="module")
def small_plans():
    mesh = load_model(ModelSpec(procedural="small_tower"))
    # a deterministic budget (at most 50 iterations), no clock: the same plans under any load
    solver = SolverParams(name="aco", aco_iterations=50)

    def run(mode):
        settings = PlanSettings(coverage=CoverageParams(enabled=False), solver=solver, routing=RoutingParams(mode=mode))
        return plan(mesh, settings, home_m=west_home(mesh), rng=np.random.default_rng(0), compare_modes=False)

    return mesh, run("straight"), run("detour")


def test_straight_mode_is_the_papers(small_plans):
    _, straight, _ = small_plans
    n = len(straight.leader_points_m)
    assert len(straight.leader_detours) == n - 1
    assert all(len(d) == 0 for d in straight.leader_detours)
    r = straight.routing
    assert r["mode"] == "straight" and r["detoured"] == 0
    assert r["blocked_straight"] > 0  # the paper's straight legs graze the L-shaped building
    assert r["J_routed"] == pytest.approx(r["J_straight"])
    assert r["J_straight"] == pytest.approx(straight.results["aco"][0].cost_j)
    for plan_ in small_plans[1:]:  # stopped by its iteration budget or stagnation, never by a clock
        assert {r.stop_reason for r in plan_.results["aco"]} <= {"max_iterations", "stagnation", "work_budget"}


def test_detour_mode_higher_J_clear_legs(small_plans):
    # (the orders differ: detour mode's solver minimises the routed cost estimate)
    mesh, straight, detour = small_plans
    r = detour.routing
    assert r["detoured"] > 0 and r["blocked_after"] < r["blocked_straight"]
    assert r["J_routed"] >= r["J_straight"]
    assert r["min_distance_flown_m"] > r["min_distance_straight_m"]
    lead = detour.leader_points_m
    # exact check of every detoured leg: never closer than the clearance or than its own ends
    ends_d = trimesh.proximity.closest_point(mesh, lead)[1]
    for i, d in enumerate(detour.leader_detours):
        if len(d) == 0:
            continue
        poly = np.vstack([lead[i], d, lead[i + 1]])
        need = min(r["clearance_m"], ends_d[i], ends_d[i + 1]) - detour.router.field.voxel_m
        assert _true_min_distance(mesh, poly) >= need, i
        assert _true_min_distance(mesh, poly) > _true_min_distance(mesh, lead[i:i + 2])


def test_summary_table_shows_both_modes(small_plans):
    from mission.cli.plan import summary_table

    _, straight, detour = small_plans
    s = summary_table(detour, chosen="aco")
    assert "straight (paper)" in s and "legs routed" in s
    assert f"{detour.routing['blocked_straight']} blocked" in s
    assert "legs flown straight" in summary_table(straight, chosen="aco")


def test_flown_path_inserts_transit_points(small_plans):
    from planner.routing import flown_path

    _, _, detour = small_plans
    path, is_vp = flown_path(detour.leader_points_m, detour.leader_detours)
    assert is_vp.sum() == len(detour.leader_points_m)
    assert (~is_vp).sum() == detour.routing["transit_points"] > 0
    np.testing.assert_array_equal(path[is_vp], detour.leader_points_m)

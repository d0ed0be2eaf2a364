"""Take-off / transit / return legs routed around the structure with the planner's router."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _mission_box import box_plan, box_scenario, with_mission

from mission.formats.export import build_missions
from mission.paths.transit import TransitRouter
from planner.routing import (
    RoutingParams,
    build_field,
    build_router,
    formation_clearance_m,
)

HOME = (-70.0, 0.0, 0.0)  # on the -x side; the first viewpoint is on the +x side


@pytest.fixture(scope="module")
def routed_plan():
    plan = box_plan(n_ring=4, levels=(8.0,), roof=False)
    clearance = formation_clearance_m(RoutingParams(), plan.formation.offsets_m)
    field = build_field(plan.mesh, clearance, floor_z_m=0.0)
    router = build_router(field, plan.leader_points_m)
    return dataclasses.replace(plan, router=router)


def _phase_violations(built, phase):
    return [v for v in built.doc["checks"]["clearance"]["violations"] if v["phase"] == phase]


def test_direct_transit_would_cut_the_box(routed_plan):
    """The case the routing is for exists: without it the approach goes through the box."""
    sc = with_mission(box_scenario(), home_m=HOME, route_over=False)
    built = build_missions(routed_plan, sc, with_plot=False)
    assert any(v["cuts_structure"] for v in _phase_violations(built, "approach"))


def test_approach_and_return_are_routed_around_the_box_in_formation(routed_plan):
    sc = with_mission(box_scenario(), home_m=HOME)
    built = build_missions(routed_plan, sc, with_plot=False)
    (s,) = built.sorties
    assert s.routed_in and not s.unroutable
    assert built.doc["checks"]["clearance"]["pass"], built.doc["checks"]["clearance"]["violations"][:3]
    assert built.doc["checks"]["separation"]["pass"]
    # the routed part is the leader's polyline plus one offset per drone: a rigid formation,
    # every drone's legs the same vector (so the synchronised speeds are equal)
    first = s.kinds.index("inspect")
    rel = s.points_m[:, 4:first + 1] - s.points_m[:, 4:first + 1].mean(axis=0, keepdims=True)
    np.testing.assert_allclose(rel, np.broadcast_to(rel[:, :1], rel.shape), atol=1e-9)
    assert first > 5  # the route has intermediate points (the straight leg is blocked)
    legs = np.diff(s.points_m[:, 4:first + 1], axis=1)
    np.testing.assert_allclose(legs, np.broadcast_to(legs[:1], legs.shape), atol=1e-9)
    spd = s.timing.speed_m_s[:, 4:first]
    np.testing.assert_allclose(spd, np.broadcast_to(spd[:1], spd.shape), atol=1e-9)
    assert built.summary["transit"]["routed_approaches"] == [1]


def test_clear_direct_legs_are_kept(routed_plan):
    """Home on the side of the first and last viewpoints: the direct legs are clear."""
    sc = with_mission(box_scenario(), home_m=(70.0, 0.0, 0.0))
    plan = dataclasses.replace(routed_plan, order=np.arange(4))
    built = build_missions(plan, sc, with_plot=False)
    (s,) = built.sorties
    assert not s.routed_in
    assert s.kinds[:5] == ("launch", "takeoff", "transit", "transit", "inspect")


def test_transit_router_caches_and_reports_blocked_legs(routed_plan):
    tr = TransitRouter(routed_plan.router, 5.0)
    a, b = np.array([-40.0, 0.0, 8.0]), routed_plan.leader_points_m[0]
    q1 = tr.route(a, b)
    q2 = tr.route(a, b)
    assert len(q1) >= 1 and tr.route_calls == 1
    np.testing.assert_allclose(q1, q2)
    through = np.stack([np.array([[-40.0, 0.0, 8.0], [40.0, 0.0, 8.0]])])
    assert not tr.legs_clear(through)
    around = np.stack([np.vstack([a, q1, b])])
    assert tr.legs_clear(around) and tr.min_distance(around) > 5.0 > tr.min_distance(through)


def test_prefetch_routes_every_approach_with_one_search_per_form_up_point(routed_plan):
    from mission.paths.transit import formup_leader

    lead = routed_plan.leader_points_m
    launch = np.array([[-70.0, y, 0.0] for y in (-6.0, -2.0, 2.0, 6.0)])
    s = np.array([formup_leader(launch, p) for p in lead])
    tr = TransitRouter(routed_plan.router, 5.0)
    tr.prefetch(s, lead)
    assert tr.route_calls == len(lead) and tr.route_searches == len({float(p[2]) for p in s})
    one_by_one = TransitRouter(routed_plan.router, 5.0)
    routed = 0
    for a, b in zip(s, lead):
        q = tr.route(a, b)
        np.testing.assert_allclose(q, one_by_one.route(a, b), atol=1e-9)  # same as one call at a time
        np.testing.assert_allclose(tr.route(b, a), q[::-1])  # the return is the approach reversed
        routed += len(q) > 0
    assert routed > 0 and tr.route_calls == len(lead)  # all served from the cache

"""Per-drone routes: a drone's inspection leg closer than the margin is routed alone."""

from __future__ import annotations

import numpy as np
import trimesh
from _mission_box import box_mesh

from mission.paths.drone_legs import route_drone_legs
from planner.routing import build_field, build_router


def _box_router(clearance_m=19.0):
    mesh = box_mesh()
    field = build_field(mesh, clearance_m, floor_z_m=0.0)
    return mesh, build_router(field, np.zeros((0, 3)))


def _grazing_legs():
    # 4 drones fly +x past the box's -y wall (y = -10): drone 0 at 2 m, the others far out
    y = np.array([-12.0, -40.0, -50.0, -60.0])
    a = np.column_stack([np.full(4, -30.0), y, np.full(4, 15.0)])
    b = np.column_stack([np.full(4, 30.0), y, np.full(4, 15.0)])
    return np.stack([a, b], axis=1)  # (4, 2, 3)


def _exact_min_distance(mesh, pts, step_m=0.25):
    samples = []
    for p, q in zip(pts[:-1], pts[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(q - p) / step_m)) + 1)
        samples.append(p + np.linspace(0, 1, n)[:, None] * (q - p))
    _, d, _ = trimesh.proximity.closest_point(mesh, np.vstack(samples))
    return float(d.min())


def test_a_grazing_drone_leg_is_routed_at_the_margin():
    mesh, router = _box_router()
    legs = _grazing_legs()
    assert _exact_min_distance(mesh, legs[0]) < 3.0
    r = route_drone_legs(legs, router, 5.0, min_separation_m=5.0)
    k = r.points_m.shape[1] - 2
    assert k >= 1 and r.report["drone_legs_routed"] == 1 and r.report["points_inserted"] == k
    assert r.points_m.shape == (4, k + 2, 3)
    assert r.source.tolist() == [0] * (k + 1) + [1] and r.inserted.tolist() == [False] + [True] * k + [False]
    np.testing.assert_allclose(r.points_m[:, [0, -1]], legs)  # the waypoints themselves do not move
    assert _exact_min_distance(mesh, r.points_m[0]) >= 5.0
    for i in (1, 2, 3):  # the others fly their own straight leg, in order
        p = r.points_m[i]
        np.testing.assert_allclose(p[:, 1:], np.broadcast_to(legs[i, 0, 1:], (k + 2, 2)), atol=1e-9)
        assert np.all(np.diff(p[:, 0]) > 0)


def test_drone_leg_routes_that_break_the_separation_are_dropped():
    _, router = _box_router()
    legs = _grazing_legs()
    r = route_drone_legs(legs, router, 5.0, min_separation_m=1000.0)
    assert r.points_m.shape == legs.shape and r.report["points_inserted"] == 0
    assert r.report["rejected_for_separation"] >= 1 and r.report["drone_legs_close"] >= 1


def test_clear_drone_legs_are_left_alone():
    _, router = _box_router()
    legs = _grazing_legs()
    legs[0, :, 1] = -35.0
    r = route_drone_legs(legs, router, 5.0, min_separation_m=5.0)
    assert r.report["drone_legs_close"] == 0 and r.points_m.shape == legs.shape and not r.inserted.any()

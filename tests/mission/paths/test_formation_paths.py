"""Follower waypoints: offsets rotate with the heading (paper eqs. 2-3), roofs keep it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.paths.formation_paths import body_frames, follower_waypoints
from planner.formation import Camera, Formation, FormationSpec, make_formation

OFFSETS = np.array([[0.0, 6.0, 4.0], [0.0, -6.0, 4.0], [0.0, 6.0, -4.0], [0.0, -6.0, -4.0]])
FORM = Formation(footprint_h_m=9.0, footprint_w_m=13.0, h_f_m=17.0, w_f_m=25.0, offsets_m=OFFSETS)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 135.0, -60.0, 180.0])
def test_offsets_rotate_with_heading(yaw_deg):
    psi = math.radians(yaw_deg)
    look = np.array([[math.cos(psi), math.sin(psi), 0.0]])
    lead = np.array([[5.0, -3.0, 12.0]])
    fw = follower_waypoints(lead, look, FORM)
    rel = fw.points_m[:, 0] - lead[0]
    left = np.array([-math.sin(psi), math.cos(psi), 0.0])
    fwd = look[0]
    # body y maps to the left of the heading, body z stays up, nothing along the look
    np.testing.assert_allclose(rel @ left, OFFSETS[:, 1], atol=1e-12)
    np.testing.assert_allclose(rel[:, 2], OFFSETS[:, 2], atol=1e-12)
    np.testing.assert_allclose(rel @ fwd, 0.0, atol=1e-12)
    assert fw.yaw_rad[0] == pytest.approx(math.atan2(math.sin(psi), math.cos(psi)))


def test_formation_shape_is_kept_and_turns_between_viewpoints():
    look = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0]])
    lead = np.array([[0.0, 0, 10], [5, 5, 10], [10, 0, 10]])
    fw = follower_waypoints(lead, look, FORM)
    d0 = np.linalg.norm(OFFSETS[:, None] - OFFSETS[None], axis=2)
    for k in range(3):
        dk = np.linalg.norm(fw.points_m[:, k, None] - fw.points_m[None, :, k], axis=2)
        np.testing.assert_allclose(dk, d0, atol=1e-12)
    # drone 1 (left, +y) is on the +y side facing +x and on the -x side facing +y
    assert fw.points_m[0, 0, 1] > lead[0, 1] and fw.points_m[0, 1, 0] < lead[1, 0]


@pytest.mark.parametrize("wall_yaw_deg, roof_yaw_deg", [(90.0, 0.0), (100.0, 180.0), (-30.0, 0.0), (-150.0, 180.0)])
def test_roof_keeps_previous_heading_snapped_to_the_tile_axis(wall_yaw_deg, roof_yaw_deg):
    psi = math.radians(wall_yaw_deg)
    look = np.array([[math.cos(psi), math.sin(psi), 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    lead = np.array([[0.0, 0, 10], [0, 0, 40], [5, 0, 40], [0, 0, 10]])
    fw = follower_waypoints(lead, look, FORM)
    assert fw.yaw_rad[0] == pytest.approx(psi)
    # over the roof: the nearer of 0 and pi (the roof tiles' axis), at most a quarter turn
    np.testing.assert_allclose(np.cos(fw.yaw_rad[1:3] - math.radians(roof_yaw_deg)), 1.0, atol=1e-12)
    assert fw.yaw_rad[3] == pytest.approx(0.0)
    # tilted over the roof: the formation lies flat, every drone at the leader's height
    np.testing.assert_allclose(fw.points_m[:, 1, 2], 40.0, atol=1e-9)
    # and spans w (body y) across the planning y axis, h (body z) along x
    rel = fw.points_m[:, 1] - lead[1]
    np.testing.assert_allclose(np.abs(rel[:, 1]), np.abs(OFFSETS[:, 1]), atol=1e-9)
    np.testing.assert_allclose(np.abs(rel[:, 0]), np.abs(OFFSETS[:, 2]), atol=1e-9)
    # untilted: the paper's vertical layout is kept
    fw2 = follower_waypoints(lead, look, FORM, tilt=False)
    np.testing.assert_allclose(fw2.points_m[:, 1, 2], 40.0 + OFFSETS[:, 2], atol=1e-9)


@pytest.mark.parametrize("tilt", [True, False])
def test_followers_sit_at_their_offsets_in_a_frame_built_from_the_look(tilt):
    """p_i = leader + R @ Delta_i, R checked against a frame built here from each look:
    forward along the look (tilted) or its horizontal part, left horizontal, up = fwd x left."""
    rng = np.random.default_rng(3)
    look = rng.normal(size=(12, 3))
    look[:, 2] *= 0.5  # none vertical
    lead = rng.uniform(-50, 50, (12, 3))
    form = make_formation(Camera(), FormationSpec())
    fw = follower_waypoints(lead, look, form, tilt=tilt)
    for k in range(len(look)):
        h = np.array([look[k, 0], look[k, 1], 0.0]) / np.hypot(look[k, 0], look[k, 1])
        fwd = look[k] / np.linalg.norm(look[k]) if tilt else h
        left = np.array([-h[1], h[0], 0.0])
        up = np.cross(fwd, left)
        rel = fw.points_m[:, k] - lead[k]
        np.testing.assert_allclose(np.column_stack([rel @ fwd, rel @ left, rel @ up]), form.offsets_m, atol=1e-9)
        assert fw.yaw_rad[k] == pytest.approx(math.atan2(look[k, 1], look[k, 0]))


def test_first_roof_takes_next_heading():
    look = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    fw = follower_waypoints(np.zeros((2, 3)), look, FORM)
    np.testing.assert_allclose(fw.yaw_rad, math.pi)


@pytest.mark.parametrize("elev_deg", [-30.0, -60.0, 20.0])
def test_sloped_surface_keeps_formation_parallel(elev_deg):
    th = math.radians(elev_deg)
    look = np.array([[math.cos(th) * 0.6, math.cos(th) * 0.8, math.sin(th)]])
    fw = follower_waypoints(np.array([[1.0, 2.0, 30.0]]), look, FORM)
    rel = fw.points_m[:, 0] - [1.0, 2.0, 30.0]
    # every drone keeps the same distance to a plane perpendicular to the look vector
    np.testing.assert_allclose(rel @ look[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), np.linalg.norm(OFFSETS, axis=1), atol=1e-12)


def test_body_frames_are_rotations():
    rng = np.random.default_rng(0)
    R = body_frames(rng.uniform(-3, 3, 20), rng.uniform(-90, 90, 20))
    np.testing.assert_allclose(np.einsum("nij,nik->njk", R, R), np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_with_the_planners_formation():
    form = make_formation(Camera(), FormationSpec())
    look = np.array([[0.0, -1.0, 0.0]])
    fw = follower_waypoints(np.array([[0.0, 30.0, 20.0]]), look, form)
    assert fw.points_m.shape == (len(form.offsets_m), 1, 3)
    np.testing.assert_allclose(fw.points_m[:, 0].mean(axis=0), [0.0, 30.0, 20.0] + form.offsets_m.mean(axis=0) * [1, 1, 1], atol=1e-9)

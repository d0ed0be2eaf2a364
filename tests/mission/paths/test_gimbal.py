"""Gimbal aiming: the camera looks along the look vector (perpendicular to the face)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from mission.paths.formation_paths import follower_waypoints
from mission.paths.gimbal import aim_along, camera_axis, look_pitch_deg
from planner.formation import Camera, FormationSpec, make_formation

FORMATION = make_formation(Camera(), FormationSpec())


def _aimed_axes(look, **kw):
    aim = aim_along(look, **kw)
    return aim, camera_axis(aim.yaw_rad, aim.gimbal_pitch_deg, aim.gimbal_yaw_deg)


def test_vertical_walls_pitch_zero():
    mesh = trimesh.creation.box(extents=(10, 20, 30))
    walls = np.abs(mesh.face_normals[:, 2]) < 1e-9
    look = -mesh.face_normals[walls]
    aim, axis = _aimed_axes(look)
    np.testing.assert_allclose(aim.gimbal_pitch_deg, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ij,ij->i", axis, look), 1.0, atol=1e-12)
    np.testing.assert_allclose(aim.gimbal_yaw_deg, 0.0)


@pytest.mark.parametrize("slope_deg", [15.0, 45.0, 70.0])
def test_sloped_faces_are_seen_perpendicularly(slope_deg):
    # a pyramid-like roof face tilted by slope_deg, facing four directions
    s = math.radians(slope_deg)
    normals = np.array([[math.sin(s) * math.cos(a), math.sin(s) * math.sin(a), math.cos(s)] for a in np.linspace(0, 6, 4)])
    look = -normals
    aim, axis = _aimed_axes(look)
    np.testing.assert_allclose(aim.gimbal_pitch_deg, -(90.0 - slope_deg), atol=1e-9)
    np.testing.assert_allclose(np.einsum("ij,ij->i", axis, look), 1.0, atol=1e-12)
    assert not aim.clamped.any()


@pytest.mark.parametrize(("before", "roof_yaw"), [
    ([0.0, 1.0, 0.0], 0.0),  # after a north-facing look: snapped to 0 (ties to 0)
    ([0.3, -1.0, 0.0], 0.0),
    ([-1.0, 0.4, 0.0], math.pi),  # after a west-ish look: snapped to pi
], ids=["north", "south-east", "west"])
def test_roof_looks_straight_down_at_the_snapped_previous_heading(before, roof_yaw):
    look = np.array([before, [0.0, 0.0, -1.0]])
    aim, axis = _aimed_axes(look)
    assert aim.gimbal_pitch_deg[1] == pytest.approx(-90.0)
    assert aim.yaw_rad[0] == pytest.approx(math.atan2(before[1], before[0]))
    assert aim.yaw_rad[1] == pytest.approx(roof_yaw)
    np.testing.assert_allclose(axis[1], [0, 0, -1], atol=1e-12)


def test_camera_looks_along_every_face_of_a_solid_and_the_formation_spans_across_it():
    # every face of an icosphere seen from outside: the camera axis from the vehicle heading
    # and the gimbal pitch is the look vector itself wherever the gimbal can reach it
    # (looks at or below the horizon, the Solo's [-90, 0]); looks upwards are clamped to the
    # horizon, still facing the look's horizontal direction
    mesh = trimesh.creation.icosphere(subdivisions=2)
    look = -mesh.face_normals
    look = np.vstack([look, [[0.0, 0.0, -1.0]] * 3])  # and roofs, after the last face
    aim, axis = _aimed_axes(look)
    unit = look / np.linalg.norm(look, axis=1, keepdims=True)
    down = unit[:, 2] <= 0.0
    np.testing.assert_allclose(axis[down], unit[down], atol=1e-9)
    assert not aim.clamped[down].any() and aim.clamped[~down].all()
    horiz = unit[~down] * [1.0, 1.0, 0.0]
    np.testing.assert_allclose(axis[~down], horiz / np.linalg.norm(horiz, axis=1, keepdims=True), atol=1e-9)
    np.testing.assert_allclose(aim.wanted_pitch_deg, np.degrees(np.arcsin(unit[:, 2])), atol=1e-9)
    # the formation the export flies spans its width (body y: drones 0 and 1 differ only
    # in y) square to the camera's heading, on the camera's left, roofs included
    flown = follower_waypoints(np.zeros((len(look), 3)), look, FORMATION)
    span = flown.points_m[0] - flown.points_m[1]
    span /= np.linalg.norm(span, axis=1, keepdims=True)
    left = np.column_stack([-np.sin(aim.yaw_rad), np.cos(aim.yaw_rad), np.zeros(len(look))])
    np.testing.assert_allclose(span, left, atol=1e-9)


@pytest.mark.parametrize("limits", [(-60.0, 0.0), (-90.0, -20.0)])
def test_camera_axis_stops_at_the_gimbal_limits(limits):
    lo, hi = limits
    look = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # -90, -45, 0 deg
    aim, axis = _aimed_axes(look, pitch_min_deg=lo, pitch_max_deg=hi)
    want = np.array([-90.0, -45.0, 0.0])
    got = np.clip(want, lo, hi)
    assert aim.clamped.tolist() == (want != got).tolist()
    np.testing.assert_allclose(np.degrees(np.arcsin(axis[:, 2])), got, atol=1e-9)
    np.testing.assert_allclose(aim.wanted_pitch_deg, want, atol=1e-9)


def test_looking_up_is_clamped_for_the_solo_gimbal():
    look = np.array([[1.0, 0.0, 0.5], [1.0, 0.0, -0.5]])
    aim = aim_along(look, pitch_min_deg=-90.0, pitch_max_deg=0.0)
    assert aim.clamped.tolist() == [True, False]
    assert aim.gimbal_pitch_deg[0] == 0.0
    assert aim.wanted_pitch_deg[0] == pytest.approx(math.degrees(math.atan(0.5)))
    # a gimbal that can look up is not clamped
    assert not aim_along(look, pitch_min_deg=-90.0, pitch_max_deg=30.0).clamped.any()


def test_pitch_sign():
    assert look_pitch_deg(np.array([[0.0, 1.0, -1.0]]))[0] == pytest.approx(-45.0)

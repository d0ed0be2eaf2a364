"""Camera footprint and formation (paper eqs. 1-3) against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.errors import ParamError, PlannerError
from planner.formation import (
    Camera,
    Formation,
    FormationSpec,
    follower_positions,
    formation_frames,
    formation_headings,
    footprint,
    heading_frame,
    make_formation,
)


def test_footprint_hand_values():
    # d = 10, alpha = beta = 90 deg: h = w = 2 * 10 * tan(45 deg) = 20
    h, w = footprint(Camera(alpha_deg=90.0, beta_deg=90.0, distance_m=10.0))
    assert h == pytest.approx(20.0)
    assert w == pytest.approx(20.0)
    # alpha = 60 deg, d = 5: h = 10 tan(30 deg) = 5.7735
    h, _ = footprint(Camera(alpha_deg=60.0, beta_deg=90.0, distance_m=5.0))
    assert h == pytest.approx(10.0 / math.sqrt(3.0))


def test_paper_footprint_48_by_34():
    f = make_formation(Camera(), FormationSpec())
    assert f.footprint_h_m == pytest.approx(18.398, abs=1e-3)
    assert f.footprint_w_m == pytest.approx(24.512, abs=1e-3)
    assert f.w_f_m == pytest.approx(48.0, abs=0.05)
    assert f.h_f_m == pytest.approx(34.0, abs=0.05)


def test_offsets_2x2_from_eq2_eq3():
    cam = Camera(alpha_deg=90.0, beta_deg=90.0, distance_m=10.0)  # h = w = 20
    f = make_formation(cam, FormationSpec(rows=2, cols=2, overlap_w=0.25, overlap_h=0.5))
    # neighbours: (w - w_ij) = 15 apart along y, (h - h_ij) = 10 apart along z
    expected = np.array([[0, 7.5, 5.0], [0, -7.5, 5.0], [0, 7.5, -5.0], [0, -7.5, -5.0]])
    np.testing.assert_allclose(f.offsets_m, expected)
    assert f.w_f_m == pytest.approx(2 * 20 - 5.0)
    assert f.h_f_m == pytest.approx(2 * 20 - 10.0)
    assert f.n_uav == 4


def test_single_uav_and_3x1():
    cam = Camera(alpha_deg=90.0, beta_deg=90.0, distance_m=10.0)
    one = make_formation(cam, FormationSpec(rows=1, cols=1))
    np.testing.assert_allclose(one.offsets_m, [[0, 0, 0]])
    assert one.w_f_m == pytest.approx(20.0) and one.h_f_m == pytest.approx(20.0)
    col = make_formation(cam, FormationSpec(rows=3, cols=1, overlap_h=0.1))
    np.testing.assert_allclose(col.offsets_m[:, 2], [18.0, 0.0, -18.0])
    assert col.h_f_m == pytest.approx(3 * 20 - 2 * 2.0)


def test_followers_turn_with_the_heading():
    f = make_formation(Camera(), FormationSpec())
    leader = np.array([[10.0, 20.0, 30.0]])
    # looking along +y: the body's left (+y_body) is world -x
    pos = follower_positions(leader, np.array([[0.0, 1.0, 0.0]]), f)[0]
    assert pos[0, 0] < leader[0, 0] and pos[1, 0] > leader[0, 0]
    np.testing.assert_allclose(pos[:, 1], leader[0, 1])
    np.testing.assert_allclose(np.linalg.norm(pos - leader, axis=1), np.linalg.norm(f.offsets_m, axis=1))
    # straight down: heading 0, body x = world x
    np.testing.assert_allclose(heading_frame(np.array([[0.0, 0.0, -1.0]]))[0], np.eye(3))


@pytest.mark.parametrize(
    "cls, kwargs, field",
    [
        (FormationSpec, {"overlap_w": 1.0}, "overlap_w"),
        (FormationSpec, {"overlap_h": -0.1}, "overlap_h"),
        (FormationSpec, {"rows": 0}, "rows"),
        (FormationSpec, {"cols": 2.5}, "cols"),
        (Camera, {"distance_m": 0.0}, "distance_m"),
        (Camera, {"distance_m": -5.0}, "distance_m"),
        (Camera, {"alpha_deg": 180.0}, "alpha_deg"),
    ],
)
def test_invalid_parameters(cls, kwargs, field):
    with pytest.raises(ParamError) as e:
        cls(**kwargs)
    assert e.value.field == field
    assert "must be" in str(e.value)


@pytest.mark.parametrize(
    "prev_deg, roof_deg", [(0.0, 0.0), (89.0, 0.0), (90.0, 0.0), (91.0, 180.0), (180.0, 180.0), (-100.0, 180.0)]
)
def test_roof_heading_is_the_previous_one_snapped_to_the_tile_axis(prev_deg, roof_deg):
    psi = math.radians(prev_deg)
    look = np.array([[math.cos(psi), math.sin(psi), 0.0], [0.0, 0.0, -1.0]])
    yaw = formation_headings(look)
    assert yaw[0] == pytest.approx(math.atan2(math.sin(psi), math.cos(psi)))
    assert math.cos(yaw[1] - math.radians(roof_deg)) == pytest.approx(1.0)


@pytest.mark.parametrize("elev_deg", [0.0, -30.0, -90.0, 45.0])
def test_tilted_frame_forward_is_the_look(elev_deg):
    th = math.radians(elev_deg)
    look = np.array([[0.6 * math.cos(th), 0.8 * math.cos(th), math.sin(th)]])
    ff = formation_frames(look)
    R = ff.frames[0]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[:, 0], look[0], atol=1e-12)
    assert ff.pitch_deg[0] == pytest.approx(elev_deg)
    # untilted: body z stays up
    np.testing.assert_allclose(formation_frames(look, tilt=False).frames[0][:, 2], [0, 0, 1], atol=1e-12)


def test_formation_carries_the_camera_of_its_footprints():
    cam = Camera(alpha_deg=60.0, beta_deg=90.0, distance_m=12.5)
    f = make_formation(cam, FormationSpec())
    assert f.camera is cam and f.distance_m == 12.5
    assert (f.footprint_h_m, f.footprint_w_m) == footprint(cam)
    bare = Formation(footprint_h_m=9.0, footprint_w_m=13.0, h_f_m=17.0, w_f_m=25.0, offsets_m=np.zeros((1, 3)))
    assert bare.camera is None and bare.n_uav == 1  # a hand-built formation (mission tests) still works
    with pytest.raises(PlannerError, match="no camera"):
        _ = bare.distance_m

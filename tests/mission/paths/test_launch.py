"""Launch: the default home beside the model, where the home comes from, the launch row."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from _mission_box import box_plan

from mission.config.params import MissionParams
from mission.errors import MissionError
from mission.paths.launch import (
    Home,
    default_home,
    launch_points,
    plan_home,
    resolve_home,
)


def _l_shape():
    """An L-shaped building off the origin: two boxes, 30 x 10 and 10 x 30, on z = 2."""
    a = trimesh.creation.box(extents=(30.0, 10.0, 20.0))
    a.apply_translation((115.0, -45.0, 12.0))
    b = trimesh.creation.box(extents=(10.0, 30.0, 40.0))
    b.apply_translation((105.0, -35.0, 22.0))
    return trimesh.util.concatenate([a, b])  # x 100..130, y -50..-20, z 2..42


@pytest.mark.parametrize("clearance_m", [0.0, 15.0, 40.0])
def test_default_home_is_the_clearance_west_of_the_footprint(clearance_m):
    home = default_home(_l_shape(), MissionParams(launch_clearance_m=clearance_m))
    np.testing.assert_allclose(home, [100.0 - clearance_m, -35.0, 2.0], atol=1e-9)
    # no vertex of the model is closer than the clearance, horizontally
    xy = _l_shape().vertices[:, :2]
    assert np.linalg.norm(xy - home[:2], axis=1).min() >= clearance_m - 1e-9


def test_default_home_of_a_point_cloud_and_of_nothing():
    cloud = trimesh.PointCloud(np.array([[0.0, 0.0, 1.0], [10.0, 4.0, 3.0]]))
    np.testing.assert_allclose(default_home(cloud, MissionParams()), [-15.0, 2.0, 1.0])
    with pytest.raises(MissionError, match="no finite vertices"):
        default_home(trimesh.PointCloud(np.zeros((0, 3))), MissionParams())


def test_resolve_home_prefers_the_scenario():
    mesh = _l_shape()
    assert resolve_home(mesh, MissionParams()).source == "default beside the model"
    h = resolve_home(mesh, MissionParams(home_m=(1.0, 2.0, 3.0)))
    assert h.source == "mission.home_m" and h.position_m.tolist() == [1.0, 2.0, 3.0]


def test_plan_home_names_where_the_plans_home_came_from(caplog):
    plan = box_plan()
    mp = MissionParams(launch_clearance_m=12.0)
    no_home = plan_home(plan, mp)  # a hand-made plan without one: the default
    assert no_home.source == "default beside the model" and no_home.position_m.tolist() == [-22.0, 0.0, 0.0]
    same = plan_home(dataclasses.replace(plan, home_m=np.array([-22.0, 0.0, 0.0])), mp)
    assert same.source == "default beside the model"
    other = plan_home(dataclasses.replace(plan, home_m=np.array([50.0, 5.0, 0.0])), mp)
    assert other.source == "plan.home_m" and other.position_m.tolist() == [50.0, 5.0, 0.0]
    given = dataclasses.replace(mp, home_m=(-60.0, 0.0, 0.0))
    assert plan_home(dataclasses.replace(plan, home_m=np.array([-60.0, 0.0, 0.0])), given).source == "mission.home_m"
    won = plan_home(dataclasses.replace(plan, home_m=np.array([50.0, 5.0, 0.0])), given)
    assert won.source == "mission.home_m" and won.position_m.tolist() == [-60.0, 0.0, 0.0]
    assert "differs from the plan's home" in caplog.text


def test_home_is_validated():
    with pytest.raises(MissionError, match="home source"):
        Home(np.zeros(3), "somewhere")
    with pytest.raises(MissionError, match="one finite point"):
        Home(np.array([0.0, np.nan, 0.0]), "plan.home_m")


def test_line_faces_the_model_and_keeps_the_drones_in_the_order_they_go():
    home = np.array([-25.0, 0.0, 0.0])
    first = np.array([[30.0, 10.0, 20.0], [30.0, -10.0, 20.0], [30.0, 12.0, 5.0], [30.0, -12.0, 5.0]])
    pts = launch_points(home, first, np.zeros(2), MissionParams(launch_spacing_m=6.0), 4)
    np.testing.assert_allclose(pts[:, [0, 2]], np.broadcast_to([-25.0, 0.0], (4, 2)))  # a row across +x
    np.testing.assert_allclose(np.sort(pts[:, 1]), [-9.0, -3.0, 3.0, 9.0])
    # sorted along the row like their first slots: no two transit legs cross
    assert np.argsort(pts[:, 1]).tolist() == np.argsort(first[:, 1]).tolist()
    np.testing.assert_allclose(pts.mean(axis=0), home)


def test_grid_is_centred_and_spaced():
    home = np.array([0.0, -40.0, 1.0])
    first = np.array([[5.0, 0.0, 9.0], [-5.0, 0.0, 9.0], [5.0, 0.0, 1.0], [-5.0, 0.0, 1.0]])
    pts = launch_points(home, first, np.zeros(2), MissionParams(launch_layout="grid", launch_spacing_m=4.0), 4)
    np.testing.assert_allclose(pts.mean(axis=0), home)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    assert d[d > 0].min() == pytest.approx(4.0)
    assert sorted(map(tuple, np.round(pts[:, :2] - home[:2], 9))) == [(-2.0, -2.0), (-2.0, 2.0), (2.0, -2.0), (2.0, 2.0)]


def test_explicit_launch_points_override_and_must_match_the_drones():
    pts = ((0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (10.0, 0.0, 0.0), (15.0, 0.0, 0.0))
    got = launch_points(np.zeros(3), np.zeros((4, 3)), np.ones(2), MissionParams(launch_points_m=pts), 4)
    np.testing.assert_array_equal(got, np.array(pts))
    with pytest.raises(MissionError, match="must give 3 points"):
        launch_points(np.zeros(3), np.zeros((3, 3)), np.ones(2), MissionParams(launch_points_m=pts), 3)

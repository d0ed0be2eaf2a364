"""Coverage estimate: occlusion, fractions, seeding, the flown roof layout."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from planner.coverage import CoverageParams, estimate_coverage, sample_surface
from planner.errors import ParamError, PlannerError
from planner.formation import Camera, FormationSpec, make_formation
from planner.model_io import ModelSpec, load_model
from planner.raycast import SegmentIndex

CAM = Camera()
FORM = make_formation(CAM, FormationSpec())
PARAMS = CoverageParams(samples=4000)


def _ring_of_viewpoints(half, z, d):
    """Viewpoints d in front of each side of a square block of half-width ``half``."""
    pts, looks = [], []
    for nx, ny in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        for s in np.linspace(-half + 10, half - 10, 3):
            p = np.array([nx * (half + d) + (s if ny else 0), ny * (half + d) + (s if nx else 0), z])
            pts.append(p)
            looks.append([-nx, -ny, 0.0])
    return np.array(pts), np.array(looks, float)


def test_walls_seen_from_all_around_are_covered():
    block = trimesh.creation.box(extents=(40, 40, 30)).apply_translation([0, 0, 15])
    pts, looks = _ring_of_viewpoints(20.0, 15.0, CAM.distance_m)
    cov = estimate_coverage(block, pts, looks, FORM, PARAMS, rng=np.random.default_rng(0))
    assert cov["vertical"] > 0.95
    assert cov["upward"] < 0.05  # the roof is not seen from the side
    assert cov["downward"] is None  # the floor is on the ground and left out
    none = estimate_coverage(block, np.zeros((0, 3)), np.zeros((0, 3)), FORM, PARAMS,
                             rng=np.random.default_rng(0))
    assert none["overall"] == 0.0


def test_occluded_block_is_not_covered():
    block = trimesh.creation.box(extents=(40, 40, 30)).apply_translation([0, 0, 15])
    screen = trimesh.creation.box(extents=(1, 80, 60)).apply_translation([30, 0, 30])  # between
    scene = trimesh.util.concatenate([block, screen])
    p = np.array([[20.0 + CAM.distance_m, 0, 15]])
    look = np.array([[-1.0, 0, 0]])
    cov_free = estimate_coverage(block, p, look, FORM, PARAMS, rng=np.random.default_rng(0))
    idx = SegmentIndex(scene.triangles)
    cov_hidden = estimate_coverage(block, p, look, FORM, PARAMS, rng=np.random.default_rng(0), index=idx)
    assert cov_free["vertical"] > 0.1
    assert cov_hidden["vertical"] == 0.0


def test_same_seed_same_estimate():
    mesh = load_model(ModelSpec(procedural="small_tower"))
    pts, looks = _ring_of_viewpoints(20.0, 17.0, CAM.distance_m)
    pts[:, :2] += 20.0
    a = estimate_coverage(mesh, pts, looks, FORM, PARAMS, rng=np.random.default_rng(7))
    b = estimate_coverage(mesh, pts, looks, FORM, PARAMS, rng=np.random.default_rng(7))
    assert a == b


def test_samples_are_area_weighted():
    mesh = trimesh.creation.box(extents=(100, 1, 1))
    pts, normals, _ = sample_surface(mesh, 20000, np.random.default_rng(0))
    big = np.abs(normals[:, 0]) < 0.5
    assert big.mean() == pytest.approx(400 / 402, abs=0.01)
    assert np.allclose(np.abs(pts).max(axis=0), [50, 0.5, 0.5])


@pytest.mark.parametrize("kwargs, field", [({"samples": 10}, "samples"), ({"max_range_factor": 0.5}, "max_range_factor"),
                                           ({"max_incidence_deg": 0}, "max_incidence_deg")])
def test_invalid_params(kwargs, field):
    with pytest.raises(ParamError) as e:
        CoverageParams(**kwargs)
    assert e.value.field == field


def test_roof_coverage_is_the_flown_layout_and_does_not_depend_on_the_order():
    """Over a roof the formation lies flat at d (tilted frame, as flown): it sees h_f x w_f
    of the roof, more than the upright layout's h x w_f; and the roof's heading (previous
    one snapped to 0 / pi) gives the same estimate whichever wall came before."""
    from planner.formation import follower_positions

    roof = trimesh.creation.box(extents=(200, 200, 2)).apply_translation([0, 0, -1])
    top = np.array([[0.0, 0.0, CAM.distance_m]])
    down = np.array([[0.0, 0.0, -1.0]])
    cams = follower_positions(top, down, FORM)[0]
    np.testing.assert_allclose(cams[:, 2], CAM.distance_m)  # flat, every camera at d
    params = CoverageParams(samples=20000)
    cov = estimate_coverage(roof, top, down, FORM, params, rng=np.random.default_rng(1))
    seen = cov["upward"] * 200 * 200
    assert seen == pytest.approx(FORM.h_f_m * FORM.w_f_m, rel=0.1)
    walls = [np.array([[150.0, 0.0, 5.0]]), np.array([[0.0, 150.0, 5.0]])]
    wall_looks = [np.array([[-1.0, 0.0, 0.0]]), np.array([[0.0, -1.0, 0.0]])]  # far off: see nothing
    covs = []
    for w, wl in zip(walls, wall_looks):
        pts, looks = np.vstack([w, top]), np.vstack([wl, down])
        covs.append(estimate_coverage(roof, pts, looks, FORM, params, rng=np.random.default_rng(1))["upward"])
    assert covs[0] == covs[1] == cov["upward"]


def test_field_of_view_and_range_come_from_the_formations_camera():
    block = trimesh.creation.box(extents=(40, 40, 30)).apply_translation([0, 0, 15])
    p = np.array([[20.0 + CAM.distance_m, 0, 15]])
    look = np.array([[-1.0, 0, 0]])
    narrow = make_formation(Camera(alpha_deg=20.0, beta_deg=20.0), FormationSpec())
    wide = estimate_coverage(block, p, look, FORM, PARAMS, rng=np.random.default_rng(0))
    slim = estimate_coverage(block, p, look, narrow, PARAMS, rng=np.random.default_rng(0))
    assert 0.0 < slim["vertical"] < wide["vertical"]  # the narrower camera sees less of the wall
    far = make_formation(Camera(distance_m=40.0), FormationSpec())
    assert estimate_coverage(block, p, look, far, PARAMS, rng=np.random.default_rng(0))["max_range_m"] == 1.5 * 40.0
    with pytest.raises(PlannerError, match="no camera"):
        estimate_coverage(block, p, look, dataclasses.replace(FORM, camera=None), PARAMS, rng=np.random.default_rng(0))


def test_each_camera_is_counted_along_its_own_axis():
    from planner.coverage import camera_coverage
    from planner.formation import body_frames

    block = trimesh.creation.box(extents=(40, 40, 30)).apply_translation([0, 0, 15])
    cam = np.array([[20.0 + CAM.distance_m, 30.0, 15.0]])  # beside the east wall's end
    along = body_frames(np.array([np.pi]), np.array([0.0]))  # the parallel camera: looking west
    away = body_frames(np.array([0.0]), np.array([0.0]))  # looking east, away from the block
    yaw_to = np.arctan2(-30.0, -(20.0 + CAM.distance_m))  # turned onto the block's centre
    turned = body_frames(np.array([yaw_to]), np.array([0.0]))
    cov = {name: camera_coverage(block, cam, fr, CAM, PARAMS, rng=np.random.default_rng(0))["vertical"]
           for name, fr in (("along", along), ("away", away), ("turned", turned))}
    assert cov["away"] == 0.0
    assert cov["turned"] > cov["along"] > 0.0

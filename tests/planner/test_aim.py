"""Per-drone aim on small generated shapes: each camera perpendicular to its own patch.

Every case runs the real ray caster on a small watertight mesh; the expected geometry
comes from the shape itself (a column's axis, a sphere's centre, a roof plane's
normal), never from the code under test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from _launch import west_home
from _shapes import box, column, dome, house

from planner.aim import (
    SEPARATION_MARGIN_M,
    SLIDE_SEPARATION_MARGIN_M,
    AimLimits,
    AimParams,
    aim_cameras,
)
from planner.coverage import CoverageParams
from planner.errors import ParamError
from planner.footprint import surface_samples, triangle_normals
from planner.formation import Camera, Formation, FormationSpec, make_formation
from planner.pipeline import (
    aim_stage,
    build_formation,
    leg_costs,
    make_viewpoints,
    order_viewpoints,
    prepare_model,
)
from planner.raycast import SegmentIndex
from planner.routing import RoutingParams
from planner.solve import SolverParams
from planner.viewpoints import ViewpointParams

CAMERA = Camera()
D = CAMERA.distance_m
FORMATION = make_formation(CAMERA, FormationSpec())


def _aim(mesh, leader, look, *, formation=FORMATION, params=AimParams(), limits=AimLimits(), distance_m=None,
         floor_z_m=-math.inf):
    index = SegmentIndex(mesh.triangles)
    samples = surface_samples(mesh, formation.camera, np.random.default_rng(3))
    return aim_cameras(index, triangle_normals(index), samples, np.asarray(leader, float), np.asarray(look, float),
                       formation, params, limits=limits, distance_m=distance_m, floor_z_m=floor_z_m)


def _ring(radius_m: float, z_m: float, n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Leader viewpoints on a horizontal circle around the z axis, looking at it."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False) + 0.3
    out = np.column_stack([np.cos(a), np.sin(a), np.zeros(n)])
    return out * radius_m + [0.0, 0.0, z_m], -out


def _line_gap(p: np.ndarray, axis: np.ndarray, q: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Distance between the lines p + t axis (k, 3 each) and q + s direction (3,)."""
    n = np.cross(axis, direction)
    return np.abs(np.einsum("ki,ki->k", p - q, n)) / np.linalg.norm(n, axis=1)


def test_column_every_follower_looks_at_its_axis_square_to_the_surface():
    mesh = column(radius_m=5.0, height_m=40.0)
    leader, look = _ring(5.0 + D, 20.0)
    aim = _aim(mesh, leader, look)
    pos, axes = aim.positions_m.reshape(-1, 3), aim.axes.reshape(-1, 3)
    assert aim.photo.all() and aim.axis_hit.all()
    assert _line_gap(pos, axes, np.zeros(3), np.array([0.0, 0.0, 1.0])).max() < 1.0
    assert np.nanmax(aim.incidence_deg) < 10.0
    # the paper's parallel cameras, 11.7 m to the side of a 10 m column, all miss it
    assert not aim.parallel["axis_hit"].any()
    # kept near d from the surface it photographs
    np.testing.assert_allclose(aim.distance_m, D, atol=1.5)


def test_flat_wall_wider_than_the_formation_keeps_the_parallel_aim():
    mesh = box((200.0, 10.0, 80.0))  # the face y = -5 is 200 m x 80 m
    leader = np.array([[10.0, -5.0 - D, 40.0], [-30.0, -5.0 - D, 30.0]])
    look = np.array([[0.0, 1.0, 0.0]] * 2)
    aim = _aim(mesh, leader, look)
    assert aim.photo.all() and aim.axis_hit.all()
    np.testing.assert_allclose(aim.axes, np.broadcast_to(look[:, None, :], aim.axes.shape), atol=math.radians(0.5))
    np.testing.assert_allclose(aim.positions_m, aim.slots_m, atol=0.05)
    np.testing.assert_allclose(aim.incidence_deg, 0.0, atol=0.5)


def test_dome_cameras_look_at_its_centre():
    mesh = dome(radius_m=15.0)
    leader, look = _ring(15.0 + D, 10.0)  # the lower cameras 2 m above the ground
    aim = _aim(mesh, leader, look)
    pos, axes = aim.positions_m.reshape(-1, 3), aim.axes.reshape(-1, 3)
    assert aim.photo.all() and aim.axis_hit.all()
    # a sphere's normals all pass through its centre (its 7.5 deg facets: within 4 deg)
    to_centre = -pos / np.linalg.norm(pos, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(np.einsum("ki,ki->k", axes, to_centre), -1, 1))).max() < 4.0
    assert np.nanmax(aim.incidence_deg) < 10.0
    assert np.median(aim.parallel["incidence_deg"][aim.parallel["axis_hit"]]) > 20.0  # the paper's cameras: slanted


def test_pitched_roof_each_camera_square_to_the_roof_plane_under_it():
    pitch = 20.0
    mesh = house(pitch_deg=pitch)
    ridge = float(mesh.bounds[1, 2])
    aim = _aim(mesh, [[0.0, 0.0, ridge + D]], [[0.0, 0.0, -1.0]])
    # heading 0 over a roof: the formation's "up" axis is +x, its "left" +y, so two
    # cameras are over each roof plane (x < 0 and x > 0)
    side = np.sign(aim.slots_m[0, :, 0])
    assert (side != 0).all() and aim.photo.all() and aim.axis_hit.all()
    s, c = math.sin(math.radians(pitch)), math.cos(math.radians(pitch))
    for i in range(4):
        inward = np.array([-side[i] * s, 0.0, -c])  # minus the normal of the plane under camera i
        assert np.degrees(np.arccos(np.clip(aim.axes[0, i] @ inward, -1, 1))) < 3.0
        assert aim.pitch_deg[0, i] == pytest.approx(-(90.0 - pitch), abs=3.0)
    assert np.nanmax(aim.incidence_deg) < 5.0
    np.testing.assert_allclose(aim.parallel["incidence_deg"], pitch, atol=0.5)  # straight down: the roof's pitch


def test_a_camera_whose_footprint_holds_no_structure_takes_no_photo():
    # a slim pillar and a formation 70 m wide: the outer cameras' footprints (cast to 2 d)
    # hold nothing, the inner ones see the pillar
    mesh = column(radius_m=1.5, height_m=30.0, sections=16)
    offsets = np.array([[0.0, 35.0, 0.0], [0.0, 3.0, 0.0], [0.0, -3.0, 0.0], [0.0, -35.0, 0.0]])
    wide = Formation(footprint_h_m=18.4, footprint_w_m=24.5, h_f_m=18.4, w_f_m=94.5, offsets_m=offsets, camera=CAMERA)
    aim = _aim(mesh, [[-1.5 - D, 0.0, 15.0]], [[1.0, 0.0, 0.0]], formation=wide)
    assert aim.photo.tolist() == [[False, True, True, False]]
    # a camera without a photo flies its slot along the leader's look
    np.testing.assert_allclose(aim.positions_m[0, [0, 3]], aim.slots_m[0, [0, 3]])
    np.testing.assert_allclose(aim.axes[0, [0, 3]], [[1.0, 0.0, 0.0]] * 2, atol=1e-12)
    rep = aim.report()
    assert rep["no_structure"] == 2 and rep["photos"] == 2
    assert rep["no_structure_at"] == [{"order_pos": 0, "slot": 0}, {"order_pos": 0, "slot": 3}]
    # the paper's mode keeps a photo everywhere
    par = _aim(mesh, [[-1.5 - D, 0.0, 15.0]], [[1.0, 0.0, 0.0]], formation=wide, params=AimParams(mode="parallel"))
    assert par.photo.all() and par.report()["no_structure"] == 0


@pytest.mark.parametrize("pitch_min", [-60.0, -80.0])
def test_the_camera_pitch_stays_in_the_gimbal_range(pitch_min):
    mesh = house(pitch_deg=20.0)
    ridge = float(mesh.bounds[1, 2])
    aim = _aim(mesh, [[0.0, 0.0, ridge + D]], [[0.0, 0.0, -1.0]], limits=AimLimits(pitch_min_deg=pitch_min))
    assert (aim.pitch_deg >= pitch_min - 1e-9).all() and (aim.pitch_deg <= 0.0).all()
    assert (np.degrees(np.arcsin(aim.axes[..., 2])) >= pitch_min - 1e-9).all()


def test_moves_keep_d_and_never_enter_the_clearance():
    mesh = column(radius_m=5.0, height_m=40.0)
    leader, look = _ring(5.0 + D, 20.0)

    def exact_distance(p):  # to the column's side (the cameras are level with it)
        return np.hypot(p[:, 0], p[:, 1]) - 5.0

    free = _aim(mesh, leader, look, distance_m=exact_distance)
    assert free.moved_m.max() > 1.0 and not free.clearance_limited.any()
    np.testing.assert_allclose(free.distance_m, D, atol=1.5)
    # a clearance wider than d: no camera may come closer than 21 m to the column
    tight = _aim(mesh, leader, look, distance_m=exact_distance, limits=AimLimits(clearance_m=21.0))
    got = exact_distance(tight.positions_m.reshape(-1, 3))
    assert got.min() >= min(21.0, exact_distance(tight.slots_m.reshape(-1, 3)).min()) - 1e-9
    assert tight.clearance_limited.any()
    # no move at all: every camera stays on its slot and only turns
    still = _aim(mesh, leader, look, params=AimParams(keep_distance=False))
    np.testing.assert_allclose(still.positions_m, still.slots_m)


def test_moves_keep_the_cameras_apart():
    mesh = dome(radius_m=15.0)
    leader, look = _ring(15.0 + D, 10.0)
    aim = _aim(mesh, leader, look, limits=AimLimits(min_separation_m=16.0))
    p = aim.positions_m
    gap = np.linalg.norm(p[:, :, None] - p[:, None, :], axis=3)[:, ~np.eye(4, dtype=bool)]
    slots = np.linalg.norm(aim.slots_m[:, :, None] - aim.slots_m[:, None, :], axis=3)[:, ~np.eye(4, dtype=bool)]
    # the formation's 15.6 m vertical pairs stay as far apart as they were
    assert (gap >= np.minimum(slots, 17.0) - 1e-9).all()


def test_aim_params_are_validated():
    with pytest.raises(ParamError, match="mode"):
        AimParams(mode="sideways")
    with pytest.raises(ParamError, match="iterations"):
        AimParams(iterations=0)
    with pytest.raises(ParamError, match="pitch_max_deg"):
        AimLimits(pitch_min_deg=0.0, pitch_max_deg=-10.0)


@pytest.fixture(scope="module")
def house_plan():
    """The pitched-roof house of the bench (20 m x 30 m, 8 m eaves, 20 deg roof) through the
    planner's own stages at the paper's spacing: viewpoints, leg costs, order, aim."""
    mesh = house(pitch_deg=20.0)
    model = prepare_model(mesh, proxy_max_faces=CoverageParams().proxy_max_faces)
    formation = build_formation(CAMERA, FormationSpec())
    vps = make_viewpoints(model, formation, ViewpointParams(), rng=np.random.default_rng(5))
    solver = SolverParams(name="aco", aco_iterations=30, runs=1)
    costs = leg_costs(model, formation, vps, RoutingParams(), w1=solver.w1, w2=solver.w2,
                      home_m=west_home(mesh, D))
    order = order_viewpoints(vps, costs, solver, solvers=["aco"])
    limits = AimLimits()

    def run(params=None):
        return aim_stage(model, formation, vps, costs, order, params or AimParams(), limits=limits).aim

    return {"mesh": mesh, "run": run, "limits": limits}


def test_house_photos_meet_the_issue_target_with_the_paper_spacing(house_plan):
    aim = house_plan["run"]()
    rep = aim.report()
    # issue 13: at least 80 % of the photos' axes on the structure, median incidence <= 10 deg
    assert rep["photos"] >= 0.9 * rep["cameras"]
    assert rep["photos_axis_on_structure"] >= 0.8
    assert rep["photos_incidence_median_deg"] <= 10.0
    # a camera that only moves along its axis cannot: the upper row looks down at the walls
    along = house_plan["run"](AimParams(slide_factor=0.0)).report()
    assert along["photos_incidence_median_deg"] > 15.0


def test_house_moved_cameras_keep_the_separation_and_the_clearance(house_plan):
    aim, limits = house_plan["run"](), house_plan["limits"]
    still = house_plan["run"](AimParams(slide_factor=0.0))
    p = aim.positions_m
    off = ~np.eye(p.shape[1], dtype=bool)
    gap = np.linalg.norm(p[:, :, None] - p[:, None, :], axis=3)
    assert gap[:, off].min() >= limits.min_separation_m + SEPARATION_MARGIN_M - 1e-9
    # a pair with a slid camera (not where the axis-only aim put it) keeps the wider margin
    slid = np.linalg.norm(p - still.positions_m, axis=2) > 0.5
    pair = (slid[:, :, None] | slid[:, None, :]) & off
    assert pair.any() and gap[pair].min() >= limits.min_separation_m + SLIDE_SEPARATION_MARGIN_M - 1e-9
    # the exact distance to the mesh (not the routing field the aim used)
    _, dist, _ = trimesh.proximity.closest_point(house_plan["mesh"], p.reshape(-1, 3))
    assert dist.min() >= limits.clearance_m
    assert not house_plan["mesh"].contains(p.reshape(-1, 3)).any()
    # no camera more than d from its slot; the upper row did move (the eaves are 10 m below it)
    assert (aim.moved_m <= D + 1e-6).all() and aim.moved_m.max() > 5.0


def test_the_slide_guard_undoes_a_viewpoint_whose_slides_lose_surface(house_plan):
    from planner.aim import guard_slides

    slid, still = house_plan["run"](), house_plan["run"](AimParams(slide_factor=0.0))
    assert slid.slide_state is not None and (slid.slide_state == 1).sum() >= 4  # the house keeps its slides
    assert slid.report()["slide_viewpoints"]["undone"] == 0
    # two viewpoints alone (nothing else sees their surface): at the first the "slid"
    # cameras turned to the sky and see nothing, the second did not slide at all
    k = np.flatnonzero(slid.slide_state == 1)[:2]
    still2 = still.subset(k)
    sky = still2.pitch_deg.copy()
    sky[0] = 60.0
    blind = dataclasses.replace(still2, pitch_deg=sky, positions_m=slid.positions_m[k])
    blind = dataclasses.replace(blind, positions_m=np.where(np.arange(2)[:, None, None] == 0, blind.positions_m,
                                                            still2.positions_m))
    mesh = house_plan["mesh"]
    index = SegmentIndex(mesh.triangles)
    samples = surface_samples(mesh, CAMERA, np.random.default_rng(3))
    out = guard_slides(blind, still2, samples, index, CAMERA, max_loss=0.02)
    assert out.slide_state.tolist() == [2, 0]
    np.testing.assert_allclose(out.pitch_deg, still2.pitch_deg)
    np.testing.assert_allclose(out.positions_m, still2.positions_m)
    assert out.report()["slide_viewpoints"] == {"kept": 0, "undone": 1}
    # a guard that allows any loss keeps it
    assert guard_slides(blind, still2, samples, index, CAMERA, max_loss=1.0).slide_state.tolist() == [1, 0]

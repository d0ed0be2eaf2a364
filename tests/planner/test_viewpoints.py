"""Viewpoints (paper eqs. 4-6): distance and look, clusters per block, odd models."""

from __future__ import annotations

import dataclasses
import inspect
import math

import numpy as np
import pytest
import trimesh

from planner.coverage import CoverageParams, estimate_coverage
from planner.errors import ParamError, PlannerError
from planner.formation import Camera, FormationSpec, follower_positions, make_formation
from planner.mesh import clean_mesh
from planner.model_io import ModelSpec, load_model
from planner.procedural import box_union
from planner.slicing import section_samples, slice_heights
from planner.viewpoints import ViewpointParams, downsample_contour, generate_viewpoints

D = 20.0
FORMATION = make_formation(Camera(distance_m=D), FormationSpec())


@pytest.fixture(scope="module")
def twin():
    return load_model(ModelSpec(procedural="twin_tower"))


@pytest.fixture(scope="module")
def twin_vps(twin):
    return generate_viewpoints(twin, FORMATION, ViewpointParams(), rng=np.random.default_rng(0))


def _look_hits(mesh, vps):
    """Distance along each look vector to the first surface hit (inf if none)."""
    ray = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
    loc, idx, _ = ray.intersects_location(vps.positions_m, vps.look, multiple_hits=False)
    dist = np.full(len(vps), np.inf)
    dist[idx] = np.linalg.norm(loc - vps.positions_m[idx], axis=1)
    return dist


def _check_distance_and_look(mesh, vps):
    assert len(vps) > 0
    np.testing.assert_allclose(np.linalg.norm(vps.look, axis=1), 1.0)
    dist = _look_hits(mesh, vps)
    # the camera looks at the surface and it is d away (within the clearance slack)
    assert np.isfinite(dist).all()
    assert np.median(np.abs(dist - D)) < 0.05 * D
    assert ((dist > 0.85 * D) & (dist < 1.05 * D)).mean() > 0.95
    # nothing is closer than 0.9 d (up to the clearance samples' spacing)
    closest, _, _ = trimesh.proximity.closest_point(mesh, vps.positions_m)
    gap = np.linalg.norm(closest - vps.positions_m, axis=1)
    assert gap.min() > 0.9 * D - 1.0


def test_twin_tower_viewpoints_at_d_and_looking_at_the_surface(twin, twin_vps):
    _check_distance_and_look(twin, twin_vps)
    side = ~twin_vps.roof
    assert np.abs(twin_vps.look[side, 2]).max() < 1e-9  # horizontal looks on walls
    np.testing.assert_allclose(twin_vps.look[twin_vps.roof], [[0, 0, -1]] * int(twin_vps.roof.sum()))


@pytest.mark.parametrize("mode", ["full", "paper"])
def test_dbscan_separates_the_two_towers_below_and_above_the_bridge(twin, twin_vps, mode):
    vps = twin_vps if mode == "full" else generate_viewpoints(
        twin, FORMATION, ViewpointParams(mode=mode), rng=np.random.default_rng(0))
    heights = vps.heights_m
    bridged = 0
    for j, z in enumerate(heights):
        sel = (vps.layer == j) & ~vps.roof
        n_clusters = len(np.unique(vps.cluster[sel]))
        if z < 290.0 or 360.0 < z < 600.0 - FORMATION.h_f_m / 2:
            assert n_clusters == 2, f"slice at {z:.1f} m"
            # one cluster per tower: tower 1 at y < 90 + d, tower 2 beyond the gap
            ys = [vps.positions_m[sel & (vps.cluster == c), 1] for c in np.unique(vps.cluster[sel])]
            assert sorted(float(np.median(y) < 121.3) for y in ys) == [0.0, 1.0]
        if 310.0 < z < 340.0:  # at the bridge: one joined block
            assert n_clusters == 1
            bridged += 1
    assert bridged == 1  # the slicing plane through the bridge exists and joins the towers


def test_paper_mode_has_no_roof_and_fewer_points(twin, twin_vps):
    paper = generate_viewpoints(twin, FORMATION, ViewpointParams(mode="paper"), rng=np.random.default_rng(0))
    assert not paper.roof.any() and twin_vps.roof.any()
    assert len(paper) < len(twin_vps)
    # the paper's slice planes (text before eq. 5): from min z + h_f/2 in steps of delta_h, not above max z - h_f/2
    h_f = FORMATION.h_f_m
    np.testing.assert_allclose(paper.heights_m[:2], [h_f / 2, 1.5 * h_f])
    assert paper.heights_m[-1] <= 669.75 - h_f / 2


def test_slice_heights():
    np.testing.assert_allclose(slice_heights(0, 100, 34, 34, mode="paper"), [17, 51])
    full = slice_heights(0, 100, 34, 34)
    assert full[0] == 17 and full[-1] == pytest.approx(83) and np.diff(full).max() <= 34
    np.testing.assert_allclose(slice_heights(0, 20, 34, 30), [10.0])  # lower than h_f: one layer


def test_low_structure_gets_one_layer():
    low = box_union([(0, 30, 0, 20, 0, 8.0)])
    vps = generate_viewpoints(low, FORMATION, ViewpointParams(mode="paper"), rng=np.random.default_rng(0))
    assert len(np.unique(vps.layer)) == 1 and len(vps) >= 4
    np.testing.assert_allclose(vps.heights_m, [4.0])  # the plane at mid-height...
    # ...but flown high enough that the lower row (7.8 m below the leader) stays 3 m up
    low_row = -FORMATION.offsets_m[:, 2].min()
    assert low_row > 4.0
    np.testing.assert_allclose(vps.positions_m[:, 2], 3.0 + low_row)
    fol = follower_positions(vps.positions_m, vps.look, FORMATION)
    assert fol[:, :, 2].min() == pytest.approx(3.0)
    assert vps.height_report["lifted"] == len(vps) and vps.height_report["floor_z_m"] == 3.0
    # and the lower cameras (footprint half-height h/2) still see the base and the top
    h = FORMATION.footprint_h_m
    assert fol[:, :, 2].min() - h / 2 < 0.0 and fol[:, :, 2].min() + h / 2 > 8.0
    # a lower floor lifts less; the full mode's roof tiles are d above the roof
    vps0 = generate_viewpoints(low, FORMATION, ViewpointParams(mode="paper", min_drone_height_m=0.0),
                               rng=np.random.default_rng(0))
    np.testing.assert_allclose(vps0.positions_m[:, 2], low_row)
    full = generate_viewpoints(low, FORMATION, ViewpointParams(), rng=np.random.default_rng(0))
    assert full.roof.any() and np.allclose(full.positions_m[full.roof, 2], 8.0 + D)
    assert follower_positions(full.positions_m, full.look, FORMATION)[:, :, 2].min() >= 3.0 - 1e-9


@pytest.mark.parametrize("value", [-1.0, 1e4, float("nan")])
def test_min_drone_height_is_validated(value):
    with pytest.raises(ParamError, match="min_drone_height_m"):
        ViewpointParams(min_drone_height_m=value)


def test_low_structure_section_merges_cuts_through_the_height():
    # a deck on two piers, lower than h_f: the mid-height plane cuts only the piers
    bridge = box_union([(0, 100, 0, 12, 20, 24), (10, 14, 4, 8, 0, 20), (86, 90, 4, 8, 0, 20)])
    vps = generate_viewpoints(bridge, FORMATION, ViewpointParams(mode="paper"), rng=np.random.default_rng(0))
    assert vps.height_report["cut_heights_m"] is not None
    side = vps.positions_m
    # viewpoints along the deck's long sides, far from the piers, on both sides
    mid = (side[:, 0] > 30) & (side[:, 0] < 70)
    assert (mid & (side[:, 1] < 0)).any() and (mid & (side[:, 1] > 12)).any()


def test_open_mesh_and_disjoint_parts():
    a = trimesh.creation.box(extents=(30, 30, 60)).apply_translation([0, 0, 30])
    b = trimesh.creation.box(extents=(20, 20, 40)).apply_translation([120, 0, 20])
    keep = a.face_normals[:, 2] < 0.5  # remove the roof and the floor of a
    open_a = trimesh.Trimesh(a.vertices, a.faces[keep])
    mesh = clean_mesh(trimesh.util.concatenate([open_a, b]))
    assert not mesh.is_watertight
    vps = generate_viewpoints(mesh, FORMATION, ViewpointParams(), rng=np.random.default_rng(0))
    _check_distance_and_look(mesh, vps)
    first = vps.layer == 0
    assert len(np.unique(vps.cluster[first])) == 2  # one cluster per part
    # viewpoints all around both parts, none inside the open box
    assert (np.abs(vps.positions_m[:, :2]).max(axis=1) > 15 + 0.9 * D - 1).sum() >= 1
    inside_a = (np.abs(vps.positions_m[:, 0]) < 15) & (np.abs(vps.positions_m[:, 1]) < 15) & ~vps.roof
    assert not inside_a.any()


def test_concave_corner_keeps_clearance():
    l_shape = load_model(ModelSpec(procedural="small_tower"))
    vps = generate_viewpoints(l_shape, FORMATION, ViewpointParams(mode="paper"), rng=np.random.default_rng(0))
    _check_distance_and_look(l_shape, vps)


def test_downsample_contour_spacing():
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = np.column_stack([50 * np.cos(t), 50 * np.sin(t), np.zeros_like(t)])
    keep = downsample_contour(circle, 48.0, closed_tol_m=48.0)
    assert len(keep) == int(np.ceil(2 * np.pi * 50 / 48.0))
    p = circle[keep]
    ang = np.sort(np.arctan2(p[:, 1], p[:, 0]))
    gaps = np.diff(np.append(ang, ang[0] + 2 * np.pi)) * 50
    assert gaps.max() <= 48.0 + 1.0


def test_section_samples_normals_point_out():
    box = trimesh.creation.box(extents=(10, 10, 10))
    pts, n = section_samples(box.vertices, box.faces, box.face_normals, 0.0, 0.5)
    assert len(pts) >= 70
    assert (np.einsum("ij,ij->i", n, pts) > 0).all()
    np.testing.assert_allclose(n[:, 2], 0)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"overlap_w": 1.2}, "overlap_w"), ({"overlap_h": 1.0}, "overlap_h"), ({"mode": "fancy"}, "mode"),
     ({"dbscan_eps_m": 0}, "dbscan_eps_m"), ({"clearance_frac": 1.5}, "clearance_frac"),
     ({"follower_clearance_m": -1.0}, "follower_clearance_m"), ({"follower_clearance_m": float("nan")}, "follower_clearance_m")],
)
def test_invalid_params(kwargs, field):
    with pytest.raises(ParamError) as e:
        ViewpointParams(**kwargs)
    assert e.value.field == field


def _follower_gaps(mesh, vps):
    """Exact distance from each viewpoint's nearest follower to the surface."""
    from planner.formation import follower_positions

    fol = follower_positions(vps.positions_m, vps.look, FORMATION).reshape(-1, 3)
    _, dist, _ = trimesh.proximity.closest_point(mesh, fol)
    return dist.reshape(len(vps), -1).min(axis=1)


def test_followers_keep_their_clearance_at_a_concave_corner():
    # an L: at the inner corner the leader keeps 0.7 d, but a follower 11.7 m to the side does not
    l_shape = box_union([(0, 80, 0, 25, 0, 40), (0, 25, 0, 80, 0, 40)])
    base = ViewpointParams(mode="paper", clearance_frac=0.7)
    off = generate_viewpoints(l_shape, FORMATION, dataclasses.replace(base, follower_clearance_m=0.0),
                              rng=np.random.default_rng(0))
    on = generate_viewpoints(l_shape, FORMATION, base, rng=np.random.default_rng(0))
    assert off.follower_report is None
    assert _follower_gaps(l_shape, off).min() < 5.0  # the case exists without the check
    gaps = _follower_gaps(l_shape, on)
    assert gaps.min() >= 5.0
    rep = on.follower_report
    assert rep["without_check"] == len(off) and rep["without_check_failing"] >= 1
    assert rep["dropped_candidates"] + rep["moved_outward"] >= rep["without_check_failing"]
    # the corner is still inspected: moved, not simply emptied
    assert len(on) >= len(off) - rep["without_check_failing"]


def test_roof_tiles_match_the_flown_formation_footprint():
    # the roof formation lies flat at d with heading 0 or pi: h_f along x, w_f along y
    block = box_union([(0, 60, 0, 90, 0, 30)])
    params = ViewpointParams()
    vps = generate_viewpoints(block, FORMATION, params, rng=np.random.default_rng(0))
    roof = vps.roof
    tile_x = FORMATION.h_f_m * (1 - params.overlap_h)
    tile_y = FORMATION.w_f_m * (1 - params.overlap_w)
    assert tile_x > 1.5 * FORMATION.footprint_h_m  # the case where one camera's footprint differs
    assert roof.sum() == math.ceil(60 / tile_x) * math.ceil(90 / tile_y)
    np.testing.assert_allclose(vps.positions_m[roof, 2], 30 + D, atol=1e-6)
    # and the flown roof formation covers the whole roof from those tiles alone
    cov = estimate_coverage(block, vps.positions_m[roof], vps.look[roof], FORMATION,
                            CoverageParams(samples=4000), rng=np.random.default_rng(1))
    assert cov["upward"] >= 0.995


def test_d_comes_from_the_formation_and_nowhere_else():
    # generate_viewpoints has no parameter through which a d other than the formation's
    # (the d its footprints h_f, w_f were computed at) could come in
    params = inspect.signature(generate_viewpoints).parameters
    assert not [p for p in params if p in ("d", "distance", "distance_m", "camera")]
    l_shape = load_model(ModelSpec(procedural="small_tower"))
    with pytest.raises(TypeError):
        generate_viewpoints(l_shape, FORMATION, 30.0, ViewpointParams(), rng=np.random.default_rng(0))
    # the viewpoints are where the formation's camera puts them: at 15 m and 25 m
    for d in (15.0, 25.0):
        form = make_formation(Camera(distance_m=d), FormationSpec())
        vps = generate_viewpoints(l_shape, form, ViewpointParams(mode="paper"), rng=np.random.default_rng(0))
        assert np.median(np.abs(_look_hits(l_shape, vps) - d)) < 0.05 * d
    # a formation built by hand from its figures has no camera, hence no d to plan with
    bare = dataclasses.replace(FORMATION, camera=None)
    with pytest.raises(PlannerError, match="no camera"):
        generate_viewpoints(l_shape, bare, ViewpointParams(), rng=np.random.default_rng(0))

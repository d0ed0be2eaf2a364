"""Inside / outside without a watertight mesh (planner.occupancy), and the planner parts that use it."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planner.errors import ParamError
from planner.model_io import ModelSpec, load_model
from planner.occupancy import build_occupancy, cloud_points
from planner.routing import build_field, field_distance

CENTRE = np.array([[0.0, 0.0, 10.0]])
OUTSIDE = np.array([[25.0, 0.0, 10.0], [0.0, 0.0, 40.0], [0.0, -30.0, 5.0]])


def _box_with_hole(hole_m: float) -> trimesh.Trimesh:
    """A 20 m box (base at z = 0) without the faces of a ``hole_m`` square window in its +x wall."""
    box = trimesh.creation.box(extents=(20.0, 20.0, 20.0)).apply_translation([0, 0, 10.0])
    for _ in range(4):
        box = box.subdivide()
    c = box.triangles_center
    hole = (box.face_normals[:, 0] > 0.9) & (np.abs(c[:, 1]) < hole_m / 2) & (np.abs(c[:, 2] - 10) < hole_m / 2)
    return trimesh.Trimesh(box.vertices, box.faces[~hole])


def test_a_mesh_with_a_hole_still_has_an_inside():
    mesh = _box_with_hole(1.5)
    assert not mesh.is_watertight
    occ = build_occupancy(mesh, voxel_m=1.0)
    assert occ.inside(CENTRE).all() and not occ.inside(OUTSIDE).any()


def test_a_hole_wider_than_the_closing_is_a_real_opening():
    occ = build_occupancy(_box_with_hole(8.0), voxel_m=1.0)
    assert not occ.inside(CENTRE).any()


def test_a_sparse_point_cloud_has_an_inside_and_keeps_its_raw_points(tmp_path):
    """A 20 m box scanned sparsely (about one point per 0.6 m, 5 cm noise), no normals:
    the splat mesh has gaps, the closed occupancy of its raw points does not."""
    box = trimesh.creation.box(extents=(20.0, 20.0, 20.0)).apply_translation([0, 0, 10.0])
    pts, _ = trimesh.sample.sample_surface(box, 6000, seed=2)
    pts = pts + np.random.default_rng(2).normal(0.0, 0.05, pts.shape)
    trimesh.PointCloud(pts).export(tmp_path / "box.ply")
    mesh = load_model(ModelSpec(path=str(tmp_path / "box.ply")))
    raw = cloud_points(mesh)
    assert raw is not None and len(raw) > 0.9 * len(pts)
    # the raw points travel with the mesh, in its (grounded) frame
    assert raw[:, 2].min() == pytest.approx(mesh.bounds[0, 2], abs=0.5)
    occ = build_occupancy(mesh, voxel_m=1.0)
    centre = CENTRE + [0, 0, mesh.bounds[0, 2] - box.bounds[0, 2]]
    assert occ.inside(centre).all() and not occ.inside(OUTSIDE).any()
    # the routing field blocks the inside too (far from any point of the scan)
    field = build_field(mesh, 8.0, voxel_m=1.0)
    assert field_distance(field, centre)[0] == -1.0


def test_voxel_must_be_positive():
    with pytest.raises(ParamError):
        build_occupancy(trimesh.creation.box(), voxel_m=0.0)

"""The segment ray caster against trimesh's, the inside test, the proxy of huge meshes."""

from __future__ import annotations

import numpy as np
import trimesh

from planner.mesh import face_components
from planner.model_io import ModelSpec, load_model
from planner.procedural import small_tower
from planner.raycast import SegmentIndex, ray_index


def test_segment_hits_match_trimesh(shared_dir):
    mesh = load_model(ModelSpec(path=str(shared_dir / "models" / "turtle_tower_raw.stl"),
                                up_axis="y", scale=3.0, rotate_z_deg=180.0))
    rng = np.random.default_rng(5)
    lo, hi = mesh.bounds
    a = rng.uniform(lo - 20, hi + 20, size=(3000, 3))
    b = a + rng.normal(0, 25, size=a.shape)
    mine = SegmentIndex(mesh.triangles).segment_hits(a, b)
    d = b - a
    length = np.linalg.norm(d, axis=1)
    loc, idx, _ = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        a, d / length[:, None], multiple_hits=True)
    t = np.linalg.norm(loc - a[idx], axis=1)
    ref = np.zeros(len(a), bool)
    ref[idx[(t > 1e-6) & (t < length[idx] - 1e-6)]] = True
    assert mine.sum() > 200  # the test is not vacuous
    assert (mine != ref).mean() < 0.002  # grazing hits on edges may differ


def test_inside_with_overlapping_and_open_parts():
    a = trimesh.creation.box(extents=(10, 10, 10))
    b = trimesh.creation.box(extents=(10, 10, 10)).apply_translation([5, 0, 0])  # overlaps a
    mesh = trimesh.util.concatenate([a, b])
    idx = SegmentIndex(mesh.triangles, face_components(mesh))
    pts = np.array([[0.0, 0, 0], [3, 0, 0], [8, 0, 0], [20, 0, 0], [0, 0, 8]])
    np.testing.assert_array_equal(idx.inside(pts), [True, True, True, False, False])
    keep = a.face_normals[:, 2] < 0.5  # a tube: no roof, no floor
    tube = trimesh.Trimesh(a.vertices, a.faces[keep])
    assert not SegmentIndex(tube.triangles).inside(np.zeros((1, 3)))[0]


def test_ray_index_casts_on_a_proxy_above_the_face_limit():
    mesh = load_model(ModelSpec(procedural="small_tower"))
    full, tol_full = ray_index(mesh, max_faces=len(mesh.faces))
    assert len(full.tri) == len(mesh.faces) and tol_full == 0.05
    fine = small_tower(subdivide_m=1.0)
    limit = len(fine.faces) // 4
    proxy, tol = ray_index(fine, max_faces=limit)
    cell = np.sqrt(2.0 * fine.area / limit)
    assert len(proxy.tri) < len(fine.faces) and tol == 1.5 * cell
    # the proxy still tells inside from outside and blocks a segment through the building
    lo, hi = fine.bounds
    centre = 0.5 * (lo + hi)
    inside = np.array([[lo[0] + 5.0, lo[1] + 5.0, 10.0]])
    outside = np.array([[lo[0] - 30.0, centre[1], 10.0]])
    assert proxy.inside(inside)[0] and not proxy.inside(outside)[0]
    assert proxy.segment_hits(outside, inside)[0]

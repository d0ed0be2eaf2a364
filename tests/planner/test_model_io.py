"""Loading and cleaning models: formats, units, axes, point clouds, bad files."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planner.errors import ModelError, ParamError
from planner.mesh import clean_mesh, remove_outliers
from planner.model_io import ModelSpec, load_model, to_planning_frame


def _box(extents=(10.0, 20.0, 30.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents)


@pytest.mark.parametrize("ext", ["stl", "ply", "obj"])
def test_formats_round_trip(tmp_path, ext):
    path = tmp_path / f"box.{ext}"
    _box().export(path)
    m = load_model(ModelSpec(path=str(path)))
    np.testing.assert_allclose(m.extents, [10, 20, 30], atol=1e-6)
    assert m.bounds[0, 2] == pytest.approx(0.0)  # grounded
    assert m.is_watertight and m.volume == pytest.approx(6000.0)


def test_units_axes_and_transform(tmp_path):
    path = tmp_path / "box.stl"
    _box((100.0, 2000.0, 300.0)).export(path)  # x 0.1 m, y 2 m, z 0.3 m in mm
    m = load_model(ModelSpec(path=str(path), units="mm", up_axis="y"))
    # y-up: (x, y, z) -> (x, -z, y): the file's y (2 m) becomes the height
    np.testing.assert_allclose(m.extents, [0.1, 0.3, 2.0], atol=1e-9)
    m = load_model(ModelSpec(path=str(path), units="mm", scale=10.0, rotate_z_deg=90.0))
    np.testing.assert_allclose(m.extents, [20.0, 1.0, 3.0], atol=1e-9)
    shift = (1, 0, 0, 5, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1)
    m = load_model(ModelSpec(path=str(path), units="mm", transform=shift, ground=False))
    assert m.bounds.mean(axis=0)[0] == pytest.approx(5.0)


def test_turtle_tower_extents(shared_dir):
    spec = ModelSpec(
        path=str(shared_dir / "models" / "turtle_tower_raw.stl"), up_axis="y", scale=3.0, rotate_z_deg=180.0
    )
    m = load_model(spec)
    np.testing.assert_allclose(m.extents, [150.0, 210.0, 231.0], atol=0.05)
    assert m.bounds[0, 2] == pytest.approx(0.0)


def test_procedural_models():
    small = load_model(ModelSpec(procedural="small_tower"))
    assert 40.0 <= small.extents[2] <= 60.0 and small.is_watertight
    twin = load_model(ModelSpec(procedural="twin_tower"))
    np.testing.assert_allclose(twin.extents, [119.14, 242.61, 669.75], atol=1e-6)
    assert twin.is_watertight and twin.volume > 0


def test_inverted_open_and_disjoint_meshes_are_oriented_outward():
    a = _box()
    b = _box().apply_translation([50.0, 0.0, 0.0])
    inverted = trimesh.Trimesh(a.vertices, a.faces[:, ::-1], process=False)
    both = trimesh.util.concatenate([inverted, b])
    m = clean_mesh(both)
    centres = m.triangles_center
    part_centre = np.where(centres[:, :1] > 25.0, [[50.0, 0, 0]], [[0.0, 0, 0]])
    assert (np.einsum("ij,ij->i", m.face_normals, centres - part_centre) > 0).all()
    # open: a box without its top, with some faces flipped at random
    keep = a.face_normals[:, 2] < 0.5
    faces = a.faces[keep].copy()
    rng = np.random.default_rng(3)
    flip = rng.random(len(faces)) < 0.5
    faces[flip] = faces[flip][:, ::-1]
    m = clean_mesh(trimesh.Trimesh(a.vertices, faces, process=False))
    assert m.is_winding_consistent
    assert (np.einsum("ij,ij->i", m.face_normals, m.triangles_center) > 0).all()


def test_cleaning_drops_duplicates_and_degenerates():
    a = _box()
    v = np.vstack([a.vertices, a.vertices])  # duplicated vertices
    f = np.vstack([a.faces, a.faces + len(a.vertices), [[0, 0, 1]], [[0, 1, 1]]])
    m = clean_mesh(trimesh.Trimesh(v, f, process=False))
    assert len(m.faces) == 12 and len(m.vertices) == 8


def test_point_cloud_ply(tmp_path):
    rng = np.random.default_rng(0)
    box = _box((20.0, 20.0, 40.0))
    pts, _ = trimesh.sample.sample_surface(box, 20000, seed=1)
    noise = rng.uniform(-200, 200, size=(20, 3))  # far outliers
    cloud = np.vstack([pts + rng.normal(0, 0.05, pts.shape), noise])
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(cloud).export(path)
    m = load_model(ModelSpec(path=str(path)))
    # the outliers are gone: the extents are the box's
    np.testing.assert_allclose(m.extents, [20.0, 20.0, 40.0], atol=1.5)
    # normals of the splats point away from the box centre
    c = m.triangles_center - m.bounds.mean(axis=0)
    assert (np.einsum("ij,ij->i", m.face_normals, c) > 0).mean() > 0.95


def test_outlier_removal_is_robust_to_many_outliers():
    # a 0.25 m grid of a 40 m x 40 m wall, 2 % outliers 1.5 m to 10 m off it: the classic
    # mean + 2 std lets the nearer ones through (the far ones inflate the std)
    rng = np.random.default_rng(0)
    g = np.arange(0.0, 40.0, 0.25)
    wall = np.column_stack([np.repeat(g, len(g)), np.tile(g, len(g)), np.zeros(len(g) ** 2)])
    n = len(wall) // 50
    off = rng.uniform(1.5, 10.0, n) * rng.choice([-1.0, 1.0], n)
    out = np.column_stack([rng.uniform(0, 40, (n, 2)), off])
    keep = remove_outliers(np.vstack([wall, out]))
    assert keep[: len(wall)].mean() > 0.995  # edges and corners kept
    assert not keep[len(wall):].any()


def _write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "name, maker, needle",
    [
        ("missing", lambda p: p / "nope.stl", "not found"),
        ("unknown format", lambda p: _write(p / "model.xyz", "1 2 3\n"), "unknown model format"),
        ("empty", lambda p: _write(p / "empty.obj", "# nothing\n"), "empty"),
        ("flat", lambda p: _write(p / "flat.obj", "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 10 10 0\nf 1 2 3\nf 2 4 3\n"), "flat"),
        ("nan", lambda p: _write(p / "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 10 0\nv 0 0 10\nf 1 2 3\nf 1 3 4\n"), "NaN"),
        ("millimetres", lambda p: _write(p / "mm.obj", "v 0 0 0\nv 40000 0 0\nv 0 20000 0\nv 0 0 60000\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"), "looks like millimetres"),
    ],
)
def test_bad_models(tmp_path, name, maker, needle):
    path = maker(tmp_path)
    with pytest.raises(ModelError) as e:
        load_model(ModelSpec(path=str(path)))
    assert needle in str(e.value)
    assert str(path) in str(e.value)


@pytest.mark.parametrize("n", [1, 3, 5])
def test_a_point_cloud_of_a_few_points_is_a_model_error(tmp_path, n):
    # fewer points than the normals' neighbourhoods need: a ModelError naming the file,
    # not scikit-learn's ValueError about n_neighbors
    path = tmp_path / f"few_{n}.ply"
    trimesh.PointCloud(np.random.default_rng(n).uniform(0.0, 10.0, (n, 3))).export(path)
    with pytest.raises(ModelError, match="fewer than 10 points after filtering") as e:
        load_model(ModelSpec(path=str(path)))
    assert str(path) in str(e.value)


def test_pure_frame_function_checks_nan():
    with pytest.raises(ModelError, match="NaN"):
        to_planning_frame(np.array([[0.0, 0, 0], [np.nan, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]),
                          ModelSpec(procedural="small_tower"))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({}, "path"),
        ({"path": "a.stl", "procedural": "small_tower"}, "path"),
        ({"procedural": "castle"}, "procedural"),
        ({"path": "a.stl", "units": "km"}, "units"),
        ({"path": "a.stl", "up_axis": "w"}, "up_axis"),
        ({"path": "a.stl", "scale": 0}, "scale"),
        ({"path": "a.stl", "transform": (1, 2, 3)}, "transform"),
    ],
)
def test_invalid_spec(kwargs, field):
    with pytest.raises(ParamError) as e:
        ModelSpec(**kwargs)
    assert e.value.field == field

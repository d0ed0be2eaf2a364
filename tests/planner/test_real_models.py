"""A gallery of "unseen real models", built in code and written to real files.

What users bring (the project brief): structures lower than the formation footprint,
open (non-watertight) meshes, point clouds without normals, files in millimetres or
feet, y-up files, several disjoint parts. Each model is generated with trimesh in a
tmp_path, written in the format a user would bring, loaded through
:func:`planner.model_io.load_model` (or the whole ``plan-mission`` CLI: scenario ->
model -> plan -> mission export and its safety checks) and checked for what a user
expects: it plans, every viewpoint is at least 0.9 d from the true surface, every
drone is at least ``min_drone_height_m`` above the ground, the cameras look at the
surface, and coverage is reported with sensible fractions.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from mission.cli.plan import main as plan_main
from planner.coverage import CoverageParams
from planner.formation import Camera, FormationSpec, follower_positions, formation_frames, make_formation
from planner.model_io import ModelSpec, load_model
from planner.pipeline import PlanSettings, plan
from planner.procedural import box_union
from planner.solve import SolverParams
from planner.viewpoints import ViewpointParams

from _launch import west_home

D = 20.0
CAMERA = Camera(distance_m=D)
FORMATION = make_formation(CAMERA, FormationSpec())
MIN_H = ViewpointParams().min_drone_height_m
# small, fast settings: these tests are about the geometry, not the tour quality
FAST_SOLVER = {"runs": 1, "aco_iterations": 300, "iterations": 50}
FAST_COVERAGE = {"samples": 8000}


# --------------------------------------------------------------------------- helpers
def _plan_cli(tmp_path: Path, name: str, model: dict, capsys) -> dict:
    """Run ``plan-mission`` on a scenario written next to the model; return its outputs."""
    scen = tmp_path / f"{name}.yaml"
    scen.write_text(yaml.safe_dump({"name": name, "model": model, "solver": FAST_SOLVER,
                                    "coverage": FAST_COVERAGE}))
    out = tmp_path / f"out_{name}"
    rc = plan_main([str(scen), "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "Traceback" not in err
    with open(out / "leader_path.csv", newline="") as f:
        rows = np.array([[float(x) for x in r] for r in list(csv.reader(f))[1:]])
    return {
        "out": out,
        "report": json.loads((out / "report.json").read_text()),
        "missions": json.loads((out / "missions.json").read_text()),
        "points": rows[:, :3],
        "look": rows[:, 3:6],
        "mesh": trimesh.load(out / "model.ply", process=False),
    }


def _plan_api(mesh: trimesh.Trimesh):
    """plan() with the default viewpoint settings (both modes' coverage)."""
    settings = PlanSettings(camera=CAMERA, coverage=CoverageParams(**FAST_COVERAGE), solver=SolverParams(**FAST_SOLVER))
    return plan(mesh, settings, home_m=west_home(mesh, CAMERA.distance_m), rng=np.random.default_rng(0))


def _check_geometry(truth: trimesh.Trimesh, points: np.ndarray, look: np.ndarray, *, tol_m: float = 0.5) -> None:
    """Viewpoints >= 0.9 d from the true surface, every drone >= MIN_H above the ground,
    and every viewpoint's cameras looking at the surface about d away."""
    assert len(points) > 0
    np.testing.assert_allclose(np.linalg.norm(look, axis=1), 1.0, atol=1e-6)
    _, gap, _ = trimesh.proximity.closest_point(truth, points)
    assert gap.min() >= 0.9 * D - tol_m, f"a viewpoint is {gap.min():.2f} m from the surface"
    fol = follower_positions(points, look, FORMATION)  # (n, 4, 3), as flown
    assert fol[:, :, 2].min() >= truth.bounds[0, 2] + MIN_H - 1e-3  # leader_path.csv: 4 decimals
    # the cameras look at the surface: at each viewpoint some drone's camera has part of
    # the surface in its field of view at about d (occlusion ignored; a small roof can
    # lie between the drones' axes, a low deck above them)
    frames = formation_frames(look).frames  # (n, 3, 3), columns: forward, left, up
    surf, _ = trimesh.sample.sample_surface(truth, 20000, seed=0)
    tan_w = math.tan(math.radians(CAMERA.beta_deg) / 2)
    tan_h = math.tan(math.radians(CAMERA.alpha_deg) / 2)
    seen = np.zeros(len(points), bool)
    for i in range(len(points)):
        rel = (surf[None, :, :] - fol[i][:, None, :]) @ frames[i]  # (4, m, 3) in body axes
        fwd = rel[..., 0]
        inside = ((fwd > 0.8 * D) & (fwd < 1.3 * D) & (np.abs(rel[..., 1]) <= tan_w * fwd)
                  & (np.abs(rel[..., 2]) <= tan_h * fwd))
        seen[i] = inside.any()
    assert seen.all(), f"{int((~seen).sum())} viewpoints see no surface at about d"


def _check_mission(res: dict) -> None:
    alt = res["missions"]["checks"]["altitude"]
    assert alt["pass"] and alt["lowest_rel_alt_m"] >= 2.0
    for drone in res["missions"]["drones"]:
        for sortie in drone["sorties"]:
            photos = [w for w in sortie["waypoints"] if w["photo"]]
            assert photos and min(w["rel_alt_m"] for w in photos) >= MIN_H - 1e-3


# --------------------------------------------------------------------------- models
def _low_building_cloud(rng: np.random.Generator) -> tuple[np.ndarray, trimesh.Trimesh]:
    """A 60 m x 30 m x 8 m building scanned as a point cloud in millimetres: walls and
    roof, no floor, 2 cm noise, 1 % outliers, no normals. Returns (points_mm, truth_m)."""
    box = trimesh.creation.box(extents=(60.0, 30.0, 8.0)).apply_translation([30.0, 15.0, 4.0])
    shell = trimesh.Trimesh(box.vertices, box.faces[box.face_normals[:, 2] > -0.5])
    pts, _ = trimesh.sample.sample_surface(shell, 40000, seed=int(rng.integers(2**31)))
    pts = pts + rng.normal(0.0, 0.02, pts.shape)
    n_out = len(pts) // 100
    outliers = rng.uniform([-10, -10, 0], [70, 40, 15], (n_out, 3))
    return np.vstack([pts, outliers]) * 1000.0, box


def test_a_low_point_cloud_in_mm_plans_above_the_ground(tmp_path, capsys):
    pts_mm, truth = _low_building_cloud(np.random.default_rng(1))
    trimesh.PointCloud(pts_mm).export(tmp_path / "low_cloud_mm.ply")  # x, y, z only
    res = _plan_cli(tmp_path, "low_cloud", {"path": "low_cloud_mm.ply", "units": "mm"}, capsys)
    mesh = res["mesh"]
    # mm -> m; the outliers metres away are gone (those within a metre of a wall cannot
    # be told from the wall by their neighbours, and a splat is 0.3 m wide)
    np.testing.assert_allclose(mesh.extents, [60, 30, 8], atol=1.5)
    # no floor was scanned, so (almost) no splat faces down: the roof's normals are not
    # flipped by the "away from the centroid" rule on a roof 30 m wide and 4 m up
    down = mesh.face_normals[:, 2] < -0.5
    assert mesh.area_faces[down].sum() / mesh.area < 0.01
    truth = truth.copy().apply_translation([0, 0, -truth.bounds[0, 2] + mesh.bounds[0, 2]])
    _check_geometry(truth, res["points"], res["look"], tol_m=0.6)
    _check_mission(res)
    cov = res["report"]["coverage"]
    assert cov["vertical"] > 0.8 and cov["upward"] > 0.8 and cov["overall"] > 0.8
    vp = res["report"]["viewpoints"]
    assert vp["roof"] >= 1 and vp["count"] > vp["roof"]


def _open_two_parts() -> trimesh.Trimesh:
    """A 20 x 20 x 60 m tower without a floor and with a hole in one wall, and a second
    15 x 15 x 25 m block 60 m away without a floor: one OBJ, two disjoint open parts."""
    tower = trimesh.creation.box(extents=(20.0, 20.0, 60.0)).apply_translation([0, 0, 30.0])
    tower = tower.subdivide().subdivide()
    c = tower.triangles_center
    keep = ~((tower.face_normals[:, 2] < -0.9)  # no floor
             | ((tower.face_normals[:, 0] > 0.9) & (np.abs(c[:, 1]) < 6) & (np.abs(c[:, 2] - 30) < 12)))  # hole
    tower = trimesh.Trimesh(tower.vertices, tower.faces[keep])
    block = trimesh.creation.box(extents=(15.0, 15.0, 25.0)).apply_translation([60.0, 0, 12.5])
    block = trimesh.Trimesh(block.vertices, block.faces[block.face_normals[:, 2] > -0.9])
    return trimesh.util.concatenate([tower, block])


def test_b_open_mesh_with_two_parts_obj(tmp_path):
    truth = _open_two_parts()
    assert not truth.is_watertight
    path = tmp_path / "two_parts_open.obj"
    truth.export(path)
    mesh = load_model(ModelSpec(path=str(path)))
    assert not mesh.is_watertight
    res = _plan_api(mesh)
    vps = res.viewpoints
    _check_geometry(truth, vps.positions_m, vps.look)
    # both parts inspected: viewpoints around each, none inside the open tower
    p = vps.positions_m
    assert ((p[:, 0] > 40) & ~vps.roof).any() and ((p[:, 0] < 20) & ~vps.roof).any()
    assert not ((np.abs(p[:, 0]) < 10) & (np.abs(p[:, 1]) < 10) & (p[:, 2] < 60)).any()
    assert vps.roof.sum() >= 2  # both roofs
    cov = res.coverage
    assert cov["vertical"] > 0.85 and cov["upward"] > 0.85


def _bridge() -> trimesh.Trimesh:
    """A 200 m x 12 m x 3 m deck 25 m above the ground on three 4 x 4 m piers."""
    deck = (0.0, 200.0, 0.0, 12.0, 25.0, 28.0)
    piers = [(x - 2.0, x + 2.0, 4.0, 8.0, 0.0, 25.0) for x in (20.0, 100.0, 180.0)]
    return box_union([deck, *piers])


def test_c_bridge_stl_underside_reported_not_seen(tmp_path, capsys):
    truth = _bridge()
    truth.export(tmp_path / "bridge.stl")
    res = _plan_cli(tmp_path, "bridge", {"path": "bridge.stl"}, capsys)
    _check_geometry(truth, res["points"], res["look"])
    _check_mission(res)
    cov = res["report"]["coverage"]
    # the gimbal cannot look up: the deck's underside is reported as mostly unseen (the
    # lower cameras, aimed at the piers, see some of it at a slant: ~35 %, ~10 % parallel)
    assert cov["downward"] is not None and cov["downward"] < 0.5
    assert cov["by_aim"]["parallel"]["downward"] < cov["downward"]
    assert cov["upward"] > 0.9  # the deck's top, from the roof viewpoints
    assert cov["vertical"] > 0.6  # the deck's sides and the piers' outer faces
    # the deck's long sides are seen from viewpoints along them, away from the piers
    p = res["points"]
    mid = (p[:, 0] > 40) & (p[:, 0] < 80)
    assert (mid & (p[:, 1] < 0)).any() and (mid & (p[:, 1] > 12)).any()


def _blade(length_m: float = 60.0, n_sec: int = 40, n_around: int = 24) -> trimesh.Trimesh:
    """A wind-turbine-blade-like shape standing on its root: elliptic sections tapered
    from a 4 m chord to 1 m, 25 % thick, twisted by 20 deg over 60 m, capped."""
    z = np.linspace(0.0, length_m, n_sec)
    chord = 4.0 - 3.0 * z / length_m
    twist = np.radians(20.0) * z / length_m
    t = np.linspace(0.0, 2 * math.pi, n_around, endpoint=False)
    ex = 0.5 * chord[:, None] * np.cos(t)[None, :]
    ey = 0.125 * chord[:, None] * np.sin(t)[None, :]
    x = ex * np.cos(twist)[:, None] - ey * np.sin(twist)[:, None]
    y = ex * np.sin(twist)[:, None] + ey * np.cos(twist)[:, None]
    v = np.column_stack([x.ravel(), y.ravel(), np.repeat(z, n_around)])
    faces = []
    for i in range(n_sec - 1):
        for j in range(n_around):
            a, b = i * n_around + j, i * n_around + (j + 1) % n_around
            faces += [[a, b, b + n_around], [a, b + n_around, a + n_around]]
    v = np.vstack([v, [0, 0, 0], [0, 0, length_m]])
    bot, top = len(v) - 2, len(v) - 1
    last = (n_sec - 1) * n_around
    for j in range(n_around):
        faces.append([bot, (j + 1) % n_around, j])
        faces.append([top, last + j, last + (j + 1) % n_around])
    m = trimesh.Trimesh(v, np.array(faces), process=True)
    trimesh.repair.fix_normals(m)
    return m


@pytest.mark.parametrize("pose", ["standing", "lying"])
def test_d_slender_blade_binary_stl(tmp_path, pose):
    truth = _blade()
    if pose == "lying":  # on the ground, 60 m along x, its 4 m chord upright: lower than h_f
        truth.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
        truth.apply_translation([0, 0, -truth.bounds[0, 2]])
    assert truth.is_watertight
    path = tmp_path / "blade.stl"
    path.write_bytes(trimesh.exchange.stl.export_stl(truth))  # binary STL
    assert not path.read_bytes()[:5].lower().startswith(b"solid")
    mesh = load_model(ModelSpec(path=str(path)))
    res = _plan_api(mesh)
    vps = res.viewpoints
    _check_geometry(truth, vps.positions_m, vps.look)
    side = ~vps.roof
    if pose == "standing":
        # every slice of the slender blade (sections a few metres round) gets viewpoints
        # on both faces, up to the tip
        assert len(np.unique(vps.layer[side])) == len(vps.heights_m)
        assert vps.positions_m[side, 2].max() >= 60.0 - FORMATION.h_f_m / 2 - 1e-6
        for j in np.unique(vps.layer[side]):
            lk = vps.look[side & (vps.layer == j)]
            assert lk.shape[0] >= 2 and (lk @ lk.T).min() < 0  # both sides
    else:
        assert vps.height_report["lifted"] >= 1 and vps.height_report["cut_heights_m"] is not None
        lk = vps.look[side]
        assert (lk[:, 1] > 0.9).any() and (lk[:, 1] < -0.9).any()  # both long faces
    assert res.coverage["vertical"] > 0.85


def test_e_feet_y_up_ply_mesh(tmp_path):
    # a 30 x 18 x 45 m building (planning frame) written y-up in feet
    truth = box_union([(0.0, 30.0, 0.0, 18.0, 0.0, 45.0)])
    v = truth.vertices
    file_v = np.column_stack([v[:, 0], v[:, 2], -v[:, 1]]) / 0.3048  # z up -> y up, m -> ft
    path = tmp_path / "building_ft_yup.ply"
    trimesh.Trimesh(file_v, truth.faces, process=False).export(path)
    mesh = load_model(ModelSpec(path=str(path), units="ft", up_axis="y"))
    np.testing.assert_allclose(mesh.bounds, truth.bounds, atol=1e-6)
    res = _plan_api(mesh)
    vps = res.viewpoints
    _check_geometry(truth, vps.positions_m, vps.look)
    assert res.coverage["vertical"] > 0.9 and res.coverage["upward"] > 0.9

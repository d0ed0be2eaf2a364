"""The plan's 3D scene (mission.formats.scene) on the hand-built box mission: the counts
match the model and the missions, every camera arrow ends on the wall it is aimed at, the
frames are the flight log's, and big models are decimated to the cap."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh
from _mission_box import box_plan, box_scenario

from mission.formats.export import build_missions
from mission.formats.mission_view import mission_view
from mission.formats.scene import (
    ENU_FRAME,
    SCENE_TOPIC,
    TF_TOPIC,
    model_triangles,
    plan_path_topic,
    plan_scene,
    quat_x_to,
    restamp,
)
from mission.paths.geodetic import enu_to_model, model_to_enu
from mission.telemetry.topics import ENU_FRAME as LOG_ENU_FRAME

D_M = 20.0


def _rotate(q, v):
    """Rotate vector v (3,) by quaternion q (w, x, y, z)."""
    w, x, y, z = q
    u = np.array([x, y, z])
    v = np.asarray(v, float)
    return 2 * u.dot(v) * u + (w * w - u.dot(u)) * v + 2 * w * np.cross(u, v)


@pytest.fixture(scope="module")
def box():
    """The box mission (2 sorties) planned at a turned origin, and its missions.json doc."""
    plan = box_plan()
    sc = box_scenario(origin={"heading_deg": 37.0}, vehicle={"endurance_s": 300})
    built = build_missions(plan, sc, with_plot=False)
    doc = json.loads(json.dumps(built.doc))  # as read back from missions.json
    return plan, sc, doc


@pytest.fixture(scope="module")
def scene(box):
    plan, sc, doc = box
    view = mission_view(doc)
    msgs = plan_scene(plan.mesh.vertices, plan.mesh.faces, view, axis_length_m=D_M, t_ns=123)
    return view, msgs, {e["id"]: e for e in next(m for m in msgs if m.topic == SCENE_TOPIC).message["entities"]}


def test_counts_match_the_model_and_the_missions(box, scene):
    plan, _, doc = box
    view, msgs, ents = scene
    assert len(view.tracks) == 8  # 4 drones x 2 sorties
    tri = ents["model"]["triangles"][0]
    assert len(tri["indices"]) == 3 * len(plan.mesh.faces)
    assert max(tri["indices"]) < len(tri["points"])
    for d in doc["drones"]:
        for s in d["sorties"]:
            path = ents[f"uav{d['id']}/s{s['index']}/path"]["lines"][0]
            assert len(path["points"]) == 1 + len(s["waypoints"])  # the launch point, then every waypoint
            arrows = ents[f"uav{d['id']}/s{s['index']}/photos"]["arrows"]
            assert len(arrows) == sum(w["photo"] for w in s["waypoints"]) > 0
        fixes = [m for m in msgs if m.topic == plan_path_topic(d["id"])]
        assert len(fixes) == sum(1 + len(s["waypoints"]) for s in d["sorties"])
        assert f"uav{d['id']}/launch" in ents
    assert all(m.t_ns == 123 for m in msgs)


def test_every_entity_is_in_the_flight_logs_frame_and_the_tf_turns_plan_into_enu(box, scene):
    _, sc, _ = box
    view, msgs, ents = scene
    assert ENU_FRAME == LOG_ENU_FRAME
    assert {e["frame_id"] for e in ents.values()} == {LOG_ENU_FRAME}
    tf = next(m for m in msgs if m.topic == TF_TOPIC).message
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("enu", "plan")
    q = tuple(tf["rotation"][k] for k in "wxyz")
    p = np.array([12.0, -5.0, 7.0])
    np.testing.assert_allclose(_rotate(q, p), model_to_enu(p, sc.origin), atol=1e-9)
    # the path's points are the missions.json waypoints turned into ENU
    tr = view.tracks[0]
    pts = np.array([[q_["x"], q_["y"], q_["z"]] for q_ in ents["uav1/s1/path"]["lines"][0]["points"]])
    np.testing.assert_allclose(enu_to_model(pts, sc.origin), tr.points_m, atol=2e-3)


def test_each_camera_arrow_points_at_the_box_about_d_away(box, scene):
    plan, sc, _ = box
    _, _, ents = scene
    starts, dirs, lengths = [], [], []
    for eid, e in ents.items():
        if not eid.endswith("/photos"):
            continue
        for a in e["arrows"]:
            pose = a["pose"]
            q = tuple(pose["orientation"][k] for k in "wxyz")
            starts.append([pose["position"][k] for k in "xyz"])
            dirs.append(_rotate(q, [1.0, 0.0, 0.0]))
            lengths.append(a["shaft_length"] + a["head_length"])
    assert len(starts) == 68 and np.allclose(lengths, D_M)
    o = enu_to_model(np.array(starts), sc.origin)
    v = enu_to_model(np.array(dirs), sc.origin)
    loc, ray, _ = plan.mesh.ray.intersects_location(o, v, multiple_hits=False)
    hit = np.full(len(o), np.inf)
    hit[ray] = np.linalg.norm(loc - o[ray], axis=1)
    # every camera looks at the box, about d away: exactly d from the walls facing the ring
    # and from the roof; from the ring's diagonal viewpoints the box's corner is nearer for
    # the formation's centre and farther for the drones beside it (parallel cameras)
    assert np.isfinite(hit).all(), hit
    assert 0.75 * D_M <= float(hit.min()) and float(hit.max()) <= 1.25 * D_M, hit
    assert float(np.median(np.abs(hit - D_M))) < 0.01


def test_quat_x_to_turns_x_onto_the_axis():
    rng = np.random.default_rng(7)
    for a in list(rng.normal(size=(50, 3))) + [np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0])]:
        a = a / np.linalg.norm(a)
        np.testing.assert_allclose(_rotate(quat_x_to(a), [1.0, 0.0, 0.0]), a, atol=1e-9)


def test_restamp_moves_every_timestamp(scene):
    _, msgs, _ = scene
    later = restamp(msgs, 5 * 10**9 + 7)
    assert all(m.t_ns == 5 * 10**9 + 7 for m in later)
    ent = later[1].message["entities"][0]
    assert ent["timestamp"] == {"sec": 5, "nsec": 7}
    assert later[-1].message["timestamp"] == {"sec": 5, "nsec": 7}
    assert msgs[1].message["entities"][0]["timestamp"] == {"sec": 0, "nsec": 123}  # the original is kept


def test_a_big_model_is_decimated_to_the_cap_and_keeps_its_shape():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=30.0)  # 20,480 triangles
    v, f = model_triangles(sphere.vertices, sphere.faces, max_triangles=5000)
    assert 0.9 * 5000 <= len(f) <= 5000
    r = np.linalg.norm(v, axis=1)
    assert float(np.abs(r - 30.0).max()) < 1.5  # the cells are ~1.5 m on a 30 m sphere
    # under the cap every triangle is kept; vertices are split only at sharp edges
    v2, f2 = model_triangles(sphere.vertices, sphere.faces, max_triangles=50_000)
    assert len(f2) == len(sphere.faces) and len(v2) == len(sphere.vertices)
    cube = trimesh.creation.box(extents=(10, 10, 10))
    v3, f3 = model_triangles(cube.vertices, cube.faces)
    assert len(f3) == 12 and len(v3) == 24  # each face flat: its own 4 corners


def test_bad_arguments_are_refused(box):
    plan, _, doc = box
    view = mission_view(doc)
    with pytest.raises(ValueError, match="axis_length_m"):
        plan_scene(plan.mesh.vertices, plan.mesh.faces, view, axis_length_m=math.nan)
    with pytest.raises(ValueError, match="max_triangles"):
        model_triangles(plan.mesh.vertices, plan.mesh.faces, max_triangles=0)

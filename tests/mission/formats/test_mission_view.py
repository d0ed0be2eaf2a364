"""missions.json read for drawing (mission.formats.mission_view): camera axes from each
drone's own heading and gimbal angles, in both frames; gaps filled as the autopilot would;
a document without what the drawings need is one line naming it."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from _mission_box import box_plan, box_scenario
from mission.formats.export import build_missions
from mission.formats.mission_view import MissionViewError, drone_colour, mission_view
from mission.paths.geodetic import model_to_enu


@pytest.fixture(scope="module")
def doc():
    built = build_missions(box_plan(), box_scenario(origin={"heading_deg": -50.0}), with_plot=False)
    return json.loads(json.dumps(built.doc))


def test_camera_axes_agree_in_both_frames_and_follow_each_drones_values(doc):
    d = copy.deepcopy(doc)
    w = d["drones"][2]["sorties"][0]["waypoints"][5]
    w.update(heading_deg=10.0, gimbal_pitch_deg=-30.0, gimbal_yaw_deg=20.0)  # one drone aims on its own
    view = mission_view(d)
    for tr in view.tracks:
        np.testing.assert_allclose(model_to_enu(tr.camera_axis_m(view.origin), view.origin), tr.camera_axis_enu(),
                                   atol=1e-12)
    a = view.tracks_of(3)[0].camera_axis_enu()[6]  # row 0 is the launch point
    b, p = np.radians(30.0), np.radians(-30.0)
    np.testing.assert_allclose(a, [np.sin(b) * np.cos(p), np.cos(b) * np.cos(p), np.sin(p)], atol=1e-12)
    other = view.tracks_of(2)[0]
    assert other.heading_deg[6] == doc["drones"][1]["sorties"][0]["waypoints"][5]["heading_deg"]


def test_a_missing_angle_keeps_the_previous_waypoints(doc):
    d = copy.deepcopy(doc)
    wps = d["drones"][0]["sorties"][0]["waypoints"]
    del wps[4]["heading_deg"]
    wps[4]["gimbal_pitch_deg"] = None
    tr = mission_view(d).tracks_of(1)[0]
    assert tr.heading_deg[5] == wps[3]["heading_deg"] and tr.gimbal_pitch_deg[5] == wps[3]["gimbal_pitch_deg"]


def test_counts_and_colours(doc):
    view = mission_view(doc)
    assert view.drone_ids == (1, 2, 3, 4)
    for tr, d in zip(view.tracks, doc["drones"]):
        assert len(tr.points_m) == 1 + len(d["sorties"][0]["waypoints"]) and tr.kinds[0] == "launch"
        assert int(tr.photo.sum()) == sum(w["photo"] for w in d["sorties"][0]["waypoints"])
    assert len(view.fence_xy_m) == len(doc["checks"]["geofence"]["polygon_latlon"]) >= 3
    assert drone_colour(1) == drone_colour(9) != drone_colour(2)


@pytest.mark.parametrize("change, expect", [
    (lambda d: d.pop("drones"), "not a missions.json document (KeyError: 'drones')"),
    (lambda d: d.update(drones=[]), "no drones"),
    (lambda d: d["origin"].update(lat_deg=123.0), "origin.lat_deg"),
    (lambda d: d["drones"][0]["sorties"][0]["waypoints"][0].update(x=float("nan")), "a waypoint is not finite"),
])
def test_a_bad_document_is_one_line_naming_it(doc, change, expect):
    d = copy.deepcopy(doc)
    change(d)
    with pytest.raises(MissionViewError) as e:
        mission_view(d, source="OUT/missions.json")
    msg = str(e.value)
    assert msg.startswith("OUT/missions.json: ") and expect in msg and "\n" not in msg, msg

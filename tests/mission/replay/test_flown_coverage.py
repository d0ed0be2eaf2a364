"""The flown coverage of replay-flight (mission.replay.coverage) on synthetic logs
written by the real logger, where the answer is known: a camera square to a flat wall
at d images exactly its footprint h x w (eq. 1) head-on; one turned away images
nothing; the ground sampling distance follows the sensor; the rule is the plan's
estimate's (the same cameras give the same fractions as planner.coverage)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from mission.cli.replay import main as replay_main
from mission.paths.geodetic import GeoOrigin, model_to_geodetic
from mission.replay.analysis import analyse_flight
from mission.replay.coverage import flown_coverage
from mission.telemetry.attitude import quat_from_euler_deg
from mission.telemetry.reader import read_flight_log, validate_flight_log
from mission.telemetry.writer import FlightLogWriter
from planner.camera_view import axis_hits, ground_samples, seen_samples, surface_fractions
from planner.coverage import CoverageParams, estimate_coverage, sample_surface
from planner.formation import Camera, FormationSpec, formation_frames, make_formation
from planner.procedural import small_tower
from planner.raycast import SegmentIndex

T0 = 1_700_000_000 * 10**9
#: The planning frame's +y points 30 deg east of north: the log's ENU and NED
#: attitudes must be turned into it.
ORIGIN = GeoOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0, heading_deg=30.0)
D = 20.0
CAM = Camera(alpha_deg=49.4, beta_deg=63.0, distance_m=D)
#: a wall 100 m wide, 1 m thick, 60 m high; its face y = -0.5 looks along -y
WALL = (100.0, 1.0, 60.0)
SAMPLES = 100_000


def _wall_mesh() -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=WALL)
    box.apply_translation((0.0, 0.0, WALL[2] / 2))
    return box


def _write_log(folder: Path, photos: list[tuple[np.ndarray, float, float]], *, camera: Camera = CAM,
               mesh: trimesh.Trimesh | None = None, planned: dict | None = None, samples: int = SAMPLES) -> Path:
    """A log of drone 1's ``photos`` ((position in the planning frame, bearing_deg,
    pitch_deg) each), with model.ply and report.json attached."""
    folder.mkdir(parents=True, exist_ok=True)
    mesh = _wall_mesh() if mesh is None else mesh
    mesh.export(folder / "model.ply")
    report = {"formation": {"camera": {k: getattr(camera, k) for k in camera.__dataclass_fields__}},
              "coverage": {**(planned or {}), "params": {"samples": samples}}}
    (folder / "report.json").write_text(json.dumps(report))
    path = folder / "flight.mcap"
    with FlightLogWriter(path) as w:
        w.attach_file(folder / "model.ply")
        w.attach_file(folder / "report.json")
        w.metadata("flight", {"origin": json.dumps([ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_amsl_m,
                                                    ORIGIN.heading_deg])})
        for k, (pos, bearing, pitch) in enumerate(photos):
            lat, lon, alt = (float(np.asarray(c)) for c in model_to_geodetic(np.asarray(pos, float), ORIGIN))
            w.location(1, T0 + k, lat, lon, alt)
            q = None if bearing is None else tuple(float(c) for c in quat_from_euler_deg(0.0, pitch, bearing))
            w.photo(1, T0 + k, index=k, lat_deg=lat, lon_deg=lon, alt_amsl_m=alt, camera_q_ned=q,
                    camera_heading_deg=bearing, camera_pitch_deg=pitch)
    return path


#: d in front of the wall's face, mid-height; the face's inward normal (+y in the
#: planning frame) is the compass bearing ORIGIN.heading_deg
FRONT = np.array([0.0, -WALL[1] / 2 - D, 30.0])
FACING = ORIGIN.heading_deg


def _valid_area(mesh: trimesh.Trimesh) -> float:
    down = mesh.face_normals[:, 2] < -0.9
    return float(mesh.area - mesh.area_faces[down].sum())  # the ground footprint is left out


def test_a_camera_square_to_a_wall_images_its_footprint(tmp_path):
    flog = read_flight_log(_write_log(tmp_path, [(FRONT, FACING, 0.0)]))
    assert validate_flight_log(flog) == []
    cov, plot = flown_coverage(flog, flog.attachments["model.ply"], ORIGIN)
    h = 2 * D * math.tan(math.radians(CAM.alpha_deg) / 2)
    w = 2 * D * math.tan(math.radians(CAM.beta_deg) / 2)
    imaged_m2 = cov["flown"]["overall"] * _valid_area(_wall_mesh())
    # binomial sampling error of ~2,900 samples in the footprint: 1.8 %; 6 % is > 3 sigma
    assert imaged_m2 == pytest.approx(h * w, rel=0.06)
    assert cov["flown"]["upward"] == 0.0 and cov["flown"]["vertical"] > 0
    assert (cov["photos"], cov["photos_with_attitude"], cov["axis_hits"]) == (1, 1, 1)
    assert cov["distance_m"]["median"] == pytest.approx(D, abs=0.01)
    assert cov["incidence_deg"]["median"] == pytest.approx(0.0, abs=0.01)
    assert cov["gsd_cm_per_px"] is None and "sensor_width_mm" in cov["gsd_note"]
    assert cov["rule"]["camera_source"] == "report.json" and cov["rule"]["samples"] == SAMPLES
    # the imaged samples lie in the footprint on the face, in ENU for the plot
    front = plot["samples_enu"][plot["imaged"]]
    assert len(front) > 0 and plot["normals_enu"].shape == plot["samples_enu"].shape


def test_a_turned_or_tilted_camera_meets_the_wall_at_its_angle(tmp_path):
    flog = read_flight_log(_write_log(tmp_path, [(FRONT, FACING + 30.0, 0.0), (FRONT, FACING, -20.0)]))
    cov, _ = flown_coverage(flog, flog.attachments["model.ply"], ORIGIN)
    assert cov["axis_hits"] == 2
    assert cov["incidence_deg"]["min"] == pytest.approx(20.0, abs=0.01)
    assert cov["incidence_deg"]["max"] == pytest.approx(30.0, abs=0.01)
    assert cov["distance_m"]["max"] == pytest.approx(D / math.cos(math.radians(30.0)), abs=0.01)


def test_a_camera_looking_past_the_structure_images_nothing(tmp_path):
    photos = [(FRONT, FACING + 180.0, 0.0),  # its back to the wall
              (FRONT + [0.0, 0.0, 60.0], FACING, 30.0),  # above it, looking up at the sky
              (FRONT, None, 0.0)]  # no attitude: counted, not used
    flog = read_flight_log(_write_log(tmp_path, photos))
    cov, _ = flown_coverage(flog, flog.attachments["model.ply"], ORIGIN)
    assert cov["flown"]["overall"] == 0.0
    assert (cov["photos"], cov["photos_with_attitude"], cov["axis_hits"]) == (3, 2, 0)
    assert cov["axis_hit_fraction"] == 0.0 and cov["incidence_deg"] is None and cov["distance_m"] is None
    assert cov["per_drone"] == [{"drone_id": 1, "photos": 3, "without_attitude": 1, "axis_hits": 0,
                                 "incidence_median_deg": None}]


def test_ground_sampling_distance_from_the_sensor(tmp_path):
    cam = Camera(alpha_deg=49.4, beta_deg=63.0, distance_m=D, sensor_width_mm=6.17, image_width_px=4000,
                 focal_length_mm=5.0)
    flog = read_flight_log(_write_log(tmp_path, [(FRONT, FACING, 0.0)], camera=cam, samples=2000))
    cov, _ = flown_coverage(flog, flog.attachments["model.ply"], ORIGIN)
    assert cov["gsd_cm_per_px"]["median"] == pytest.approx(100 * 6.17 * D / (5.0 * 4000), abs=1e-3)
    assert cov["gsd_note"] is None


def test_the_rule_is_the_plans_estimate():
    """The flown coverage's cameras, placed where the plan's estimate places the
    formation (parallel cameras), give exactly the estimate's fractions."""
    mesh = small_tower()
    form = make_formation(CAM, FormationSpec())
    lead = np.array([[20.0, -D, 24.0], [60.0, 20.0, 24.0], [20.0, 60.0, 24.0], [-D, 20.0, 40.0]])
    look = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    params = CoverageParams(samples=4000)
    index = SegmentIndex(mesh.triangles)
    est = estimate_coverage(mesh, lead, look, form, params, rng=np.random.default_rng(3), index=index)
    frames = formation_frames(look, tilt=True).frames
    cams = (lead[:, None, :] + np.einsum("nij,kj->nki", frames, form.offsets_m)).reshape(-1, 3)
    axes = np.repeat(frames, form.n_uav, axis=0)
    pts, normals, _ = sample_surface(mesh, params.samples, np.random.default_rng(3))
    ground = ground_samples(pts, normals, float(mesh.bounds[0, 2]))
    seen = seen_samples(pts, normals, cams, axes[:, :, 0], axes[:, :, 1], axes[:, :, 2], alpha_deg=CAM.alpha_deg,
                        beta_deg=CAM.beta_deg, max_range_m=params.max_range_factor * D,
                        max_incidence_deg=params.max_incidence_deg, index=index, skip=ground)
    fr = surface_fractions(seen, normals, ground)
    assert 0.2 < est["overall"] < 0.9
    for k in ("overall", "vertical", "upward", "downward", "samples"):
        assert fr[k] == est[k]


def test_axis_hits_takes_the_nearest_face():
    mesh = _wall_mesh()
    index = SegmentIndex(mesh.triangles)
    cams = np.array([FRONT, FRONT, [0.0, 0.5 + D, 30.0]])
    fwd = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, -1.0, 0.0]])
    hit, dist, inc = axis_hits(cams, fwd, index, max_range_m=2 * D)
    assert hit.tolist() == [True, False, True]
    assert dist[[0, 2]] == pytest.approx([D, D]) and inc[[0, 2]] == pytest.approx([0.0, 0.0], abs=1e-9)
    # inside the wall the first face met is the back of the far face: above 90 deg
    h2, d2, i2 = axis_hits(np.array([[0.0, 0.0, 30.0]]), np.array([[0.0, 1.0, 0.0]]), index, max_range_m=D)
    assert h2[0] and d2[0] == pytest.approx(0.5) and i2[0] == pytest.approx(180.0)


def test_replay_flight_reports_the_flown_coverage(tmp_path, capsys):
    log_path = _write_log(tmp_path, [(FRONT, FACING, 0.0)], planned={"overall": 0.05, "vertical": 0.06,
                                                                     "upward": 0.0, "downward": None},
                          samples=5000)
    png = tmp_path / "flown.png"
    assert replay_main([str(log_path), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    cov = out["coverage"]
    assert cov["available"] and cov["planned"]["overall"] == 0.05
    assert cov["flown_minus_planned_points"] == pytest.approx(100 * (cov["flown"]["overall"] - 0.05), abs=0.01)
    assert png.stat().st_size > 10_000
    assert replay_main([str(log_path)]) == 0
    text = capsys.readouterr().out
    assert "flown coverage (1 photos, 1 with the camera's attitude" in text
    assert "optical axis meets the structure within 40 m: 1 of 1 (100.0 %)" in text
    assert replay_main([str(log_path), "--json", "--no-coverage"]) == 0
    assert json.loads(capsys.readouterr().out)["coverage"] is None


def test_without_a_model_the_coverage_says_why(tmp_path):
    log_path = tmp_path / "nomodel.mcap"
    with FlightLogWriter(log_path) as w:
        w.metadata("flight", {"origin": json.dumps([ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_amsl_m, 30.0])})
        w.location(1, T0, ORIGIN.lat_deg, ORIGIN.lon_deg, 500.0)
    rep, _ = analyse_flight(log_path)
    assert rep.coverage == {"available": False,
                            "reason": "no model.ply (neither attached to the log nor in --plan OUT)"}


def test_each_photos_bearing_against_the_plans(tmp_path):
    """The k-th photo's camera bearing (its logged attitude) against the k-th photo
    waypoint's heading + gimbal yaw: the largest error and the photos > 10 deg off."""
    from _synthetic_flight import WPS, _missions_doc, _plan_doc

    doc = _missions_doc([(1, np.zeros(3), WPS, {0, 1, 2})])
    wps = doc["drones"][0]["sorties"][0]["waypoints"]
    wps[0]["heading_deg"], wps[1]["heading_deg"], wps[2]["heading_deg"] = 350.0, 90.0, 180.0
    wps[2]["gimbal_pitch_deg"] = -90.0  # straight down: no bearing to compare
    (tmp_path / "missions.json").write_text(json.dumps(doc))
    (tmp_path / "uav1.plan").write_text(json.dumps(_plan_doc(np.zeros(3), WPS, {0, 1, 2})))
    log_path = tmp_path / "aim.mcap"
    with FlightLogWriter(log_path) as w:
        for name in ("missions.json", "uav1.plan"):
            w.attach_file(tmp_path / name)
        for k, (bearing, pitch) in enumerate([(5.0, -30.0), (88.0, -30.0), (270.0, -90.0)]):
            w.location(1, T0 + k, ORIGIN.lat_deg, ORIGIN.lon_deg, 500.0)
            q = tuple(float(c) for c in quat_from_euler_deg(0.0, pitch, bearing))
            w.photo(1, T0 + k, index=k, lat_deg=ORIGIN.lat_deg, lon_deg=ORIGIN.lon_deg, alt_amsl_m=500.0,
                    camera_q_ned=q, camera_heading_deg=bearing, camera_pitch_deg=pitch)
    rep, _ = analyse_flight(log_path, coverage=False)
    (r,) = rep.drones
    assert r.max_bearing_error_deg == pytest.approx(15.0) and r.off_aim_photos == 1
    assert rep.coverage is None

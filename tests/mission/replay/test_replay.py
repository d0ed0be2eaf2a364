"""replay-flight on a synthetic flight written by the real logger: every figure is
checked against the geometry the flight was built from."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from mission.cli.replay import main as replay_main
from mission.replay.analysis import analyse_flight
from mission.replay.geometry import point_polyline_distance
from mission.replay.report import format_report
from mission.telemetry.writer import FlightLogWriter

from _synthetic_flight import (ALT, DEVIATION_M, T0, _geo, _missions_doc, _plan_doc, write_synthetic_flight)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    return write_synthetic_flight(tmp_path_factory.mktemp("synth"))


def test_point_polyline_distance():
    poly = np.array([[0.0, 0, 0], [10, 0, 0]])
    d = point_polyline_distance(np.array([[5.0, 3, 0], [-4, 0, 3], [12, 0, 0]]), poly)
    assert d == pytest.approx([3.0, 5.0, 2.0])


def test_replay_figures_match_the_synthetic_flight(synth):
    rep, extra = analyse_flight(synth["log"])
    by = {r.drone_id: r for r in rep.drones}
    assert set(by) == {1, 2}
    for d in (1, 2):
        r = by[d]
        assert r.waypoints_planned == 3 and r.waypoints_reached == 3
        assert r.photos_planned == 2 and r.photos_taken == 2
        assert r.max_gimbal_error_deg == pytest.approx(0.5, abs=1e-6)
        assert r.flight_time_s == pytest.approx(synth["flight_time_s"][d], rel=1e-6)
        assert r.distance_flown_m == pytest.approx(synth["dist"][d], rel=0.02)
        assert r.battery_used_percent == pytest.approx(synth["battery"][d], rel=1e-6)
    assert by[1].max_deviation_m == pytest.approx(DEVIATION_M, abs=0.05)
    assert by[2].max_deviation_m == pytest.approx(0.0, abs=0.05)
    # the drones fly the same shape 10 m apart, at the same time
    assert rep.min_separation_m == pytest.approx(10.0, abs=0.3)
    assert rep.min_separation_pair == (1, 2)
    # box faces: x in [13, 17], y in [20, 24], z in [0, 8]; drone 1's leg 2 runs along x=30,
    # its leg 1 along y=10 (11.5 with the deviation) and its return from (30,30) to (0,0)
    tr = synth["tracks"][1]
    air = tr[tr[:, 2] > 0.05]
    box = trimesh.creation.box(extents=(4.0, 4.0, 8.0))
    box.apply_translation((15.0, 22.0, 4.0))
    expected = float(trimesh.proximity.closest_point(box, air)[1].min())
    assert by[1].min_clearance_m == pytest.approx(expected, abs=1e-3)
    assert rep.min_clearance_m <= by[1].min_clearance_m
    assert not rep.truncated


def test_replay_with_plan_folder_gives_the_same_figures(synth):
    a, _ = analyse_flight(synth["log"])
    b, _ = analyse_flight(synth["log"], plan_dir=Path(synth["log"]).parent)
    assert a.to_dict() == b.to_dict()


def test_cli_prints_json_and_plots(synth, tmp_path, capsys):
    png = tmp_path / "paths.png"
    assert replay_main([str(synth["log"]), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["drones"]) == 2 and out["min_separation_m"] > 9
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert replay_main([str(synth["log"])]) == 0
    text = capsys.readouterr().out
    assert "smallest separation" in text and "uav1" in text


@pytest.mark.parametrize(
    "args",
    [["/nonexistent/flight.mcap"], ["{log}", "--plan", "/nonexistent/out"], ["{log}", "--reach-tol", "0"], ["{bad}"]],
    ids=["missing-log", "missing-plan", "bad-tolerance", "not-mcap"],
)
def test_cli_user_mistakes_exit_2(synth, tmp_path, capsys, args):
    bad = tmp_path / "bad.mcap"
    bad.write_text("hello")
    argv = [a.format(log=synth["log"], bad=bad) for a in args]
    assert replay_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("replay-flight: ") and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_truncated_log_replays_up_to_the_cut(synth, tmp_path):
    data = Path(synth["log"]).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.9)])
    # the log was written in one go (one flush at close): a cut keeps the attachments
    # only if they come first, which they do
    try:
        rep, _ = analyse_flight(cut)
    except Exception as e:  # pragma: no cover - reported below
        pytest.fail(f"a cut log must replay: {e}")
    assert rep.truncated


@pytest.mark.parametrize("progress_passed", [True, False], ids=["autopilot-passed-it", "no-progress"])
def test_waypoint_hidden_by_a_sample_gap_counts_only_with_the_autopilots_progress(tmp_path, progress_passed):
    launch = np.zeros(3)
    wps = np.array([[0.0, 10.0, ALT], [20.0, 10.0, ALT]])
    mj = _missions_doc([(1, launch, wps, set())])
    plan = _plan_doc(launch, wps, set())
    log_path = tmp_path / "gap.mcap"
    # flown: climb, then a gap in the samples that jumps past the first waypoint's corner
    track = [launch, launch + [0, 0, ALT], np.array([0.0, 0.0, ALT]), np.array([6.0, 10.0, ALT]), wps[1]]
    with FlightLogWriter(log_path) as w:
        w.attach("missions.json", json.dumps(mj).encode())
        w.attach("uav1.plan", json.dumps(plan).encode())
        w.armed(1, T0, True, True)
        w.flight_mode(1, T0, "MISSION")
        for i, p in enumerate(track):
            t = T0 + i * 10**9
            w.location(1, t, *_geo(p))
            seq = mj["drones"][0]["sorties"][0]["waypoints"][0]["plan_seq"] + 1  # ArduPilot: +1
            w.mission_progress(1, t, 1, seq + (1 if (progress_passed and i >= 3) else 0), 4)
    rep, _ = analyse_flight(log_path)
    r = rep.drones[0]
    if progress_passed:
        assert (r.waypoints_reached, r.waypoints_by_progress, r.missed_waypoints) == (2, 1, [])
    else:
        assert (r.waypoints_reached, r.missed_waypoints) == (1, [0])


@pytest.mark.parametrize("case", ["yaml-as-log", "empty-log", "bad-plan-in-folder"])
def test_cli_error_names_each_file_once(synth, tmp_path, capsys, case):
    log, plan = synth["log"], None
    if case == "yaml-as-log":
        log = tmp_path / "scenario.yaml"
        log.write_text("name: x\n")
    elif case == "empty-log":
        log = tmp_path / "empty.mcap"
        log.write_bytes(b"")
    else:
        plan = tmp_path / "out"
        plan.mkdir()
        (plan / "uav1.plan").write_text("{")
    argv = [str(log)] + ([] if plan is None else ["--plan", str(plan)])
    assert replay_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    named = plan if plan is not None else log
    assert err.startswith(f"replay-flight: {named}: ")
    assert err.count(str(named)) == 1
    if plan is not None:
        assert str(log) not in err and "uav1.plan" in err
    else:
        assert "MCAP" in err or "flight log" in err


def test_separation_is_not_interpolated_across_a_telemetry_gap(tmp_path):
    """Drone 2 circles drone 1 (hovering) at RADIUS; its samples stop for GAP_S while it
    flies an arc: the chord across the arc would pass well inside the circle, but the
    separation flown (and sampled) never falls below RADIUS."""
    radius, omega, gap = 6.0, 1.0 / 3.0, (3.0, 7.0)  # m, rad/s, gap start/end (s)
    centre = np.array([0.0, 0.0, ALT])
    circle = lambda t: centre + radius * np.array([math.cos(omega * t), math.sin(omega * t), 0.0])  # noqa: E731
    chord_mid = (circle(gap[0]) + circle(gap[1])) / 2
    assert np.linalg.norm(chord_mid - centre) < radius - 1.0  # the false close approach
    launches = {1: np.zeros(3), 2: np.array([radius, 0.0, 0.0])}
    wps = {1: np.array([centre]), 2: np.array([circle(0.0), circle(9.0)])}
    mj = _missions_doc([(d, launches[d], wps[d], set()) for d in (1, 2)])
    log_path = tmp_path / "gap_sep.mcap"
    with FlightLogWriter(log_path) as w:
        w.attach("missions.json", json.dumps(mj).encode())
        for d in (1, 2):
            w.attach(f"uav{d}.plan", json.dumps(_plan_doc(launches[d], wps[d], set())).encode())
            w.armed(d, T0, True, True)
            w.flight_mode(d, T0, "MISSION")
            for i in range(91):  # 9 s at 10 Hz
                t_s = i / 10
                if d == 2 and gap[0] < t_s < gap[1]:
                    continue
                p = centre if d == 1 else circle(t_s)
                w.location(d, T0 + i * 10**8, *_geo(p))
    rep, _ = analyse_flight(log_path)
    by = {r.drone_id: r for r in rep.drones}
    assert rep.min_separation_m == pytest.approx(radius, abs=0.05)
    assert rep.separation_excluded_s == pytest.approx(gap[1] - gap[0], abs=0.5)
    assert by[2].max_telemetry_gap_s == pytest.approx(gap[1] - gap[0], abs=1e-6)
    assert by[1].max_telemetry_gap_s == pytest.approx(0.1, abs=1e-6)
    text = format_report(rep)
    assert "not measured over" in text and "(telemetry gap)" in text
    # interpolating straight across the gap (the old behaviour) finds the false approach
    loose, _ = analyse_flight(log_path, max_gap_s=10.0)
    assert loose.min_separation_m < radius - 1.0 and loose.separation_excluded_s == 0.0


@pytest.mark.parametrize(
    "missions, reason",
    [({"origin": {"lat_deg": 47.0, "lon_deg": 8.0, "alt_amsl_m": 500.0}}, "missing field 'drones'"),
     ({"origin": {"lat_deg": 47.0}, "drones": []}, "missing field 'lon_deg'"),
     ({"origin": {"lat_deg": 47.0, "lon_deg": 8.0, "alt_amsl_m": 500.0}, "drones": [{"id": 1, "launch": 3}]},
      "TypeError: ")],
    ids=["no-drones", "half-an-origin", "launch-not-an-object"],
)
def test_an_attached_missions_json_replay_cannot_read_is_one_line(tmp_path, capsys, missions, reason):
    log_path = tmp_path / "broken.mcap"
    with FlightLogWriter(log_path) as w:
        w.attach("missions.json", json.dumps(missions).encode())
        w.location(1, T0, *_geo(np.zeros(3)))
    assert replay_main([str(log_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"replay-flight: {log_path}: missions.json: not a plan replay can read: {reason}"), err
    assert len(err.splitlines()) == 1 and "Traceback" not in err

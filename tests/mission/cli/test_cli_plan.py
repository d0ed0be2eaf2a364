"""plan-mission end to end: outputs, the summary, bad inputs (exit 2, one line, no files)."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from mission.cli.plan import _Bar, main
from mission.formats.outputs import read_leader_csv


def test_builtin_scenario_end_to_end(tmp_path, capsys):
    out = tmp_path / "out" / "small"
    assert main(["-o", str(out), "--runs", "2", "--seed", "4"]) == 0
    printed = capsys.readouterr().out
    assert "aco*" in printed and "baf" in printed and "viewpoints:" in printed
    for name in ("report.json", "leader_path.csv", "model.ply", "viewpoints.png",
                 "inspection_path.png", "convergence.png"):
        assert (out / name).is_file(), name
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = json.loads((out / "report.json").read_text())
    n = report["viewpoints"]["count"]
    assert report["formation"]["w_f_m"] == pytest.approx(48.0, abs=0.05)
    assert report["formation"]["h_f_m"] == pytest.approx(34.0, abs=0.05)
    assert report["solver"]["seeds"] == [4, 5]
    aco, baf = report["solvers"]["aco"], report["solvers"]["baf"]
    assert [r["seed"] for r in aco["per_run"]] == [4, 5]
    assert aco["improvement_vs_baf_pct"] == pytest.approx(100 * (baf["J_mean"] - aco["J_mean"]) / baf["J_mean"])
    # the search minimised J on the routed legs (routing: detour, the default); J stays the paper's
    assert aco["objective"] == "J_routed" and report["routing"]["solver_cost"] == "routed"
    assert aco["objective_mean"] == pytest.approx(np.mean([r["J_routed"] for r in aco["per_run"]]))
    assert aco["per_run"][aco["best_run_objective"]]["J_routed"] == pytest.approx(aco["objective_min"])
    assert "internal estimate" in aco["objective_note"]
    # the J as flown of every run (BAF's own order routed the same way), and the table shows it
    flown = [r["J_flown"] for r in aco["per_run"]]
    assert aco["J_flown_mean"] == pytest.approx(np.mean(flown)) and aco["best_run"] == int(np.argmin(flown))
    assert baf["J_flown_mean"] >= baf["J_mean"] - 1e-6
    assert aco["improvement_vs_baf_flown_pct"] == pytest.approx(
        100 * (baf["J_flown_mean"] - aco["J_flown_mean"]) / baf["J_flown_mean"])
    assert report["routing"]["J_routed"] == pytest.approx(aco["J_flown_best"])
    header, aco_line = printed.splitlines()[0], next(l for l in printed.splitlines() if l.startswith("aco*"))
    assert "J paper" in header and "J flown" in header and "minimised" not in header
    assert f"{aco['J_mean']:.1f}" in aco_line and f"{aco['J_flown_mean']:.1f}" in aco_line
    assert f"{aco['improvement_vs_baf_flown_pct']:.1f}" in aco_line
    assert isinstance(report["routing"]["tight_legs"], list)
    assert report["routing"]["cost_matrix"]["blocked_pairs"] == report["routing"]["blocked_pairs"]
    assert all(r["stop_reason"] != "time_limit" for r in aco["per_run"])
    assert 0 < report["coverage"]["overall"] <= 1
    assert set(report["coverage"]["by_mode"]) == {"full", "paper"}
    # every drone aimed at its own patch, the paper's parallel cameras next to it
    aim = report["aim"]
    assert aim["mode"] == "per_drone" and report["coverage"]["aim"] == "per_drone"
    assert aim["photos"] + aim["no_structure"] == aim["cameras"] == 4 * n
    assert aim["photos_axis_on_structure"] > aim["parallel"]["axis_on_structure"]
    assert set(report["coverage"]["by_aim"]) == {"per_drone", "parallel"}
    aim_line = next(l for l in printed.splitlines() if l.startswith("aim (per_drone):"))
    assert f"{aim['photos']} photos of {aim['cameras']} cameras" in aim_line
    assert report["spacing"]["spacing"] == "paper" and report["formation"]["scale_w"] == 1.0
    assert "missions" in report and "total" in report["timings_s"]
    pts, look = read_leader_csv(out / "leader_path.csv")
    assert (out / "leader_path.csv").read_text().splitlines()[0] == "x,y,z,lx,ly,lz"
    assert len(pts) == n
    np.testing.assert_allclose(np.linalg.norm(look, axis=1), 1.0, atol=1e-5)
    model = trimesh.load(out / "model.ply", process=False)
    np.testing.assert_allclose(model.extents, report["model"]["extents_m"], atol=1e-6)
    # the viewpoints are outside the model they were planned on
    assert not model.contains(pts).any()
    assert not list(out.parent.glob(".*staging*"))


def _scenario(tmp_path: Path, model_file: str | None = None, extra: str = "") -> Path:
    model = f"model:\n  path: {model_file}\n" if model_file else "model:\n  procedural: small_tower\n"
    p = tmp_path / "s.yaml"
    p.write_text(f"name: bad\n{model}{extra}")
    return p


def _obj(tmp_path: Path, name: str, text: str) -> str:
    (tmp_path / name).write_text(text)
    return name


BAD = {
    "missing scenario": lambda t: t / "nope.yaml",
    "missing model": lambda t: _scenario(t, "nope.stl"),
    "unknown format": lambda t: _scenario(t, _obj(t, "m.xyz", "0 0 0\n")),
    "empty mesh": lambda t: _scenario(t, _obj(t, "e.obj", "# empty\n")),
    "flat mesh": lambda t: _scenario(t, _obj(t, "f.obj", "v 0 0 0\nv 9 0 0\nv 0 9 0\nf 1 2 3\n")),
    "nan": lambda t: _scenario(t, _obj(t, "n.obj", "v 0 0 0\nv nan 0 0\nv 0 9 0\nv 0 0 9\nf 1 2 3\nf 1 3 4\n")),
    "overlap": lambda t: _scenario(t, extra="formation:\n  overlap_w: 1.2\n"),
    "viewpoint overlap": lambda t: _scenario(t, extra="viewpoints:\n  overlap_h: -0.5\n"),
    "d <= 0": lambda t: _scenario(t, extra="camera:\n  distance_m: 0\n"),
    "millimetres": lambda t: _scenario(t, _obj(t, "mm.obj", "v 0 0 0\nv 40000 0 0\nv 0 20000 0\nv 0 0 60000\n"
                                                "f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")),
    "vehicle field": lambda t: _scenario(t, extra="vehicle:\n  reserve_fraction: 1.5\n"),
    "mission field": lambda t: _scenario(t, extra="mission:\n  fail_on: altitude\n"),
    "launch points": lambda t: _scenario(t, extra="mission:\n  launch_points_m: [[0, 0, 0], [6, 0, 0]]\n"),
    "aim mode": lambda t: _scenario(t, extra="aim:\n  mode: sideways\n"),
    "spacing": lambda t: _scenario(t, extra="formation:\n  spacing: 10\n"),
}
NEEDLES = {
    "missing scenario": "scenario file not found", "missing model": "not found",
    "unknown format": "unknown model format", "empty mesh": "empty", "flat mesh": "flat",
    "nan": "NaN", "overlap": "formation.overlap_w: must be in [0, 1), got 1.2",
    "viewpoint overlap": "viewpoints.overlap_h: must be in [0, 1)",
    "d <= 0": "camera.distance_m: must be in (0, inf), got 0", "millimetres": "set model.units: mm",
    "vehicle field": "s.yaml: vehicle.reserve_fraction: must be in [0, 1), got 1.5",
    "mission field": "s.yaml: mission.fail_on: must be a list of check names",
    "launch points": "mission.launch_points_m: must give 4 points",
    "aim mode": "s.yaml: aim.mode: must be one of 'per_drone', 'parallel', got 'sideways'",
    "spacing": "s.yaml: formation.spacing: must be one of 'paper', 'auto', got 10",
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_inputs_exit_2_with_one_line_and_no_files(tmp_path, capsys, case):
    scenario = BAD[case](tmp_path)
    out = tmp_path / "results" / "run"
    assert main([str(scenario), "-o", str(out), "--solver", "baf"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("plan-mission: error: ")
    assert NEEDLES[case] in err[0]
    assert "Traceback" not in err[0]
    assert not (tmp_path / "results").exists()


def test_bad_seed_is_a_user_error(capsys, tmp_path):
    assert main(["--seed", "-1", "-o", str(tmp_path / "o")]) == 2
    assert "--seed: must be in [0, inf), got -1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_console_script_has_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mission.cli.plan", str(tmp_path / "missing.yaml")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"plan-mission: error: {tmp_path / 'missing.yaml'}: scenario file not found"]


def test_progress_bar_completes_when_the_run_stops_early():
    stream = io.StringIO()
    bar = _Bar(file=stream, disable=False)
    bar("aco run 1/1", 1, 5000, 10.0)
    bar("aco run 1/1", 40, 5000, 9.0)
    assert bar.bar is not None and bar.bar.n == 40
    inner = bar.bar
    bar("aco run 1/1", 40, 40, 9.0)  # the pipeline's call when solve returns
    assert bar.bar is None and inner.n == inner.total == 40
    bar("aco run 1/1", 40, 40, 9.0)  # a late report of a finished stage is ignored
    assert bar.bar is None
    bar("baf run 1/1", 1, 1, 12.0)  # a one-step solver opens and completes its bar
    assert bar.bar is None
    bar.close()
    assert "40/40" in stream.getvalue()


@pytest.mark.parametrize(("clearance_m", "distance_m"), [(15.0, 20.0), (40.0, 25.0)])
def test_launch_clearance_sets_the_default_home(tmp_path, clearance_m, distance_m):
    """mission.launch_clearance_m is honoured: measured on the written files, the launch
    row's centre lies that far outside the model's footprint (on its -x side, at its
    centre y, on its lowest z), not 2 d from it as the planner's old default had it."""
    scenario = _scenario(tmp_path, extra=f"camera:\n  distance_m: {distance_m}\n"
                                         f"mission:\n  launch_clearance_m: {clearance_m}\n")
    out = tmp_path / "out"
    assert main([str(scenario), "-o", str(out), "--solver", "baf"]) == 0
    lo, hi = trimesh.load(out / "model.ply", process=False).bounds
    doc = json.loads((out / "missions.json").read_text())
    launch = np.array([[d["launch"][k] for k in ("x", "y", "z")] for d in doc["drones"]])
    centre = launch.mean(axis=0)
    outside = np.maximum(np.maximum(lo[:2] - centre[:2], centre[:2] - hi[:2]), 0.0)
    assert np.linalg.norm(outside) == pytest.approx(clearance_m, abs=2e-3)
    assert centre[0] == pytest.approx(lo[0] - clearance_m, abs=2e-3)
    assert centre[1] == pytest.approx((lo[1] + hi[1]) / 2, abs=2e-3) and centre[2] == pytest.approx(lo[2], abs=1e-3)
    assert abs(centre[0] - (lo[0] - 2 * distance_m)) > 5.0  # the old rule: 2 d west of the model
    assert doc["home"]["source"] == "default beside the model"
    np.testing.assert_allclose([doc["home"][k] for k in ("x", "y", "z")], centre, atol=2e-3)
    # the planner got the same home
    assert json.loads((out / "report.json").read_text())["home_m"] == pytest.approx(centre.tolist(), abs=2e-3)


def test_scenario_home_is_planned_and_flown(tmp_path):
    scenario = _scenario(tmp_path, extra="mission:\n  home_m: [-30.0, -12.0, 0.0]\n")
    out = tmp_path / "out"
    assert main([str(scenario), "-o", str(out), "--solver", "baf"]) == 0
    doc = json.loads((out / "missions.json").read_text())
    assert doc["home"] == {"x": -30.0, "y": -12.0, "z": 0.0, "source": "mission.home_m"}
    launch = np.array([[d["launch"][k] for k in ("x", "y", "z")] for d in doc["drones"]])
    np.testing.assert_allclose(launch.mean(axis=0), [-30.0, -12.0, 0.0], atol=2e-3)
    assert json.loads((out / "report.json").read_text())["home_m"] == [-30.0, -12.0, 0.0]


def test_a_structure_narrower_than_the_formation_is_reported_and_auto_spacing_tightens_it(tmp_path, capsys):
    trimesh.creation.cylinder(radius=5.0, height=30.0, sections=32).apply_translation([0, 0, 15]).export(
        tmp_path / "column.stl")
    base = "name: column\nmodel:\n  path: column.stl\nsolver:\n  name: baf\ncoverage:\n  samples: 2000\n"
    printed, reports = {}, {}
    for spacing in ("paper", "auto"):
        scen = tmp_path / f"{spacing}.yaml"
        scen.write_text(base + f"formation:\n  spacing: {spacing}\n")
        assert main([str(scen), "-o", str(tmp_path / spacing)]) == 0
        printed[spacing] = capsys.readouterr().out
        reports[spacing] = json.loads((tmp_path / spacing / "report.json").read_text())
    paper, auto = reports["paper"], reports["auto"]
    assert paper["spacing"]["wider_than_structure"] and auto["spacing"]["wider_than_structure"]
    line = next(l for l in printed["paper"].splitlines() if l.startswith("the formation's footprint"))
    assert line.startswith("the formation's footprint (48 m x 34 m) is wider than the structure (10 m across")
    assert "formation.spacing: auto would space the drones" in line and line == paper["spacing"]["message"]
    assert auto["formation"]["spacing"] == "auto" and auto["formation"]["scale_w"] < 1.0
    assert auto["formation"]["w_f_m"] < paper["formation"]["w_f_m"]
    assert auto["formation"]["w_f_m"] == pytest.approx(paper["spacing"]["auto"]["w_f_m"], abs=1e-3)

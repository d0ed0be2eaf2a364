"""No user mistake ends in a traceback or eats the machine (issue 11).

Every case of the issue, run as a user would: ``plan-mission`` in a subprocess capped at
4 GB of address space and 90 s (:mod:`_capped`), ``fly-mission`` and ``replay-flight``
in-process (their mistakes are refused before any work). Each gives exit 2 and one line
that names the file or option, no traceback, and writes nothing outside its output root.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh

from mission.cli.fly import main as fly_main
from mission.cli.replay import main as replay_main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _capped import CappedPlanner  # noqa: E402
from _fs import make_unwritable, make_writable  # noqa: E402


@pytest.fixture(scope="module")
def planner():
    p = CappedPlanner()
    yield p
    p.close()


def _scenario(d: Path, text: str) -> Path:
    p = d / "s.yaml"
    p.write_text(text)
    return p


def _shed_in_mm(d: Path) -> str:
    m = trimesh.creation.box((3000, 2000, 2500))  # a 3 m x 2 m x 2.5 m shed, in mm
    m.apply_translation((0, 0, 1250))
    m.export(d / "shed.stl")
    return "shed.stl"


def _bomb() -> str:
    """560 bytes that expand to 9^10 values inside a real field (the old loader copied
    them out: MemoryError after 66 s at the 4 GB cap)."""
    parts = ["&a0 [1, 2, 3, 4, 5, 6, 7, 8, 9]"] + [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]"
                                                  for i in range(1, 10)]
    return "name: bomb\nmodel: {procedural: small_tower}\nmission:\n  geofence_m: [" + ", ".join(parts) + "]\n"


def _cloud3(d: Path) -> str:
    (d / "c.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                             "property float z\nend_header\n0 0 0\n10 0 0\n0 10 10\n")
    return "c.ply"


def _garbage(d: Path) -> str:
    (d / "g.stl").write_bytes(bytes(range(256)) * 16)
    return "g.stl"


TOWER = "name: t\nmodel: {procedural: small_tower}\n"
PLAN_CASES = {
    "built-in model in mm": (lambda d: TOWER.replace("small_tower}", "small_tower, units: mm}"),
                             "every ray crosses", "lower camera.distance_m (or check model.units: mm)"),
    "3 m shed in mm declared m": (lambda d: f"name: shed\nmodel: {{path: {_shed_in_mm(d)}}}\n",
                                  "the model is 3 km x 2 km x 2.5 km (model.units: m)", "check model.units"),
    "distance_m 100000": (lambda d: TOWER + "camera: {distance_m: 100000}\n",
                          "camera.distance_m = 100000 m gives a 240 km x 170 km formation footprint on a 48 m model",
                          "lower camera.distance_m"),
    "distance_m 0.001": (lambda d: TOWER + "camera: {distance_m: 0.001}\n", "28,236 slices", "raise camera.distance_m"),
    "distance_m 1e308": (lambda d: TOWER + "camera: {distance_m: 1.0e+308}\n", "overflows", "lower camera.distance_m"),
    "3-point cloud": (lambda d: f"name: c\nmodel: {{path: {_cloud3(d)}}}\n", "c.ply: the point cloud has fewer",
                      "points"),
    "YAML alias bomb": (lambda d: _bomb(), "s.yaml: expands to more than 100,000 values", "aliases"),
    "nesting 5000 deep": (lambda d: TOWER + "description: " + "[" * 5000 + "]" * 5000 + "\n",
                          "s.yaml: line 3: nested deeper than 32 levels", ""),
    "garbage STL": (lambda d: f"name: g\nmodel: {{path: {_garbage(d)}}}\n", "g.stl: ", ""),
    "name ../x": (lambda d: "name: ../x\nmodel: {procedural: small_tower}\n", "s.yaml: name: must be a plain folder name",
                  "out/<name>"),
    "name /etc/x": (lambda d: "name: /etc/x\nmodel: {procedural: small_tower}\n", "name: must be a plain folder name", ""),
}


@pytest.mark.parametrize("case", list(PLAN_CASES))
def test_plan_mission_mistakes_exit_2_with_one_line(planner, tmp_path, case):
    make, needle, hint = PLAN_CASES[case]
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    scenario = _scenario(tmp_path, make(tmp_path))
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    r = planner.run([scenario, "--solver", "baf", "--runs", "1"], cwd=cwd)
    assert r.rc == 2, (r.rc, r.stderr[-2000:])
    assert len(r.err_lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert r.err_lines[0].startswith("plan-mission: error: ")
    assert needle in r.err_lines[0] and hint in r.err_lines[0], r.err_lines[0]
    assert r.wall_s < 90 and r.maxrss_mb < 4096
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing written


def test_an_unwritable_output_folder_exits_2(planner, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    if not make_unwritable(ro):
        pytest.skip("cannot make a folder unwritable here")
    try:
        r = planner.run(["--solver", "baf", "--runs", "1", "-o", ro / "out"], cwd=tmp_path)
    finally:
        make_writable(ro)
    assert r.rc == 2 and len(r.err_lines) == 1, r.stderr[-2000:]
    assert f"{ro / 'out'}: cannot create the output folder" in r.err_lines[0]
    assert list(ro.iterdir()) == []


def test_a_replan_leaves_no_stale_sortie_files(planner, tmp_path):
    """Two sorties, then one: the uavN_s2.plan files of the first plan do not survive."""
    out = tmp_path / "out"
    two = _scenario(tmp_path, TOWER + "vehicle: {endurance_s: 240, reserve_fraction: 0.0}\n")
    r = planner.run([two, "--solver", "baf", "--runs", "1", "-o", out], cwd=tmp_path)
    assert r.rc == 0, r.stderr[-2000:]
    assert list(out.glob("uav1_s2.plan"))
    one = _scenario(tmp_path, TOWER)
    r = planner.run([one, "--solver", "baf", "--runs", "1", "-o", out], cwd=tmp_path)
    assert r.rc == 0, r.stderr[-2000:]
    assert sorted(p.name for p in out.glob("uav*.plan")) == [f"uav{i}.plan" for i in range(1, 5)]
    doc = json.loads((out / "missions.json").read_text())
    assert set(doc["manifest"]["files"]) == {p.name for p in out.iterdir()} - {"missions.json"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.yaml"]


# ---------------------------------------------------------------------------------
# fly-mission and replay-flight
# ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def planned(tmp_path_factory, planner) -> Path:
    d = tmp_path_factory.mktemp("planned")
    r = planner.run(["--solver", "baf", "--runs", "1", "-o", d / "out"], cwd=d)
    assert r.rc == 0, r.stderr
    return d / "out"


@pytest.mark.parametrize("argv, expect", [
    (["--connect", "foo://bar"] * 4, "--connect foo://bar: not a MAVSDK URL"),
    (["--connect", "udpin://0.0.0.0:99999"] * 4, "--connect udpin://0.0.0.0:99999: expected udpin://HOST:PORT"),
    (["--log", "{tmp}/no/such/x.mcap"], "--log {tmp}/no/such/x.mcap: no such folder {tmp}/no/such"),
    (["--log", "{tmp}"], "--log {tmp}: is a folder"),
    (["--speedup", "nan", "--sim"], "--speedup must be > 0, got nan"),
], ids=["bad-url", "bad-port", "log-folder-missing", "log-is-a-folder", "speedup-nan"])
def test_fly_mission_option_mistakes_exit_2(planned, tmp_path, capsys, argv, expect):
    args = [str(planned), "--no-live"] + [a.format(tmp=tmp_path) for a in argv]
    assert fly_main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"fly-mission: {expect.format(tmp=tmp_path)}"), err


def test_replay_refuses_another_plan_and_a_nan_tolerance(planned, tmp_path, capsys):
    from _synthetic_flight import write_synthetic_flight

    write_synthetic_flight(tmp_path / "synth")
    log = tmp_path / "synth" / "flight.mcap"
    assert replay_main([str(log), "--plan", str(planned)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"replay-flight: --plan {planned}: it is not the plan this flight flew")
    assert replay_main([str(log), "--reach-tol", "nan"]) == 2
    assert capsys.readouterr().err.strip() == "replay-flight: --reach-tol must be a finite number > 0, got nan"
    corrupt = tmp_path / "corrupt"
    shutil.copytree(planned, corrupt)
    (corrupt / "missions.json").write_text("{not json")
    assert replay_main([str(log), "--plan", str(corrupt)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missions.json: not a plan replay can read" in err[0]


def test_console_scripts_end_without_traceback(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[3])}
    r = subprocess.run([sys.executable, "-m", "mission.cli.fly", str(tmp_path / "nope")], capture_output=True,
                       text=True, timeout=60, env=env)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        f"fly-mission: {tmp_path / 'nope'}: no such folder (the OUT folder of plan-mission)"]


def test_planning_past_its_wall_time_budget_exits_2_naming_the_stage(planner, tmp_path):
    r = planner.run(["--solver", "aco", "--runs", "3", "--max-time", "0.5", "-o", tmp_path / "out"], cwd=tmp_path)
    assert r.rc == 2 and len(r.err_lines) == 1, r.stderr[-2000:]
    assert r.err_lines[0].startswith("plan-mission: error: planning took longer than its 0.5 s budget (in stage: ")
    assert "raise --max-time" in r.err_lines[0]
    assert not (tmp_path / "out").exists() and r.wall_s < 30


def test_each_stage_is_shown_on_a_terminal(capsys):
    from mission.cli.plan import _Stages

    stages = _Stages(tty=True)
    stages("viewpoints")
    stages("solver")
    err = capsys.readouterr().err.splitlines()
    assert [line.split("] ", 1)[1] for line in err] == ["viewpoints", "solver"]
    assert all(line.startswith("plan-mission: [") for line in err)
    _Stages(tty=False)("quiet")  # not a terminal: only the -v log
    assert capsys.readouterr().err == ""

"""One plan set, all or nothing: OUT is swapped in whole, never mixed, litter cleaned."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from _fs import make_unwritable, make_writable

from mission.formats.manifest import manifest_problems, seal_plan_set, set_files
from mission.formats.outputs import OutputError, clean_litter, staged_output


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _write_set(stage: Path, tag: str, plans: int) -> None:
    for i in range(1, plans + 1):
        (stage / f"uav{i}.plan").write_text(f"{tag} plan {i}")
    (stage / "missions.json").write_text(json.dumps({"scenario": tag, "drones": []}))


def _verified(out: Path) -> list[str]:
    doc = json.loads((out / "missions.json").read_text())
    names = set_files(out)
    return manifest_problems(doc, {n: (out / n).read_bytes() for n in names}, names)


def test_a_failed_run_leaves_out_and_its_parents_as_they_were(tmp_path):
    out = tmp_path / "a" / "b"
    with pytest.raises(RuntimeError):
        with staged_output(out) as stage:
            (stage / "report.json").write_text("{}")
            raise RuntimeError("boom")
    assert not (tmp_path / "a").exists()
    out.mkdir(parents=True)
    (out / "report.json").write_text("old")
    with pytest.raises(RuntimeError):
        with staged_output(out) as stage:
            (stage / "report.json").write_text("new")
            raise RuntimeError("boom")
    assert (out / "report.json").read_text() == "old"
    assert sorted(p.name for p in out.parent.iterdir()) == ["b"]


def test_a_replan_replaces_out_whole_keeps_flight_logs_and_seals_it(tmp_path):
    out = tmp_path / "out"
    with staged_output(out, seal=seal_plan_set) as stage:  # two sorties: uav1_s2.plan ...
        _write_set(stage, "old", 2)
        (stage / "uav1_s2.plan").write_text("old sortie 2")
    (out / "flight-20260101-000000.mcap").write_bytes(b"log")  # fly-mission's default log
    (out / "notes.txt").write_text("mine")
    with staged_output(out, seal=seal_plan_set) as stage:
        _write_set(stage, "new", 1)
    assert sorted(p.name for p in out.iterdir()) == ["flight-20260101-000000.mcap", "missions.json", "uav1.plan"]
    assert (out / "uav1.plan").read_text() == "new plan 1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging folder left
    assert oct(out.stat().st_mode & 0o777) != oct(0o700)  # the usual mode, not mkdtemp's
    doc = json.loads((out / "missions.json").read_text())
    assert set(doc["manifest"]["files"]) == {"uav1.plan"}  # the carried log is not part of the set
    assert _verified(out) == []
    (out / "uav1.plan").write_text("new plan 1, edited")
    assert _verified(out) == ["uav1.plan: differs from the manifest (edited, or from another plan)"]


def test_litter_of_dead_runs_is_cleaned_and_of_live_ones_kept(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = tmp_path / f".out.staging-{_dead_pid()}-abcd1234"
    legacy = tmp_path / ".out.staging-k2j4h5g6"  # the old naming, without a pid
    live = tmp_path / f".out.staging-{os.getppid()}-live0000"
    for d in (dead, legacy, live):
        d.mkdir()
        (d / "uav1.plan").write_text("half")
    with staged_output(out) as stage:
        (stage / "report.json").write_text("{}")
    assert not dead.exists() and not legacy.exists()
    assert live.exists()  # another plan-mission on the same OUT, still running


def test_the_previous_set_is_restored_when_a_fallback_swap_was_cut(tmp_path):
    out = tmp_path / "out"
    aside = tmp_path / f".out.previous-{_dead_pid()}"
    aside.mkdir()
    (aside / "uav1.plan").write_text("previous")
    clean_litter(out)
    assert (out / "uav1.plan").read_text() == "previous" and not aside.exists()


CHILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from mission.formats.manifest import seal_plan_set
    from mission.formats.outputs import staged_output
    out, tag, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    with staged_output(out, seal=seal_plan_set) as stage:
        (stage / "missions.json").write_text('{"scenario": "%s", "drones": []}' % tag)
        for i in range(1, n + 1):
            (stage / f"uav{i}.plan").write_text(tag * 20000)
            print(i, flush=True)
            time.sleep(0.01)
    print("done", flush=True)
""")


@pytest.mark.parametrize("kill_after", [1, 5, 15, "done"])
def test_a_run_killed_at_any_point_leaves_one_whole_set(tmp_path, kill_after):
    """SIGKILL while the new set is written (or after it is in place): OUT is the old
    set or the new one, whole (its manifest verifies), never a mix; the next run
    removes the litter."""
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[3])}
    subprocess.run([sys.executable, "-c", CHILD, str(out), "old", "4"], check=True, env=env, capture_output=True)
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(out), "new", "16"], stdout=subprocess.PIPE, text=True,
                         env=env)
    for line in p.stdout:
        if line.strip() == str(kill_after):
            p.send_signal(signal.SIGKILL)
            break
    p.wait()
    doc = json.loads((out / "missions.json").read_text())
    assert _verified(out) == []
    assert len(list(out.glob("uav*.plan"))) == (16 if doc["scenario"] == "new" else 4)
    assert doc["scenario"] == ("new" if kill_after == "done" else "old")
    with staged_output(out) as stage:
        (stage / "x").write_text("x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_an_unwritable_output_folder_is_an_output_error(tmp_path):
    parent = tmp_path / "ro"
    parent.mkdir()
    if not make_unwritable(parent):
        pytest.skip("cannot make a folder unwritable here")
    try:
        with pytest.raises(OutputError, match=r"ro/out: cannot create the output folder"):
            with staged_output(parent / "out") as stage:
                (stage / "x").write_text("x")
        assert list(parent.iterdir()) == []
    finally:
        make_writable(parent)


def test_a_file_that_cannot_be_removed_does_not_mix_the_sets(tmp_path):
    """The issue's case: one file of the old set cannot be replaced (immutable as root,
    or OUT unwritable otherwise). Either the new set is swapped in whole (the old one
    stays beside OUT as litter, retried later) or the run fails with OutputError and
    OUT is the old set, whole: never a new missions.json with old plans."""
    out = tmp_path / "out"
    with staged_output(out, seal=seal_plan_set) as stage:
        _write_set(stage, "old", 3)
    target = out / "uav2.plan"
    pinned = os.geteuid() == 0 and shutil.which("chattr") and \
        subprocess.run(["chattr", "+i", str(target)], capture_output=True).returncode == 0
    if not pinned and not make_unwritable(out):
        pytest.skip("cannot make a file unremovable here")
    try:
        try:
            with staged_output(out, seal=seal_plan_set) as stage:
                _write_set(stage, "new", 2)
            swapped = True
        except OutputError:
            swapped = False
        assert _verified(out) == []
        tag = json.loads((out / "missions.json").read_text())["scenario"]
        assert tag == ("new" if swapped else "old")
        assert len(list(out.glob("uav*.plan"))) == (2 if swapped else 3)
        assert all(p.read_text().startswith(tag) for p in out.glob("uav*.plan"))
    finally:
        for p in [*tmp_path.rglob("*"), tmp_path]:
            make_writable(p)

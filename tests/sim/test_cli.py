"""``sim-fleet`` as a user runs it: starts, reports, stops cleanly on Ctrl-C."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from sim_testkit import next_base_port

pytestmark = pytest.mark.timeout(30)


def test_sim_fleet_runs_and_stops_on_sigint():
    base = next_base_port(2)
    p = subprocess.Popen([sys.executable, "-m", "sim.cli", "-n", "2", "--base-port", str(base),
                          "--speedup", "5", "--report-s", "0.5"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=10)
    assert p.returncode == 0, out
    assert f"udpin://0.0.0.0:{base}" in out and f"udpin://0.0.0.0:{base + 1}" in out
    assert "sysid 2" in out and "stopped" in out
    assert "Traceback" not in out


@pytest.mark.parametrize("args, field, ours", [
    (["--drop", "2"], "drop", True), (["-n", "0"], "n", True),
    (["--home", "1,2"], "--home", False), (["--home", "95,0,10"], "lat", True),
    (["--speedup", "0"], "speedup", True), (["--autopilot", "inav"], "--autopilot", False),
])
def test_sim_fleet_bad_arguments_exit_2_with_one_line(args, field, ours):
    r = subprocess.run([sys.executable, "-m", "sim.cli", *args], capture_output=True,
                       text=True, timeout=20)
    assert r.returncode == 2
    assert field in r.stderr and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines[-1].startswith("sim-fleet: error: ") and field in lines[-1]
    if ours:  # the simulator's own ConfigError: that one line only (argparse adds its usage)
        assert len(lines) == 1

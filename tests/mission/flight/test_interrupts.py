"""Ctrl-C and SIGTERM at every phase before take-off stop the sequence: nothing that has
not armed arms, a drone armed on the ground disarms, airborne ones come back down.

``fly-mission --connect`` runs as a subprocess against a simulated fleet in this process
(real MAVSDK, real simulator, UDP loopback, time warp 20); the signal is sent when its
``-v`` log announces the phase (``phase: <name>``), and the simulator's own state is
sampled every 10 ms meanwhile: whether each vehicle ever armed, how high it flew, what
it held at the end.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mission.cli.plan import main as plan_main
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.simulated import SimulatedFleet

SPEEDUP = 20.0
REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("interrupts") / "out"
    assert plan_main(["-o", str(out), "--solver", "baf", "--runs", "1"]) == 0
    return out


class _Sampler(threading.Thread):
    """The simulator's ground truth, every 10 ms: ever armed, highest altitude."""

    def __init__(self, fleet: SimulatedFleet) -> None:
        super().__init__(daemon=True)
        self.fleet = fleet
        self.stop = False
        n = len(fleet.vehicles)
        self.ever_armed = [False] * n
        self.max_up_m = [0.0] * n

    def run(self) -> None:
        while not self.stop:
            for i, v in enumerate(self.fleet.vehicles):
                self.ever_armed[i] |= bool(v.armed)
                self.max_up_m[i] = max(self.max_up_m[i], float(v.position[2]))
            time.sleep(0.01)


def _fly_and_signal(out: Path, phase: str, sig: signal.Signals, base_port: int, tmp_path: Path) -> dict:
    mission = load_fleet_mission(out)
    with SimulatedFleet(mission, speedup=SPEEDUP, base_port=base_port, seed=0) as fleet:
        sampler = _Sampler(fleet)
        sampler.start()
        cmd = [sys.executable, "-m", "mission.cli.fly", str(out), "--no-live", "-v", "--log",
               str(tmp_path / "f.mcap")]
        for i in range(len(mission.drones)):
            cmd += ["--connect", f"udpin://0.0.0.0:{base_port + i}"]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        lines: list[str] = []
        sent = threading.Event()

        def read() -> None:
            for line in p.stderr:
                lines.append(line.rstrip("\n"))
                if not sent.is_set() and line.rstrip().endswith(f"phase: {phase}"):
                    p.send_signal(sig)
                    sent.set()

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        stdout = p.stdout.read()
        rc = p.wait(timeout=120)
        reader.join(5)
        deadline = time.monotonic() + 30  # what was airborne comes down
        while time.monotonic() < deadline and not all(v.landed and not v.armed for v in fleet.vehicles):
            time.sleep(0.1)
        time.sleep(0.3)
        sampler.stop = True
        sampler.join()
        return {"rc": rc, "sent": sent.is_set(), "lines": lines, "stdout": stdout,
                "ever_armed": sampler.ever_armed, "max_up_m": sampler.max_up_m,
                "armed_at_end": [v.armed for v in fleet.vehicles], "landed": [v.landed for v in fleet.vehicles],
                "uploaded": [len(v.mission_items) for v in fleet.vehicles]}


def _last_line(r: dict) -> str:
    own = [line for line in r["lines"] if line.startswith("fly-mission: ")]
    return own[-1] if own else ""


@pytest.mark.timeout(150)
@pytest.mark.parametrize("phase, sig", [("connect", signal.SIGINT), ("preflight", signal.SIGINT),
                                        ("upload", signal.SIGINT), ("upload", signal.SIGTERM)],
                         ids=["connect", "preflight", "upload", "upload-sigterm"])
def test_a_stop_on_the_ground_arms_nothing(planned, tmp_path, udp_base_port, phase, sig):
    r = _fly_and_signal(planned, phase, sig, udp_base_port(4), tmp_path)
    assert r["sent"], r["lines"][-20:]
    assert r["rc"] == (130 if sig == signal.SIGINT else 143), (r["rc"], r["lines"][-20:])
    what = "Ctrl-C" if sig == signal.SIGINT else "SIGTERM"
    line = _last_line(r)
    # the phase announced, or the next one if the announced one was over when the signal came
    assert line.startswith(f"fly-mission: {what} during ") and line.endswith("nothing armed"), line
    assert not any(r["ever_armed"]), r["ever_armed"]  # the simulator never armed
    assert max(r["max_up_m"]) < 0.5
    if phase == "connect":
        assert r["uploaded"] == [0, 0, 0, 0]
    assert "Traceback" not in "\n".join(r["lines"])


@pytest.mark.timeout(150)
@pytest.mark.parametrize("phase", ["arming", "take-off"])
def test_a_stop_during_arming_or_take_off_brings_every_drone_down(planned, tmp_path, udp_base_port, phase):
    r = _fly_and_signal(planned, phase, signal.SIGINT, udp_base_port(4), tmp_path)
    assert r["sent"], r["lines"][-20:]
    assert all(r["landed"]) and not any(r["armed_at_end"]), (r["landed"], r["armed_at_end"])
    assert not any("mission started" in line for line in r["lines"])  # no mission was flown
    takeoff_alt_m, rtl_alt_m = 10.0, 15.0  # the plan's NAV_TAKEOFF; ArduCopter's RTL_ALT in the simulator
    assert max(r["max_up_m"]) <= rtl_alt_m + 1.5, r["max_up_m"]
    line = _last_line(r)
    if r["rc"] == 130:  # stopped before any drone left the ground: armed ones were disarmed
        assert max(r["max_up_m"]) < 0.5 and line.endswith("no drone took off; any armed drone was disarmed"), line
    else:  # some had taken off: held, then (no operator at a terminal: on_stop return) brought home
        assert r["rc"] == 1 and "aborted: Ctrl-C during" in line, (r["rc"], line)
        assert any(m > 0.5 for m in r["max_up_m"])
        assert any("airborne after the stop: holding" in x for x in r["lines"])
    if phase == "take-off":
        assert r["rc"] == 1 and all(r["ever_armed"]) and max(r["max_up_m"]) > 0.5 * takeoff_alt_m / 2

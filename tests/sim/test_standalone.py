"""The simulator stands alone: it speaks MAVLink and knows nothing of how its mission
was made, so no module of ``sim`` imports the planner or the mission packages."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(60)

PROBE = """
import importlib, json, pkgutil, sys
import sim
names = sorted(m.name for m in pkgutil.walk_packages(sim.__path__, "sim."))
for name in names:
    importlib.import_module(name)
leaked = sorted(m for m in sys.modules if m.split(".")[0] in ("planner", "mission"))
print(json.dumps({"modules": names, "leaked": leaked}))
"""


def test_no_sim_module_imports_planner_or_mission():
    # a fresh interpreter: the test session itself has imported planner and mission
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                       timeout=50, check=True)
    seen = json.loads(r.stdout.strip().splitlines()[-1])
    assert {"sim.vehicle", "sim.fleet", "sim.cli", "sim.mission_item"} <= set(seen["modules"])
    assert seen["leaked"] == []

"""Per-drone mission files from a plan. STUB: owned by the mission work.

``export_missions(plan, scenario, out_dir)`` is called by ``plan-mission`` with the
staging folder (files written there are moved into OUT atomically at the end); it
returns a JSON-able summary that goes into report.json under ``missions``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def export_missions(plan: Any, scenario: Any, out_dir: Path) -> dict[str, Any]:
    """Write uavN.plan, uavN.waypoints, missions.json and the drone-path plot into ``out_dir``."""
    return {}

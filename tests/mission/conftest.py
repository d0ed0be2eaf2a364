"""Fixtures of the mission tests: the helpers beside this file (``_mission_box``,
``_mavsdk_import``) are importable from every subfolder."""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

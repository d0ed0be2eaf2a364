"""Fixtures shared by every test package.

``shared_dir`` is ``../shared`` beside the repository (the paper, the Turtle Tower
model, real .plan fixtures). A user's fresh clone has no such folder: tests that need
it skip with a clear reason, except under CI (``CI=true``), where its absence fails.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("COLONY_SHARED", REPO.parent / "shared"))
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if SHARED.is_dir():
        return SHARED
    msg = f"{SHARED} is missing: it holds the paper's models and real .plan fixtures"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(msg + " (CI=true, so this is an error)")
    pytest.skip(msg)


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA

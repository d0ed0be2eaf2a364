"""The package boundaries of issue 14, read from the source (the import-linter contracts
in pyproject.toml say the same, for indirect imports too): only
mission.flight.vehicles imports mavsdk, only mission.flight.simulated imports sim."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def _importers(top: str, packages: tuple[str, ...]) -> set[str]:
    """Modules of ``packages`` that import ``top`` or one of its submodules."""
    found = set()
    for pkg in packages:
        for path in sorted((REPO / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                if any(n == top or n.startswith(top + ".") for n in names):
                    found.add(".".join(path.relative_to(REPO).with_suffix("").parts))
    return found


@pytest.mark.parametrize(
    "top, packages, only",
    [("mavsdk", ("planner", "mission", "sim"), {"mission.flight.vehicles"}),
     ("sim", ("mission",), {"mission.flight.simulated"})],
    ids=["mavsdk", "sim"],
)
def test_one_module_imports_each_outside_world(top, packages, only):
    assert _importers(top, packages) == only

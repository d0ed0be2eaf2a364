"""The shipped scenarios load, and bad fields name the file, the field and the range."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mission.errors import ScenarioError
from mission.config.scenario import BUILTIN_SCENARIO, load_scenario, scenario_from_dict
from planner.model_io import load_model

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"


def test_builtin_matches_small_tower_yaml():
    builtin = load_scenario(None)
    shipped = load_scenario(SCENARIOS / "small_tower.yaml")
    assert builtin.name == shipped.name == "small_tower"
    assert builtin.model == shipped.model
    assert builtin.camera == shipped.camera and builtin.formation == shipped.formation
    assert BUILTIN_SCENARIO["model"] == {"procedural": "small_tower"}


def test_twin_tower_yaml():
    s = load_scenario(SCENARIOS / "twin_tower.yaml")
    assert s.model.procedural == "twin_tower"
    assert s.camera.distance_m == 20.0 and s.solver.runs == 10
    mesh = load_model(s.model)
    np.testing.assert_allclose(mesh.extents, [119.14, 242.61, 669.75], atol=1e-6)


def test_turtle_tower_yaml(shared_dir):
    s = load_scenario(SCENARIOS / "turtle_tower.yaml")
    assert Path(s.model.path) == (shared_dir / "models" / "turtle_tower_raw.stl").resolve()
    mesh = load_model(s.model)
    np.testing.assert_allclose(mesh.extents, [150.0, 210.0, 231.0], atol=0.05)


@pytest.mark.parametrize(
    "section, field, value, needle",
    [
        ("formation", "overlap_w", 1.2, "formation.overlap_w: must be in [0, 1), got 1.2"),
        ("viewpoints", "overlap_h", -0.1, "viewpoints.overlap_h: must be in [0, 1)"),
        ("camera", "distance_m", 0, "camera.distance_m: must be in (0, inf)"),
        ("model", "units", "km", "model.units: must be one of"),
        ("viewpoints", "mode", "fancy", "viewpoints.mode: must be one of"),
        ("coverage", "samples", 5, "coverage.samples: must be"),
        ("formation", "colour", "red", "formation.colour: unknown field"),
    ],
)
def test_bad_fields_name_file_and_field(tmp_path, section, field, value, needle):
    data = {"name": "x", "model": {"procedural": "small_tower"}}
    data.setdefault(section, {})
    data[section] = {**data[section], field: value}
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(data, source="scenarios/x.yaml")
    assert str(e.value).startswith("scenarios/x.yaml: ")
    assert needle in str(e.value)

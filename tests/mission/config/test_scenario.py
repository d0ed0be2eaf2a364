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


def test_the_paper_scenarios_keep_the_parallel_cameras_and_the_others_aim_per_drone():
    for path in sorted(SCENARIOS.glob("*.yaml")):
        s = load_scenario(path)
        paper = path.stem.endswith("_paper")
        assert s.aim.mode == ("parallel" if paper else "per_drone"), path.name
        assert s.formation.spacing == "paper", path.name  # eqs. 1-3 unless a scenario asks for auto
    assert load_scenario(None).aim.mode == "per_drone"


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
        ("aim", "mode", "parallel_cameras", "aim.mode: must be one of 'per_drone', 'parallel'"),
        ("aim", "range_factor", 0.5, "aim.range_factor: must be in [1, 10], got 0.5"),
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


@pytest.mark.parametrize(
    "section, field, value, needle",
    [
        ("mission", "max_alt_m", -5, "mission.max_alt_m: must be in (0, inf), got -5"),
        ("mission", "min_alt_m", 500, "mission.min_alt_m: must be in [0, 120], got 500"),
        ("mission", "home_m", [1, 2], "mission.home_m: must be a list of 3 numbers, got (1, 2)"),
        ("mission", "launch_points_m", 5, "mission.launch_points_m: must be a list of [x, y, z] points, got 5"),
        ("mission", "launch_points_m", [[0, 0]], "mission.launch_points_m[0]: must be a list of 3 numbers"),
        ("mission", "geofence_m", [[0, 0], [1, 0]], "mission.geofence_m: must be a list of at least 3 [x, y] points"),
        ("mission", "route_over", "yes", "mission.route_over: must be true or false, got 'yes'"),
        ("mission", "fail_on", 5, "mission.fail_on: must be a list of check names"),
        ("mission", "fail_on", ["altitude", "noise"], "mission.fail_on[1]: must be one of"),
        ("mission", "launch_layout", "circle", "mission.launch_layout: must be one of 'line', 'grid', got 'circle'"),
        ("vehicle", "autopilot", "inav", "vehicle.autopilot: must be one of 'ardupilot', 'px4', got 'inav'"),
        ("vehicle", "cruise_speed_m_s", 12.0, "vehicle.cruise_speed_m_s: must be in (0, max_speed_m_s=10], got 12.0"),
        ("vehicle", "reserve_fraction", 1.0, "vehicle.reserve_fraction: must be in [0, 1), got 1.0"),
        ("vehicle", "design_wind_m_s", 31, "vehicle.design_wind_m_s: must be in [0, 30], got 31"),
        ("vehicle", "hover_current_a", 0, "vehicle.hover_current_a: must be in (0, 500], got 0"),
        ("vehicle", "gimbal_yaw", 1, "vehicle.gimbal_yaw: must be true or false, got 1"),
        ("vehicle", "endurance_s", float("nan"), "vehicle.endurance_s: must be a finite number in (0, inf), got nan"),
        ("origin", "lat_deg", 91, "origin.lat_deg: must be in [-90, 90], got 91"),
        ("solver", "runs", 0, "solver.runs: must be"),
        ("formation", "rows", float("nan"), "formation.rows: "),
        ("routing", "mode", "teleport", "routing.mode: must be one of"),
    ],
)
def test_every_section_names_file_field_range_and_value(section, field, value, needle):
    data = {"name": "x", "model": {"procedural": "small_tower"}, section: {field: value}}
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(data, source="scenarios/x.yaml")
    assert str(e.value).startswith(f"scenarios/x.yaml: {section}.{field}")
    assert needle in str(e.value)
    assert e.value.__cause__ is not None  # wrapped at the boundary, the field's error kept

"""Loading OUT for a flight (mission.flight.fleet_mission): the vehicle profile from
missions.json, the defaults for older outputs, and the errors naming file and field."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict

import pytest
from _synthetic_flight import write_synthetic_flight

from mission.config.vehicle_profile import VehicleProfile
from mission.errors import PlanFileError
from mission.flight.fleet_mission import load_fleet_mission


def _set_vehicle(out, vehicle) -> None:
    mj = out / "missions.json"
    doc = json.loads(mj.read_text())
    doc["vehicle"] = vehicle
    mj.write_text(json.dumps(doc))


def test_the_profile_comes_from_missions_json(tmp_path):
    write_synthetic_flight(tmp_path)
    profile = VehicleProfile(max_speed_m_s=7.0, cruise_speed_m_s=4.0, gimbal_pitch_min_deg=-80.0)
    _set_vehicle(tmp_path, asdict(profile))
    assert load_fleet_mission(tmp_path).vehicle == profile


def test_an_older_output_gets_the_default_profile_and_a_log_line(tmp_path, caplog):
    write_synthetic_flight(tmp_path)  # its missions.json has no "vehicle"
    with caplog.at_level(logging.INFO, logger="mission.flight.fleet_mission"):
        m = load_fleet_mission(tmp_path)
    assert m.vehicle == VehicleProfile(autopilot="ardupilot")
    assert any(r.getMessage().startswith(f"{tmp_path / 'missions.json'}: no vehicle profile")
               for r in caplog.records)


def test_plan_files_alone_get_the_default_profile_of_their_autopilot(tmp_path):
    write_synthetic_flight(tmp_path)
    (tmp_path / "missions.json").unlink()
    for p in tmp_path.glob("uav*.plan"):  # PX4 plans
        doc = json.loads(p.read_text())
        doc["mission"]["firmwareType"] = 12
        p.write_text(json.dumps(doc))
    m = load_fleet_mission(tmp_path)
    assert m.autopilot == "px4" and m.vehicle == VehicleProfile(autopilot="px4")
    assert [d.drone_id for d in m.drones] == [1, 2]


@pytest.mark.parametrize(
    "vehicle, message",
    [({**asdict(VehicleProfile()), "max_speed_m_s": 50.0}, "vehicle.max_speed_m_s must be in (0, 40], got 50.0"),
     ({**asdict(VehicleProfile()), "top_speed": 5.0}, "vehicle: "),
     ({**asdict(VehicleProfile()), "autopilot": "px4"}, "vehicle.autopilot 'px4' differs from autopilot 'ardupilot'"),
     ([1, 2], "vehicle: must be an object, got list")],
    ids=["out-of-range", "unknown-field", "other-autopilot", "not-an-object"],
)
def test_a_bad_profile_names_the_file_and_the_field(tmp_path, vehicle, message):
    write_synthetic_flight(tmp_path)
    _set_vehicle(tmp_path, vehicle)
    with pytest.raises(PlanFileError) as ei:
        load_fleet_mission(tmp_path)
    assert str(ei.value).startswith(f"{tmp_path / 'missions.json'}: {message}"), str(ei.value)
    if "top_speed" in vehicle:
        assert "top_speed" in str(ei.value)


def test_a_plan_the_reader_refuses_is_refused(tmp_path):
    """One .plan reader (mission.formats.plan_file): a complex item is an error, as in
    plan-mission's own files (no laxer second parser)."""
    write_synthetic_flight(tmp_path)
    p = tmp_path / "uav1.plan"
    doc = json.loads(p.read_text())
    doc["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "survey"})
    p.write_text(json.dumps(doc))
    with pytest.raises(PlanFileError, match="uav1.plan"):
        load_fleet_mission(tmp_path)

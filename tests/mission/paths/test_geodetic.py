"""Planning frame <-> WGS-84: round trips to millimetres, axes and headings, bad origins."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from mission.config.scenario import scenario_from_dict
from mission.errors import FieldError, ScenarioError
from mission.paths.geodetic import (
    GeoOrigin,
    bearing_deg_to_model_yaw,
    geodetic_to_model,
    model_to_enu,
    model_to_geodetic,
    model_yaw_to_bearing_deg,
)

ORIGINS = [
    GeoOrigin(),
    GeoOrigin(lat_deg=-35.363261, lon_deg=149.16523, alt_amsl_m=584.0, heading_deg=37.5),
    GeoOrigin(lat_deg=69.65, lon_deg=18.95, alt_amsl_m=10.0, heading_deg=-120.0),
    GeoOrigin(lat_deg=0.0, lon_deg=179.999, alt_amsl_m=0.0, heading_deg=270.0),
]


@pytest.mark.parametrize("origin", ORIGINS, ids=["zurich", "canberra-37", "tromso-120", "dateline-270"])
def test_round_trip_to_millimetres(origin):
    rng = np.random.default_rng(1)
    pts = rng.uniform([-800, -800, -20], [800, 800, 700], size=(500, 3))
    lat, lon, alt = model_to_geodetic(pts, origin)
    back = geodetic_to_model(lat, lon, alt, origin)
    assert np.abs(back - pts).max() < 1e-3


@pytest.mark.parametrize("origin", ORIGINS[:3], ids=["zurich", "canberra", "tromso"])
def test_geodetic_round_trip(origin):
    lat = origin.lat_deg + np.linspace(-0.005, 0.005, 11)
    lon = origin.lon_deg + np.linspace(0.004, -0.004, 11)
    alt = origin.alt_amsl_m + np.linspace(0, 300, 11)
    p = geodetic_to_model(lat, lon, alt, origin)
    la, lo, al = model_to_geodetic(p, origin)
    # 1e-8 deg is about a millimetre
    assert np.abs(la - lat).max() < 1e-8 and np.abs(lo - lon).max() < 1e-8 and np.abs(al - alt).max() < 1e-3


def test_heading_turns_the_model_axes():
    o = GeoOrigin(heading_deg=90.0)  # +y points east, so +x points south
    enu = model_to_enu(np.array([[0.0, 10.0, 5.0], [10.0, 0.0, 0.0]]), o)
    np.testing.assert_allclose(enu, [[10.0, 0.0, 5.0], [0.0, -10.0, 0.0]], atol=1e-12)
    # against pymap3d directly: the model's +y of 100 m is 100 m east
    lat, lon, alt = model_to_geodetic(np.array([0.0, 100.0, 0.0]), o)
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, o.lat_deg, o.lon_deg, o.alt_amsl_m)
    assert abs(e - 100.0) < 1e-3 and abs(n) < 1e-3 and abs(u) < 1e-3


@pytest.mark.parametrize("heading", [0.0, 30.0, -75.0, 200.0])
def test_bearing_of_model_directions(heading):
    o = GeoOrigin(heading_deg=heading)
    # the model's +y has the origin's heading; +x is 90 deg clockwise from it
    assert model_yaw_to_bearing_deg(np.pi / 2, o) == pytest.approx(heading % 360)
    assert model_yaw_to_bearing_deg(0.0, o) == pytest.approx((heading + 90) % 360)
    yaws = np.linspace(-3, 3, 13)
    back = bearing_deg_to_model_yaw(model_yaw_to_bearing_deg(yaws, o), o)
    np.testing.assert_allclose(np.cos(back - yaws), 1.0, atol=1e-12)


@pytest.mark.parametrize(
    "field, value",
    [("lat_deg", 91.0), ("lat_deg", -90.5), ("lon_deg", 181.0), ("alt_amsl_m", float("nan")), ("heading_deg", 400.0)],
)
def test_bad_origin_is_rejected(field, value):
    with pytest.raises(FieldError, match=field):
        GeoOrigin(**{field: value})
    with pytest.raises(ScenarioError, match=f"origin.{field}"):
        scenario_from_dict({"model": {"procedural": "small_tower"}, "origin": {field: value}}, source="x.yaml")

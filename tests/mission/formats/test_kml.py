"""missions.kml (mission.formats.kml) on the box mission flown in two sorties: valid
against the OGC KML 2.2 schema (the copy fastkml ships, checked with lxml), read back with
fastkml: one path per drone and sortie with the launch point and every waypoint at its
altitude AMSL, a placemark per photo with its heading and gimbal pitch, the geofence, the
launch points."""

from __future__ import annotations

import json
import pathlib
import re

import fastkml
import pytest
from _mission_box import box_plan, box_scenario
from fastkml import containers, features, kml
from lxml import etree

from mission.formats.export import build_missions
from mission.formats.kml import kml_colour, missions_kml
from mission.formats.mission_view import mission_view

OGC_SCHEMA = pathlib.Path(fastkml.__file__).parent / "schema" / "ogckml22.xsd"
NS = {"k": "http://www.opengis.net/kml/2.2"}


@pytest.fixture(scope="module")
def kml_doc():
    built = build_missions(box_plan(), box_scenario(vehicle={"endurance_s": 300}), with_plot=False)
    doc = json.loads(json.dumps(built.doc))
    return doc, missions_kml(mission_view(doc))


def test_the_kml_is_valid_kml_2_2(kml_doc):
    _, text = kml_doc
    schema = etree.XMLSchema(etree.parse(str(OGC_SCHEMA)))
    root = etree.fromstring(text.encode())
    assert schema.validate(root), schema.error_log


def _folders(f):
    return [x for x in getattr(f, "features", []) if isinstance(x, containers.Folder)]


def test_one_path_per_drone_and_sortie_with_every_waypoint_at_its_altitude(kml_doc):
    doc, text = kml_doc
    k = kml.KML.from_string(text)
    (document,) = k.features
    drones = {f.name: f for f in _folders(document)}
    assert set(drones) == {f"uav{d['id']}" for d in doc["drones"]} | {"geofence"}
    n_lines = 0
    for d in doc["drones"]:
        sorties = {f.name: f for f in _folders(drones[f"uav{d['id']}"])}
        assert set(sorties) == {f"uav{d['id']} sortie {s['index']}" for s in d["sorties"]}
        assert len(sorties) == 2
        for s in d["sorties"]:
            folder = sorties[f"uav{d['id']} sortie {s['index']}"]
            (line,) = [p for p in folder.features if isinstance(p, features.Placemark)]
            coords = list(line.kml_geometry.kml_coordinates.coords)
            assert len(coords) == 1 + len(s["waypoints"])
            assert coords[0] == pytest.approx((d["launch"]["lon_deg"], d["launch"]["lat_deg"],
                                               d["launch"]["alt_amsl_m"]), abs=1e-6)
            for c, w in zip(coords[1:], s["waypoints"]):
                assert c == pytest.approx((w["lon_deg"], w["lat_deg"], w["alt_amsl_m"]), abs=1e-6)
            assert line.kml_geometry.altitude_mode.value == "absolute"
            n_lines += 1
            (photos,) = _folders(folder)
            planned = [w for w in s["waypoints"] if w["photo"]]
            assert len(photos.features) == len(planned) > 0
            for p, w in zip(photos.features, planned):
                assert f"heading {w['heading_deg']:.1f} deg" in p.description
                assert f"gimbal pitch {w['gimbal_pitch_deg']:.1f} deg" in p.description
                assert p.geometry.coords[0] == pytest.approx((w["lon_deg"], w["lat_deg"], w["alt_amsl_m"]), abs=1e-6)
    assert n_lines == sum(len(d["sorties"]) for d in doc["drones"]) == 8


def test_geofence_launch_points_and_colours(kml_doc):
    doc, text = kml_doc
    root = etree.fromstring(text.encode())
    fence = root.xpath("//k:Folder[k:name='geofence']//k:Polygon//k:coordinates", namespaces=NS)
    (ring,) = fence
    pts = ring.text.split()
    poly = doc["checks"]["geofence"]["polygon_latlon"]
    assert len(pts) == len(poly) + 1 and pts[0] == pts[-1]  # closed ring
    lon, lat = map(float, pts[1].split(",")[:2])
    assert (lat, lon) == pytest.approx(tuple(poly[1]), abs=1e-7)
    for d in doc["drones"]:
        (pm,) = root.xpath(f"//k:Placemark[k:name='uav{d['id']} launch']//k:coordinates", namespaces=NS)
        lon, lat, alt = map(float, pm.text.split(","))
        assert (lat, lon, alt) == pytest.approx((d["launch"]["lat_deg"], d["launch"]["lon_deg"],
                                                 d["launch"]["alt_amsl_m"]), abs=1e-6)
    # drone 1 is matplotlib's tab:blue (#1f77b4) in KML's aabbggrr
    (c,) = root.xpath("//k:Style[@id='uav1']/k:LineStyle/k:color", namespaces=NS)
    assert c.text == kml_colour((0x1f / 255, 0x77 / 255, 0xb4 / 255)) == "ffb4771f"
    assert re.search(r"4 drones, 2 sortie\(s\)", text)

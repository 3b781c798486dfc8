"""routes.kml: valid KML 2.2 (element order of the OGC schema, coordinates, closed rings),
what Google Earth shows (a folder per vehicle, 3D route, home and tasks, zones with holes),
and read back by GDAL's LIBKML driver as an independent reader."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import shapely

from gcs_planner.mission import NoFlyZone, Vehicle
from gcs_planner.missionfiles import routes_kml, write_routes_kml

NS = "{http://www.opengis.net/kml/2.2}"

#: The children each element may have, in the order of OGC 07-147r2 (ogckml22.xsd) for the
#: elements this writer uses (a Feature's name, open, description, styleUrl, StyleSelector,
#: then its Geometry or Features).
ORDER = {
    "kml": ["Document"],
    "Document": ["name", "open", "description", "Style", "Folder", "Placemark"],
    "Folder": ["name", "open", "description", "Folder", "Placemark"],
    "Placemark": ["name", "description", "styleUrl", "Point", "LineString", "Polygon"],
    "Style": ["IconStyle", "LineStyle", "PolyStyle"],
    "IconStyle": ["color", "scale"],
    "LineStyle": ["color", "width"],
    "PolyStyle": ["color"],
    "Point": ["extrude", "altitudeMode", "coordinates"],
    "LineString": ["extrude", "tessellate", "altitudeMode", "coordinates"],
    "Polygon": ["extrude", "tessellate", "altitudeMode", "outerBoundaryIs", "innerBoundaryIs"],
    "outerBoundaryIs": ["LinearRing"],
    "innerBoundaryIs": ["LinearRing"],
    "LinearRing": ["coordinates"],
}
#: Elements that hold exactly one of their children (a Placemark one Geometry).
ONE_OF = {"Placemark": {"Point", "LineString", "Polygon"}}
ALTITUDE_MODES = {"clampToGround", "relativeToGround", "absolute"}
TUPLE = re.compile(r"-?\d+(\.\d+)?,-?\d+(\.\d+)?(,-?\d+(\.\d+)?)?")


def validate_kml(text: str) -> ET.Element:
    """Check the document against the KML 2.2 rules its elements are bound by."""
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>')
    root = ET.fromstring(text)
    assert root.tag == f"{NS}kml"
    styles = set()
    for el in root.iter():
        assert el.tag.startswith(NS), el.tag
        tag = el.tag[len(NS):]
        if tag == "Style":
            styles.add(el.get("id"))
        if tag not in ORDER:
            assert len(el) == 0, f"{tag} should be a leaf"
            continue
        kids = [c.tag[len(NS):] for c in el]
        allowed = ORDER[tag]
        assert all(k in allowed for k in kids), (tag, kids)
        ranks = [allowed.index(k) for k in kids]
        assert ranks == sorted(ranks), f"{tag} children out of schema order: {kids}"
        for single in ("name", "description", "styleUrl", "coordinates", "altitudeMode", "LinearRing"):
            assert kids.count(single) <= 1, (tag, single)
        if tag in ONE_OF:
            assert sum(k in ONE_OF[tag] for k in kids) == 1, (tag, kids)
        if tag == "Polygon":
            assert kids.count("outerBoundaryIs") == 1
    for el in root.iter(f"{NS}altitudeMode"):
        assert el.text in ALTITUDE_MODES
    for el in root.iter(f"{NS}color"):
        assert re.fullmatch(r"[0-9a-f]{8}", el.text), el.text
    for el in root.iter(f"{NS}styleUrl"):
        assert el.text.startswith("#") and el.text[1:] in styles
    for el in root.iter(f"{NS}coordinates"):
        tuples = el.text.split()
        assert tuples and all(TUPLE.fullmatch(t) for t in tuples), el.text[:80]
        for t in tuples:
            lon, lat = map(float, t.split(",")[:2])
            assert -180 <= lon <= 180 and -90 <= lat <= 90
    for ring in root.iter(f"{NS}LinearRing"):
        tuples = ring.find(f"{NS}coordinates").text.split()
        assert len(tuples) >= 4 and tuples[0] == tuples[-1]
    return root


def wp(lat, lon, alt, task=None):
    return SimpleNamespace(lat_deg=lat, lon_deg=lon, alt_amsl_m=alt, task=task)


def routes():
    v1 = Vehicle("uav1", 36.60, -84.30)
    r1 = SimpleNamespace(vehicle=v1, tasks=["t01", "t02"], length_m=2345.0, waypoints=[
        wp(36.60, -84.30, 540.0, "home"), wp(36.61, -84.29, 560.5), wp(36.62, -84.25, 602.25, "t01"),
        wp(36.58, -84.22, 580.0, "t02"), wp(36.60, -84.30, 540.0, "home")])
    r2 = SimpleNamespace(vehicle=Vehicle("uav2", 36.55, -84.20), tasks=[], length_m=0.0,
                         waypoints=[wp(36.55, -84.20, 400.0, "home")])
    return [r1, r2]


ZONES = (NoFlyZone("quarry", ((36.58, -84.28), (36.59, -84.28), (36.59, -84.27))),
         NoFlyZone("reserve & park", ((36.50, -84.30), (36.54, -84.30), (36.54, -84.24), (36.50, -84.24)),
                   (((36.51, -84.29), (36.53, -84.29), (36.53, -84.25), (36.51, -84.25)),)))


def test_routes_kml_is_valid_kml_22_with_a_folder_per_vehicle() -> None:
    root = validate_kml(routes_kml(routes(), ZONES, name="demo <survey>"))
    doc = root.find(f"{NS}Document")
    assert doc.find(f"{NS}name").text == "demo <survey>"
    folders = doc.findall(f"{NS}Folder")
    assert [f.find(f"{NS}name").text for f in folders] == ["uav1", "uav2", "No-fly zones"]
    names = [p.find(f"{NS}name").text for p in folders[0].findall(f"{NS}Placemark")]
    assert names == ["uav1 route", "uav1 home", "t01", "t02"]
    line = folders[0].find(f"{NS}Placemark/{NS}LineString")
    assert line.find(f"{NS}altitudeMode").text == "absolute"
    xyz = np.array([[float(c) for c in t.split(",")] for t in line.find(f"{NS}coordinates").text.split()])
    np.testing.assert_array_equal(xyz, [[w.lon_deg, w.lat_deg, w.alt_amsl_m] for w in routes()[0].waypoints])
    home = folders[0].findall(f"{NS}Placemark")[1].find(f"{NS}Point")
    assert home.find(f"{NS}altitudeMode").text == "clampToGround"
    t01 = folders[0].findall(f"{NS}Placemark")[2].find(f"{NS}Point/{NS}coordinates").text
    assert t01 == "-84.25000000,36.62000000,602.250"
    # A vehicle without tasks: its route is its home point.
    assert folders[1].find(f"{NS}Placemark/{NS}Point") is not None
    reserve = folders[2].findall(f"{NS}Placemark")[1].find(f"{NS}Polygon")
    assert len(reserve.findall(f"{NS}innerBoundaryIs")) == 1


def test_routes_kml_reads_back_through_gdal(tmp_path) -> None:
    path = write_routes_kml(tmp_path / "routes.kml", routes(), ZONES, name="demo")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["routes.kml"]
    layers = [str(n) for n, _ in pyogrio.list_layers(path)]
    assert layers == ["uav1", "uav2", "No-fly zones"]
    meta, _, wkb, fields = pyogrio.raw.read(path, layer="uav1")
    geoms = shapely.from_wkb(wkb)
    assert [g.geom_type for g in geoms] == ["LineString", "Point", "Point", "Point"]
    assert shapely.get_coordinates(geoms[0], include_z=True)[:, 2].tolist() == \
        [540.0, 560.5, 602.25, 580.0, 540.0]
    meta, _, wkb, fields = pyogrio.raw.read(path, layer="No-fly zones")
    zones = shapely.from_wkb(wkb)
    names = dict(zip(meta["fields"], fields))["Name"].tolist()
    assert names == ["quarry", "reserve & park"]
    assert len(zones[1].interiors) == 1 and zones[1].is_valid
    assert zones[1].area == pytest.approx(0.04 * 0.06 - 0.02 * 0.04)


def test_plan_writes_routes_kml_for_google_earth(tmp_path, monkeypatch) -> None:
    """routes.kml of a real plan: its route lines are routes.geojson's, zones included."""
    import json

    from test_pipeline import DEMO, mission_copy, plan

    monkeypatch.setenv("GCS_PLANNER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("GCS_PLANNER_PROGRESS", "0")

    def small(doc):
        doc["vehicles"] = doc["vehicles"][:2]
        doc["tasks"] = doc["tasks"][:6]

    out = tmp_path / "out"
    rc, _, err = plan(str(mission_copy(tmp_path, small)), "--out", str(out))
    assert rc == 0, err
    root = validate_kml((out / "routes.kml").read_text())
    geo = json.loads((out / "routes.geojson").read_text())
    lines = {f["properties"]["vehicle"]: f["geometry"]["coordinates"] for f in geo["features"]
             if f["geometry"]["type"] == "LineString"}
    doc = root.find(f"{NS}Document")
    folders = {f.find(f"{NS}name").text: f for f in doc.findall(f"{NS}Folder")}
    assert list(folders) == ["uav1", "uav2", "No-fly zones"] and lines
    for name in lines:
        coords = folders[name].find(f"{NS}Placemark/{NS}LineString/{NS}coordinates").text.split()
        np.testing.assert_allclose([[float(c) for c in t.split(",")] for t in coords], lines[name],
                                   atol=1e-6)
    zones = doc.findall(f"{NS}Folder")[-1].findall(f"{NS}Placemark")
    assert len(zones) == 2 and DEMO.exists()

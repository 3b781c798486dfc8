"""Mission inputs from GIS files: each format, a projected CRS, names, vehicle fields, zones
with holes, mixing with inline lists, and every bad case as one line naming file, layer,
feature and field."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import shapely
import yaml

from gcs_planner.cli import main
from gcs_planner.errors import MissionError
from gcs_planner.mission import NoFlyZone, Task, load_mission, read_task_file

ROOT = Path(__file__).resolve().parent.parent
DEM = ROOT / "dem" / "jacksboro.tif"

TASKS = [("t01", 36.62, -84.25), ("t02", 36.58, -84.22), ("t03", 36.57, -84.28)]
VEHICLES = [("uav1", 36.60, -84.30), ("uav2", 36.55, -84.20)]
#: A zone with one hole (lat, lon rings, open).
OUTER = [(36.56, -84.30), (36.60, -84.30), (36.60, -84.24), (36.56, -84.24)]
HOLE = [(36.57, -84.29), (36.59, -84.29), (36.59, -84.25), (36.57, -84.25)]

BASE: dict[str, Any] = {
    "name": "gis", "dem": str(DEM), "safety_height_m": 40,
    "vehicles": [{"name": n, "lat": la, "lon": lo} for n, la, lo in VEHICLES],
    "tasks": [{"name": n, "lat": la, "lon": lo} for n, la, lo in TASKS],
}


def mission(tmp_path: Path, **sections: Any) -> Path:
    doc = copy.deepcopy(BASE)
    doc.update(sections)
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


# -- writing the files (by hand for the text formats, by pyogrio for the binary ones) ---------

def geojson(path: Path, features: list[tuple[dict, dict | None]]) -> Path:
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": props, "geometry": geom} for props, geom in features]}))
    return path


def point(lat: float, lon: float) -> dict:
    return {"type": "Point", "coordinates": [lon, lat]}


def ring_lonlat(ring: list[tuple[float, float]]) -> list[list[float]]:
    return [[lon, lat] for lat, lon in [*ring, ring[0]]]


def kml_text(placemarks: str, folder: str | None = None) -> str:
    body = f"<Folder><name>{folder}</name>{placemarks}</Folder>" if folder else placemarks
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">'
            f"<Document><name>doc</name>{body}</Document></kml>\n")


def kml_point(name: str, lat: float, lon: float, data: dict | None = None) -> str:
    extended = ""
    if data:
        extended = "<ExtendedData>" + "".join(
            f'<Data name="{k}"><value>{v}</value></Data>' for k, v in data.items()) + "</ExtendedData>"
    return (f"<Placemark><name>{name}</name>{extended}<Point><coordinates>{lon},{lat},0"
            "</coordinates></Point></Placemark>")


def ogr(path: Path, geoms: list, fields: dict[str, list], *, driver: str, crs: str = "EPSG:4326",
        layer: str | None = None, geometry_type: str = "Point", append: bool = False) -> Path:
    """Write a layer with pyogrio (the reader's own library), shapely geometries given."""
    columns = [np.array(v, dtype=object if isinstance(v[0], str) else None) for v in fields.values()]
    pyogrio.raw.write(path, shapely.to_wkb(np.array(geoms, dtype=object)), columns, list(fields),
                      driver=driver, crs=crs, layer=layer, geometry_type=geometry_type,
                      append=append)
    return path


def lonlat_points(rows) -> list:
    return [shapely.Point(lon, lat) for _, lat, lon in rows]


TASK_FORMATS = ["geojson", "kml", "kmz", "shp", "gpkg", "csv"]


def write_tasks(tmp_path: Path, fmt: str) -> Path:
    names = [n for n, *_ in TASKS]
    if fmt == "geojson":
        return geojson(tmp_path / "tasks.geojson",
                       [({"name": n}, point(la, lo)) for n, la, lo in TASKS])
    if fmt in ("kml", "kmz"):
        text = kml_text("".join(kml_point(n, la, lo) for n, la, lo in TASKS))
        if fmt == "kml":
            (tmp_path / "tasks.kml").write_text(text)
            return tmp_path / "tasks.kml"
        with zipfile.ZipFile(tmp_path / "tasks.kmz", "w") as z:
            z.writestr("doc.kml", text)
        return tmp_path / "tasks.kmz"
    if fmt == "csv":
        path = tmp_path / "tasks.csv"
        path.write_text("Name,Latitude,Longitude,note\n"
                        + "".join(f"{n},{la},{lo},x\n" for n, la, lo in TASKS))
        return path
    driver = {"shp": "ESRI Shapefile", "gpkg": "GPKG"}[fmt]
    return ogr(tmp_path / f"tasks.{fmt}", lonlat_points(TASKS), {"name": names}, driver=driver)


# -- reading each format ---------------------------------------------------------------------

@pytest.mark.parametrize("fmt", TASK_FORMATS)
def test_tasks_from_each_format_equal_the_inline_list(tmp_path, fmt) -> None:
    path = write_tasks(tmp_path, fmt)
    m = load_mission(mission(tmp_path, tasks={"file": path.name}))
    assert m.tasks == tuple(Task(n, la, lo) for n, la, lo in TASKS)
    assert m.tasks[1].source.startswith(f"{path}: layer ") and "feature 1 (t02)" in m.tasks[1].source


def test_projected_shapefile_is_transformed_to_wgs84(tmp_path) -> None:
    from rasterio.warp import transform

    lats, lons = [la for _, la, _ in TASKS], [lo for *_, lo in TASKS]
    x, y = transform("EPSG:4326", "EPSG:32616", lons, lats)
    path = ogr(tmp_path / "utm.shp", [shapely.Point(a, b) for a, b in zip(x, y)],
               {"name": [n for n, *_ in TASKS]}, driver="ESRI Shapefile", crs="EPSG:32616")
    assert path.with_suffix(".prj").exists()
    m = load_mission(mission(tmp_path, tasks={"file": "utm.shp"}))
    got = np.array([(t.lat_deg, t.lon_deg) for t in m.tasks])
    np.testing.assert_allclose(got, np.column_stack([lats, lons]), atol=1e-8)
    # The same file without its .prj: the CRS must be given, and then reads the same.
    path.with_suffix(".prj").unlink()
    with pytest.raises(MissionError, match=r"utm.shp: layer 'utm': declares no CRS and its "
                                           r"coordinates are not longitude/latitude"):
        load_mission(mission(tmp_path, tasks={"file": "utm.shp"}))
    again = load_mission(mission(tmp_path, tasks={"file": "utm.shp", "crs": "EPSG:32616"}))
    assert again.tasks == m.tasks


def test_names_from_a_chosen_property_the_feature_name_or_the_index(tmp_path) -> None:
    geojson(tmp_path / "poles.geojson", [
        ({"pole_id": "P-17", "name": "ignored"}, point(36.62, -84.25)),
        ({"pole_id": 18}, {"type": "MultiPoint", "coordinates": [[-84.22, 36.58], [-84.28, 36.57]]}),
    ])
    m = load_mission(mission(tmp_path, tasks={"file": "poles.geojson", "name": "pole_id"}))
    assert [t.name for t in m.tasks] == ["P-17", "18-1", "18-2"]
    geojson(tmp_path / "bare.geojson", [({}, point(36.62, -84.25)), ({"NAME": "x"}, point(36.58, -84.22))])
    m = load_mission(mission(tmp_path, tasks={"file": "bare.geojson"}))
    assert [t.name for t in m.tasks] == ["bare-0", "x"]
    assert read_task_file(tmp_path / "poles.geojson", name="pole_id") == list(
        load_mission(mission(tmp_path, tasks={"file": "poles.geojson", "name": "pole_id"})).tasks)


def test_inline_lists_mix_with_files(tmp_path) -> None:
    write_tasks(tmp_path, "geojson")
    geojson(tmp_path / "more.geojson", [({"name": "t09"}, point(36.61, -84.18))])
    m = load_mission(mission(tmp_path, tasks=[{"name": "t00", "lat": 36.6, "lon": -84.26},
                                              {"file": "tasks.geojson"}, {"file": "more.geojson"}]))
    assert [t.name for t in m.tasks] == ["t00", "t01", "t02", "t03", "t09"]


def test_vehicle_fields_come_from_properties_and_the_reference(tmp_path) -> None:
    (tmp_path / "launch.kml").write_text(kml_text(
        kml_point("uav1", 36.60, -84.30, {"speed_mps": "14", "firmware": "PX4", "sysid": "7"})
        + kml_point("uav2", 36.55, -84.20), folder="sites"))
    m = load_mission(mission(tmp_path, vehicles={"file": "launch.kml", "max_flight_time_s": 1800}))
    v1, v2 = m.vehicles
    assert (v1.name, v1.speed_mps, v1.firmware, v1.sysid, v1.max_flight_time_s) == \
        ("uav1", 14.0, "px4", 7, 1800.0)
    assert (v2.name, v2.speed_mps, v2.firmware, v2.sysid) == ("uav2", 12.0, "ardupilot", None)
    assert (v2.lat_deg, v2.lon_deg) == (36.55, -84.20)


def test_shapefile_vehicle_fields_cut_to_ten_characters_are_recognised(tmp_path) -> None:
    with pytest.warns(RuntimeWarning):  # GDAL tells that it cuts the long names
        ogr(tmp_path / "launch.shp", lonlat_points(VEHICLES),
            {"name": ["uav1", "uav2"], "max_flight_time_s": [1200.0, 900.0],
             "climb_rate_mps": [4.0, 5.0], "sysid": [3.0, 4.0]}, driver="ESRI Shapefile")
    m = load_mission(mission(tmp_path, vehicles={"file": "launch.shp"}))
    assert [(v.max_flight_time_s, v.climb_rate_mps, v.sysid) for v in m.vehicles] == \
        [(1200.0, 4.0, 3), (900.0, 5.0, 4)]


def test_misspelt_vehicle_property_is_warned_about(tmp_path, capsys) -> None:
    geojson(tmp_path / "launch.geojson", [({"name": n, "speed_mph": 30}, point(la, lo))
                                          for n, la, lo in VEHICLES])
    m = load_mission(mission(tmp_path, vehicles={"file": "launch.geojson"}))
    assert m.vehicles[0].speed_mps == 12.0
    assert "property 'speed_mph' is not a vehicle field (did you mean 'speed_mps'?)" in \
        capsys.readouterr().err


def holed_zones_gpkg(tmp_path: Path) -> Path:
    """restricted: a holed polygon and a two-part multipolygon; other: one more layer."""
    holed = shapely.Polygon([(lo, la) for la, lo in OUTER], [[(lo, la) for la, lo in HOLE]])
    two = shapely.MultiPolygon([shapely.box(-84.20, 36.50, -84.19, 36.51),
                                shapely.box(-84.18, 36.50, -84.17, 36.51)])
    path = ogr(tmp_path / "airspace.gpkg", [holed, two], {"name": ["ring", "pair"]},
               driver="GPKG", layer="restricted", geometry_type="MultiPolygon")
    ogr(path, [shapely.box(-84.1, 36.5, -84.09, 36.51)], {"name": ["x"]}, driver="GPKG",
        layer="other", geometry_type="Polygon", append=True)
    return path


def test_zones_with_holes_and_multipolygons_from_a_geopackage_layer(tmp_path) -> None:
    holed_zones_gpkg(tmp_path)
    m = load_mission(mission(tmp_path, no_fly={"file": "airspace.gpkg", "layer": "restricted"}))
    assert [z.name for z in m.no_fly] == ["ring", "pair-1", "pair-2"]
    ring = m.no_fly[0]
    assert set(ring.polygon) == set(OUTER) and len(ring.holes) == 1 and set(ring.holes[0]) == set(HOLE)
    assert m.no_fly[0] == NoFlyZone("ring", ring.polygon, ring.holes)
    assert "part 2" in m.no_fly[2].source
    with pytest.raises(MissionError, match=r"airspace.gpkg: has 2 layers \(restricted, other\); "
                                           "choose one with layer:"):
        load_mission(mission(tmp_path, no_fly={"file": "airspace.gpkg"}))


def test_inline_zone_with_a_hole_equals_the_file_zone(tmp_path) -> None:
    geojson(tmp_path / "zone.geojson", [({"name": "ring"}, {
        "type": "Polygon", "coordinates": [ring_lonlat(OUTER), ring_lonlat(HOLE)]})])
    from_file = load_mission(mission(tmp_path, no_fly={"file": "zone.geojson"})).no_fly
    inline = load_mission(mission(tmp_path, no_fly=[{
        "name": "ring", "polygon": [list(p) for p in OUTER],
        "holes": [[list(p) for p in HOLE]]}])).no_fly
    assert from_file == inline


def test_touching_zones_with_a_repeated_name_load_from_a_file(tmp_path) -> None:
    west = [(36.50, -84.30), (36.52, -84.30), (36.52, -84.28), (36.50, -84.28)]
    east = [(36.50, -84.28), (36.52, -84.28), (36.52, -84.26), (36.50, -84.26)]
    geojson(tmp_path / "z.geojson", [({"name": "danger area"}, {"type": "Polygon",
                                      "coordinates": [ring_lonlat(r)]}) for r in (west, east)])
    m = load_mission(mission(tmp_path, no_fly={"file": "z.geojson"}))
    assert [z.name for z in m.no_fly] == ["danger area", "danger area"]
    assert [set(z.polygon) for z in m.no_fly] == [set(west), set(east)]


def test_kml_folders_are_read_together(tmp_path) -> None:
    placemarks = kml_point("t01", *TASKS[0][1:]) + \
        f"<Folder><name>north</name>{kml_point('t02', *TASKS[1][1:])}" \
        f"<Folder><name>deep</name>{kml_point('t03', *TASKS[2][1:])}</Folder></Folder>"
    (tmp_path / "tasks.kml").write_text(kml_text(placemarks))
    m = load_mission(mission(tmp_path, tasks={"file": "tasks.kml"}))
    assert sorted(t.name for t in m.tasks) == ["t01", "t02", "t03"]


# -- bad inputs: one line naming file, layer, feature and field; exit 2; nothing written -------

def run_plan(path: Path, out: Path) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["plan", str(path), "--out", str(out)])
    return rc, err.getvalue()


def _line_zone(tmp_path):
    geojson(tmp_path / "z.geojson", [({"name": "fence"}, {
        "type": "LineString", "coordinates": [[-84.3, 36.5], [-84.2, 36.5], [-84.2, 36.6]]})])
    return {"no_fly": {"file": "z.geojson"}}, \
        "z.geojson: layer 'z': feature 0 (fence): is a LineString, not a Polygon"


def _unclosed(tmp_path):
    (tmp_path / "z.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "open"}, "geometry": {
            "type": "Polygon", "coordinates": [[[-84.3, 36.5], [-84.2, 36.5], [-84.2, 36.6]]]}}]}))
    return {"no_fly": {"file": "z.geojson"}}, \
        "z.geojson: layer 'z': feature 0 (open): its geometry is invalid: a ring is not closed"


def _antimeridian(tmp_path):
    geojson(tmp_path / "z.geojson", [({"name": "pacific"}, {"type": "Polygon", "coordinates": [
        [[179.9, 36.5], [-179.9, 36.5], [-179.9, 36.6], [179.9, 36.6], [179.9, 36.5]]]})])
    return {"no_fly": {"file": "z.geojson"}}, \
        "z.geojson: layer 'z': feature 0 (pacific): spans longitudes -179.9 to 179.9: it crosses the antimeridian"


def _bowtie(tmp_path):
    geojson(tmp_path / "z.geojson", [({"name": "bow"}, {"type": "Polygon", "coordinates": [
        [[-84.3, 36.5], [-84.2, 36.6], [-84.2, 36.5], [-84.3, 36.6], [-84.3, 36.5]]]})])
    return {"no_fly": {"file": "z.geojson"}}, \
        "z.geojson: layer 'z': feature 0 (bow): is not a valid polygon: self-intersection at (36.550000, -84.250000)"


def _hole_outside(tmp_path):
    far = [(36.40, -84.10), (36.41, -84.10), (36.41, -84.09)]
    return {"no_fly": [{"name": "bad", "polygon": [list(p) for p in OUTER],
                        "holes": [[list(p) for p in far]]}]}, \
        "mission.yaml: no_fly[0]: its holes do not fit its exterior: hole lies outside shell"


def _outside_dem(tmp_path):
    geojson(tmp_path / "t.geojson", [({"name": "a"}, point(36.6, -84.25)),
                                     ({"name": "far"}, point(40.0, -84.25))])
    return {"tasks": {"file": "t.geojson"}}, \
        "t.geojson: layer 't': feature 1 (far): (40.000000, -84.250000) is outside the DEM"


def _missing_name_property(tmp_path):
    geojson(tmp_path / "t.geojson", [({"name": "a"}, point(36.6, -84.25))])
    return {"tasks": {"file": "t.geojson", "name": "pole_id"}}, \
        "t.geojson: layer 't': no property 'pole_id' to name the features (its properties: name)"


def _empty_name(tmp_path):
    geojson(tmp_path / "t.geojson", [({"pole_id": "a"}, point(36.6, -84.25)),
                                     ({"pole_id": None}, point(36.6, -84.24))])
    return {"tasks": {"file": "t.geojson", "name": "pole_id"}}, \
        "t.geojson: layer 't': feature 1: pole_id: is empty; every feature needs a name"


def _unreadable(tmp_path):
    (tmp_path / "t.geojson").write_text("{this is not json")
    return {"tasks": {"file": "t.geojson"}}, "t.geojson: cannot read it as a GIS file"


def _empty_file(tmp_path):
    (tmp_path / "t.geojson").write_text("")
    return {"tasks": {"file": "t.geojson"}}, "t.geojson: the file is empty"


def _no_features(tmp_path):
    geojson(tmp_path / "t.geojson", [])
    return {"tasks": {"file": "t.geojson"}}, "t.geojson: layer 't' holds no feature"


def _missing_file(tmp_path):
    return {"tasks": {"file": "nowhere.gpkg"}}, "nowhere.gpkg: file not found"


def _bad_value(tmp_path):
    (tmp_path / "v.kml").write_text(kml_text(kml_point("uav1", 36.6, -84.3, {"speed_mps": "fast"})
                                             + kml_point("uav2", 36.55, -84.2)))
    return {"vehicles": {"file": "v.kml"}}, \
        "v.kml: layer 'doc': feature 0 (uav1): speed_mps: 'fast' is not a number"


def _bad_vehicle_name(tmp_path):
    (tmp_path / "v.kml").write_text(kml_text(kml_point("Launch A", 36.6, -84.3)))
    return {"vehicles": {"file": "v.kml"}}, \
        "v.kml: layer 'doc': feature 0 (Launch A): Name: 'Launch A' is not a valid vehicle name"


def _duplicate_across(tmp_path):
    geojson(tmp_path / "t.geojson", [({"name": "t02"}, point(36.6, -84.25))])
    return {"tasks": [{"name": "t02", "lat": 36.58, "lon": -84.22}, {"file": "t.geojson"}]}, \
        "t.geojson: layer 't': feature 0 (t02): name: duplicate name 't02' (also tasks[0])"


def _point_for_zone(tmp_path):
    geojson(tmp_path / "z.geojson", [({"name": "pin"}, point(36.6, -84.25))])
    return {"no_fly": {"file": "z.geojson"}}, "z.geojson: layer 'z': feature 0 (pin): is a Point"


def _polygon_for_task(tmp_path):
    geojson(tmp_path / "t.geojson", [({"name": "area"}, {"type": "Polygon", "coordinates": [
        ring_lonlat(OUTER)]})])
    return {"tasks": {"file": "t.geojson"}}, \
        "t.geojson: layer 't': feature 0 (area): is a Polygon; tasks need Point or MultiPoint"


def _unknown_layer(tmp_path):
    holed_zones_gpkg(tmp_path)
    return {"no_fly": {"file": "airspace.gpkg", "layer": "restricted_areas"}}, \
        "airspace.gpkg: has no layer 'restricted_areas' (its layers: restricted, other)"


def _unknown_ref_key(tmp_path):
    write_tasks(tmp_path, "geojson")
    return {"tasks": {"file": "tasks.geojson", "layr": "x"}}, \
        "mission.yaml: tasks.layr: unknown key (did you mean 'layer'?)"


def _csv_without_coordinates(tmp_path):
    (tmp_path / "t.csv").write_text("name,north,east\na,36.6,-84.25\n")
    return {"tasks": {"file": "t.csv"}}, \
        "t.csv: layer 't': feature 0 (a): has no geometry (no latitude/longitude columns found"


BAD = [_line_zone, _unclosed, _antimeridian, _bowtie, _hole_outside, _outside_dem,
       _missing_name_property, _empty_name, _unreadable, _empty_file, _no_features,
       _missing_file, _bad_value, _bad_vehicle_name, _duplicate_across, _point_for_zone,
       _polygon_for_task, _unknown_layer, _unknown_ref_key, _csv_without_coordinates]


@pytest.mark.parametrize("case", BAD, ids=[c.__name__.strip("_") for c in BAD])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, case) -> None:
    sections, expected = case(tmp_path)
    out = tmp_path / "out"
    rc, err = run_plan(mission(tmp_path, **sections), out)
    assert rc == 2 and expected in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


# -- end to end: a plan from files is the plan from the same mission in YAML -----------------

HOLE_MISSION = {
    "name": "hole", "dem": str(DEM), "safety_height_m": 40, "ceiling_amsl_m": 950,
    "vehicles": [{"name": "uav1", "lat": 36.600, "lon": -84.322, "speed_mps": 15, "sysid": 3}],
    "tasks": [{"name": "t03", "lat": 36.63011, "lon": -84.30507},
              {"name": "t07", "lat": 36.61729, "lon": -84.31654},
              {"name": "t17", "lat": 36.56981, "lon": -84.31118}],
    "no_fly": [{"name": "reserve",
                "polygon": [[36.53, -84.36], [36.66, -84.36], [36.66, -84.26], [36.53, -84.26]],
                "holes": [[[36.55, -84.34], [36.64, -84.34], [36.64, -84.28], [36.55, -84.28]]]}],
}


def hole_mission_as_files(tmp_path: Path) -> Path:
    """HOLE_MISSION with its vehicles in a KML, tasks in a GeoJSON, zone in a GeoPackage."""
    (tmp_path / "launch.kml").write_text(kml_text("".join(
        kml_point(v["name"], v["lat"], v["lon"], {"speed_mps": v["speed_mps"], "sysid": v["sysid"]})
        for v in HOLE_MISSION["vehicles"]), folder="sites"))
    geojson(tmp_path / "tasks.geojson", [({"name": t["name"]}, point(t["lat"], t["lon"]))
                                         for t in HOLE_MISSION["tasks"]])
    zone = HOLE_MISSION["no_fly"][0]
    poly = shapely.Polygon([(lo, la) for la, lo in zone["polygon"]],
                           [[(lo, la) for la, lo in h] for h in zone["holes"]])
    ogr(tmp_path / "airspace.gpkg", [poly], {"name": ["reserve"]}, driver="GPKG",
        layer="restricted", geometry_type="Polygon")
    doc = dict(HOLE_MISSION, vehicles={"file": "launch.kml"}, tasks={"file": "tasks.geojson"},
               no_fly={"file": "airspace.gpkg", "layer": "restricted"})
    path = tmp_path / "files.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.slow
def test_plan_from_gis_files_equals_the_yaml_plan_and_flies_inside_the_hole(tmp_path, monkeypatch):
    monkeypatch.setenv("GCS_PLANNER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("GCS_PLANNER_PROGRESS", "0")
    inline = tmp_path / "inline.yaml"
    inline.write_text(yaml.safe_dump(HOLE_MISSION, sort_keys=False))
    files = hole_mission_as_files(tmp_path)
    a, b = load_mission(inline), load_mission(files)
    assert (a.vehicles, a.tasks, a.no_fly) == (b.vehicles, b.tasks, b.no_fly)
    outs = []
    for path in (inline, files):
        out = tmp_path / f"out-{path.stem}"
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            assert main(["plan", str(path), "--out", str(out)]) == 0, err.getvalue()
        outs.append(out)
    docs = [json.loads((o / "plan.json").read_text()) for o in outs]
    for key in ("J", "total_m", "makespan_m"):
        assert docs[0][key] == docs[1][key]
    assert [v["tasks"] for v in docs[0]["vehicles"]] == [v["tasks"] for v in docs[1]["vehicles"]]
    for name in ("uav1.waypoints", "uav1.plan", "routes.geojson", "routes.kml"):
        assert (outs[0] / name).read_text() == (outs[1] / name).read_text(), name
    # The routes stay in the hole: the .plan's exclusion fences are the zone's hole-free
    # pieces, and the independent check of the written directory passes.
    plan_doc = json.loads((outs[1] / "uav1.plan").read_text())
    assert len(plan_doc["geoFence"]["polygons"]) >= 2
    with contextlib.redirect_stdout(io.StringIO()) as report:
        assert main(["check", str(outs[1])]) == 0
    assert "FAIL" not in report.getvalue()

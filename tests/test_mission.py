"""Mission file: schema, one-line errors naming the field, and placing points on the DEM."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import scipy.ndimage
import yaml

from gcs_planner import cli
from gcs_planner.errors import MissionError
from gcs_planner.mission import Mission, load_mission, locate_points, no_fly_xy
from gcs_planner.oracle import compute_oracle
from gcs_planner.space import build_space
from gcs_planner.terrain import Terrain, load_terrain

ROOT = Path(__file__).resolve().parent.parent
DEM = ROOT / "dem" / "jacksboro.tif"
DEMO = ROOT / "missions" / "jacksboro_demo.yaml"

BASE: dict[str, Any] = {
    "name": "unit",
    "dem": str(DEM),
    "alpha": 0.5,
    "safety_height_m": 40,
    "vehicles": [
        {"name": "uav1", "lat": 36.60, "lon": -84.30},
        {"name": "uav2", "lat": 36.55, "lon": -84.20, "speed_mps": 10, "sysid": 2},
    ],
    "tasks": [
        {"name": "t01", "lat": 36.62, "lon": -84.25},
        {"name": "t02", "lat": 36.58, "lon": -84.22},
        {"name": "t03", "lat": 36.57, "lon": -84.28},
        {"name": "t04", "lat": 36.61, "lon": -84.18},
    ],
    "no_fly": [
        {"name": "quarry", "polygon": [[36.58, -84.28], [36.59, -84.28], [36.59, -84.27]]},
    ],
}


def write(tmp_path: Path, data: Any, name: str = "mission.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def mutate(fn: Callable[[dict], Any]) -> Callable[[], dict]:
    def make() -> dict:
        data = copy.deepcopy(BASE)
        fn(data)
        return data
    return make


def setitem(path: str, value: Any) -> Callable[[], dict]:
    """A copy of BASE with one field set, e.g. setitem('tasks.3.lat', 95.2)."""
    def fn(data: dict) -> None:
        keys = [int(k) if k.isdigit() else k for k in path.split(".")]
        node = data
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return mutate(fn)


def delitem(path: str) -> Callable[[], dict]:
    def fn(data: dict) -> None:
        keys = [int(k) if k.isdigit() else k for k in path.split(".")]
        node = data
        for k in keys[:-1]:
            node = node[k]
        del node[keys[-1]]
    return mutate(fn)


BOWTIE = [[36.58, -84.28], [36.59, -84.27], [36.58, -84.27], [36.59, -84.28]]

BAD_INPUTS: list[tuple[str, Callable[[], Any], str]] = [
    ("latitude", setitem("tasks.3.lat", 95.2), "tasks[3].lat: 95.2 is not a latitude"),
    ("longitude", setitem("vehicles.1.lon", -184.0), "vehicles[1].lon: -184.0 is not a longitude"),
    ("unknown top key", setitem("alpah", 0.3), "alpah: unknown key (did you mean 'alpha'?)"),
    ("unknown vehicle key", setitem("vehicles.0.sped_mps", 9),
     "vehicles[0].sped_mps: unknown key (did you mean 'speed_mps'?)"),
    ("unknown task key", setitem("tasks.0.altitude", 9), "tasks[0].altitude: unknown key"),
    ("missing task field", delitem("tasks.1.lon"), "tasks[1]: missing field 'lon'"),
    ("missing vehicle name", delitem("vehicles.0.name"), "vehicles[0]: missing field 'name'"),
    ("missing safety height", delitem("safety_height_m"), "missing field 'safety_height_m'"),
    ("missing dem", delitem("dem"), "missing field 'dem'"),
    ("missing tasks", delitem("tasks"), "missing field 'tasks'"),
    ("text for a number", setitem("vehicles.0.speed_mps", "fast"),
     "vehicles[0].speed_mps: 'fast' is not a number"),
    ("bool for a number", setitem("alpha", True), "alpha: True is not a number"),
    ("number for a bool", setitem("return_home", 1), "return_home: 1 is not true or false"),
    ("number for a name", setitem("tasks.2.name", 7), "tasks[2].name: 7 is not text"),
    ("fraction for an int", setitem("vehicles.0.capacity", 99.5),
     "vehicles[0].capacity: 99.5 is not a whole number"),
    ("nan", setitem("safety_height_m", math.nan), "safety_height_m: nan is not a finite number"),
    ("inf", setitem("vehicles.0.max_range_m", math.inf),
     "vehicles[0].max_range_m: inf is not a finite number"),
    ("nan latitude", setitem("tasks.0.lat", math.nan), "tasks[0].lat: nan is not a finite number"),
    ("duplicate task", setitem("tasks.2.name", "t01"),
     "tasks[2].name: duplicate name 't01' (also tasks[0])"),
    ("duplicate vehicle", setitem("vehicles.1.name", "uav1"), "vehicles[1].name: duplicate name"),
    ("task named like a vehicle", setitem("tasks.1.name", "uav2"),
     "tasks[1].name: 'uav2' is also the name of vehicles[1]"),
    ("unsafe vehicle name", setitem("vehicles.0.name", "../uav"),
     "vehicles[0].name: '../uav' is not a valid vehicle name"),
    ("duplicate sysid", setitem("vehicles.0.sysid", 2), "vehicles[1].sysid: 2 is already the sysid"),
    ("sysid of a gcs", setitem("vehicles.0.sysid", 255), "vehicles[0].sysid: 255 is not a MAVLink"),
    ("unknown firmware", setitem("vehicles.1.firmware", "inav"),
     "vehicles[1].firmware: 'inav' is not a supported autopilot (use ardupilot or px4)"),
    ("firmware not text", setitem("vehicles.0.firmware", 4), "vehicles[0].firmware: 4 is not text"),
    ("empty firmware", setitem("vehicles.0.firmware", None), "vehicles[0].firmware: is empty"),
    ("K = 0", setitem("vehicles", []), "vehicles: the list is empty; a mission needs at least one vehicle"),
    ("N = 0", setitem("tasks", []), "tasks: the list is empty; a mission needs at least one task"),
    ("null tasks", setitem("tasks", None), "tasks: is empty"),
    ("alpha above 1", setitem("alpha", 1.5), "alpha: 1.5 is not a weight in 0..1"),
    ("alpha below 0", setitem("alpha", -0.1), "alpha: -0.1 is not a weight in 0..1"),
    ("zero safety height", setitem("safety_height_m", 0), "safety_height_m: 0 must be positive"),
    ("negative max agl", setitem("max_agl_m", -5), "max_agl_m: -5 must be positive"),
    ("safety above max agl", setitem("safety_height_m", 150),
     "safety_height_m: 150 m is above max_agl_m 120 m"),
    ("negative speed", setitem("vehicles.1.speed_mps", -3), "vehicles[1].speed_mps: -3 must be positive"),
    ("reserve of 1", setitem("vehicles.0.reserve", 1.0), "vehicles[0].reserve: 1.0 is not a fraction"),
    ("zero resolution", setitem("resolution_m", 0), "resolution_m: 0 must be positive"),
    ("polygon of 2", setitem("no_fly.0.polygon", [[36.58, -84.28], [36.59, -84.28]]),
     "no_fly[0].polygon: has 2 distinct vertices; a zone needs at least 3"),
    ("closed ring of 2", setitem("no_fly.0.polygon", [[36.58, -84.28], [36.59, -84.28], [36.58, -84.28]]),
     "no_fly[0].polygon: has 2 distinct vertices"),
    ("self-intersecting polygon", setitem("no_fly.0.polygon", BOWTIE),
     "no_fly[0].polygon: edges 0-1 and 2-3 cross or touch"),
    ("flat polygon", setitem("no_fly.0.polygon", [[36.58, -84.28], [36.59, -84.28], [36.60, -84.28]]),
     "no_fly[0].polygon: has no area"),
    ("polygon vertex", setitem("no_fly.0.polygon.1", [36.59]), "no_fly[0].polygon[1]: [36.59] is not a [lat, lon] pair"),
    ("polygon latitude", setitem("no_fly.0.polygon.2", [136.59, -84.27]),
     "no_fly[0].polygon[2]: 136.59 is not a latitude"),
    ("zone without name", delitem("no_fly.0.name"), "no_fly[0]: missing field 'name'"),
    ("dem missing", setitem("dem", "nowhere/none.tif"), "dem: DEM file nowhere/none.tif not found"),
    ("task not a mapping", setitem("tasks.0", "t01"), "tasks[0]: expected a mapping"),
    ("tasks csv missing", setitem("tasks", {"csv": "none.csv"}), "tasks.csv: file"),
    ("tasks mapping typo", setitem("tasks", {"cvs": "t.csv"}), "tasks.cvs: unknown key (did you mean 'csv'?)"),
    ("syntax error", lambda: "name: x\ndem: a.tif\nvehicles: [{name: a, lat: 1\n  tasks: 3\n",
     "YAML syntax error"),
    ("indentation", lambda: "name: x\n  dem: y\n", "line 2: YAML syntax error: mapping values are not allowed"),
    ("duplicate key", lambda: "name: x\nalpha: 0.5\nalpha: 0.7\n",
     "line 3: YAML syntax error: duplicate key 'alpha' (first on line 2)"),
    ("empty file", lambda: "", "the file is empty"),
    ("comments only", lambda: "# nothing yet\n", "the file is empty"),
    ("a list at the top", lambda: "- name: x\n", "expected a mapping of mission fields"),
]


@pytest.mark.parametrize("make, expected", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_mission_gives_one_line_naming_the_field(tmp_path, make, expected) -> None:
    path = write(tmp_path, make())
    with pytest.raises(MissionError) as info:
        load_mission(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert expected in message
    assert "\n" not in message


def _by_id(name: str) -> tuple[Callable[[], Any], str]:
    return next((make, expected) for n, make, expected in BAD_INPUTS if n == name)


def _dem_variant(tmp_path: Path, kind: str) -> Path:
    """A copy of the shipped DEM with a nodata hole at (36.57, -84.28), no CRS, or garbage."""
    import rasterio

    path = tmp_path / f"{kind}.tif"
    if kind == "garbage":
        path.write_bytes(b"not a raster at all\n" * 50)
        return path
    with rasterio.open(DEM) as src:
        data, profile = src.read(1), src.profile
        if kind == "holed":
            row, col = src.index(-84.28, 36.57)
            data[row - 3:row + 4, col - 3:col + 4] = src.nodata
        else:
            profile.pop("crs")
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data, 1)
    return path


# Issue 2's list of bad inputs, end to end through `gcs-planner plan` (exit 2, one line).
CLI_CASES: list[tuple[str, Callable[[Path], Any], str]] = [
    *((n, lambda _tmp, n=n: _by_id(n)[0](), _by_id(n)[1]) for n in (
        "unknown top key", "unknown vehicle key", "missing task field", "duplicate task",
        "unknown firmware",
        "K = 0", "N = 0", "syntax error", "empty file")),
    ("task outside the DEM", lambda _tmp: setitem("tasks.2.lat", 36.95)(),
     "tasks[2] (t03): (36.950000, -84.280000) is outside the DEM"),
    ("start outside the DEM", lambda _tmp: setitem("vehicles.1.lon", -83.9)(),
     "vehicles[1] (uav2): (36.550000, -83.900000) is outside the DEM"),
    ("task on nodata", lambda tmp: dict(setitem("tasks.2.lat", 36.57)(), dem=str(_dem_variant(tmp, "holed"))),
     "tasks[2] (t03): (36.570000, -84.280000) is on a nodata cell"),
    ("task in a no-fly zone", lambda _tmp: mutate(lambda d: d["tasks"][2].update(lat=36.586, lon=-84.276))(),
     "tasks[2] (t03): (36.586000, -84.276000) is in no-fly zone 'quarry'"),
    ("task above the ceiling", lambda _tmp: dict(copy.deepcopy(BASE), ceiling_amsl_m=600),
     "tasks[2] (t03): (36.570000, -84.280000) is above the ceiling"),
    ("CRS-less DEM", lambda tmp: dict(copy.deepcopy(BASE), dem=str(_dem_variant(tmp, "nocrs"))),
     "nocrs.tif: the DEM has no coordinate reference system"),
    ("unreadable DEM", lambda tmp: dict(copy.deepcopy(BASE), dem=str(_dem_variant(tmp, "garbage"))),
     "garbage.tif: cannot read the DEM"),
]


@pytest.mark.parametrize("make, expected", [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_bad_mission_through_the_cli_exits_2(tmp_path, capsys, make, expected) -> None:
    path = write(tmp_path, make(tmp_path))
    assert cli.main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_syntax_error_names_the_line(tmp_path) -> None:
    text = "name: x\ndem: a.tif\nceiling_amsl_m: [1\nmax_agl_m: 100\n"
    with pytest.raises(MissionError, match=r"line 4: YAML syntax error: .*flow sequence on line 3"):
        load_mission(write(tmp_path, text))


def test_missing_mission_file(tmp_path) -> None:
    with pytest.raises(MissionError, match="mission file not found"):
        load_mission(tmp_path / "nope.yaml")


# -- valid files ------------------------------------------------------------------------------

def test_minimal_mission_gets_the_documented_defaults(tmp_path) -> None:
    data = {"dem": str(DEM), "safety_height_m": 30,
            "vehicles": [{"name": "a", "lat": 36.6, "lon": -84.3}],
            "tasks": [{"name": "x", "lat": 36.61, "lon": -84.29}]}
    m = load_mission(write(tmp_path, data, "survey.yaml"))
    assert m.name == "survey" and m.alpha == 0.5 and m.ceiling_amsl_m is None
    assert m.resolution_m is None and m.no_fly == () and m.max_agl_m == 120
    assert m.return_home is False and m.min_separation_m == 30 and m.min_vertical_m == 15
    v = m.vehicles[0]
    assert (v.speed_mps, v.climb_rate_mps, v.reserve, v.start_delay_s) == (12.0, 3.0, 0.2, 0.0)
    assert v.max_flight_time_s is None and v.max_range_m is None and v.sysid is None
    assert v.firmware == "ardupilot"
    assert m.names == ["a", "x"]


def test_vehicle_firmware_is_read_per_vehicle(tmp_path) -> None:
    data = copy.deepcopy(BASE)
    data["vehicles"][1]["firmware"] = " PX4 "          # as people write it
    data["vehicles"][0]["firmware"] = "ardupilot"
    m = load_mission(write(tmp_path, data))
    assert [v.firmware for v in m.vehicles] == ["ardupilot", "px4"]


def test_dem_and_csv_resolve_against_the_mission_file(tmp_path) -> None:
    sub = tmp_path / "missions"
    sub.mkdir()
    (sub / "tasks.csv").write_text(
        "# exported from the survey sheet\nname,lat,lon\n"
        "t01,36.62,-84.25\n\n 2 , 36.58 , -84.22\nnorth tower,36.57,-84.28\n")
    data = dict(BASE, tasks={"csv": "tasks.csv"}, dem=str(Path("..") / "dem.tif"))
    (tmp_path / "dem.tif").write_bytes(DEM.read_bytes())
    m = load_mission(write(sub, data))
    assert m.dem_path == (tmp_path / "dem.tif").resolve()
    assert [(t.name, t.lat_deg, t.lon_deg) for t in m.tasks] == [
        ("t01", 36.62, -84.25), ("2", 36.58, -84.22), ("north tower", 36.57, -84.28)]


def test_dem_may_be_a_list_of_tiles_or_a_glob(tmp_path) -> None:
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    for name in ("N36W085.hgt", "N36W084.hgt", "N37W085.hgt", "readme.txt"):
        (tiles / name).write_bytes(b"")
    m = load_mission(write(tmp_path, dict(BASE, dem=["tiles/N36W085.hgt", "tiles/N36W084.hgt"])))
    assert m.dem_files == ((tiles / "N36W085.hgt").resolve(), (tiles / "N36W084.hgt").resolve())
    assert m.dem_path == m.dem_files[0]
    m = load_mission(write(tmp_path, dict(BASE, dem="tiles/N3*.hgt")))
    assert [p.name for p in m.dem_files] == ["N36W084.hgt", "N36W085.hgt", "N37W085.hgt"]
    # A file named twice (a glob and itself) counts once; a single file is just dem_path.
    m = load_mission(write(tmp_path, dict(BASE, dem=["tiles/N36W084.hgt", "tiles/*.hgt"])))
    assert [p.name for p in m.dem_files] == ["N36W084.hgt", "N36W085.hgt", "N37W085.hgt"]
    assert load_mission(write(tmp_path, BASE)).dem_files == (DEM,)


@pytest.mark.parametrize("dem, expected", [
    (["tiles/a.hgt", "tiles/none.hgt"], "dem[1]: DEM file tiles/none.hgt not found (looked for "),
    ("tiles/*.tif", "dem: no DEM file matches tiles/*.tif (looked in "),
    ([], "dem: the list is empty; name the DEM file or its tiles"),
    ([3], "dem[0]: 3 is not text"),
])
def test_bad_dem_tiles_name_the_entry(tmp_path, dem, expected) -> None:
    (tmp_path / "tiles").mkdir()
    (tmp_path / "tiles" / "a.hgt").write_bytes(b"")
    with pytest.raises(MissionError) as info:
        load_mission(write(tmp_path, dict(BASE, dem=dem)))
    assert expected in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("csv_text, expected", [
    ("name,lat,lon\nt01,36.6,-84.2\nt02,95.2,-84.2\n", "tasks.csv: line 3: lat: 95.2 is not a latitude"),
    ("name,lat,lon\nt01,36.6,east\n", "tasks.csv: line 2: lon: 'east' is not a number"),
    ("name,lat,lon\nt01,36.6,nan\n", "tasks.csv: line 2: lon: nan is not a finite number"),
    ("nme,lat,lon\nt01,36.6,-84.2\n", "tasks.csv: line 1: column nme: unknown key (did you mean 'name'?)"),
    ("name,lat\nt01,36.6\n", "tasks.csv: line 1: missing column 'lon'"),
    ("name,lat,lon\nt01,36.6,-84.2\nt01,36.5,-84.2\n", "tasks.csv: line 3: name: duplicate name 't01' (also line 2)"),
    ("name,lat,lon\nt01,36.6\n", "tasks.csv: line 2: 2 values for 3 columns"),
    ("name,lat,lon\n", "tasks.csv: no tasks"),
    ("", "tasks.csv: the file is empty"),
])
def test_bad_tasks_csv_names_its_line(tmp_path, csv_text, expected) -> None:
    (tmp_path / "tasks.csv").write_text(csv_text)
    with pytest.raises(MissionError) as info:
        load_mission(write(tmp_path, dict(BASE, tasks={"csv": "tasks.csv"})))
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_yaml_scientific_numbers_and_closed_rings(tmp_path) -> None:
    text = yaml.safe_dump(BASE, sort_keys=False).replace("speed_mps: 10", "speed_mps: 1e1")
    text = text.replace("sysid: 2", "sysid: 2\n  max_range_m: 2.5e4")
    ring = [[36.58, -84.28], [36.59, -84.28], [36.59, -84.27], [36.58, -84.28]]
    data = yaml.safe_load(text)
    data["no_fly"][0]["polygon"] = ring
    m = load_mission(write(tmp_path, data))
    assert m.vehicles[1].speed_mps == 10.0 and m.vehicles[1].max_range_m == 25_000.0
    assert m.no_fly[0].polygon == tuple(map(tuple, ring[:3]))


# -- the demo mission and placing points on the terrain --------------------------------------

@pytest.fixture(scope="module")
def demo() -> Mission:
    return load_mission(DEMO)


@pytest.fixture(scope="module")
def terrain(demo) -> Terrain:
    return load_terrain(demo.dem_path, demo.resolution_m)


@pytest.fixture(scope="module")
def demo_space(demo, terrain):
    return build_space(terrain, safety_height_m=demo.safety_height_m,
                       no_fly=no_fly_xy(demo, terrain), ceiling_amsl_m=demo.ceiling_amsl_m)


def test_demo_mission_shape(demo) -> None:
    assert demo.dem_path == DEM.resolve()
    assert len(demo.vehicles) == 4 and len(demo.tasks) == 40 and len(demo.no_fly) == 2
    assert demo.safety_height_m == 40 and demo.alpha == 0.5 and demo.ceiling_amsl_m is not None
    for v in demo.vehicles:
        assert 10 <= v.speed_mps <= 20 and 40 * 60 <= v.max_flight_time_s <= 60 * 60


def test_demo_points_are_flyable_and_mutually_reachable(demo, terrain, demo_space) -> None:
    points, names = locate_points(demo, terrain, demo_space)
    assert points.shape == (44, 2) and names == demo.names
    lat, lon = terrain.to_latlon(points[:, 0], points[:, 1])
    np.testing.assert_allclose(lat, [p.lat_deg for p in (*demo.vehicles, *demo.tasks)], atol=1e-9)
    # Moves may not cut corners, so reachability is 4-connectivity of free cells.
    labels, _ = scipy.ndimage.label(~demo_space.blocked)
    row, col = terrain.rowcol(points[:, 0], points[:, 1])
    assert len(set(labels[row, col])) == 1
    # The ceiling closes real terrain (the summits: cells whose ground rises above 910 m
    # somewhere), without taking most of the map.
    h = terrain.peak_m[demo_space.above_ceiling]
    assert 0.005 < demo_space.above_ceiling.mean() < 0.05 and h.min() > 910
    # Every point's flight altitude (h + H) is under the ceiling.
    z = terrain.height(points[:, 0], points[:, 1]) + demo.safety_height_m
    assert (z < demo.ceiling_amsl_m).all() and demo.safety_height_m <= demo.max_agl_m


def test_demo_oracle_is_finite(demo, terrain, demo_space) -> None:
    points, names = locate_points(demo, terrain, demo_space)
    d = compute_oracle(demo_space, points, names, cache=False).dist
    assert np.isfinite(d).all() and (d[~np.eye(len(names), dtype=bool)] > 0).all()


def _mission_with(tmp_path: Path, **task) -> Mission:
    data = copy.deepcopy(BASE)
    data["tasks"][2].update(task)
    return load_mission(write(tmp_path, data))


def test_point_outside_the_dem_says_what_it_covers(tmp_path, terrain) -> None:
    m = _mission_with(tmp_path, lat=36.95, lon=-84.25)
    with pytest.raises(MissionError) as info:
        locate_points(m, terrain)
    msg = str(info.value)
    assert msg.startswith(f"{m.path}: tasks[2] (t03): (36.950000, -84.250000) is outside the DEM")
    assert "covers lat 36.4" in msg and "lon -84.4" in msg


def test_point_on_or_next_to_nodata(tmp_path, terrain) -> None:
    x, y = terrain.to_xy(36.57, -84.28)
    row, col = (int(v) for v in terrain.rowcol(x, y))
    elevation = terrain.elevation_m.copy()
    elevation[row, col] = np.nan
    holed = Terrain(elevation, np.isfinite(elevation), terrain.transform, terrain.crs, terrain.path)
    m = _mission_with(tmp_path, lat=36.57, lon=-84.28)
    with pytest.raises(MissionError, match=r"tasks\[2\] \(t03\): .* is on a nodata cell"):
        locate_points(m, holed)
    # One cell east, half a cell towards the hole: its own cell is valid, its height is not.
    cx, cy = holed.xy(row, col + 1)
    lat, lon = holed.to_latlon(cx - 0.4 * holed.cell_m, cy)
    m = _mission_with(tmp_path, lat=round(float(lat), 7), lon=round(float(lon), 7))
    with pytest.raises(MissionError, match="is next to a nodata cell"):
        locate_points(m, holed)


def test_point_in_no_fly_zone_or_above_ceiling(tmp_path, terrain) -> None:
    m = _mission_with(tmp_path, lat=36.586, lon=-84.276)  # inside 'quarry'
    space = build_space(terrain, safety_height_m=40, no_fly=no_fly_xy(m, terrain))
    with pytest.raises(MissionError, match=r"tasks\[2\] \(t03\): .* is in no-fly zone 'quarry'"):
        locate_points(m, terrain, space)
    locate_points(m, terrain)  # without a space, only the DEM is checked
    r, c = np.unravel_index(np.nanargmax(terrain.elevation_m), terrain.shape)
    lat, lon = terrain.to_latlon(*terrain.xy(r, c))
    m = _mission_with(tmp_path, lat=round(float(lat), 7), lon=round(float(lon), 7))
    space = build_space(terrain, safety_height_m=40, ceiling_amsl_m=1000)
    with pytest.raises(MissionError, match=r"tasks\[2\] \(t03\): .* is above the ceiling"):
        locate_points(m, terrain, space)


def test_no_fly_xy_is_metric(demo, terrain) -> None:
    zones = no_fly_xy(demo, terrain)
    assert [name for name, _ in zones] == ["quarry", "campground"]
    for (name, shape), zone in zip(zones, demo.no_fly):
        xy = shape.exterior
        assert xy.shape == (len(zone.polygon), 2) and shape.holes == ()
        lat, lon = terrain.to_latlon(xy[:, 0], xy[:, 1])
        np.testing.assert_allclose(np.column_stack([lat, lon]), zone.polygon, atol=1e-9)

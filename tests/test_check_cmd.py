"""``gcs-planner check`` end to end: real GeoTIFF, real .waypoints/.plan files, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin
from test_checks import CELL, X0, Y0, flat, latlon, mission_items

from gcs_planner import items as mi
from gcs_planner.cli import main
from gcs_planner.missionfiles import write_plan, write_waypoints
from gcs_planner.plan_record import PlanRecord, VehicleRecord
from gcs_planner.terrain import load_terrain


@pytest.fixture()
def site(tmp_path: Path) -> Path:
    """A 2 x 2 km GeoTIFF (UTM 16N) with a 70 m north-south ridge at x = 560..660 m."""
    elev = flat()
    elev[:, 28:33] = 370.0
    with rasterio.open(tmp_path / "site.tif", "w", driver="GTiff", width=100, height=100,
                       count=1, dtype="float32", crs="EPSG:32616", nodata=-32768.0,
                       transform=from_origin(X0, Y0, CELL, CELL)) as ds:
        ds.write(elev.astype("float32"), 1)
    return tmp_path


def write_mission_yaml(site: Path, vehicles: dict[str, tuple[float, float]],
                       task_xy: tuple[float, float], extra: str = "") -> Path:
    t = load_terrain(site / "site.tif")
    lines = ["name: test", "dem: site.tif", "safety_height_m: 40", "min_separation_m: 30",
             "min_vertical_m: 15", "vehicles:"]
    for name, xy in vehicles.items():
        lat, lon = latlon(t, *xy)
        lines.append(f"  - {{name: {name}, lat: {lat:.8f}, lon: {lon:.8f}, max_range_m: 20000}}")
    lat, lon = latlon(t, *task_xy)
    lines += ["tasks:", f"  - {{name: t1, lat: {lat:.8f}, lon: {lon:.8f}}}", extra]
    path = site / "mission.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_cli(capsys, *argv: object) -> tuple[int, str, str]:
    code = main(["check", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def safe_items(site: Path):
    t = load_terrain(site / "site.tif")
    return mission_items(t, (100, 1000), [(300, 1000, 115), (1100, 1000, 115)])


def test_safe_waypoints_pass_and_write_a_profile(site, capsys):
    path = write_waypoints(site / "uav1.waypoints", safe_items(site))
    mission = write_mission_yaml(site, {"uav1": (100, 1000)}, (1100, 1000))
    code, out, err = run_cli(capsys, path, "--mission", mission)
    assert code == 0, out + err
    assert out.rstrip().splitlines()[-1].startswith("PASS")
    png = site / "uav1.profile.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(png) in err


def test_leg_under_the_ridge_fails_with_exit_1(site, capsys):
    t = load_terrain(site / "site.tif")
    items = mission_items(t, (100, 1000), [(500, 1000, 40), (1100, 1000, 115)])
    path = write_plan(site / "uav1.plan", items)
    code, out, _ = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30,
                           "--no-plots", "--json")
    assert code == 1
    data = json.loads(out)
    assert not data["passed"]
    fails = [f for f in data["findings"] if f["status"] == "fail"]
    assert [(f["check"], f["item"]) for f in fails] == [("clearance", 3)]
    assert not (site / "uav1.profile.png").exists()


def test_plan_output_directory_checks_every_vehicle_and_their_separation(site, capsys):
    t = load_terrain(site / "site.tif")
    out_dir = site / "out"
    out_dir.mkdir()
    a = mission_items(t, (200, 1000), [(1800, 1000, 120)], end=mi.Command.NAV_LAND, takeoff_m=120)
    b = mission_items(t, (1000, 1800), [(1000, 200, 120)], end=mi.Command.NAV_LAND, takeoff_m=120)
    # Over the 70 m ridge at 120 m above home: 50 m clearance; they cross at the centre.
    write_waypoints(out_dir / "a.waypoints", a)
    write_plan(out_dir / "b.plan", b)
    mission = write_mission_yaml(site, {"a": (200, 1000), "b": (1000, 1800)}, (1800, 1000))
    (out_dir / "plan.json").write_text(PlanRecord(
        mission=str(mission), dem=(str(site / "site.tif"),),
        vehicles=(VehicleRecord("a", waypoints="a.waypoints"), VehicleRecord("b", plan="b.plan")),
    ).to_json())
    code, out, err = run_cli(capsys, out_dir, "--plots", site / "plots")
    assert code == 1, err
    sep = [line for line in out.splitlines() if line.startswith("FAIL   separation")]
    assert len(sep) == 1 and "a (to item 2) and b (to item 2)" in sep[0]
    assert "b" in sep[0] and "t = " in sep[0]
    assert sorted(p.name for p in (site / "plots").iterdir()) == ["a.profile.png", "b.profile.png"]
    assert "uav" not in out  # the vehicles are named by plan.json
    for name in ("a", "b"):
        assert any(line.startswith(f"PASS   clearance  {name} ") for line in out.splitlines())


def test_without_mission_the_default_floor_holds(site, capsys):
    path = write_waypoints(site / "uav1.waypoints", safe_items(site))
    code, out, err = run_cli(capsys, path, "--dem", site / "site.tif", "--json", "--no-plots")
    report = json.loads(out)
    assert code in (0, 1) and report["min_clearance_m"] == 20.0 and report["terrain_checked"]


def test_without_dem_every_terrain_free_check_runs(site, capsys):
    items = safe_items(site)
    path = write_plan(site / "uav1.plan", items, no_fly=[[(items[2].lat_deg - 1e-4,
                                                           items[2].lon_deg - 1e-4),
                                                          (items[2].lat_deg - 1e-4,
                                                           items[2].lon_deg + 1e-4),
                                                          (items[2].lat_deg + 1e-4,
                                                           items[2].lon_deg)]])
    code, out, err = run_cli(capsys, path)
    lines = out.splitlines()
    assert lines[0].startswith("TERRAIN NOT CHECKED"), out
    assert code == 1 and "no_fly" in out and "geofence polygon 1" in out   # the plan's own zone
    checks = {line.split()[1] for line in lines[2:-1]}
    assert checks >= {"sanity", "no_fly", "endurance"} and "Traceback" not in err
    assert not checks & {"clearance", "coverage", "home", "max_agl"}


def test_two_files_for_one_vehicle_is_bad_input(site, capsys):
    wp = write_waypoints(site / "uav1.waypoints", safe_items(site))
    plan = write_plan(site / "uav1.plan", safe_items(site))
    code, _, err = run_cli(capsys, wp, plan, "--dem", site / "site.tif", "--min-clearance", 30)
    assert code == 2 and "vehicle uav1 has more than one mission file" in err


def test_directory_without_plan_json_is_bad_input(site, capsys):
    code, _, err = run_cli(capsys, site)
    assert code == 2 and "plan.json" in err


# -- bad inputs: each is one line on stderr and exit 2 ------------------------------------------

def _good_text(site: Path) -> list[str]:
    return write_waypoints(site / "good.waypoints", safe_items(site)).read_text().splitlines()


def _col(line: str, column: int, value: str) -> str:
    cols = line.split("\t")
    cols[column] = value
    return "\t".join(cols)


BAD_WAYPOINTS = {
    "empty file": (lambda g: b"", "empty"),
    "wrong header": (lambda g: "\n".join(["QGC WPL 130"] + g[1:]).encode(), "wrong header"),
    "truncated line": (lambda g: "\n".join(g[:3] + ["\t".join(g[3].split("\t")[:7])]).encode(),
                       "truncated"),
    "non-numeric field": (lambda g: "\n".join(g[:3] + [_col(g[3], 10, "12O.5")] + g[4:]).encode(),
                          "'12O.5'"),
    "infinite latitude": (lambda g: "\n".join(g[:3] + [_col(g[3], 8, "inf")] + g[4:]).encode(),
                          "not a finite number"),
    "latitude 91": (lambda g: "\n".join(g[:3] + [_col(g[3], 8, "91.0")] + g[4:]).encode(),
                    "outside [-90, 90]"),
    "frame beyond MAVLink": (lambda g: "\n".join(g[:3] + [_col(g[3], 2, "256")] + g[4:]).encode(),
                             "not a MAV_FRAME"),
    "binary garbage": (lambda g: bytes(range(256)) * 4, "binary"),
}


@pytest.mark.parametrize("column, value, fragment", [
    (10, "nan", "has no altitude (NaN)"), (2, "99", "frame 99"),
])
def test_well_formed_but_unflyable_items_fail_the_sanity_check(site, capsys, column, value,
                                                               fragment):
    good = _good_text(site)
    path = site / "uav1.waypoints"
    path.write_bytes("\n".join(good[:3] + [_col(good[3], column, value)] + good[4:]).encode())
    code, out, err = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30,
                             "--no-plots")
    assert code == 1, err
    assert fragment in out and "FAIL" in out


@pytest.mark.parametrize("case", sorted(BAD_WAYPOINTS))
def test_bad_waypoints_exit_2_with_one_line(site, capsys, case):
    make, fragment = BAD_WAYPOINTS[case]
    path = site / "uav1.waypoints"
    path.write_bytes(make(_good_text(site)))
    code, out, err = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30)
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gcs-planner check: error: "), err
    assert fragment in lines[0] and "Traceback" not in err


def test_plan_with_wrong_file_type_exits_2(site, capsys):
    path = write_plan(site / "uav1.plan", safe_items(site))
    doc = json.loads(path.read_text())
    doc["fileType"] = "GeoFence"
    path.write_text(json.dumps(doc))
    code, _, err = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30)
    assert code == 2 and len(err.splitlines()) == 1 and "fileType" in err


def test_dem_that_does_not_cover_the_mission_exits_2(site, capsys):
    t = load_terrain(site / "site.tif")
    items = mission_items(t, (100, 1000), [(9000, 1000, 115)])
    path = write_waypoints(site / "far.waypoints", items)
    code, _, err = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30)
    assert code == 2 and len(err.splitlines()) == 1
    assert "does not cover vehicle far item 2" in err


def test_unreadable_dem_exits_2(site, capsys):
    path = write_waypoints(site / "uav1.waypoints", safe_items(site))
    (site / "junk.tif").write_bytes(b"not a tiff")
    code, _, err = run_cli(capsys, path, "--dem", site / "junk.tif", "--min-clearance", 30)
    assert code == 2 and len(err.splitlines()) == 1 and "junk.tif" in err


def test_nodata_hole_in_a_real_geotiff_fails_coverage(site, capsys):
    elev = flat()
    elev[45:55, 45:55] = -32768.0
    with rasterio.open(site / "holes.tif", "w", driver="GTiff", width=100, height=100, count=1,
                       dtype="float32", crs="EPSG:32616", nodata=-32768.0,
                       transform=from_origin(X0, Y0, CELL, CELL)) as ds:
        ds.write(elev.astype("float32"), 1)
    t = load_terrain(site / "holes.tif")
    items = mission_items(t, (100, 1000), [(1900, 1000, 60)], end=mi.Command.NAV_LAND)
    path = write_waypoints(site / "uav1.waypoints", items)
    code, out, _ = run_cli(capsys, path, "--dem", site / "holes.tif", "--min-clearance", 30,
                           "--no-plots")
    assert code == 1
    assert [line.split()[1] for line in out.splitlines() if line.startswith("FAIL ")] == ["coverage"]
    assert np.isnan(t.height(np.array([X0 + 1000]), np.array([Y0 - 1000])))[0]


# -- the demo, planned and checked end to end ---------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("frame", ["relative", "terrain"])
def test_demo_plan_passes_every_check(repo_root, tmp_path, capsys, frame):
    out = tmp_path / "out"
    # lpt_balanced: the exchange framework's fast balanced variant keeps this test short.
    code = main(["plan", str(repo_root / "missions" / "jacksboro_demo.yaml"), "--out", str(out),
                 "--method", "lpt_balanced", "--frame", frame])
    capsys.readouterr()
    assert code == 0
    code, text, err = run_cli(capsys, out, "--json")
    assert code == 0, text + err
    data = json.loads(text)
    assert data["passed"] and len(data["vehicles"]) == 4
    checks = {f["check"] for f in data["findings"]}
    assert {"clearance", "no_fly", "coverage", "tasks", "endurance", "separation",
            "ceiling", "max_agl", "sanity"} <= checks
    assert sum(f["check"] == "tasks" and f["status"] == "pass" for f in data["findings"]) == 40
    assert sorted(p.name for p in out.glob("*.profile.png")) == [
        f"uav{i}.profile.png" for i in range(1, 5)]


# -- a real geographic DEM (reprojected to UTM by load_terrain) --------------------------------

def _fort_worth_copy(shared_dir: Path, dest: Path, fill: float) -> Path:
    """The shared HydroSHEDS DEM with a 10 x 10 cell block around 32.672 N 97.332 W set to
    ``fill`` (its nodata value, or 0 for a zero-filled void)."""
    src = shared_dir / "dem" / "fort_worth_hydrosheds.tif"
    with rasterio.open(src) as ds:
        profile, elev = ds.profile, ds.read(1)
        row, col = ds.index(-97.332, 32.672)
    elev[row - 5:row + 5, col - 5:col + 5] = fill
    with rasterio.open(dest, "w", **profile) as ds:
        ds.write(elev, 1)
    return dest


def _fort_worth_leg(shared_dir: Path, tmp_path: Path) -> Path:
    """Home at 32.672 N 97.40 W, a terrain-following leg (60 m) east across the block, LAND."""
    t = load_terrain(shared_dir / "dem" / "fort_worth_hydrosheds.tif")
    x, y = t.to_xy(np.array([32.672]), np.array([-97.40]))
    ground = float(t.height(x, y)[0])
    home = mi.MissionItem(0, mi.Frame.GLOBAL, mi.Command.NAV_WAYPOINT, 32.672, -97.40, ground,
                          current=1)
    agl = mi.Frame.GLOBAL_TERRAIN_ALT
    items = [home, mi.MissionItem(1, agl, mi.Command.NAV_TAKEOFF, 0, 0, 60.0),
             mi.MissionItem(2, agl, mi.Command.NAV_WAYPOINT, 32.672, -97.26, 60.0),
             mi.MissionItem(3, agl, mi.Command.NAV_LAND)]
    return write_waypoints(tmp_path / "uav1.waypoints", items)


@pytest.mark.parametrize("fill", [-32768.0, 0.0])
def test_holes_in_a_real_dem_fail_coverage(shared_dir, tmp_path, capsys, fill):
    dem = _fort_worth_copy(shared_dir, tmp_path / "holey.tif", fill)
    path = _fort_worth_leg(shared_dir, tmp_path)
    code, out, _ = run_cli(capsys, path, "--dem", dem, "--min-clearance", 30, "--no-plots")
    fails = [line.split()[1:4] for line in out.splitlines() if line.startswith("FAIL ")]
    # Only the leg across the hole fails (the DEM around it is 147-298 m, never 0).
    assert code == 1 and fails == [["coverage", "uav1", "2"]], out
    intact = shared_dir / "dem" / "fort_worth_hydrosheds.tif"
    code, out, _ = run_cli(capsys, path, "--dem", intact, "--min-clearance", 30, "--no-plots")
    assert code == 0, out


def test_real_dem_elsewhere_does_not_cover_the_mission(site, shared_dir, capsys):
    path = write_waypoints(site / "uav1.waypoints", safe_items(site))   # Tennessee
    code, _, err = run_cli(capsys, path, "--dem", shared_dir / "dem" / "fort_worth_hydrosheds.tif",
                           "--min-clearance", 30)
    assert code == 2 and len(err.splitlines()) == 1
    assert "does not cover vehicle uav1 item 0" in err and "lat 32." in err


def qgc_plan(site: Path, items, polygons=(), circles=()) -> Path:
    """``survey.plan`` as QGroundControl saves a plan drawn there: its own geofence."""
    from gcs_planner.missionfiles import plan_dict

    doc = plan_dict(items)
    doc["groundStation"] = "QGroundControl"
    doc["geoFence"] = {"version": 2,
                       "breachReturn": [items[0].lat_deg, items[0].lon_deg, 50.0],
                       "polygons": [{"version": 1, "inclusion": inc,
                                     "polygon": [list(v) for v in p]} for inc, p in polygons],
                       "circles": [{"version": 1, "inclusion": inc,
                                    "circle": {"center": list(c), "radius": r}}
                                   for inc, c, r in circles]}
    path = site / "survey.plan"
    path.write_text(json.dumps(doc, indent=4))
    return path


def test_qgc_plan_leg_through_its_own_exclusion_zone_fails_no_fly(site, capsys):
    t = load_terrain(site / "site.tif")
    # The leg (300, 1000) -> (1100, 1000) crosses the square 700..800 x 900..1100 m, whose
    # corners are all off the leg; no mission file: the plan's fence is all there is.
    square = [latlon(t, x, y) for x, y in ((700, 900), (800, 900), (800, 1100), (700, 1100))]
    path = qgc_plan(site, safe_items(site), polygons=[(False, square)])
    code, out, err = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30,
                             "--no-plots", "--json")
    assert code == 1, err
    fails = [f for f in json.loads(out)["findings"] if f["status"] == "fail"]
    # The leg out and the RTL's straight line home both cross it.
    assert [(f["check"], f["item"]) for f in fails] == [("no_fly", 3), ("no_fly", 4)]
    assert "no-fly zone 'geofence polygon 1'" in fails[0]["message"]
    assert fails[0]["value"] == pytest.approx(100.0, abs=0.5)
    # With the mission file its zones are checked too, beside the plan's own.
    mission = write_mission_yaml(site, {"survey": (100, 1000)}, (1100, 1000), extra=(
        "no_fly:\n  - name: quarry\n    polygon: " + json.dumps([list(latlon(t, x, y)) for x, y in
                                                              ((400, 950), (450, 950), (450, 1050))])))
    code, out, err = run_cli(capsys, path, "--mission", mission, "--no-plots")
    assert code == 1, err
    names = sorted(line.split("'")[1] for line in out.splitlines()
                   if line.startswith("FAIL   no_fly"))
    assert names == ["geofence polygon 1"] * 2 + ["quarry"] * 2


def test_qgc_plan_leaving_its_inclusion_fence_fails(site, capsys):
    t = load_terrain(site / "site.tif")
    keep_in = [latlon(t, x, y) for x, y in ((0, 800), (900, 800), (900, 1200), (0, 1200))]
    path = qgc_plan(site, safe_items(site), polygons=[(True, keep_in)])
    code, out, err = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30,
                             "--no-plots")
    assert code == 1, err
    fails = [line for line in out.splitlines() if line.startswith("FAIL ")]
    assert len(fails) == 2 and all(" geofence " in line for line in fails)
    assert "leg 2->3 leaves (200 m outside) the inclusion fence geofence polygon 1" in fails[0]
    # A circle that holds the whole flight passes; so do the same files without a fence.
    centre = latlon(t, 600, 1000)
    path = qgc_plan(site, safe_items(site), circles=[(True, centre, 600.0)])
    code, out, err = run_cli(capsys, path, "--dem", site / "site.tif", "--min-clearance", 30,
                             "--no-plots")
    assert code == 0, out + err
    assert any(line.startswith("PASS   geofence") for line in out.splitlines())


def test_header_only_file_is_an_empty_mission_not_an_error(tmp_path, capsys):
    path = tmp_path / "empty.waypoints"
    path.write_text("QGC WPL 110\n")
    code, out, err = run_cli(capsys, path)
    assert code == 0 and "an empty mission" in out and "PASS" in out, out + err


def test_firmware_of_the_file_or_the_option_names_the_rules(site, capsys):
    items = safe_items(site)
    px4 = write_plan(site / "uav1.plan", items, firmware="px4")
    code, out, _ = run_cli(capsys, px4, "--no-plots")
    assert "flown as a copter (PX4 multicopter semantics)" in out
    wpl = write_waypoints(site / "uav1.waypoints", items)
    code, out, _ = run_cli(capsys, wpl, "--no-plots")
    assert "flown as a copter (ArduCopter semantics)" in out
    code, out, _ = run_cli(capsys, wpl, "--no-plots", "--firmware", "px4",
                           "--vehicle-type", "plane")
    assert "flown as a plane (PX4 fixed-wing semantics)" in out

"""`gcs-planner plan` end to end on the shipped demo (missions/jacksboro_demo.yaml).

The written files are re-read and re-flown here with a test-local sampler over the raw DEM
grid, independently of the stitcher and of the pre-flight checker.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib.path import Path as MplPath

from gcs_planner import items as mi
from gcs_planner.cli import main
from gcs_planner.missionfiles import read_plan, read_waypoints
from gcs_planner.mission import load_mission
from gcs_planner.plan_record import PlanRecord
from gcs_planner.terrain import load_terrain

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "missions" / "jacksboro_demo.yaml"
VEHICLES = ("uav1", "uav2", "uav3", "uav4")


@pytest.fixture(scope="module", autouse=True)
def oracle_cache(tmp_path_factory):
    """A private oracle cache shared by this module's runs (each plan reuses the oracle)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GCS_PLANNER_CACHE", str(tmp_path_factory.mktemp("cache")))
        mp.setenv("GCS_PLANNER_PROGRESS", "0")
        yield


def plan(*args: str) -> tuple[int, str, str]:
    """Run `gcs-planner plan ARGS`; returns (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["plan", *args])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    rc, stdout, stderr = plan(str(DEMO), "--out", str(out))
    assert rc == 0, stderr
    return out, stdout


@pytest.fixture(scope="module")
def mission():
    return load_mission(DEMO)


@pytest.fixture(scope="module")
def terrain(mission):
    return load_terrain(mission.dem_path)


def mission_copy(tmp_path: Path, edit) -> Path:
    """The demo mission with its DEM path made absolute and ``edit(doc)`` applied."""
    doc = yaml.safe_load(DEMO.read_text())
    doc["dem"] = str((DEMO.parent / doc["dem"]).resolve())
    edit(doc)
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@functools.lru_cache(maxsize=4)
def _source_interpolator(path: Path):
    """scipy's bilinear interpolation of a geographic DEM file's pixel centres, in lat/lon."""
    import rasterio
    from scipy.interpolate import RegularGridInterpolator

    with rasterio.open(path) as ds:
        z = ds.read(1).astype(float)
        t = ds.transform
    lat = t.f + (np.arange(z.shape[0]) + 0.5) * t.e
    lon = t.c + (np.arange(z.shape[1]) + 0.5) * t.a
    return RegularGridInterpolator((lat[::-1], lon), z[::-1], bounds_error=False)


def bilinear(terrain, x, y):
    """Test-local ground height: the DEM file's own bilinear surface (between its pixel
    centres, in its lat/lon grid), independent of the planner's resampled grid."""
    lat, lon = terrain.to_latlon(np.atleast_1d(x), np.atleast_1d(y))
    return _source_interpolator(terrain.path)(np.column_stack([lat, lon]))


def flown_legs(items, terrain):
    """AMSL polyline (x, y, z) of the cruise: take-off point, then every NAV_WAYPOINT."""
    home = items[0]
    pts = []
    for it in items[1:]:
        if it.command not in (mi.Command.NAV_TAKEOFF, mi.Command.NAV_WAYPOINT):
            continue
        x, y = terrain.to_xy(np.array([it.lat_deg]), np.array([it.lon_deg]))
        if it.frame in mi.RELATIVE_FRAMES:
            z = it.alt_m + home.alt_m
        elif it.frame in mi.TERRAIN_FRAMES:
            z = it.alt_m + float(bilinear(terrain, x, y)[0])
        else:
            z = it.alt_m
        pts.append((float(x[0]), float(y[0]), z))
    return np.array(pts)


def sample(legs, terrain):
    """Points every quarter cell along each leg: (x, y, z, ground under them)."""
    out = []
    for a, b in zip(legs[:-1], legs[1:]):
        n = max(2, int(np.ceil(np.hypot(*(b[:2] - a[:2])) / (terrain.cell_m / 4))) + 1)
        t = np.linspace(0, 1, n)[:, None]
        p = a + t * (b - a)
        out.append(np.column_stack([p, bilinear(terrain, p[:, 0], p[:, 1])]))
    return np.vstack(out)


def test_demo_writes_every_output(demo):
    out, stdout = demo
    for v in VEHICLES:
        assert (out / f"{v}.waypoints").read_text().startswith("QGC WPL 110")
        assert json.loads((out / f"{v}.plan").read_text())["fileType"] == "Plan"
        assert v in stdout
    assert (out / "routes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    geo = json.loads((out / "routes.geojson").read_text())
    assert geo["type"] == "FeatureCollection"
    assert "J =" in stdout and "makespan" in stdout
    doc = json.loads((out / "plan.json").read_text())
    # What plan wrote is the record check and upload read, to the byte.
    record = PlanRecord.read(out)
    assert record.to_json() == (out / "plan.json").read_text()
    assert record.mission_path.resolve() == DEMO.resolve()
    assert [record.mission_file(v) for v in record.vehicles] == [out / f"{v}.waypoints"
                                                                 for v in VEHICLES]
    assert (out / doc["mission"]).resolve() == DEMO.resolve()
    assert (out / doc["dem"]).resolve().is_file()
    assert doc["method"] == "exchange" and doc["checks"]["passed"] is True
    assert [v["name"] for v in doc["vehicles"]] == list(VEHICLES)
    assert doc["makespan_m"] == pytest.approx(max(v["planned_length_m"]
                                                  for v in doc["vehicles"]), abs=0.05)
    for v in doc["vehicles"]:
        items = read_waypoints(out / v["waypoints"]).items
        assert v["item_count"] == len(items)
        # Tens of waypoints per vehicle, not one per grid cell.
        assert 2 <= v["waypoint_count"] <= 120
        assert v["min_clearance_m"] >= 39.0


def test_each_task_in_exactly_one_file_at_its_position(demo, mission, terrain):
    out, _ = demo
    files = {v: read_waypoints(out / f"{v}.waypoints").items for v in VEHICLES}
    xy = {}
    for v, its in files.items():
        wps = [i for i in its if i.command == mi.Command.NAV_WAYPOINT]
        xy[v] = np.column_stack(terrain.to_xy(np.array([i.lat_deg for i in wps]),
                                              np.array([i.lon_deg for i in wps])))
    for task in mission.tasks:
        tx, ty = terrain.to_xy(np.array([task.lat_deg]), np.array([task.lon_deg]))
        holders = [v for v in VEHICLES
                   if (np.hypot(xy[v][:, 0] - tx, xy[v][:, 1] - ty) < 0.5).any()]
        assert len(holders) == 1, (task.name, holders)
    # The .plan holds the same items as the .waypoints.
    for v in VEHICLES:
        assert read_plan(out / f"{v}.plan").items == files[v]


def test_every_leg_keeps_clearance_against_the_dem(demo, mission, terrain):
    out, _ = demo
    zones = []
    for z in mission.no_fly:
        lat, lon = np.array(z.polygon).T
        zones.append(MplPath(np.column_stack(terrain.to_xy(lat, lon))))
    for v in VEHICLES:
        items = read_waypoints(out / f"{v}.waypoints").items
        assert items[-1].command == mi.Command.NAV_RETURN_TO_LAUNCH
        legs = flown_legs(items, terrain)
        # RTL flies straight home: the last waypoint is home, so that leg is planned too.
        home = legs[0]
        assert np.hypot(*(legs[-1][:2] - home[:2])) < 0.5
        s = sample(legs, terrain)
        clearance = s[:, 2] - s[:, 3]
        assert clearance.min() >= mission.safety_height_m - 1.0, v
        assert clearance.max() <= mission.max_agl_m, v
        assert s[:, 2].max() <= mission.ceiling_amsl_m
        for zone in zones:
            assert not zone.contains_points(s[:, :2]).any(), v


def test_check_command_passes_the_written_plan(demo):
    out, _ = demo
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["check", str(out), "--no-plots"])
    assert rc == 0, buf.getvalue()[-2000:]


def test_frames_give_the_right_altitudes(demo, tmp_path, mission):
    out, _ = demo
    rc, _, err = plan(str(DEMO), "--out", str(tmp_path / "amsl"), "--frame", "amsl")
    assert rc == 0, err
    rc, _, err = plan(str(DEMO), "--out", str(tmp_path / "terr"), "--frame", "terrain",
                      "--end", "land")
    assert rc == 0, err
    for v in VEHICLES:
        rel = read_waypoints(out / f"{v}.waypoints").items
        amsl = read_waypoints(tmp_path / "amsl" / f"{v}.waypoints").items
        home_m = rel[0].alt_m
        assert len(rel) == len(amsl)
        for a, b in zip(rel[1:], amsl[1:]):
            if a.command in (mi.Command.NAV_WAYPOINT, mi.Command.NAV_TAKEOFF):
                assert (a.frame, b.frame) == (mi.Frame.GLOBAL_RELATIVE_ALT, mi.Frame.GLOBAL)
                assert b.alt_m == pytest.approx(a.alt_m + home_m, abs=2e-3)
                assert (a.lat_deg, a.lon_deg) == (b.lat_deg, b.lon_deg)
        terr = read_waypoints(tmp_path / "terr" / f"{v}.waypoints").items
        wps = [i for i in terr if i.command == mi.Command.NAV_WAYPOINT and i.seq > 0]
        assert all(i.frame == mi.Frame.GLOBAL_TERRAIN_ALT for i in wps)
        assert all(i.alt_m == pytest.approx(mission.safety_height_m, abs=1e-3) for i in wps)
        assert terr[-1].command == mi.Command.NAV_LAND
        # Terrain following needs waypoints only around obstacles, not over every crest.
        assert len(wps) < len([i for i in rel if i.command == mi.Command.NAV_WAYPOINT])


def summary_rows(stdout: str) -> dict[str, dict[str, str]]:
    """The per-vehicle rows of the printed summary table, by column name."""
    lines = stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("vehicle "))
    columns = ["vehicle", "autopilot", "tasks", "planned km", "flown km", "flight min",
               "waypoints", "min clearance m"]
    assert all(c in lines[head] for c in columns), lines[head]
    rows = {}
    for line in lines[head + 1:]:
        if line.startswith("J ="):
            break
        row = dict(zip(columns, line.split()))
        rows[row["vehicle"]] = row
    return rows


def polyline_m(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def test_summary_separates_planned_and_flown_length(demo, mission, terrain):
    out, stdout = demo
    doc = json.loads((out / "plan.json").read_text())
    checks = {v["name"]: v for v in json.loads((out / "checks.json").read_text())["vehicles"]}
    rows = summary_rows(stdout)
    footer = next(line for line in stdout.splitlines() if line.startswith("J ="))
    assert "of planned km" in footer
    assert f"makespan = {doc['makespan_m'] / 1000:.2f} km" in footer
    assert "RTL home leg included" in stdout       # --end rtl on open routes
    tasks = {t.name: t for t in mission.tasks}
    for v in doc["vehicles"]:
        row = rows[v["name"]]
        assert float(row["planned km"]) == pytest.approx(v["planned_length_m"] / 1000, abs=0.006)
        assert float(row["flown km"]) == pytest.approx(v["length_m"] / 1000, abs=0.006)
        # flown = the written waypoints after the take-off, home leg included ...
        items = read_waypoints(out / v["waypoints"]).items
        legs = flown_legs(items, terrain)
        assert v["length_m"] == pytest.approx(polyline_m(legs), abs=1.0)
        # ... planned = the open route up to the last task, what J counts.
        last = tasks[v["tasks"][-1]]
        lx, ly = terrain.to_xy(np.array([last.lat_deg]), np.array([last.lon_deg]))
        k = int(np.argmin(np.hypot(legs[:, 0] - lx, legs[:, 1] - ly)))
        assert v["planned_length_m"] == pytest.approx(polyline_m(legs[:k + 1]), rel=0.1)
        assert v["length_m"] - polyline_m(legs[:k + 1]) >= np.hypot(*(legs[k, :2] - legs[0, :2]))
        # Flight time: the checker's flight model, at cruise speed plus climb and descent.
        assert v["flight_time_s"] == pytest.approx(checks[v["name"]]["duration_s"], abs=0.01)
        assert v["flight_time_s"] > v["length_m"] / mission.vehicles[0].speed_mps
        assert float(row["flight min"]) == pytest.approx(v["flight_time_s"] / 60, abs=0.06)
        assert row["autopilot"] == v["firmware"] == "ardupilot"


def px4_mission(tmp_path: Path) -> Path:
    """The demo with uav2 flying PX4."""
    def edit(doc):
        doc["vehicles"][1]["firmware"] = "px4"
    return mission_copy(tmp_path, edit)


def test_px4_vehicle_gets_px4_files_and_the_others_are_unchanged(demo, tmp_path):
    out = tmp_path / "px4"
    rc, stdout, err = plan(str(px4_mission(tmp_path)), "--out", str(out))
    assert rc == 0, err
    doc = json.loads((out / "plan.json").read_text())
    assert [v["firmware"] for v in doc["vehicles"]] == ["ardupilot", "px4", "ardupilot",
                                                        "ardupilot"]
    assert summary_rows(stdout)["uav2"]["autopilot"] == "px4"
    flown = (mi.Command.NAV_TAKEOFF, mi.Command.NAV_WAYPOINT)
    plan_doc = json.loads((out / "uav2.plan").read_text())["mission"]
    assert plan_doc["firmwareType"] == 12
    yaws = [it["params"][3] for it in plan_doc["items"] if it["command"] in flown]
    assert yaws and all(y is None for y in yaws)          # null: keep heading
    rows = [line.split("\t") for line in (out / "uav2.waypoints").read_text().splitlines()[2:]]
    assert all(r[7] == "nan" for r in rows if int(r[3]) in flown)
    assert read_plan(out / "uav2.plan").items == read_waypoints(out / "uav2.waypoints").items
    for v in ("uav1", "uav3", "uav4"):
        for suffix in (".waypoints", ".plan"):
            assert (out / f"{v}{suffix}").read_bytes() == (demo[0] / f"{v}{suffix}").read_bytes()
    ardu = json.loads((out / "uav1.plan").read_text())["mission"]
    assert ardu["firmwareType"] == 3
    assert all(it["params"][3] == 0 for it in ardu["items"] if it["command"] in flown)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["check", str(out), "--no-plots"]) == 0


def test_terrain_frame_with_a_px4_vehicle_exits_2_before_planning(tmp_path):
    out = tmp_path / "out"
    rc, _, err = plan(str(px4_mission(tmp_path)), "--out", str(out), "--frame", "terrain")
    assert rc == 2
    # One line, naming the vehicle; nothing was loaded or planned (no progress log).
    assert len(err.strip().splitlines()) == 1, err
    assert "--frame terrain" in err and "vehicle uav2 runs PX4" in err
    assert not out.exists()


def test_return_home_plans_closed_routes(tmp_path):
    out = tmp_path / "closed"
    rc, stdout, err = plan(str(DEMO), "--out", str(out), "--return-home", "--json")
    assert rc == 0, err
    doc = json.loads(stdout)
    assert doc["closed"] is True and doc["home_leg"] == "planned"
    saved = json.loads((out / "plan.json").read_text())
    assert saved["J"] == doc["J"]
    for v in doc["vehicles"]:
        items = read_waypoints(out / v["waypoints"]).items
        last = [i for i in items if i.command == mi.Command.NAV_WAYPOINT][-1]
        assert (last.lat_deg, last.lon_deg) == pytest.approx((items[0].lat_deg,
                                                              items[0].lon_deg), abs=1e-7)
        assert items[-1].command == mi.Command.NAV_RETURN_TO_LAUNCH
        # The planned length includes the flight home: within a few % of what is flown.
        assert v["planned_length_m"] == pytest.approx(v["length_m"], rel=0.1)


def ring_around(lat: float, lon: float) -> list[dict]:
    """Four no-fly bars enclosing (lat, lon) without covering it."""
    i, o = 0.004, 0.007                      # inner / outer half-size, degrees
    bars = [(lat + i, lat + o, lon - o, lon + o), (lat - o, lat - i, lon - o, lon + o),
            (lat - o, lat + o, lon - o, lon - i), (lat - o, lat + o, lon + i, lon + o)]
    return [{"name": f"ring{k}", "polygon": [[a, c], [b, c], [b, d], [a, d]]}
            for k, (a, b, c, d) in enumerate(bars)]


def unreachable_mission(tmp_path: Path) -> Path:
    def edit(doc):
        task = next(t for t in doc["tasks"] if t["name"] == "t20")
        doc["no_fly"] = list(doc.get("no_fly") or []) + ring_around(task["lat"], task["lon"])
    return mission_copy(tmp_path, edit)


def test_unreachable_task_exits_2_naming_it_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    rc, stdout, err = plan(str(unreachable_mission(tmp_path)), "--out", str(out))
    assert rc == 2
    assert "t20" in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if "error" in line]) == 1
    assert not out.exists()
    assert not list(tmp_path.glob(".out*"))         # no temporary left behind


def test_failed_run_leaves_previous_output_untouched(demo, tmp_path):
    previous = tmp_path / "out"
    shutil.copytree(demo[0], previous)
    before = {p.name: p.read_bytes() for p in previous.iterdir()}
    rc, _, _ = plan(str(unreachable_mission(tmp_path)), "--out", str(previous))
    assert rc == 2
    assert {p.name: p.read_bytes() for p in previous.iterdir()} == before


def test_refuses_to_replace_a_directory_it_did_not_write(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    rc, _, err = plan(str(DEMO), "--out", str(tmp_path))
    assert rc == 2 and "plan.json" in err
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_failing_check_refuses_unless_forced(tmp_path):
    def edit(doc):
        doc["vehicles"][0]["max_flight_time_s"] = 60

    path = mission_copy(tmp_path, edit)
    rc, stdout, err = plan(str(path), "--out", str(tmp_path / "out"))
    assert rc == 1 and "endurance" in stdout and "--force" in err
    assert not (tmp_path / "out").exists()
    rc, stdout, err = plan(str(path), "--out", str(tmp_path / "out"), "--force")
    assert rc == 1
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert doc["checks"] == {"passed": False, "forced": True, "report": "checks.txt",
                             "json": "checks.json"}
    assert "endurance" in (tmp_path / "out" / "checks.txt").read_text()


@pytest.mark.parametrize("args, needle", [
    (["--alpha", "1.5"], "--alpha"),
    (["--method", "nope"], "nope"),
    (["--time-limit", "-1"], "--time-limit"),
])
def test_bad_options_exit_2(tmp_path, args, needle):
    rc, _, err = plan(str(DEMO), "--out", str(tmp_path / "o"), *args)
    assert rc == 2 and needle in err
    assert not (tmp_path / "o").exists()


def converging_mission(tmp_path: Path) -> Path:
    """Two vehicles 40 m apart flying 3 km north to tasks 20 m apart (alpha 0: one each)."""
    def edit(doc):
        a = doc["vehicles"][0]
        dlon = 40.0 / (111_320.0 * float(np.cos(np.radians(a["lat"]))))
        doc["alpha"] = 0.0
        doc["vehicles"] = [a, {**a, "name": "uav2", "lon": a["lon"] + dlon, "sysid": 2}]
        doc["tasks"] = [{"name": "west", "lat": a["lat"] + 0.027, "lon": a["lon"] + 0.25 * dlon},
                        {"name": "east", "lat": a["lat"] + 0.027, "lon": a["lon"] + 0.75 * dlon}]
        doc["no_fly"] = []
    return mission_copy(tmp_path, edit)


def test_deconflict_layers_restitches_the_raised_vehicle(tmp_path, mission):
    path = converging_mission(tmp_path)
    rc, stdout, _ = plan(str(path), "--out", str(tmp_path / "a"), "--end", "none")
    assert rc == 1 and "separation" in stdout
    out = tmp_path / "b"
    rc, _, err = plan(str(path), "--out", str(out), "--end", "none", "--deconflict", "layers")
    assert rc == 0, err
    doc = json.loads((out / "plan.json").read_text())
    layers = sorted(v["layer_m"] for v in doc["vehicles"])
    assert layers[0] == 0 and layers[1] >= mission.min_vertical_m
    raised = next(v for v in doc["vehicles"] if v["layer_m"] > 0)
    assert raised["min_clearance_m"] >= mission.safety_height_m + layers[1] - 0.5
    assert raised["max_agl_m"] <= mission.max_agl_m
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["check", str(out), "--no-plots"]) == 0


def test_files_load_in_mavproxy_and_mavsdk_as_planned(demo, mavsdk_plan_importer):
    from pymavlink import mavwp

    out, _ = demo
    for v in VEHICLES:
        ours = read_waypoints(out / f"{v}.waypoints").items
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(out / f"{v}.waypoints")) == len(ours)
        for it, w in zip(ours, (loader.wp(i) for i in range(loader.count()))):
            assert (w.seq, w.frame, w.command) == (it.seq, it.frame, it.command)
            assert abs(w.x - it.lat_deg) <= 1e-8 and abs(w.y - it.lon_deg) <= 1e-8
            assert w.z == pytest.approx(it.alt_m, abs=1e-6)
        got = mavsdk_plan_importer(out / f"{v}.plan", "ardupilot").mission_items
        # MAVSDK hands plannedHomePosition back as item 0 in the int frame (5).
        assert [(g.seq, g.command) for g in got] == [(it.seq, it.command) for it in ours]
        assert [g.frame for g in got[1:]] == [it.frame for it in ours[1:]]
        for g, it in zip(got[1:], ours[1:]):
            assert abs(g.x / 1e7 - it.lat_deg) <= 0.51e-7 and abs(g.y / 1e7 - it.lon_deg) <= 0.51e-7
            assert g.z == pytest.approx(it.alt_m, abs=1e-3)


def test_draw_routes_on_a_given_axes():
    """The bench figures reuse the map: bare polylines and zones on the caller's Axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gcs_planner.plots import draw_routes
    from gcs_planner.terrain import Terrain

    elev = np.add.outer(np.arange(30.0), np.arange(40.0)) * 5.0
    elev[3, 4] = np.nan
    t = Terrain.from_array(elev, x0_m=500_000.0, y0_m=4_000_000.0, cell_m=100.0)
    xy = np.array([[500_500.0, 3_998_000.0], [503_000.0, 3_999_000.0]])
    zone = np.array([[501_000.0, 3_998_500.0], [501_500.0, 3_998_500.0],
                     [501_500.0, 3_999_000.0]])
    fig, (a, b) = plt.subplots(1, 2)
    draw_routes(a, t, [("nearest", xy), ("exchange", xy[::-1])], no_fly_xy=[("z", zone)],
                title="two methods")
    draw_routes(b, t, [("only", xy)], legend=False)
    assert len(a.lines) == 2 and len(a.patches) == 1 and a.get_title() == "two methods"
    assert a.get_xlim() == (0.0, 4.0) and a.get_ylim() == (0.0, 3.0)   # km from the SW corner
    assert a.get_legend() is not None and b.get_legend() is None
    plt.close(fig)


def test_coarse_planning_grid_reprojects_the_dem_once_per_grid(spike_dem, tmp_path, monkeypatch):
    """resolution_m coarser than the DEM: the native grid built for the peaks is the one the
    legs are checked against, not a second reprojection of the file."""
    from gcs_planner import terrain as terrain_module
    from gcs_planner.pipeline import plan_mission

    path, x0, y0 = spike_dem
    native = load_terrain(path)
    (slat, tlat), (slon, tlon) = native.to_latlon(np.array([x0 + 55.0, x0 + 505.0]),
                                                  np.array([y0 - 105.0, y0 - 105.0]))  # clear of the spike
    mission_path = tmp_path / "spike.yaml"
    mission_path.write_text(
        f"name: spike\ndem: {path}\nsafety_height_m: 40\nresolution_m: 50\n"
        f"vehicles:\n  - {{name: uav1, lat: {slat:.8f}, lon: {slon:.8f}}}\n"
        f"tasks:\n  - {{name: t1, lat: {tlat:.8f}, lon: {tlon:.8f}}}\n")
    grids = []
    real_grid = terrain_module.Dem._grid
    monkeypatch.setattr(terrain_module.Dem, "_grid",
                        lambda self, res, win: grids.append(res) or real_grid(self, res, win))
    result = plan_mission(load_mission(mission_path), end="land")
    assert grids == [50.0, None]
    assert result.space.terrain.cell_m == 50 and result.terrain.cell_m == 10
    assert result.terrain.fingerprint() == native.fingerprint()
    assert result.report.passed, result.report.to_text()


def test_a_mission_across_a_tile_edge_plans_on_the_mosaic(srtm_tiles, tmp_path):
    folder, _ = srtm_tiles
    mission_path = tmp_path / "seam.yaml"
    mission_path.write_text(
        f"name: seam\ndem: {folder}/N36W08?.hgt\nsafety_height_m: 40\nmax_agl_m: 150\n"
        "vehicles:\n  - {name: uav1, lat: 36.50, lon: -84.04}\n"
        "tasks:\n  - {name: east1, lat: 36.47, lon: -83.96}\n"
        "  - {name: east2, lat: 36.53, lon: -83.93}\n"
        "  - {name: west1, lat: 36.52, lon: -84.08}\n")
    out = tmp_path / "out"
    rc, stdout, stderr = plan(str(mission_path), "--out", str(out))
    assert rc == 0, stderr
    doc = json.loads((out / "plan.json").read_text())
    assert [Path(p).name for p in doc["dem"]] == ["N36W084.hgt", "N36W085.hgt"]  # the tiles
    assert sorted(doc["vehicles"][0]["tasks"]) == ["east1", "east2", "west1"]
    out_buf, err_buf = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out_buf), contextlib.redirect_stderr(err_buf):
        assert main(["check", str(out), "--no-plots"]) == 0, out_buf.getvalue()


@pytest.mark.parametrize("gap", [True, False])
def test_a_detour_beyond_the_area_read_grows_it_to_the_whole_dem_distances(tmp_path, capsys, gap):
    # A 30 km plain cut by a ridge above the ceiling from its north edge to 3 km short of the
    # south edge; points 3 km either side of it.  The first window (their box plus 2 km) is
    # cut in two.  With a gap in the ridge 3.7 km south of the points, they are joined in it,
    # but the paths' ellipses reach past its edge: it grows to hold them.  Without the gap,
    # the window grows until the ridge's end is in it (here: the whole DEM).
    import rasterio
    from rasterio.transform import from_origin

    from gcs_planner.mission import no_fly_xy
    from gcs_planner.oracle import compute_oracle
    from gcs_planner.pipeline import plan_mission
    from gcs_planner.space import build_space
    from gcs_planner.terrain import utm_crs

    x0, y0, cell, n = 700_000.0, 4_100_000.0, 100.0, 300
    z = np.full((n, n), 300.0, dtype=np.float32)
    z[: n - 30, 148:152] = 900.0
    if gap:
        z[155:159, 148:152] = 300.0
    path = tmp_path / "ridge.tif"
    with rasterio.open(path, "w", driver="GTiff", width=n, height=n, count=1, dtype="float32",
                       crs=utm_crs(37.0, -85.0), transform=from_origin(x0, y0, cell, cell)) as ds:
        ds.write(z, 1)
    t = load_terrain(path)
    (la, lb, lc), (oa, ob, oc) = t.to_latlon(np.array([x0 + 12_000, x0 + 18_000, x0 + 12_000]),
                                             np.array([y0 - 12_000, y0 - 12_000, y0 - 14_000]))
    mission_path = tmp_path / "ridge.yaml"
    mission_path.write_text(
        f"name: ridge\ndem: {path}\nsafety_height_m: 40\nceiling_amsl_m: 600\n"
        f"vehicles:\n  - {{name: uav1, lat: {la:.8f}, lon: {oa:.8f}}}\n"
        f"tasks:\n  - {{name: east, lat: {lb:.8f}, lon: {ob:.8f}}}\n"
        f"  - {{name: south, lat: {lc:.8f}, lon: {oc:.8f}}}\n")
    mission = load_mission(mission_path)
    result = plan_mission(mission, end="land")
    log = capsys.readouterr().err
    whole = build_space(t, safety_height_m=40, no_fly=no_fly_xy(mission, t), ceiling_amsl_m=600)
    reference = compute_oracle(whole, result.oracle.points_xy, result.oracle.names, cache=False)
    np.testing.assert_array_equal(result.oracle.dist, reference.dist)
    if gap:
        assert "a shortest path reaches the edge of the area read" in log
        assert result.space.terrain.valid.size < t.valid.size  # a window, not the whole DEM
        assert result.oracle.dist[0, 1] < 10_000    # through the gap
    else:
        assert "points are not joined in the area read" in log
        assert result.oracle.dist[0, 1] > 30_000    # around the ridge's end


def test_unknown_oracle_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["plan", str(DEMO), "--out", str(tmp_path / "o"), "--oracle", "fast"])
    assert info.value.code == 2 and "--oracle" in capsys.readouterr().err


def test_coarse_oracle_plan_flies_exact_legs_and_reports_their_j(demo, mission):
    from gcs_planner.oracle import compute_oracle
    from gcs_planner.pipeline import plan_mission
    from gcs_planner.planners.objective import evaluate

    result = plan_mission(mission, oracle_method="coarse")
    assert not result.oracle.exact
    sol = result.solution
    exact = compute_oracle(result.space, result.oracle.points_xy, result.oracle.names,
                           method="exact")
    J, _, _, lengths = evaluate(exact.dist, sol.routes, sol.alpha)
    assert sol.objective == pytest.approx(J, rel=1e-12)  # J of the exact paths flown
    np.testing.assert_allclose(sol.lengths, lengths, rtol=1e-12)
    exact_j = json.loads((demo[0] / "plan.json").read_text())["J"]
    assert sol.objective <= exact_j * 1.01                # and as good a plan
    assert result.report.passed, result.report.to_text()

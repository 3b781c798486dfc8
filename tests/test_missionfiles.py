"""Mission files (missionfiles): item layout, altitude frames, QGC WPL 110 / .plan / GeoJSON.

The files are checked with the tools operators load them with: pymavlink's ``mavwp``
loader (MAVProxy) for ``.waypoints`` and MAVSDK's ``import_qgroundcontrol_mission`` for
``.plan``, and every item those tools see must equal the planned one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from gcs_planner.errors import MissionFileError, PlanningError
from gcs_planner.missionfiles import (
    plan_dict,
    read_mission_file,
    read_plan,
    read_waypoints,
    route_items,
    routes_geojson,
    write_plan,
    write_routes_geojson,
    write_waypoints,
)
from gcs_planner.items import (
    AMSL_FRAMES,
    Command,
    Frame,
    MissionItem,
)


@dataclass
class Wp:
    """Stand-in for stitch.Waypoint (route_items accepts any such object)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    ground_m: float
    task: str | None = None


@dataclass
class Route:
    """Stand-in for stitch.StitchedRoute."""

    vehicle: str
    tasks: list[str]
    waypoints: list[Wp]
    length_m: float


HOME_AMSL = 312.25
H_SAFETY = 40.0
# A route over rising and falling ground: start, a valley waypoint, two tasks, a ridge.
ROUTE = [
    Wp(33.2183472, -98.1567891, HOME_AMSL + H_SAFETY, HOME_AMSL, "home"),
    Wp(33.2201234, -98.1512345, 295.5 + H_SAFETY, 295.5),
    Wp(33.2256789, -98.1498765, 340.123456789 + H_SAFETY, 340.123456789, "ridge-1"),
    Wp(33.2302468, -98.1444444, 401.75 + H_SAFETY + 3.0, 401.75),
    Wp(33.2350001, -98.1400009, 355.0 + H_SAFETY, 355.0, "valley-2"),
]


def _items(**kw):
    return route_items(ROUTE, **kw)


def _params(it) -> tuple:
    """param1-4 with NaN as None, so that NaN compares equal to NaN."""
    return tuple(None if math.isnan(v) else v for v in (it.param1, it.param2, it.param3,
                                                        it.param4))


# ------------------------------------------------------------------- route_items layout


def test_layout_home_takeoff_waypoints_rtl():
    items = _items()
    assert [it.seq for it in items] == list(range(len(items)))
    home, takeoff, *wps, rtl = items
    assert (home.command, home.frame, home.current) == (Command.NAV_WAYPOINT, Frame.GLOBAL, 1)
    assert (home.lat_deg, home.lon_deg, home.alt_m) == (33.2183472, -98.1567891, HOME_AMSL)
    assert takeoff.command == Command.NAV_TAKEOFF and takeoff.frame == Frame.GLOBAL_RELATIVE_ALT
    assert takeoff.alt_m == pytest.approx(H_SAFETY)  # the first leg's altitude above home
    assert (takeoff.lat_deg, takeoff.lon_deg) == (home.lat_deg, home.lon_deg)
    assert [w.command for w in wps] == [Command.NAV_WAYPOINT] * (len(ROUTE) - 1)
    assert [(w.lat_deg, w.lon_deg) for w in wps] == [(w.lat_deg, w.lon_deg) for w in ROUTE[1:]]
    assert (rtl.command, rtl.frame) == (Command.NAV_RETURN_TO_LAUNCH, Frame.MISSION)
    assert all(it.current == 0 for it in items[1:])
    assert all(it.autocontinue == 1 for it in items)


def test_end_land_at_last_waypoint_and_none():
    land = _items(end="land")[-1]
    assert land.command == Command.NAV_LAND
    assert (land.lat_deg, land.lon_deg) == (ROUTE[-1].lat_deg, ROUTE[-1].lon_deg)
    none = _items(end="none")
    assert none[-1].command == Command.NAV_WAYPOINT
    assert len(none) == len(_items()) - 1


def test_speed_hold_and_takeoff_override():
    items = _items(speed_mps=12.5, hold_s=3.0, takeoff_alt_m=25.0)
    assert items[1].alt_m == 25.0
    speed = items[2]
    assert (speed.command, speed.frame, speed.param1, speed.param2, speed.param3) == (
        Command.DO_CHANGE_SPEED, Frame.MISSION, 1.0, 12.5, -1.0)
    holds = {(it.lat_deg, it.lon_deg): it.param1 for it in items[3:-1]}
    for wp in ROUTE[1:]:
        assert holds[(wp.lat_deg, wp.lon_deg)] == (3.0 if wp.task else 0.0)


def test_closed_route_return_home_is_not_a_task():
    closed = ROUTE + [ROUTE[0]]
    items = route_items(closed, hold_s=5.0, end="land")
    assert items[-2].param1 == 0.0 and (items[-2].lat_deg, items[-2].lon_deg) == (
        ROUTE[0].lat_deg, ROUTE[0].lon_deg)
    assert [it.param1 for it in items[2:-2]] == [0.0, 5.0, 0.0, 5.0]


@pytest.mark.parametrize("end", ["rtl", "land"])
def test_px4_keeps_its_heading_mode_and_ardupilot_gets_zero_yaw(end):
    """PX4 turns to param4 at each item (0 = north): NaN leaves the yaw mode (face the next
    waypoint) in charge, as QGroundControl writes for PX4; ArduPilot ignores it, QGC writes 0."""
    px4, ardu = _items(end=end, speed_mps=10.0, firmware="px4"), _items(end=end, speed_mps=10.0)
    assert _items(end=end, speed_mps=10.0, firmware="ardupilot") == ardu
    headed = (Command.NAV_TAKEOFF, Command.NAV_WAYPOINT, Command.NAV_LAND)
    for a, p in zip(ardu, px4):
        assert (a.command, a.frame, a.lat_deg, a.lon_deg, a.alt_m) == (
            p.command, p.frame, p.lat_deg, p.lon_deg, p.alt_m)
        assert _params(a)[:3] == _params(p)[:3] and a.param4 == 0.0
        assert math.isnan(p.param4) == (p.command in headed and p.seq > 0), p
    assert sum(math.isnan(p.param4) for p in px4) == len(ROUTE) + (end == "land")


def test_px4_nan_yaw_round_trips_as_nan_and_null(tmp_path):
    items = _items(end="land", firmware="px4")
    wp = write_waypoints(tmp_path / "uav.waypoints", items)
    plan = write_plan(tmp_path / "uav.plan", items, firmware="px4")
    assert read_waypoints(wp).items == items and read_plan(plan).items == items
    assert wp.read_text().splitlines()[3].split("\t")[7] == "nan"
    simple = json.loads(plan.read_text())["mission"]["items"]
    assert [it["params"][3] for it in simple] == [None] * (len(items) - 1)


def test_px4_items_upload_and_verify_against_a_px4_vehicle():
    """The uploader's read-back comparison takes the NaN yaw the vehicle stores as equal."""
    from gcs_planner.mavlink import FakeAutopilot, Timing, UploadOptions, upload_mission

    items = _items(end="land", firmware="px4")
    opt = UploadOptions(ack_timeout_s=0.3, heartbeat_timeout_s=3.0)
    timing = Timing(rerequest_s=0.2, cancel_s=1.6, telemetry_s=0.2)
    with FakeAutopilot("udpin:127.0.0.1:0", firmware="px4", timing=timing) as vehicle:
        result = upload_mission(vehicle.gcs_url, items, options=opt)
        assert result.ok and result.verified, result.error
        assert [math.isnan(it.param4) for it in vehicle.mission] == [
            math.isnan(it.param4) for it in items[1:]]


def test_vehicle_without_tasks_gets_only_home():
    items = route_items(ROUTE[:1])
    assert len(items) == 1 and items[0].command == Command.NAV_WAYPOINT


@pytest.mark.parametrize("kw, match", [
    ({"frame": "agl"}, "frame"), ({"end": "loiter"}, "end"),
    ({"takeoff_alt_m": 0.0}, "take-off"), ({"speed_mps": -1.0}, "speed"),
    ({"firmware": "apm"}, "firmware"),
])
def test_route_items_bad_options(kw, match):
    with pytest.raises(PlanningError, match=match):
        _items(**kw)


def test_bad_waypoint_latitude_is_refused():
    with pytest.raises(PlanningError, match="latitude"):
        route_items([ROUTE[0], Wp(91.0, 0.0, 100.0, 50.0)])


# ------------------------------------------------------------------------ altitude frames


@pytest.mark.parametrize("frame, mav_frame", [("relative", 3), ("amsl", 0), ("terrain", 10)])
def test_frame_altitudes(frame, mav_frame):
    items = _items(frame=frame, end="land")
    wps = items[2:-1]
    for it, wp in zip(wps, ROUTE[1:]):
        assert it.frame == mav_frame
        expected = {"relative": wp.alt_amsl_m - HOME_AMSL, "amsl": wp.alt_amsl_m,
                    "terrain": wp.alt_amsl_m - wp.ground_m}[frame]
        assert it.alt_m == pytest.approx(expected, abs=5e-4)
    takeoff = items[1]
    assert takeoff.frame == mav_frame
    # Every frame puts the take-off at the same place: H_safety above the ground at home.
    assert takeoff.alt_m == pytest.approx({"relative": H_SAFETY, "amsl": HOME_AMSL + H_SAFETY,
                                           "terrain": H_SAFETY}[frame])
    assert items[0].frame == Frame.GLOBAL and items[0].alt_m == HOME_AMSL
    assert items[-1].frame == mav_frame


def test_relative_frame_uses_given_home_altitude():
    items = _items(home_amsl_m=300.0)
    assert items[0].alt_m == 300.0
    assert items[2].alt_m == pytest.approx(ROUTE[1].alt_amsl_m - 300.0)


# ------------------------------------------------------------------------- .waypoints


def test_waypoints_text_is_what_qgc_and_mavproxy_write(tmp_path):
    path = write_waypoints(tmp_path / "uav1.waypoints", _items(speed_mps=12.0))
    raw = path.read_bytes()
    assert raw.startswith(b"QGC WPL 110\n") and raw.endswith(b"\n")
    assert b"\r" not in raw and b"\n\n" not in raw
    lines = raw.decode().splitlines()[1:]
    assert not any(" " in line for line in lines)
    for i, line in enumerate(lines):
        cols = line.split("\t")
        assert len(cols) == 12
        assert cols[0] == str(i)
        assert all(c.lstrip("-").isdigit() for c in (cols[1], cols[2], cols[3], cols[11]))
        assert len(cols[8].split(".")[1]) == 8 and len(cols[9].split(".")[1]) == 8
    assert lines[3].split("\t")[8] == "33.22012340"


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("frame", ["relative", "amsl", "terrain"])
@pytest.mark.parametrize("end", ["rtl", "land", "none"])
def test_waypoints_round_trip_identical(tmp_path, frame, end, firmware):
    items = _items(frame=frame, end=end, speed_mps=11.0, hold_s=2.0, firmware=firmware)
    path = write_waypoints(tmp_path / "v.waypoints", items)
    assert read_waypoints(path).items == items
    assert read_mission_file(path).items == items


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-89.9, 89.9), st.floats(-179.9, 179.9),
                          st.floats(-400.0, 8800.0), st.floats(5.0, 500.0)),
                min_size=2, max_size=12))
def test_round_trip_any_coordinates(tmp_path_factory, points):
    wps = [Wp(lat, lon, ground + clear, ground) for lat, lon, ground, clear in points]
    wps[0] = Wp(wps[0].lat_deg, wps[0].lon_deg, wps[0].ground_m + 30.0, wps[0].ground_m)
    items = route_items(wps, frame="terrain")
    # A home at 0, 0 is none: writers refuse it (test_home_at_null_island_is_refused).
    assume(items[0].lat_deg != 0.0 or items[0].lon_deg != 0.0)
    d = tmp_path_factory.mktemp("rt")
    back_w = read_waypoints(write_waypoints(d / "a.waypoints", items)).items
    back_p = read_plan(write_plan(d / "a.plan", items)).items
    assert back_w == items and back_p == items
    for it, wp in zip(back_w[2:-1], wps[1:]):
        assert abs(it.lat_deg - wp.lat_deg) <= 1e-8 and abs(it.lon_deg - wp.lon_deg) <= 1e-8


def _mavwp_items(path: Path):
    from pymavlink import mavwp
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    return n, [loader.wp(i) for i in range(loader.count())]


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("frame", ["relative", "amsl", "terrain"])
def test_mavproxy_loader_reads_our_items(tmp_path, frame, firmware):
    items = _items(frame=frame, speed_mps=12.0, firmware=firmware)
    path = write_waypoints(tmp_path / "uav.waypoints", items)
    n, loaded = _mavwp_items(path)
    assert n == len(items)
    for ours, w in zip(items, loaded):
        assert (w.seq, w.frame, w.command, w.current, w.autocontinue) == (
            ours.seq, ours.frame, ours.command, ours.current, ours.autocontinue)
        assert _params(w) == _params(ours)
        assert abs(w.x - ours.lat_deg) <= 1e-8 and abs(w.y - ours.lon_deg) <= 1e-8
        assert w.z == pytest.approx(ours.alt_m, abs=1e-6)


def test_params_keep_every_digit(tmp_path):
    items = _items(speed_mps=12.345678901, hold_s=1e-9)
    path = write_waypoints(tmp_path / "p.waypoints", items)
    assert read_waypoints(path).items == items
    assert "\t1.000000\t12.345678901\t-1.000000\t" in path.read_text()


def test_failed_write_keeps_previous_file(tmp_path):
    path = write_waypoints(tmp_path / "uav.waypoints", _items())
    before = path.read_bytes()
    bad = _items()
    bad[3] = bad[3].with_seq(7)
    with pytest.raises(MissionFileError, match="uav.waypoints: item 3 has seq 7"):
        write_waypoints(path, bad)
    with pytest.raises(MissionFileError, match="uav.plan: item 3 has seq 7"):
        write_plan(tmp_path / "uav.plan", bad)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["uav.waypoints"]


# ------------------------------------------------------------------------------ .plan


def test_plan_structure(tmp_path):
    items = _items(speed_mps=12.0)
    zone = type("Zone", (), {"name": "quarry",
                             "polygon": ((33.1, -98.2), (33.1, -98.1), (33.2, -98.1),
                                         (33.1, -98.2))})()
    path = write_plan(tmp_path / "uav1.plan", items, no_fly=[zone],
                      cruise_speed_mps=12.0, hover_speed_mps=4.0)
    doc = json.loads(path.read_text())
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "gcs-planner")
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 3, 2)
    assert (m["cruiseSpeed"], m["hoverSpeed"]) == (12.0, 4.0)
    assert m["plannedHomePosition"] == [items[0].lat_deg, items[0].lon_deg, HOME_AMSL]
    assert len(m["items"]) == len(items) - 1
    for obj, it in zip(m["items"], items[1:]):
        assert obj["type"] == "SimpleItem" and obj["doJumpId"] == it.seq
        assert obj["params"][4:] == [it.lat_deg, it.lon_deg, it.alt_m]
        assert (obj["command"], obj["frame"], obj["autoContinue"]) == (it.command, it.frame,
                                                                       True)
        if it.command in (Command.NAV_WAYPOINT, Command.NAV_TAKEOFF):
            assert (obj["AltitudeMode"], obj["Altitude"]) == (1, it.alt_m)
            assert obj["AMSLAltAboveTerrain"] is None
        else:
            assert "AltitudeMode" not in obj
    fence = doc["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    assert fence["polygons"] == [{"inclusion": False, "version": 1,
                                  "polygon": [[33.1, -98.2], [33.1, -98.1], [33.2, -98.1]]}]
    assert doc["rallyPoints"] == {"points": [], "version": 2}


def test_plan_px4_option_and_terrain_refused():
    assert plan_dict(_items(), firmware="px4")["mission"]["firmwareType"] == 12
    with pytest.raises(MissionFileError, match="PX4.*terrain"):
        plan_dict(_items(frame="terrain"), firmware="px4")


@pytest.mark.parametrize("frame", ["relative", "amsl", "terrain"])
def test_plan_and_waypoints_readers_agree(tmp_path, frame):
    items = _items(frame=frame, end="land", speed_mps=9.0)
    a = read_mission_file(write_waypoints(tmp_path / "x.waypoints", items)).items
    b = read_mission_file(write_plan(tmp_path / "x.plan", items)).items
    assert a == b == items


# --------------------------------------------------------------- MAVSDK plan importer


def _assert_same(sdk_item, ours, *, home=False):
    assert (sdk_item.command, sdk_item.autocontinue) == (ours.command, ours.autocontinue)
    if home:
        assert sdk_item.frame in AMSL_FRAMES
    else:
        assert sdk_item.frame == ours.frame
    assert _params(sdk_item) == _params(ours)
    # MISSION_ITEM_INT carries degrees * 1e7 as int32 and z as float32.
    assert abs(sdk_item.x / 1e7 - ours.lat_deg) <= 0.51e-7
    assert abs(sdk_item.y / 1e7 - ours.lon_deg) <= 0.51e-7
    assert sdk_item.z == pytest.approx(ours.alt_m, abs=1e-4 * max(1.0, abs(ours.alt_m)))


@pytest.mark.parametrize("frame", ["relative", "amsl", "terrain"])
def test_mavsdk_imports_plan_for_ardupilot(tmp_path, mavsdk_plan_importer, frame):
    items = _items(frame=frame, speed_mps=12.0)
    zone = [(33.21, -98.16), (33.21, -98.15), (33.22, -98.15)]
    path = write_plan(tmp_path / "uav.plan", items, no_fly=[zone])
    data = mavsdk_plan_importer(path, "ardupilot")
    got = data.mission_items
    # For ArduPilot MAVSDK puts plannedHomePosition back as item 0, like our reader.
    assert [g.seq for g in got] == [it.seq for it in items]
    _assert_same(got[0], items[0], home=True)
    for g, ours in zip(got[1:], items[1:]):
        _assert_same(g, ours)
    fence = [(g.x / 1e7, g.y / 1e7) for g in data.geofence_items]
    assert len(fence) == len(zone)
    for (lat, lon), (zlat, zlon) in zip(fence, zone):
        assert abs(lat - zlat) <= 1e-7 and abs(lon - zlon) <= 1e-7


def test_mavsdk_imports_plan_for_px4(tmp_path, mavsdk_plan_importer):
    items = _items(frame="relative", end="land", firmware="px4")
    assert math.isnan(items[2].param4)  # MAVSDK keeps the NaN yaw (null in the file)
    path = write_plan(tmp_path / "uav.plan", items, firmware="px4")
    got = mavsdk_plan_importer(path, "px4").mission_items
    assert len(got) == len(items) - 1  # PX4 missions carry no home item
    for g, ours in zip(got, items[1:]):
        _assert_same(g, ours)


# ---------------------------------------------------------------------------- GeoJSON


def test_routes_geojson(tmp_path):
    routes = [Route("uav1", ["ridge-1", "valley-2"], ROUTE, 2345.5),
              Route("uav2", [], ROUTE[:1], 0.0)]
    path = write_routes_geojson(tmp_path / "routes.geojson", routes)
    doc = json.loads(path.read_text())
    assert doc == routes_geojson(routes)
    assert doc["type"] == "FeatureCollection"
    lines = [f for f in doc["features"] if "vehicle" in f["properties"]
             and "name" not in f["properties"]]
    assert [f["properties"]["vehicle"] for f in lines] == ["uav1", "uav2"]
    line = lines[0]
    assert line["geometry"]["type"] == "LineString"
    assert line["properties"] == {"vehicle": "uav1", "length_m": 2345.5,
                                  "tasks": ["ridge-1", "valley-2"]}
    lon, lat, alt = line["geometry"]["coordinates"][2]
    assert (lon, lat) == (ROUTE[2].lon_deg, ROUTE[2].lat_deg)
    assert alt == pytest.approx(ROUTE[2].alt_amsl_m, abs=1e-3)
    assert lines[1]["geometry"] == {"type": "Point",
                                    "coordinates": [ROUTE[0].lon_deg, ROUTE[0].lat_deg,
                                                    ROUTE[0].alt_amsl_m]}
    tasks = [f for f in doc["features"] if "name" in f["properties"]]
    assert [(f["properties"]["name"], f["properties"]["vehicle"]) for f in tasks] == [
        ("ridge-1", "uav1"), ("valley-2", "uav1")]
    assert tasks[1]["geometry"]["coordinates"][:2] == [ROUTE[4].lon_deg, ROUTE[4].lat_deg]


def test_plan_round_trips_a_land_in_mission_frame(tmp_path):
    # Plans made elsewhere (Mission Planner, QGC) may land "here" in frame 2: no altitude keys.
    items = _items(frame="relative", end="none")
    items.append(MissionItem(len(items), Frame.MISSION, Command.NAV_LAND))
    assert read_plan(write_plan(tmp_path / "x.plan", items)).items == items


def test_home_at_null_island_is_refused(tmp_path):
    # Readers take a home at 0, 0 as "set by the vehicle", so a writer cannot write one.
    items = route_items([Wp(0.0, 0.0, 30.0, 0.0), Wp(0.001, 0.0, 30.0, 0.0)], frame="relative")
    with pytest.raises(MissionFileError, match="latitude/longitude 0, 0"):
        write_waypoints(tmp_path / "a.waypoints", items)
    with pytest.raises(MissionFileError, match="latitude/longitude 0, 0"):
        write_plan(tmp_path / "a.plan", items)

"""Pre-flight checks on hand-made missions over synthetic terrains (gcs_planner.checks)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs_planner import items as mi
from gcs_planner.checks import VehicleMission, deconflict, run_checks
from gcs_planner.errors import DemError, MissionError, PlanningError
from gcs_planner.missionfiles import FenceCircle, FencePolygon, GeoFence
from gcs_planner.mission import Mission, NoFlyZone, Task, Vehicle
from gcs_planner.flight import CRUISE, Resume, fly_mission
from gcs_planner.separation import find_conflicts
from gcs_planner.terrain import Terrain

CELL = 20.0
X0, Y0 = 700_000.0, 4_070_000.0   # north-west corner, UTM 16N (Tennessee)
GROUND = 300.0


def flat(rows: int = 100, cols: int = 100) -> np.ndarray:
    return np.full((rows, cols), GROUND)


def terrain_of(elev: np.ndarray) -> Terrain:
    return Terrain.from_array(elev, x0_m=X0, y0_m=Y0, cell_m=CELL)


def mission_of(**kw) -> Mission:
    base = dict(path=Path("m.yaml"), name="t", dem_path=Path("dem.tif"), alpha=0.5,
                safety_height_m=40.0, ceiling_amsl_m=None, resolution_m=None,
                vehicles=(), tasks=(), no_fly=())
    base.update(kw)
    return Mission(**base)


def latlon(t: Terrain, x: float, y: float) -> tuple[float, float]:
    lat, lon = t.to_latlon(np.array([X0 + x]), np.array([Y0 - y]))
    return float(lat[0]), float(lon[0])


def mission_items(t: Terrain, home_xy, points, *, frame=mi.Frame.GLOBAL_RELATIVE_ALT,
                  takeoff_m: float = 40.0, end=mi.Command.NAV_RETURN_TO_LAUNCH) -> list[mi.MissionItem]:
    """Home, takeoff, one waypoint per (east_m, south_m, alt) from the grid's NW corner, end."""
    lat, lon = latlon(t, *home_xy)
    ground = float(t.height(np.array([X0 + home_xy[0]]), np.array([Y0 - home_xy[1]]))[0])
    out = [mi.MissionItem(0, mi.Frame.GLOBAL, mi.Command.NAV_WAYPOINT, lat, lon, ground, current=1),
           mi.MissionItem(1, frame, mi.Command.NAV_TAKEOFF, 0.0, 0.0, takeoff_m)]
    for x, y, alt in points:
        la, lo = latlon(t, x, y)
        out.append(mi.MissionItem(len(out), frame, mi.Command.NAV_WAYPOINT, la, lo, alt))
    if end is not None:  # RTL has no position; LAND without one lands where it is
        out.append(mi.MissionItem(len(out), mi.Frame.MISSION if end == mi.Command.NAV_RETURN_TO_LAUNCH
                                  else frame, end))
    return out


# -- terrain clearance ----------------------------------------------------------------------

def ridge_terrain() -> Terrain:
    elev = flat()
    elev[:, 28:33] = 370.0      # a north-south ridge, x = 560..660 m
    return terrain_of(elev)


def test_leg_dipping_below_ridge_fails_exactly_that_leg():
    t = ridge_terrain()
    # Leg 3->4 climbs from 40 m to 115 m above home across the 70 m ridge and is below it
    # there; every other leg (and the RTL at 115 m) clears it by > 40 m.
    items = mission_items(t, (100, 1000), [(300, 1000, 40), (500, 1000, 40),
                                           (1100, 1000, 115), (1100, 1400, 115)])
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    fails = report.failed("clearance")
    assert [f.item for f in fails] == [4]
    f = fails[0]
    assert f.vehicle == "uav1" and f.limit == pytest.approx(39.0)
    # The worst point lies on the ridge, where the leg is at 340 + 60..160 / 600 * 75 m.
    assert f.value < 0
    x, y = t.to_xy(np.array([f.lat_deg]), np.array([f.lon_deg]))
    assert 560 <= x[0] - X0 <= 660
    assert not report.passed


def test_same_mission_raised_passes_and_samples_every_half_cell():
    t = ridge_terrain()
    items = mission_items(t, (100, 1000), [(300, 1000, 115), (1100, 1000, 115)])
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert report.passed, report.to_text()
    path = report.paths["uav1"]
    same = path.seg[1:] == path.seg[:-1]
    step = np.hypot(np.diff(path.x_m), np.diff(path.y_m))[same]
    assert step.max() <= CELL / 2 + 1e-9


def test_thin_ridge_between_waypoints_is_not_missed():
    # A one-cell ridge between two waypoints that are both well clear of the ground.
    elev = flat()
    elev[:, 50] = 380.0
    t = terrain_of(elev)
    items = mission_items(t, (100, 1000), [(1900, 1000, 60)], end=None)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert [f.item for f in report.failed("clearance")] == [2]


def test_leg_clearance_is_exact_not_sampled_on_rough_terrain():
    # Rough random terrain (spikes, saddles): the lowest clearance of each leg reported by the
    # flight model must match a 1 cm dense sampling of the leg over the bilinear DEM, and never
    # be higher than it (half-cell samples alone miss up to a quarter of a one-cell spike).
    rng = np.random.default_rng(3)
    t = terrain_of(300.0 + rng.uniform(0, 150, (100, 100)))
    pts = [(float(x), float(y), 500.0) for x, y in rng.uniform(100, 1900, (12, 2))]
    items = mission_items(t, (1000, 1000), pts, frame=mi.Frame.GLOBAL, takeoff_m=500.0, end=None)
    path = fly_mission(VehicleMission("u", items), t, Vehicle("u", 0, 0))
    for g in np.flatnonzero(path.seg_kind == 0):
        on = path.seg == g
        ours = float(np.min(path.agl_m[on]))
        xa, xb = path.x_m[on][[0, -1]]
        ya, yb = path.y_m[on][[0, -1]]
        length = float(np.hypot(xb - xa, yb - ya))
        f = np.linspace(0.0, 1.0, int(length / 0.01) + 2)
        dense = float(np.min(500.0 - t.height(xa + f * (xb - xa), ya + f * (yb - ya))))
        assert ours <= dense + 1e-6
        assert dense - ours < 0.05


def test_terrain_frame_follows_the_ground_over_the_ridge():
    t = ridge_terrain()
    items = mission_items(t, (100, 1000), [(1100, 1000, 45), (1900, 1000, 45)],
                          frame=mi.Frame.GLOBAL_TERRAIN_ALT, end=mi.Command.NAV_LAND)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert not report.failed("clearance"), report.to_text()
    path = report.paths["uav1"]
    # Height above ground interpolates linearly from the 40 m takeoff to 45 m at x = 1100.
    on_ridge = (path.seg == 1) & (path.x_m - X0 > 570) & (path.x_m - X0 < 650)
    expected = 40 + 5 * (path.x_m[on_ridge] - X0 - 100) / 1000
    assert np.allclose(path.z_m[on_ridge], 370 + expected)


def test_relative_altitudes_hang_from_the_home_item():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(1000, 1000, 50)], end=mi.Command.NAV_LAND)
    # Home altitude 250 m in the file (50 m under the DEM): the flight is 50 m lower.
    items[0] = replace(items[0], alt_m=250.0)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert report.paths["uav1"].z_m.max() == pytest.approx(300.0)
    assert [f.item for f in report.failed("clearance")] == [2]
    assert any(f.check == "home" and f.status == "warn" for f in report.findings)
    # Item 0 above the ground: the vehicle arms on the ground and flies everything lower.
    items[0] = replace(items[0], alt_m=320.0)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert [f.value for f in report.failed("home")] == [pytest.approx(20.0)]
    assert "20 m lower" in report.failed("home")[0].message


def test_low_waypoint_warns_ceiling_and_max_agl_fail():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(600, 1000, 3), (900, 1000, 200)])
    m = mission_of(ceiling_amsl_m=450.0)
    report = run_checks([VehicleMission("uav1", items)], t, m, min_clearance_m=1.0)
    assert [f.item for f in report.findings if f.check == "low_agl"] == [2]
    assert {f.item for f in report.failed("max_agl")} == {3, 4}   # the leg up, and the RTL
    assert {f.item for f in report.failed("ceiling")} == {3, 4}
    assert report.failed("max_agl")[0].limit == 120.0


# -- no-fly zones ----------------------------------------------------------------------------

def test_leg_clipping_a_no_fly_corner_fails_with_endpoints_outside():
    t = terrain_of(flat())
    # Square zone x, y in 800..1000 m; the leg (600, 1050) -> (1050, 600) cuts its corner
    # near (900, 900) with both endpoints and every waypoint outside it.
    corners = [(800, 800), (1000, 800), (1000, 1000), (800, 1000)]
    zone = NoFlyZone("quarry", tuple(latlon(t, x, y) for x, y in corners))
    items = mission_items(t, (600, 1400), [(600, 1050, 60), (1050, 600, 60), (1400, 600, 60)],
                          end=mi.Command.NAV_LAND)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of(no_fly=(zone,)))
    fails = report.failed("no_fly")
    assert [f.item for f in fails] == [3]
    assert "quarry" in fails[0].message
    # Inside from (800, 850) to (850, 800): 70.7 m, entered on the zone's west edge.
    assert fails[0].value == pytest.approx(np.hypot(50, 50), abs=0.5)
    x, y = t.to_xy(np.array([fails[0].lat_deg]), np.array([fails[0].lon_deg]))
    assert x[0] - X0 == pytest.approx(800, abs=0.5) and Y0 - y[0] == pytest.approx(850, abs=0.5)


def test_leg_passing_beside_a_zone_passes():
    t = terrain_of(flat())
    corners = [(800, 800), (1000, 800), (1000, 1000), (800, 1000)]
    zone = NoFlyZone("quarry", tuple(latlon(t, x, y) for x, y in corners))
    items = mission_items(t, (600, 1400), [(600, 990, 60), (990, 600, 60)], end=mi.Command.NAV_LAND)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of(no_fly=(zone,)))
    assert not report.failed("no_fly"), report.to_text()


def test_waypoint_inside_no_fly_zone_fails():
    t = terrain_of(flat())
    corners = [(800, 800), (1000, 800), (1000, 1000), (800, 1000)]
    zone = NoFlyZone("school", tuple(latlon(t, x, y) for x, y in corners))
    items = mission_items(t, (100, 900), [(900, 900, 60), (1500, 900, 60)], end=None)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of(no_fly=(zone,)))
    assert {f.item for f in report.failed("no_fly")} == {2, 3}


# -- a .plan's own geofence -------------------------------------------------------------------

SQUARE = [(800, 800), (1000, 800), (1000, 1000), (800, 1000)]   # x east, y south (m)


def fence_polygon(t: Terrain, corners, inclusion: bool) -> FencePolygon:
    return FencePolygon(inclusion, tuple(latlon(t, x, y) for x, y in corners))


def fenced(items, fence: GeoFence) -> list[VehicleMission]:
    return [VehicleMission("uav1", items, fence=fence)]


def test_plan_exclusion_polygon_is_a_no_fly_zone_even_without_a_mission():
    t = terrain_of(flat())
    items = mission_items(t, (600, 1400), [(600, 1050, 60), (1050, 600, 60), (1400, 600, 60)],
                          end=mi.Command.NAV_LAND)
    fence = GeoFence(polygons=(fence_polygon(t, SQUARE, inclusion=False),))
    report = run_checks(fenced(items, fence), t, None, min_clearance_m=30)
    (fail,) = report.failed("no_fly")
    assert fail.item == 3 and "no-fly zone 'geofence polygon 1'" in fail.message
    assert fail.value == pytest.approx(np.hypot(50, 50), abs=0.5)
    # Beside the mission's own zones; the same polygon from both is reported once.
    quarry = NoFlyZone("quarry", tuple(latlon(t, x, y) for x, y in SQUARE))
    report = run_checks(fenced(items, fence), t, mission_of(no_fly=(quarry,)))
    assert ["quarry" in f.message for f in report.failed("no_fly")] == [True]
    other = GeoFence(polygons=(fence_polygon(t, [(1100, 500), (1200, 500), (1200, 700)],
                                             inclusion=False),) + fence.polygons)
    report = run_checks(fenced(items, other), t, mission_of(no_fly=(quarry,)))
    assert sorted(f.message.split("'")[1] for f in report.failed("no_fly")) == [
        "geofence polygon 1", "quarry"]


def test_plan_exclusion_circle_crossed_between_waypoints_fails():
    t = terrain_of(flat())
    items = mission_items(t, (100, 900), [(300, 900, 60), (1500, 900, 60)], end=None)
    lat, lon = latlon(t, 900, 960)
    fence = GeoFence(circles=(FenceCircle(False, (lat, lon), 100.0),))
    (fail,) = run_checks(fenced(items, fence), t, None, min_clearance_m=30).failed("no_fly")
    # The leg y = 900 cuts the circle 60 m from its centre: a chord of 2 * 80 m.
    assert fail.item == 3 and "geofence circle 1" in fail.message
    assert fail.value == pytest.approx(160.0, abs=0.5)
    far = GeoFence(circles=(FenceCircle(False, latlon(t, 900, 1010), 100.0),))
    assert not run_checks(fenced(items, far), t, None, min_clearance_m=30).failed("no_fly")


def test_leaving_the_plan_inclusion_fence_fails_the_geofence_check():
    t = terrain_of(flat())
    items = mission_items(t, (100, 900), [(300, 900, 60), (700, 900, 60), (1500, 900, 60)])
    keep_in = [(0, 700), (1000, 700), (1000, 1100), (0, 1100)]
    fence = GeoFence(polygons=(fence_polygon(t, keep_in, inclusion=True),))
    report = run_checks(fenced(items, fence), t, None, min_clearance_m=30)
    fail, back = report.failed("geofence")
    assert fail.item == 4 and "leaves (500 m outside) the inclusion fence geofence polygon 1" \
        in fail.message                                       # x 1000..1500 outside
    assert fail.value == pytest.approx(500.0, abs=0.5)
    x, _ = t.to_xy(np.array([fail.lat_deg]), np.array([fail.lon_deg]))
    assert x[0] - X0 == pytest.approx(1000, abs=0.5)         # where it leaves
    # The RTL flies home from outside the fence.
    assert back.item == 5 and "starts outside (500 m outside)" in back.message
    inside = mission_items(t, (100, 900), [(300, 900, 60), (900, 900, 60)])
    report = run_checks(fenced(inside, fence), t, None, min_clearance_m=30)
    assert report.passed and [f.status for f in report.findings
                              if f.check == "geofence"] == ["pass"]
    circle = GeoFence(circles=(FenceCircle(True, latlon(t, 500, 900), 450.0),))
    fails = run_checks(fenced(items, circle), t, None, min_clearance_m=30).failed("geofence")
    assert [f.item for f in fails] == [4, 5] and fails[0].value == pytest.approx(550, abs=0.5)


def test_several_inclusion_zones_ardupilot_intersection_px4_union():
    """ArduPilot must stay inside every inclusion zone, PX4 inside at least one."""
    t = terrain_of(flat())
    items = mission_items(t, (100, 900), [(300, 900, 60), (1500, 900, 60)], end=None)
    west = fence_polygon(t, [(0, 700), (1000, 700), (1000, 1100), (0, 1100)], inclusion=True)
    east = fence_polygon(t, [(900, 700), (1900, 700), (1900, 1100), (900, 1100)],
                         inclusion=True)
    ardupilot = run_checks(fenced(items, GeoFence(polygons=(west, east))), t, None,
                           min_clearance_m=30).failed("geofence")
    # Outside the eastern zone from the take-off to x = 900, outside the western from 1000.
    assert sorted((f.item, f.message.split("inclusion fence ")[1].split(":")[0])
                  for f in ardupilot) == [(1, "geofence polygon 2"), (2, "geofence polygon 2"),
                                          (3, "geofence polygon 1"), (3, "geofence polygon 2")]
    px4 = run_checks(fenced(items, GeoFence(polygons=(west, east), inclusion_union=True)), t,
                     None, min_clearance_m=30)
    assert not px4.failed("geofence") and px4.passed
    # A gap between the zones is outside the union.
    gap = fence_polygon(t, [(1050, 700), (1900, 700), (1900, 1100), (1050, 1100)], True)
    (fail,) = run_checks(fenced(items, GeoFence(polygons=(west, gap), inclusion_union=True)),
                         t, None, min_clearance_m=30).failed("geofence")
    assert "the union of geofence polygon 1, geofence polygon 2" in fail.message
    assert fail.value == pytest.approx(50.0, abs=0.5)


def test_segment_circle_test_agrees_with_dense_sampling():
    from gcs_planner.checks import _inside_length, _Zone

    rng = np.random.default_rng(11)
    s = np.linspace(0.0, 1.0, 4001)
    hits = 0
    for _ in range(300):
        zone = _Zone("c", center=rng.uniform(-20, 20, 2), radius_m=float(rng.uniform(10, 90)))
        a, b = rng.uniform(-150, 150, (2, 2))
        ts = zone.crossings(a[None], b[None])[0]
        pts = a + s[:, None] * (b - a)
        inside = zone.inside(pts[:, 0], pts[:, 1])
        length = float(np.hypot(*(b - a)))
        exact = _inside_length(a, b, ts, zone.inside)
        assert exact == pytest.approx(inside.mean() * length, abs=(ts.size + 1) * length / 4000)
        hits += inside.any()
    assert 50 < hits < 250


# -- coverage ------------------------------------------------------------------------------------

def test_nodata_hole_under_a_leg_fails_coverage():
    elev = flat()
    elev[45:55, 45:55] = np.nan
    t = terrain_of(elev)
    items = mission_items(t, (100, 1000), [(1900, 1000, 60), (1900, 1800, 60)], end=None)
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert [f.item for f in report.failed("coverage")] == [2]


def test_zero_filled_void_in_high_terrain_is_a_hole_but_sea_is_not():
    elev = flat()
    elev[45:50, 45:50] = 0.0            # void filled with 0 amid 300 m hills
    elev[:, 90:] = 0.0                  # sea along the east edge, low coast next to it
    elev[:, 85:90] = 4.0
    t = terrain_of(elev)
    void = mission_items(t, (100, 950), [(1500, 950, 400)], end=None)
    sea = mission_items(t, (100, 100), [(1700, 100, 400), (1900, 100, 400)], end=None)
    report = run_checks([VehicleMission("a", void), VehicleMission("b", sea)], t,
                        mission_of(max_agl_m=500))
    assert [(f.vehicle, f.item) for f in report.failed("coverage")] == [("a", 2)]


def test_dem_not_covering_the_mission_is_bad_input():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(5000, 1000, 60)])
    with pytest.raises(DemError, match="does not cover vehicle uav1 item 2"):
        run_checks([VehicleMission("uav1", items)], t, mission_of())


def test_waypoint_in_the_nodata_margin_of_the_dem_is_not_covered():
    # The east edge of the grid holds no data (as after a reprojection): a waypoint there is
    # off the DEM (bad input), unlike a hole inside the data (a coverage failure).
    elev = flat()
    elev[:, 80:] = np.nan
    t = terrain_of(elev)
    items = mission_items(t, (100, 1000), [(1700, 1000, 60)])
    with pytest.raises(DemError, match="does not cover vehicle uav1 item 2"):
        run_checks([VehicleMission("uav1", items)], t, mission_of())


# -- tasks, endurance, sanity -------------------------------------------------------------------

def test_every_task_visited():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 60)])
    tasks = (Task("seen", *latlon(t, 902, 1000)), Task("missed", *latlon(t, 900, 500)))
    report = run_checks([VehicleMission("uav1", items)], t, mission_of(tasks=tasks))
    status = {f.message.split("'")[1]: f.status for f in report.findings if f.check == "tasks"}
    assert status == {"seen": "pass", "missed": "fail"}


def test_endurance_counts_climb_and_fails_over_the_limit():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(1900, 1000, 60)])
    v = Vehicle("uav1", *latlon(t, 100, 1000), speed_mps=10.0, climb_rate_mps=2.0,
                max_range_m=4000.0, max_flight_time_s=420.0, reserve=0.2)
    path = fly_mission(VehicleMission("uav1", items), t, v)
    # Climb 40 m, 60 m up along the 1800 m leg, 1800 m back at 360 m AMSL, descend 60 m.
    assert path.length_m == pytest.approx(40 + np.hypot(1800, 20) + 1800 + 60, abs=0.5)
    assert path.duration_s == pytest.approx(20 + np.hypot(1800, 20) / 10 + 180 + 30, abs=0.5)
    report = run_checks([VehicleMission("uav1", items, vehicle=v)], t, mission_of())
    fails = report.failed("endurance")
    assert len(fails) == 2 and {f.unit for f in fails} == {"m", "s"}
    assert fails[0].limit == pytest.approx(3200.0)
    roomy = replace(v, max_range_m=10_000.0, max_flight_time_s=3600.0)
    assert not run_checks([VehicleMission("uav1", items, vehicle=roomy)], t,
                          mission_of()).failed("endurance")


def test_sanity_sequence_command_and_capacity():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 60), (1200, 1000, 60)])
    items[3] = replace(items[3], seq=7)
    items[2] = replace(items[2], command=31000)
    v = Vehicle("uav1", *latlon(t, 100, 1000), capacity=4)
    report = run_checks([VehicleMission("uav1", items, vehicle=v)], t, mission_of())
    msgs = [f.message for f in report.failed("sanity")]
    assert any("item 3 has seq 7" in m for m in msgs)
    assert any("capacity of 4" in m for m in msgs)
    # An unknown command is a warning naming it, flown as no motion.
    warned = [f.message for f in report.findings if f.status == "warn" and f.check == "sanity"]
    assert any("item 2: unknown command 31000" in m for m in warned)


def test_missing_home_fails_sanity_without_flying():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 60)])[1:]
    items = [it.with_seq(i) for i, it in enumerate(items)]
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert report.failed("sanity") and "uav1" not in report.paths


def test_do_jump_loop_is_flown_repeatedly():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 60), (900, 600, 60)], end=None)
    once = fly_mission(VehicleMission("u", items), t, Vehicle("u", 0, 0)).length_m
    items.append(mi.MissionItem(len(items), mi.Frame.MISSION, mi.Command.DO_JUMP, param1=2, param2=2))
    thrice = fly_mission(VehicleMission("u", items), t, Vehicle("u", 0, 0)).length_m
    loop = 400 + 400                  # 3 -> 2 is the jump's leg, then 2 -> 3
    assert thrice - once == pytest.approx(2 * loop, rel=1e-3)


def test_resumed_mission_starts_in_the_air_where_the_vehicle_is():
    # Flying at 60 m over (500, 1000), told to carry on at item 3: straight to it, then home.
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 60), (900, 600, 60), (100, 600, 60)])
    lat, lon = latlon(t, 500, 1000)
    v = Vehicle("u", 0, 0, speed_mps=10.0)
    resumed = VehicleMission("u", items, resume=Resume(3, lat, lon, GROUND + 60.0))
    path = fly_mission(resumed, t, v)
    assert path.airborne[0] and path.t_s[0] == 0.0
    assert (path.x_m[0] - X0, Y0 - path.y_m[0]) == pytest.approx((500, 1000), abs=0.01)
    assert path.z_m[0] == pytest.approx(GROUND + 60.0)
    first = np.flatnonzero(path.seg == 0)
    assert path.seg_from[0] == -1 and path.seg_item[0] == 3 and path.seg_kind[0] == CRUISE
    # 500 m diagonal to (900, 600), 800 m to item 4, RTL 400 m home, then 60 m down.
    assert path.length_m == pytest.approx(math.hypot(400, 400) + 800 + 400 + 60, rel=1e-6)
    assert (path.x_m[first[-1]] - X0, Y0 - path.y_m[first[-1]]) == pytest.approx((900, 600))
    assert not path.airborne[-1]
    # Nothing before item 3 is flown, and the checks report the resumed leg by name.
    assert 2 not in set(path.seg_item)
    report = run_checks([resumed], t, mission_of(vehicles=(v,)))
    assert report.passed
    home = [f for f in report.findings if f.check == "home"]
    assert home[0].value == pytest.approx(0.0)  # the ground at home, not at the resume point
    low = replace(resumed, resume=Resume(3, lat, lon, GROUND + 5.0))
    fails = run_checks([low], t, mission_of(vehicles=(v,))).failed("clearance")
    assert fails and "leg from the resume point to item 3" in fails[0].message


def test_resumed_mission_with_nothing_left_holds_in_the_air():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 60)], end=None)
    lat, lon = latlon(t, 500, 1000)
    path = fly_mission(VehicleMission("u", items, resume=Resume(9, lat, lon, GROUND + 60)),
                       t, Vehicle("u", 0, 0))
    assert path.duration_s == 0.0 and path.airborne.all() and path.length_m == 0.0


def test_resumed_vehicles_are_traffic_from_the_first_instant():
    t = terrain_of(flat())
    a = mission_items(t, (200, 1000), [(1800, 1000, 40)])
    lat, lon = latlon(t, 1000, 1000)
    # Both resumed at the same point and altitude: a conflict at t = 0.
    vms = [VehicleMission(n, a, resume=Resume(2, lat, lon, GROUND + 40)) for n in "ab"]
    paths = [fly_mission(vm, t, Vehicle(vm.name, 0, 0)) for vm in vms]
    c = find_conflicts(paths, [0.0, 0.0], min_separation_m=30, min_vertical_m=15)
    assert c and c[0].t_start_s == 0.0


def test_without_mission_the_default_clearance_floor_applies():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 15)])
    report = run_checks([VehicleMission("uav1", items)], t, None)
    assert report.min_clearance_m == 20.0 and [f.item for f in report.failed()] == [2, 3]
    assert run_checks([VehicleMission("uav1", items)], t, None, min_clearance_m=10).passed


def test_without_terrain_the_other_checks_run_on_a_blank_grid():
    t = terrain_of(flat())
    items = mission_items(t, (100, 1000), [(900, 1000, 15), (900, 1400, 15)])
    a = run_checks([VehicleMission("uav1", items)], t, mission_of())
    b = run_checks([VehicleMission("uav1", items)], None, mission_of())
    assert not b.terrain_checked and b.to_text().startswith("TERRAIN NOT CHECKED")
    assert {f.check for f in b.findings} >= {"sanity", "endurance", "no_fly"}
    assert not {f.check for f in b.findings} & {"clearance", "home", "coverage", "low_agl"}
    # The same flight: same length and duration over the blank grid as over the DEM.
    pa, pb = a.paths["uav1"], b.paths["uav1"]
    assert pb.length_m == pytest.approx(pa.length_m, rel=1e-3)
    assert pb.duration_s == pytest.approx(pa.duration_s, rel=1e-3)


# -- separation and deconfliction ----------------------------------------------------------------

def crossing(t: Terrain) -> list[VehicleMission]:
    """Two vehicles crossing at the grid centre (1000, 1000) at the same time and altitude."""
    a = mission_items(t, (200, 1000), [(1800, 1000, 40)])
    b = mission_items(t, (1000, 1800), [(1000, 200, 40)])
    return [VehicleMission("a", a), VehicleMission("b", b)]


def test_crossing_vehicles_are_found_at_the_crossing():
    t = terrain_of(flat())
    m = mission_of(vehicles=(Vehicle("a", 0, 0), Vehicle("b", 0, 0)))
    report = run_checks(crossing(t), t, m)
    fails = report.failed("separation")
    assert fails and {(f.vehicle, f.other) for f in fails} == {("a", "b")}
    first = fails[0]
    # Both climb 40 m at 3 m/s then fly 800 m at 12 m/s to the centre.
    assert first.time_s == pytest.approx(40 / 3 + 800 / 12, abs=1.0)
    assert first.value < 5.0
    x, y = t.to_xy(np.array([first.lat_deg]), np.array([first.lon_deg]))
    assert abs(x[0] - X0 - 1000) < 10 and abs(Y0 - y[0] - 1000) < 10


def test_start_delay_in_the_mission_separates_them():
    t = terrain_of(flat())
    m = mission_of(vehicles=(Vehicle("a", 0, 0), Vehicle("b", 0, 0, start_delay_s=20.0)))
    assert not run_checks(crossing(t), t, m).failed("separation")


def test_fast_crossing_between_grid_times_is_not_stepped_over():
    t = terrain_of(flat())
    fast = (Vehicle("a", 0, 0, speed_mps=60.0), Vehicle("b", 0, 0, speed_mps=60.0))
    paths = [fly_mission(vm, t, v) for vm, v in zip(crossing(t), fast)]
    c = find_conflicts(paths, [0.0, 0.0], min_separation_m=5.0, min_vertical_m=15.0,
                       time_step_s=2.0)
    # Out through the centre and back again on the RTL legs.
    assert len(c) == 2 and max(x.horizontal_m for x in c) < 5.0


@pytest.mark.parametrize("mode", ["layers", "delay"])
def test_deconflict_clears_the_crossing(mode):
    t = terrain_of(flat())
    m = mission_of(vehicles=(Vehicle("a", 0, 0), Vehicle("b", 0, 0)))
    result = deconflict(crossing(t), t, m, mode=mode)
    fixed, delays = result.missions, result.delays_s
    report = run_checks(fixed, t, m)
    assert report.passed, report.to_text()
    if mode == "layers":
        assert delays == {"a": 0.0, "b": 0.0}
        lift = [it.alt_m for it in fixed[1].items[1:3]]
        assert lift == [60.0, 60.0]                       # 40 + (15 + 5) m
        assert result.layers_m == {"b": 20.0}             # the layer it was raised by
        assert fixed[0].items == crossing(t)[0].items     # the first keeps its layer
    else:
        assert delays["a"] == 0.0 and delays["b"] > 0 and result.layers_m == {}
        assert fixed[1].vehicle.start_delay_s == delays["b"]


def test_report_text_and_json():
    t = ridge_terrain()
    items = mission_items(t, (100, 1000), [(500, 1000, 40), (1100, 1000, 115)])
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    text = report.to_text()
    assert "FAIL   clearance" in text and text.rstrip().splitlines()[-1].startswith("FAIL")
    data = json.loads(report.to_json())
    assert data["passed"] is False
    assert data["vehicles"][0]["name"] == "uav1"
    bad = [f for f in data["findings"] if f["status"] == "fail"]
    assert bad[0]["check"] == "clearance" and bad[0]["item"] == 3


def test_side_by_side_takeoff_needs_a_delay_not_a_layer():
    t = terrain_of(flat())
    a = mission_items(t, (1000, 1000), [(1000, 200, 40)])
    b = mission_items(t, (1010, 1000), [(1010, 1800, 40)])
    missions = [VehicleMission("a", a), VehicleMission("b", b)]
    m = mission_of(vehicles=(Vehicle("a", 0, 0), Vehicle("b", 0, 0)))
    fails = run_checks(missions, t, m).failed("separation")
    assert fails and fails[0].time_s < 1.0          # both climbing side by side at t = 0
    with pytest.raises(PlanningError, match="deconflict delay"):
        deconflict(missions, t, m, mode="layers")
    result = deconflict(missions, t, m, mode="delay")
    assert result.delays_s == {"a": 0.0, "b": 10.0}
    assert run_checks(result.missions, t, m).passed


def test_a_parked_vehicle_is_no_traffic():
    t = terrain_of(flat())
    flying = mission_items(t, (1000, 1000), [(1000, 200, 40)])
    parked = mission_items(t, (1010, 1000), [], end=None)[:1]     # home only: nothing to fly
    m = mission_of(vehicles=(Vehicle("a", 0, 0), Vehicle("b", 0, 0)))
    report = run_checks([VehicleMission("a", flying), VehicleMission("b", parked)], t, m)
    assert report.passed, report.to_text()


# -- geometry of the no-fly test against dense sampling ----------------------------------------

def test_segment_polygon_test_agrees_with_dense_sampling():
    from gcs_planner.checks import _crossings, _inside, _inside_length

    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 1.0, 4001)
    hits = 0
    for _ in range(300):
        # A random star-shaped polygon (often concave) and a random segment near it.
        angles = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(3, 9)))
        radii = rng.uniform(20, 100, angles.size)
        poly = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
        a, b = rng.uniform(-150, 150, (2, 2))
        ts = _crossings(a[None], b[None], poly)[0]
        start_in = _inside(a[:1], a[1:], poly)[0]
        pts = a + s[:, None] * (b - a)
        inside = _inside(pts[:, 0], pts[:, 1], poly)
        length = float(np.hypot(*(b - a)))
        # Samples < 11 cm apart: the exact length inside matches theirs to a spacing per
        # crossing, and whatever a sample sees inside, the exact test sees too.
        exact = (_inside_length(a, b, ts, lambda x, y, poly=poly: _inside(x, y, poly))
                 if (ts.size or start_in) else 0.0)
        spacing = length / 4000
        assert exact == pytest.approx(inside.mean() * length, abs=(ts.size + 1) * spacing)
        assert (ts.size > 0 or start_in) or not inside.any()
        hits += inside.any()
    assert 50 < hits < 250      # both cases are well represented


def test_separation_finds_every_pair_a_fine_clock_finds():
    # Random straight-leg missions on flat ground at two altitudes: whatever a 0.05 s clock
    # sees closer than (30 - 4) m horizontally and 15 m vertically, the 0.5 s check must find
    # (the 4 m is the corner a turn inside a 0.5 s step can cut at 12 m/s).
    t = terrain_of(flat())
    rng = np.random.default_rng(11)
    found = 0
    for _ in range(5):
        missions, vehicles = [], []
        for k in range(5):
            home = tuple(rng.uniform(200, 1800, 2))
            pts = [(*rng.uniform(200, 1800, 2), float(rng.choice([40.0, 50.0]))) for _ in range(3)]
            missions.append(VehicleMission(f"v{k}", mission_items(t, home, pts)))
            vehicles.append(Vehicle(f"v{k}", 0, 0, start_delay_s=float(rng.uniform(0, 60))))
        paths = [fly_mission(vm, t, v) for vm, v in zip(missions, vehicles)]
        delays = [v.start_delay_s for v in vehicles]
        ours = {(c.a, c.b) for c in find_conflicts(paths, delays, min_separation_m=30.0,
                                                   min_vertical_m=15.0)}
        clock = np.arange(0.0, max(d + p.duration_s for p, d in zip(paths, delays)), 0.05)
        pos = []
        for p, d in zip(paths, delays):
            tt = clock - d
            air = (tt > 0) & ((tt < p.duration_s) | p.ends_airborne)
            pos.append([np.interp(tt, p.t_s, c) for c in (p.x_m, p.y_m, p.z_m)] + [air])
        fine = set()
        for i in range(5):
            for j in range(i + 1, 5):
                a, b = pos[i], pos[j]
                close = ((np.hypot(a[0] - b[0], a[1] - b[1]) < 26.0)
                         & (np.abs(a[2] - b[2]) < 15.0) & a[3] & b[3])
                if close.any():
                    fine.add((f"v{i}", f"v{j}"))
        assert fine <= ours
        found += len(fine)
    assert found >= 3      # the random traffic does meet


def test_px4_nan_yaw_is_a_valid_default_for_every_check():
    """PX4 missions carry param4 (yaw) NaN = keep the yaw mode; that is no sanity failure."""
    t = terrain_of(flat())
    items = [replace(it, param4=float("nan")) if it.seq > 0 and it.command in (
        mi.Command.NAV_TAKEOFF, mi.Command.NAV_WAYPOINT) else it
        for it in mission_items(t, (100, 1000), [(300, 1000, 40), (900, 1200, 40)])]
    report = run_checks([VehicleMission("uav1", items)], t, mission_of())
    assert report.passed, report.to_text()
    assert [f.status for f in report.findings if f.check == "sanity"] == ["pass"]


def test_separation_between_files_without_mission_or_dem_uses_the_default_minima():
    t = terrain_of(flat())
    a = mission_items(t, (100, 1000), [(1900, 1000, 40)])
    b = mission_items(t, (1900, 1010), [(100, 1010, 40)])
    report = run_checks([VehicleMission("a", a), VehicleMission("b", b)], None, None)
    fails = report.failed("separation")
    assert fails and all(f.limit == 30.0 and {f.vehicle, f.other} == {"a", "b"} for f in fails)

"""The checker flies the whole mission vocabulary (copter, plane and VTOL flight models)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs_planner import items as mi
from gcs_planner.checks import VehicleMission, run_checks
from gcs_planner.mission import Vehicle
from gcs_planner.flight import CLIMB, CRUISE, DESCENT, HOLD, fly_mission

from test_checks import GROUND, X0, Y0, flat, latlon, mission_of, terrain_of

C, F = mi.Command, mi.Frame


def _items(t, *rows):
    """Home at (100, 1000) then (command, east_m, south_m, alt, params...) rows, relative."""
    lat, lon = latlon(t, 100, 1000)
    out = [mi.MissionItem(0, F.GLOBAL, C.NAV_WAYPOINT, lat, lon, GROUND, current=1)]
    for cmd, x, y, alt, *params in rows:
        la, lo = latlon(t, x, y) if x is not None else (0.0, 0.0)
        p = list(params) + [0.0] * (4 - len(params))
        frame = F.MISSION if x is None and cmd not in (C.NAV_TAKEOFF, C.NAV_VTOL_TAKEOFF) else \
            F.GLOBAL_RELATIVE_ALT
        out.append(mi.MissionItem(len(out), frame, cmd, la, lo, alt, *p))
    return out


def _fly(items, model="copter", firmware=None, **vehicle):
    t = terrain_of(flat())
    v = Vehicle("v", 0.0, 0.0, speed_mps=10.0, climb_rate_mps=2.0, **vehicle)
    return fly_mission(VehicleMission("v", items, firmware=firmware), t, v, model=model)


T = terrain_of(flat())


def test_spline_is_flown_as_a_curve_through_its_waypoints():
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40), (C.NAV_WAYPOINT, 500, 1000, 40),
                   (C.NAV_SPLINE_WAYPOINT, 900, 600, 40), (C.NAV_WAYPOINT, 1300, 600, 40))
    path = _fly(items)
    spline = path.seg_item[path.seg] == 3
    x, y = path.x_m[spline] - X0, Y0 - path.y_m[spline]
    # It ends on its waypoint and bulges off the straight line 500,1000 -> 900,600.
    assert (x[-1], y[-1]) == pytest.approx((900, 600), abs=1e-6)
    off = np.abs((x - 500) + (y - 1000)) / math.sqrt(2)
    assert off.max() > 10
    assert path.length_m > 400 + 400 * math.sqrt(2) + 400


def test_loiters_turns_time_and_to_alt():
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40),
                   (C.NAV_LOITER_TURNS, 500, 1000, 40, 2, 0, 50),
                   (C.NAV_LOITER_TIME, 900, 1000, 40, 30),
                   (C.NAV_LOITER_TO_ALT, 900, 1400, 80, 0, 40))
    path = _fly(items)
    turns = (path.seg_item[path.seg] == 2) & (path.seg_from[path.seg] == 2)
    r = np.hypot(path.x_m[turns] - (X0 + 500), path.y_m[turns] - (Y0 - 1000))
    assert r.max() == pytest.approx(50, abs=1e-6)       # the circle is flown
    holds = path.seg_kind == HOLD
    assert 30.0 in np.diff(path.t_s)[np.isin(path.seg[1:], np.flatnonzero(holds))]
    end = path.seg_ends()[path.seg_item == 4][-1]
    assert path.z_m[end] == pytest.approx(GROUND + 80)  # climbed to the item's altitude


def test_plane_takes_off_as_a_climb_out_and_lands_on_an_approach():
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40), (C.NAV_WAYPOINT, 1500, 1000, 40),
                   (C.NAV_LAND, 1900, 1000, 0))
    copter, plane = _fly(items), _fly(items, "plane")
    climb = plane.seg_kind[plane.seg] == CLIMB
    # 40 m at 2 m/s is 20 s, flown at 10 m/s: 200 m east of home.
    assert plane.x_m[climb].max() - (X0 + 100) == pytest.approx(200, abs=1e-6)
    assert np.ptp(copter.x_m[copter.seg_kind[copter.seg] == CLIMB]) == 0
    approach = plane.seg_kind[plane.seg] == DESCENT
    assert np.ptp(plane.x_m[approach]) == pytest.approx(400, abs=1e-6)
    assert np.ptp(copter.x_m[copter.seg_kind[copter.seg] == DESCENT]) == 0


def test_vtol_takes_off_and_lands_vertically_but_loiters_as_a_plane():
    items = _items(T, (C.NAV_VTOL_TAKEOFF, None, None, 40),
                   (C.NAV_LOITER_TIME, 900, 1000, 40, 10), (C.NAV_VTOL_LAND, 1500, 1000, 0))
    path = _fly(items, "vtol")
    assert np.ptp(path.x_m[path.seg_kind[path.seg] == CLIMB]) == 0
    assert np.ptp(path.x_m[path.seg_kind[path.seg] == DESCENT]) == 0
    loiter = (path.seg_item[path.seg] == 2) & (path.seg_from[path.seg] == 2)
    r = np.hypot(path.x_m[loiter] - (X0 + 900), path.y_m[loiter] - (Y0 - 1000))
    assert r.max() == pytest.approx(60, abs=1e-6)       # WP_LOITER_RAD default


def test_plane_rtl_loiters_over_home_and_notes_the_landing_sequence():
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40), (C.NAV_WAYPOINT, 900, 1000, 40),
                   (C.DO_LAND_START, 900, 1000, 0), (C.NAV_LAND, 1300, 1000, 0),
                   (C.NAV_RETURN_TO_LAUNCH, None, None, 0))
    items[5], items[4] = items[4].with_seq(5), items[5].with_seq(4)
    path = _fly(items, "plane")
    assert path.ends_airborne
    assert any("DO_LAND_START item 3" in n for n in path.notes)


def test_holds_jumps_and_speed():
    base = [(C.NAV_TAKEOFF, None, None, 40), (C.DO_CHANGE_SPEED, None, None, 0, 1, 5),
            (C.NAV_WAYPOINT, 600, 1000, 40), (C.NAV_DELAY, None, None, 0, 20),
            (C.CONDITION_DELAY, None, None, 0, 5), (C.DO_DIGICAM_CONTROL, None, None, 0),
            (C.NAV_WAYPOINT, 1100, 1000, 40)]
    plain = _fly(_items(T, *base))
    # 500 m at 5 m/s twice, 25 s of holds, the climb and the rest: the speed applies.
    held = np.diff(plain.t_s)[plain.seg_kind[plain.seg[1:]] == HOLD]
    assert sorted(held[held > 0]) == [5.0, 20.0]
    looped = _fly(_items(T, *base, (C.DO_JUMP, None, None, 0, 3, 2)))
    tagged = _fly(_items(T, base[0], (C.JUMP_TAG, None, None, 0, 7), *base[1:],
                         (C.DO_JUMP_TAG, None, None, 0, 7, 2)))
    assert looped.length_m > plain.length_m + 2 * 900
    assert tagged.length_m > plain.length_m + 2 * 900
    forever = _fly(_items(T, *base, (C.DO_JUMP, None, None, 0, 3, -1)))
    assert any("repeats forever" in n for n in forever.notes)
    once = _fly(_items(T, *base, (C.DO_JUMP, None, None, 0, 3, 1)))
    assert forever.length_m == pytest.approx(once.length_m)
    assert once.length_m < looped.length_m


def test_report_names_the_flight_model_and_warns_about_unknown_commands():
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40), (31000, None, None, 0),
                   (C.NAV_WAYPOINT, 600, 1000, 40), (C.NAV_RETURN_TO_LAUNCH, None, None, 0))
    for model in ("copter", "plane"):
        report = run_checks([VehicleMission("v", items, model=model)], T, mission_of())
        text = report.to_text()
        assert f"flown as a {model}" in text
        assert "unknown command 31000" in text and report.passed, text


@pytest.mark.parametrize("angle", [90.0, -90.0, 270.0, -400.0])
def test_arc_waypoint_is_flown_round_its_arc(angle):
    # From 500,1000 to 900,1000 (east): a chord of 400 m turned through `angle` degrees
    # (param1, as ArduPilot's autotest missions and pymavlink's ardupilotmega give it).
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40), (C.NAV_WAYPOINT, 500, 1000, 40),
                   (C.NAV_ARC_WAYPOINT, 900, 1000, 60, angle), (C.NAV_WAYPOINT, 1300, 1000, 60))
    path = _fly(items)
    ends = path.seg_ends()[path.seg_item == 3]           # the vertices the arc is flown by
    x, y = path.x_m[ends] - X0, Y0 - path.y_m[ends]      # east, south
    assert (x[-1], y[-1]) == pytest.approx((900, 1000), abs=1e-6)
    radius = 200.0 / abs(math.sin(math.radians(angle) / 2))
    # Every vertex on the circle through both ends; a clockwise arc (seen from above, north
    # up) going east bulges north, i.e. to smaller "south" values.
    centre_south = 1000 + 200.0 / math.tan(math.radians(angle) / 2)   # right of the chord
    assert np.hypot(x - 700, y - centre_south) == pytest.approx(radius, abs=1e-6)
    assert (y.min() < 1000 - 1) if angle > 0 else (y.max() > 1000 + 1)
    flown = path.seg_item[path.seg] == 3
    assert path.z_m[flown][-1] == pytest.approx(GROUND + 60)
    # Its horizontal length is the arc's (10-degree chords are 0.13 % short of the arc).
    polyline = np.hypot(np.diff(np.r_[500, x]), np.diff(np.r_[1000, y])).sum()
    assert polyline == pytest.approx(radius * math.radians(abs(angle)), rel=2e-3)


def test_arc_waypoint_is_skipped_by_a_plane_and_by_px4():
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40), (C.NAV_WAYPOINT, 500, 1000, 40),
                   (C.NAV_ARC_WAYPOINT, 900, 1000, 40, 90), (C.NAV_WAYPOINT, 1300, 1000, 40))
    for path in (_fly(items, "plane"), _fly(items, firmware="px4")):
        assert 3 not in path.seg_item
        assert any("NAV_ARC_WAYPOINT" in n and "not flown" in n for n in path.notes)


def test_px4_takeoff_flies_to_its_position_and_rtl_climbs_to_60_m():
    items = _items(T, (C.NAV_TAKEOFF, 300, 1000, 30), (C.NAV_WAYPOINT, 900, 1000, 30),
                   (C.NAV_RETURN_TO_LAUNCH, None, None, 0))
    ardu, px4 = _fly(items), _fly(items, firmware="px4")
    # ArduCopter climbs where it stands and ignores the take-off's lat/lon; PX4 flies on to it.
    to_takeoff = px4.seg_item[px4.seg] == 1
    assert px4.x_m[to_takeoff].max() - X0 == pytest.approx(300, abs=1e-6)
    assert ardu.x_m[ardu.seg_item[ardu.seg] == 1].max() - X0 == pytest.approx(100, abs=1e-6)
    # RTL: ArduCopter returns at 30 m (above its 15 m RTL_ALT), PX4 climbs to 60 m first.
    rtl = lambda p: p.z_m[p.seg_item[p.seg] == 3].max() - GROUND  # noqa: E731
    assert rtl(ardu) == pytest.approx(30) and rtl(px4) == pytest.approx(60)
    plane = _fly(items, "plane", firmware="px4")
    assert plane.ends_airborne and plane.z_m[-1] - GROUND == pytest.approx(30)
    circling = (plane.seg_item[plane.seg] == 3) & (plane.seg_from[plane.seg] == 3)
    r = np.hypot(plane.x_m - (X0 + 100), plane.y_m - (Y0 - 1000))[circling]
    assert r.max() == pytest.approx(80, abs=1e-6)        # NAV_LOITER_RAD
    vtol = _fly(items, "vtol", firmware="px4")
    assert not vtol.ends_airborne                          # a PX4 VTOL lands at home


def test_frame_2_takeoff_is_flown_as_amsl_and_guided_holds_for_its_limits():
    lat, lon = latlon(T, 100, 1000)
    home = mi.MissionItem(0, F.GLOBAL, C.NAV_WAYPOINT, lat, lon, GROUND, current=1)
    takeoff = mi.MissionItem(1, F.MISSION, C.NAV_TAKEOFF, lat, lon, GROUND + 50)
    wp_lat, wp_lon = latlon(T, 600, 1000)
    rest = [mi.MissionItem(2, F.MISSION, C.DO_GUIDED_LIMITS, 0, 0, 0, 45),
            mi.MissionItem(3, F.MISSION, C.NAV_GUIDED_ENABLE, 0, 0, 0, 1),
            mi.MissionItem(4, F.GLOBAL_RELATIVE_ALT, C.NAV_WAYPOINT, wp_lat, wp_lon, 50)]
    path = _fly([home, takeoff, *rest])
    assert path.z_m[path.seg_item[path.seg] == 1].max() == pytest.approx(GROUND + 50)
    held = np.diff(path.t_s)[path.seg_kind[path.seg[1:]] == HOLD]
    assert 45.0 in held
    assert any("NAV_GUIDED_ENABLE" in n for n in path.notes)
    report = run_checks([VehicleMission("v", [home, takeoff, *rest])], T, mission_of())
    assert "frame 2 (MISSION): ArduPilot flies its altitude as AMSL" in report.to_text()


def test_report_names_px4_when_the_file_says_px4():
    items = _items(T, (C.NAV_TAKEOFF, None, None, 40), (C.NAV_WAYPOINT, 600, 1000, 40))
    for model, words in (("copter", "PX4 multicopter"), ("plane", "PX4 fixed-wing"),
                         ("vtol", "PX4 VTOL")):
        report = run_checks([VehicleMission("v", items, model=model, firmware="px4")], T,
                            mission_of())
        assert f"flown as a {model} ({words} semantics)" in report.to_text()

"""Strict mission-file readers: every bad input gives one clear MissionFileError line.

Each message must name the file and the line (``.waypoints``) or JSON key (``.plan``) at
fault; the CLI turns it into exit code 2 without a traceback.  Files written by other
tools (Mission Planner's CRLF lines and command-0 home, QGroundControl's null params) load.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_planner.errors import MissionFileError
from gcs_planner.missionfiles import (
    FenceCircle,
    FencePolygon,
    GeoFence,
    read_mission_fence,
    read_mission_file,
    read_plan,
    read_plan_geofence,
    read_waypoints,
)
from gcs_planner.items import Command, MissionItem

HOME = ("0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t33.21834720\t-98.15678910\t"
        "312.250000\t1")
TAKEOFF = ("1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t33.21834720\t-98.15678910\t"
           "40.000000\t1")
WP = "2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t33.22012340\t-98.15123450\t42.500000\t1"
RTL = "3\t0\t2\t20\t0.000000\t0.000000\t0.000000\t0.000000\t0.00000000\t0.00000000\t0.000000\t1"
GOOD = ["QGC WPL 110", HOME, TAKEOFF, WP, RTL]


def _write(tmp_path: Path, lines: list[str], name: str = "m.waypoints") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _fails(path: Path, *fragments: str, reader=read_waypoints) -> str:
    with pytest.raises(MissionFileError) as info:
        reader(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg
    for fragment in fragments:
        assert fragment in msg, msg
    return msg


def _with(line: str, column: int, value: str) -> str:
    cols = line.split("\t")
    cols[column] = value
    return "\t".join(cols)


def test_good_file_reads(tmp_path):
    items = read_waypoints(_write(tmp_path, GOOD))
    assert [it.command for it in items] == [16, 22, 16, 20]
    assert items[0] == MissionItem(seq=0, frame=0, command=16, lat_deg=33.2183472,
                                   lon_deg=-98.1567891, alt_m=312.25, current=1)


# ------------------------------------------------------------ .waypoints bad inputs


def test_missing_file(tmp_path):
    _fails(tmp_path / "nope.waypoints", "no such file")


def test_empty_file(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_bytes(b"")
    _fails(path, "empty")


def test_whitespace_only_file_is_empty(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_bytes(b"\n \n")
    _fails(path, "empty")


def test_wrong_header(tmp_path):
    _fails(_write(tmp_path, ["QGC WPL 120"] + GOOD[1:]), ":1:", "wrong header", "QGC WPL 110")


def test_header_only_has_no_home(tmp_path):
    _fails(_write(tmp_path, ["QGC WPL 110"]), "no mission items", "home")


def test_truncated_line(tmp_path):
    truncated = "\t".join(WP.split("\t")[:9])
    msg = _fails(_write(tmp_path, GOOD[:3] + [truncated] + GOOD[4:]), ":4:", "9 tab-separated",
                 "expected 12")
    assert "truncated" in msg


def test_truncated_file_mid_line(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_text("\n".join(GOOD)[:-25])  # the download broke off in the last line
    _fails(path, ":5:", "tab-separated fields")


def test_space_separated_line(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [WP.replace("\t", " ")] + GOOD[4:]), ":4:", "tabs")


def test_non_numeric_field(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 9, "-98.15x")] + GOOD[4:]), ":4:",
           "column 10 (longitude)", "'-98.15x'", "a number")


@pytest.mark.parametrize("raw", ["1_000.5", "\u0663\u0663.2", "0x21", "33.2.1", ""])
def test_numbers_qgc_cannot_read_are_refused(tmp_path, raw):
    # Python's float() takes the first two; QGroundControl would read them as 0.
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 8, raw)] + GOOD[4:]), ":4:",
           "column 9 (latitude)", "a number")


def test_trailing_tab_is_a_13th_field(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [WP + "\t"] + GOOD[4:]), ":4:", "13 tab-separated")


def test_header_with_trailing_space(tmp_path):
    _fails(_write(tmp_path, ["QGC WPL 110 "] + GOOD[1:]), ":1:", "wrong header")


def test_form_feed_is_not_a_line_break(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 8, "33.2\x0c2")] + GOOD[4:]), ":4:",
           "column 9 (latitude)")


def test_oversized_file_is_refused_unread(tmp_path):
    path = tmp_path / "huge.waypoints"
    with path.open("wb") as fh:
        fh.truncate(65 * 2**20)  # sparse: costs no disk
    _fails(path, "too large")


def test_non_integer_command(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 3, "16.5")] + GOOD[4:]), ":4:",
           "column 4 (command)", "an integer")


@pytest.mark.parametrize("column, value, name", [
    (8, "nan", "column 9 (latitude)"), (10, "inf", "column 11 (altitude)"),
    (9, "-inf", "column 10 (longitude)"), (4, "inf", "column 5 (param1)"),
])
def test_nan_and_inf(tmp_path, column, value, name):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, column, value)] + GOOD[4:]), ":4:", name)


def test_nan_param_is_mavlink_default(tmp_path):
    items = read_waypoints(_write(tmp_path, GOOD[:3] + [_with(WP, 7, "nan")] + GOOD[4:]))
    assert math.isnan(items[2].param4)


@pytest.mark.parametrize("column, value, what", [
    (8, "91.0", "latitude 91.0 is outside [-90, 90]"),
    (8, "-90.5", "latitude -90.5 is outside"),
    (9, "180.0001", "longitude 180.0001 is outside [-180, 180]"),
])
def test_lat_lon_out_of_range(tmp_path, column, value, what):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, column, value)] + GOOD[4:]), ":4:", what)


def test_lat_out_of_range_on_home(tmp_path):
    _fails(_write(tmp_path, [GOOD[0], _with(HOME, 8, "91")] + GOOD[2:]), ":2:", "latitude 91")


def test_lat_ignored_on_non_positional_item(tmp_path):
    # DO_/RTL items carry no position: whatever their lat column holds is not flown.
    items = read_waypoints(_write(tmp_path, GOOD[:4] + [_with(RTL, 8, "123.0")]))
    assert items[3].lat_deg == 123.0


def test_any_frame_and_command_is_read_as_it_is(tmp_path):
    # A file is a transport: frames and commands outside the planner's own are items too.
    items = read_waypoints(_write(tmp_path, GOOD[:3] + [_with(_with(WP, 2, "1"), 3, "206")]
                                  + GOOD[4:]))
    assert (items[2].frame, items[2].command) == (1, 206)


def test_frame_and_command_must_fit_mavlink(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 2, "256")] + GOOD[4:]), ":4:",
           "column 3 (frame)", "not a MAV_FRAME")
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 3, "65536")] + GOOD[4:]), ":4:",
           "column 4 (command)", "not a MAV_CMD")


@pytest.mark.parametrize("seqs", [(0, 1, 3, 4), (0, 2, 1, 3), (1, 2, 3, 4), (0, 1, 1, 2)])
def test_sequence_numbers_must_be_0_to_n(tmp_path, seqs):
    lines = [_with(line, 0, str(s)) for line, s in zip(GOOD[1:], seqs)]
    bad = next(i for i, s in enumerate(seqs) if s != i)
    _fails(_write(tmp_path, GOOD[:1] + lines), f":{bad + 2}:", f"sequence number {seqs[bad]}",
           f"expected {bad}")


@pytest.mark.parametrize("current", ["2", "-1"])
def test_current_must_be_0_or_1(tmp_path, current):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 1, current)] + GOOD[4:]), ":4:",
           "column 2 (current)", "0 or 1")


def test_binary_garbage_nul(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_bytes(b"QGC WPL 110\n\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    _fails(path, ":4:", "binary data", "NUL")


def test_binary_garbage_not_utf8(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_bytes(("\n".join(GOOD[:3]) + "\n").encode() + b"2\t0\t3\t\xff\xfe\x9c\n")
    _fails(path, ":4:", "not UTF-8", "0xff")


def test_no_home_item(tmp_path):
    lines = [GOOD[0]] + [_with(line, 0, str(i)) for i, line in enumerate(GOOD[2:])]
    _fails(_write(tmp_path, lines), ":2:", "no home item", "command 22")


def test_home_must_be_amsl(tmp_path):
    _fails(_write(tmp_path, [GOOD[0], _with(HOME, 2, "3")] + GOOD[2:]), ":2:", "home",
           "frame 3", "AMSL")


def test_comment_line(tmp_path):
    _fails(_write(tmp_path, GOOD[:2] + ["# leg to ridge"] + GOOD[2:]), ":3:", "comment")


def test_directory_is_not_a_file(tmp_path):
    _fails(tmp_path, "directory")


# ----------------------------------------------------- files written by other tools


def test_mission_planner_file_crlf_and_command0_home(tmp_path):
    lines = [GOOD[0], _with(HOME, 3, "0")] + GOOD[2:]
    path = tmp_path / "mp.waypoints"
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode())
    items = read_waypoints(path)
    assert items[0].command == Command.NAV_WAYPOINT
    assert items == read_waypoints(_write(tmp_path, GOOD))


def test_trailing_blank_lines_and_bom(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_bytes(b"\xef\xbb\xbf" + ("\n".join(GOOD) + "\n\n\n").encode())
    assert read_waypoints(path) == read_waypoints(_write(tmp_path, GOOD, "ref.waypoints"))


# --------------------------------------------------------------------- .plan inputs


def _plan() -> dict:
    """A QGroundControl-style plan with the same mission as GOOD."""
    return {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": 15,
            "hoverSpeed": 5, "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [33.2183472, -98.1567891, 312.25],
            "items": [
                {"AMSLAltAboveTerrain": None, "Altitude": 40, "AltitudeMode": 1,
                 "autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
                 "params": [0, 0, 0, 0, 33.2183472, -98.1567891, 40], "type": "SimpleItem"},
                {"AMSLAltAboveTerrain": None, "Altitude": 42.5, "AltitudeMode": 1,
                 "autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
                 "params": [0, 0, 0, 0, 33.2201234, -98.1512345, 42.5], "type": "SimpleItem"},
                {"autoContinue": True, "command": 20, "doJumpId": 3, "frame": 2,
                 "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem"},
            ],
        },
    }


def _write_plan(tmp_path: Path, doc) -> Path:
    path = tmp_path / "m.plan"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc, indent=4))
    return path


def _plan_fails(tmp_path: Path, doc, *fragments: str) -> str:
    return _fails(_write_plan(tmp_path, doc), *fragments, reader=read_plan)


def test_qgc_plan_reads_like_the_waypoints_file(tmp_path):
    assert read_plan(_write_plan(tmp_path, _plan())) == read_waypoints(_write(tmp_path, GOOD))


def test_qgc_null_params_are_nan(tmp_path):
    doc = _plan()
    doc["mission"]["items"][1]["params"][3] = None  # QGC writes yaw NaN as null
    assert math.isnan(read_plan(_write_plan(tmp_path, doc))[2].param4)


def test_plan_invalid_json(tmp_path):
    text = json.dumps(_plan(), indent=4)
    _plan_fails(tmp_path, text[: len(text) // 2], "invalid JSON", "m.plan:")


def test_plan_nan_literal_is_not_json(tmp_path):
    text = json.dumps(_plan()).replace("42.5]", "NaN]")
    assert "NaN]" in text
    _plan_fails(tmp_path, text, "NaN is not valid JSON")


def test_plan_wrong_file_type(tmp_path):
    doc = _plan()
    doc["fileType"] = "GeoFence"
    _plan_fails(tmp_path, doc, "fileType", "'GeoFence'", "expected 'Plan'")


def test_plan_top_level_not_object(tmp_path):
    _plan_fails(tmp_path, [1, 2, 3], "not a JSON object")


@pytest.mark.parametrize("path_keys, key", [
    ((), "fileType"), ((), "mission"), ((), "groundStation"), ((), "geoFence"),
    ((), "rallyPoints"), (("mission",), "items"), (("mission",), "firmwareType"),
    (("mission",), "plannedHomePosition"), (("mission", "items", 1), "params"),
    (("mission", "items", 1), "command"), (("mission", "items", 1), "autoContinue"),
])
def test_plan_missing_keys(tmp_path, path_keys, key):
    doc = _plan()
    obj = doc
    for k in path_keys:
        obj = obj[k]
    del obj[key]
    _plan_fails(tmp_path, doc, f"missing key {key!r}")


def test_plan_wrong_versions(tmp_path):
    doc = _plan()
    doc["mission"]["version"] = 1
    _plan_fails(tmp_path, doc, "mission.version", "expected 2")


@pytest.mark.parametrize("index, value, fragments", [
    (4, 91.0, ("mission.items[1].params[4] (latitude)", "91.0 is outside")),
    (5, -181.0, ("mission.items[1].params[5] (longitude)", "outside [-180, 180]")),
    (6, "42", ("mission.items[1].params[6] (altitude)", "not a number")),
    (4, None, ("mission.items[1].params[4] (latitude)", "null is not a number")),
    (0, 1e999, ("mission.items[1].params[0]",)),  # json writes Infinity: not JSON
])
def test_plan_bad_param_values(tmp_path, index, value, fragments):
    doc = _plan()
    doc["mission"]["items"][1]["params"][index] = value
    if isinstance(value, float) and math.isinf(value):
        _plan_fails(tmp_path, doc, "Infinity is not valid JSON")
    else:
        _plan_fails(tmp_path, doc, *fragments)


@pytest.mark.parametrize("old, new, fragment", [
    ("42.5]", "1" + "0" * 400 + "]", "params[6] (altitude): inf is not a finite number"),
    ('"frame": 3', '"frame": 3' + "0" * 30, "frame: 29999"),
    ("42.5]", "1e400]", "params[6] (altitude): inf is not a finite number"),
])
def test_plan_huge_numbers(tmp_path, old, new, fragment):
    text = json.dumps(_plan()).replace(old, new, 1)
    assert new in text
    _plan_fails(tmp_path, text, fragment)


def test_plan_params_count(tmp_path):
    doc = _plan()
    doc["mission"]["items"][0]["params"] = [0, 0, 0, 33.2, -98.1, 40]
    _plan_fails(tmp_path, doc, "mission.items[0].params", "6 values, expected 7")


def test_plan_frame_and_command_must_fit_mavlink(tmp_path):
    doc = _plan()
    doc["mission"]["items"][2]["frame"] = 300
    _plan_fails(tmp_path, doc, "mission.items[2].frame", "not a MAV_FRAME")
    doc = _plan()
    doc["mission"]["items"][1]["command"] = 70000
    _plan_fails(tmp_path, doc, "mission.items[1].command", "not a MAV_CMD")


def test_plan_bad_home(tmp_path):
    doc = _plan()
    doc["mission"]["plannedHomePosition"] = [91.0, -98.1, 300]
    _plan_fails(tmp_path, doc, "mission.plannedHomePosition", "latitude 91.0")
    doc["mission"]["plannedHomePosition"] = [33.2, -98.1]
    _plan_fails(tmp_path, doc, "mission.plannedHomePosition", "[latitude, longitude")


def test_plan_complex_item_not_supported(tmp_path):
    doc = _plan()
    doc["mission"]["items"].insert(1, {"type": "ComplexItem", "complexItemType": "survey",
                                       "version": 5})
    _plan_fails(tmp_path, doc, "mission.items[1]", "ComplexItem 'survey' is not supported")


def test_plan_altitude_keys_must_agree_with_params(tmp_path):
    doc = _plan()
    doc["mission"]["items"][1]["Altitude"] = 80
    _plan_fails(tmp_path, doc, "mission.items[1].Altitude", "80", "would fly")
    doc = _plan()
    doc["mission"]["items"][1]["AltitudeMode"] = 2  # absolute, but frame 3 is relative
    _plan_fails(tmp_path, doc, "mission.items[1].AltitudeMode", "contradicts frame 3")


def test_plan_do_jump_translated_from_jump_id(tmp_path):
    doc = _plan()
    for obj in doc["mission"]["items"]:
        obj["doJumpId"] += 10
    doc["mission"]["items"].insert(2, {"autoContinue": True, "command": 177, "doJumpId": 99,
                                       "frame": 2, "params": [12, 2, 0, 0, 0, 0, 0],
                                       "type": "SimpleItem"})
    items = read_plan(_write_plan(tmp_path, doc))
    assert items[3].command == 177 and items[3].param1 == 2.0  # doJumpId 12 is seq 2
    doc["mission"]["items"][2]["params"][0] = 50
    _plan_fails(tmp_path, doc, "DO_JUMP to doJumpId 50")


# -- the .plan's geofence -----------------------------------------------------------------

SQUARE = [[33.219, -98.157], [33.219, -98.152], [33.221, -98.152], [33.221, -98.157]]


def _fenced(**fence) -> dict:
    """_plan() with a geofence as QGroundControl saves it (GeoFenceController::save)."""
    doc = _plan()
    doc["geoFence"] = {"version": 2, "polygons": [], "circles": [], **fence}
    return doc


def test_qgc_geofence_polygons_and_circles_are_read(tmp_path):
    doc = _fenced(
        polygons=[{"inclusion": False, "polygon": SQUARE, "version": 1},
                  {"inclusion": True, "polygon": [v + [0.0] for v in SQUARE] + [SQUARE[0]],
                   "version": 1}],
        circles=[{"circle": {"center": [33.22, -98.155], "radius": 150.5}, "inclusion": True,
                  "version": 1}],
        breachReturn=[33.2185, -98.1565, 60.0])
    fence = read_plan_geofence(_write_plan(tmp_path, doc))
    square = tuple(tuple(v) for v in SQUARE)
    # Vertices may carry an altitude and close the ring explicitly; both are dropped.
    assert fence == GeoFence((FencePolygon(False, square), FencePolygon(True, square)),
                             (FenceCircle(True, (33.22, -98.155), 150.5),), False)
    assert read_mission_fence(tmp_path / "m.plan") == fence
    # The mission items are untouched by the fence.
    assert read_plan(tmp_path / "m.plan") == read_waypoints(_write(tmp_path, GOOD))


def test_px4_inclusion_zones_form_a_union(tmp_path):
    doc = _fenced(polygons=[{"inclusion": True, "polygon": SQUARE, "version": 1}])
    doc["mission"]["firmwareType"] = 12
    assert read_plan_geofence(_write_plan(tmp_path, doc)).inclusion_union


def test_old_or_missing_fence_is_empty_as_in_qgc_and_waypoints_have_none(tmp_path):
    for fence in ({}, {"version": 1, "polygon": [[1, 2]]}):
        doc = _plan()
        doc["geoFence"] = fence
        assert read_plan_geofence(_write_plan(tmp_path, doc)).empty
    assert read_mission_fence(_write(tmp_path, GOOD)) == GeoFence()


@pytest.mark.parametrize("fence, fragments", [
    ({"version": 3}, ("geoFence.version", "expected 2")),
    ({"polygons": None}, ("geoFence.polygons", "not an array")),
    ({"polygons": [{"inclusion": False, "polygon": SQUARE}]},
     ("geoFence.polygons[0]", "missing key 'version'")),
    ({"polygons": [{"polygon": SQUARE, "version": 1}]},
     ("geoFence.polygons[0]", "missing key 'inclusion'")),
    ({"polygons": [{"inclusion": "no", "polygon": SQUARE, "version": 1}]},
     ("geoFence.polygons[0].inclusion", "not true/false")),
    ({"polygons": [{"inclusion": False, "polygon": SQUARE[:2], "version": 1}]},
     ("geoFence.polygons[0].polygon", "2 vertices", "at least 3")),
    ({"polygons": [{"inclusion": False, "polygon": [[91, 0]] + SQUARE, "version": 1}]},
     ("geoFence.polygons[0].polygon[0]", "latitude 91.0 is outside")),
    ({"polygons": [{"inclusion": False, "polygon": [[1, "x"]] + SQUARE, "version": 1}]},
     ("geoFence.polygons[0].polygon[0]", "is not [latitude, longitude]")),
    ({"circles": [{"circle": {"center": [33.2, -98.1], "radius": 0}, "inclusion": True,
                   "version": 1}]}, ("geoFence.circles[0].circle.radius", "positive")),
    ({"circles": [{"circle": {"radius": 50}, "inclusion": True, "version": 1}]},
     ("geoFence.circles[0].circle", "missing key 'center'")),
    ({"circles": [{"inclusion": True, "version": 1}]},
     ("geoFence.circles[0]", "missing key 'circle'")),
    ({"breachReturn": [33.2, 200.0, 50]}, ("geoFence.breachReturn", "longitude 200.0")),
])
def test_bad_geofence_is_a_clear_error(tmp_path, fence, fragments):
    doc = _fenced()
    doc["geoFence"].update(fence)
    _fails(_write_plan(tmp_path, doc), *fragments, reader=read_plan_geofence)


def test_plan_binary_garbage(tmp_path):
    path = tmp_path / "m.plan"
    path.write_bytes(b"\x1f\x8b\x08\x00\x00\x00\x00\x00\x00\x03")
    _fails(path, "binary data", reader=read_plan)


def test_plan_empty(tmp_path):
    _plan_fails(tmp_path, "", "empty")


# ------------------------------------------------------------------ read_mission_file


def test_dispatch_by_content_without_suffix(tmp_path):
    w = _write(tmp_path, GOOD, "mission.txt")
    p = _write_plan(tmp_path, _plan()).rename(tmp_path / "mission.json")
    assert read_mission_file(w) == read_mission_file(p) == read_waypoints(w)


def test_dispatch_unknown_content(tmp_path):
    path = tmp_path / "mission.csv"
    path.write_text("lat,lon,alt\n")
    _fails(path, "neither", reader=read_mission_file)
    _fails(tmp_path / "missing.txt", "no such file", reader=read_mission_file)


def test_dispatch_by_suffix_gives_that_format_errors(tmp_path):
    path = tmp_path / "broken.plan"
    path.write_text("QGC WPL 110\n")
    _fails(path, "invalid JSON", reader=read_mission_file)


# ------------------------------------------------------------------- fuzzing: no traceback

_TOKENS = st.sampled_from(["\t", "\n", "\r\n", " ", "0", "1", "16", "-", ".", "e", "nan",
                           "inf", "91", "QGC WPL 110", "\x00", "\xff", "{", "}", "[", "]",
                           '"', ":", ",", "null", "true", '"type"', '"SimpleItem"'])


def _read_any(path: Path) -> None:
    try:
        read_mission_file(path)
    except MissionFileError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)


@settings(max_examples=150, deadline=None)
@given(st.lists(_TOKENS, max_size=60), st.sampled_from(["f.waypoints", "f.plan", "f.txt"]))
def test_fuzzed_text_raises_only_mission_file_errors(tmp_path_factory, tokens, name):
    path = tmp_path_factory.mktemp("fuzz") / name
    path.write_bytes("".join(tokens).encode("utf-8", "surrogateescape"))
    _read_any(path)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, len("\n".join(GOOD)) - 1), st.text(max_size=3))
def test_mutated_good_file_raises_only_mission_file_errors(tmp_path_factory, at, insert):
    text = "\n".join(GOOD)
    path = tmp_path_factory.mktemp("mut") / "m.waypoints"
    path.write_text(text[:at] + insert + text[at + 1:], encoding="utf-8",
                    errors="surrogatepass")
    _read_any(path)


@settings(max_examples=150, deadline=None)
@given(st.recursive(st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers()
                    | st.text(max_size=5),
                    lambda kids: st.lists(kids, max_size=4)
                    | st.dictionaries(st.sampled_from(["type", "command", "frame", "params",
                                                       "autoContinue", "doJumpId",
                                                       "Altitude", "AltitudeMode"]), kids,
                                      max_size=4),
                    max_leaves=12))
def test_fuzzed_plan_items_raise_only_mission_file_errors(tmp_path_factory, value):
    doc = _plan()
    doc["mission"]["items"].append(value)
    path = tmp_path_factory.mktemp("pl") / "m.plan"
    path.write_text(json.dumps(doc))
    _read_any(path)

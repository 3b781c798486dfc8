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
    fence_items,
    read_mission_file,
    read_plan,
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
    items = read_waypoints(_write(tmp_path, GOOD)).items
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
    _fails(_write(tmp_path, ["QGC WPL 130"] + GOOD[1:]), ":1:", "wrong header", "QGC WPL 110")


def _warned(read, *fragments: str) -> None:
    text = " | ".join(read.warnings)
    for fragment in fragments:
        assert fragment in text, text


def test_header_only_is_an_empty_mission(tmp_path):
    read = read_waypoints(_write(tmp_path, ["QGC WPL 110"]))
    assert len(read.items) == 1 and not read.home_in_file
    _warned(read, "empty mission")


def test_truncated_line(tmp_path):
    truncated = "\t".join(WP.split("\t")[:9])
    msg = _fails(_write(tmp_path, GOOD[:3] + [truncated] + GOOD[4:]), ":4:", "9 tab-separated",
                 "expected 12")
    assert "truncated" in msg


def test_truncated_file_mid_line(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_text("\n".join(GOOD)[:-25])  # the download broke off in the last line
    _fails(path, ":5:", "tab-separated fields")


def test_space_separated_line_reads_as_mavproxy_reads_it(tmp_path):
    read = read_waypoints(_write(tmp_path, GOOD[:3] + [WP.replace("\t", "  ")] + GOOD[4:]))
    assert read.items == read_waypoints(_write(tmp_path, GOOD, "ref.waypoints")).items
    _warned(read, "1 line(s)", "whitespace", "QGroundControl refuses")


def test_non_numeric_field(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 9, "-98.15x")] + GOOD[4:]), ":4:",
           "column 10 (longitude)", "'-98.15x'", "a number")


@pytest.mark.parametrize("raw", ["1_000.5", "\u0663\u0663.2", "0x21", "33.2.1", ""])
def test_numbers_qgc_cannot_read_are_refused(tmp_path, raw):
    # Python's float() takes the first two; QGroundControl would read them as 0.
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 8, raw)] + GOOD[4:]), ":4:",
           "column 9 (latitude)", "a number")


def test_trailing_tab_is_whitespace(tmp_path):
    _warned(read_waypoints(_write(tmp_path, GOOD[:3] + [WP + "\t"] + GOOD[4:])), "whitespace")
    _fails(_write(tmp_path, GOOD[:3] + [WP + "\t1"] + GOOD[4:]), ":4:", "13 tab-separated")


def test_header_with_trailing_space(tmp_path):
    _warned(read_waypoints(_write(tmp_path, ["QGC WPL 110 "] + GOOD[1:])), ":1:", "header")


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
    items = read_waypoints(_write(tmp_path, GOOD[:3] + [_with(WP, 7, "nan")] + GOOD[4:])).items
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
    items = read_waypoints(_write(tmp_path, GOOD[:4] + [_with(RTL, 8, "123.0")])).items
    assert items[3].lat_deg == 123.0


def test_any_frame_and_command_is_read_as_it_is(tmp_path):
    # A file is a transport: frames and commands outside the planner's own are items too.
    items = read_waypoints(_write(tmp_path, GOOD[:3] + [_with(_with(WP, 2, "1"), 3, "206")]
                                  + GOOD[4:])).items
    assert (items[2].frame, items[2].command) == (1, 206)


def test_frame_and_command_must_fit_mavlink(tmp_path):
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 2, "256")] + GOOD[4:]), ":4:",
           "column 3 (frame)", "not a MAV_FRAME")
    _fails(_write(tmp_path, GOOD[:3] + [_with(WP, 3, "65536")] + GOOD[4:]), ":4:",
           "column 4 (command)", "not a MAV_CMD")


@pytest.mark.parametrize("seqs", [(0, 1, 3, 4), (0, 2, 1, 3), (0, 1, 1, 2)])
def test_sequence_numbers_are_renumbered_in_file_order(tmp_path, seqs):
    lines = [_with(line, 0, str(s)) for line, s in zip(GOOD[1:], seqs)]
    bad = next(i for i, s in enumerate(seqs) if s != i)
    read = read_waypoints(_write(tmp_path, GOOD[:1] + lines))
    assert read.items == read_waypoints(_write(tmp_path, GOOD, "ref.waypoints")).items
    _warned(read, f":{bad + 2}:", f"sequence number {seqs[bad]}", "renumbered")


def test_jump_to_a_repeated_sequence_number_is_ambiguous(tmp_path):
    jump = "3\t0\t2\t177\t1\t2\t0\t0\t0\t0\t0\t1"
    lines = [GOOD[0], HOME, TAKEOFF, _with(WP, 0, "1"), jump]
    _fails(_write(tmp_path, lines), ":5:", "DO_JUMP to seq 1", "several items")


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


def test_no_home_row_px4_mavsdk_convention(tmp_path):
    """seq 0 is the take-off: home is made at its position, on the ground."""
    lines = [GOOD[0]] + [_with(line, 0, str(i)) for i, line in enumerate(GOOD[2:])]
    read = read_waypoints(_write(tmp_path, lines))
    assert not read.home_in_file
    home = read.items[0]
    assert (home.command, home.frame, home.alt_m) == (16, 3, 0.0)
    assert (home.lat_deg, home.lon_deg) == (33.2183472, -98.1567891)
    assert [it.command for it in read.items] == [16, 22, 16, 20]
    _warned(read, ":2:", "no home row", "22 NAV_TAKEOFF")


def test_qgc_wpl_120_has_no_home_row_and_its_jumps_shift(tmp_path):
    jump = "3\t0\t2\t177\t1\t2\t0\t0\t0\t0\t0\t1"
    lines = ["QGC WPL 120"] + [_with(line, 0, str(i)) for i, line in enumerate(GOOD[2:])]
    read = read_waypoints(_write(tmp_path, lines[:3] + [jump] + lines[3:]))
    assert read.items[3].command == 177 and read.items[3].param1 == 2.0  # was seq 1
    _warned(read, "QGC WPL 120")


def test_home_row_in_another_frame_is_read_as_amsl(tmp_path):
    read = read_waypoints(_write(tmp_path, [GOOD[0], _with(HOME, 2, "3")] + GOOD[2:]))
    assert read.items == read_waypoints(_write(tmp_path, GOOD, "ref.waypoints")).items
    _warned(read, ":2:", "frame 3", "AMSL")


def test_comments_blank_lines_no_final_newline(tmp_path):
    path = tmp_path / "autotest.txt"
    path.write_text("\n".join(GOOD[:2] + ["# leg to ridge", "", "  # indented"] + GOOD[2:]))
    read = read_waypoints(path)
    assert read.items == read_waypoints(_write(tmp_path, GOOD, "ref.waypoints")).items
    _warned(read, "2 comment line(s)")


def test_any_command_mavproxy_fence_and_rally_items(tmp_path):
    cam = "4\t0\t0\t203\t0\t0\t0\t0\t1\t0\t0\t1"
    fence = [f"{5 + k}\t0\t0\t5001\t4\t0\t0\t0\t{lat}\t{lon}\t0\t1"
             for k, (lat, lon) in enumerate([(33.21, -98.16), (33.21, -98.15),
                                             (33.23, -98.15), (33.23, -98.16)])]
    rally = "9\t0\t3\t5100\t0\t0\t0\t0\t33.219\t-98.157\t30\t1"
    circle = "10\t0\t0\t5004\t25\t0\t0\t0\t33.22\t-98.152\t0\t1"
    read = read_waypoints(_write(tmp_path, GOOD + [cam] + fence + [rally, circle]))
    assert [it.command for it in read.items] == [16, 22, 16, 20, 203]
    assert read.items[4].lat_deg == 1.0  # DO_DIGICAM_CONTROL's shutter command in x
    assert read.fence == GeoFence((FencePolygon(True, ((33.21, -98.16), (33.21, -98.15),
                                                      (33.23, -98.15), (33.23, -98.16))),),
                                  (FenceCircle(False, (33.22, -98.152), 25.0),))
    assert [(p.lat_deg, p.alt_m) for p in read.rally] == [(33.219, 30.0)]
    _warned(read, "5 fence and 1 rally item(s)")


def test_directory_is_not_a_file(tmp_path):
    _fails(tmp_path, "directory")


# ----------------------------------------------------- files written by other tools


def test_mission_planner_file_crlf_and_command0_home(tmp_path):
    lines = [GOOD[0], _with(HOME, 3, "0")] + GOOD[2:]
    path = tmp_path / "mp.waypoints"
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode())
    items = read_waypoints(path).items
    assert items[0].command == Command.NAV_WAYPOINT
    assert items == read_waypoints(_write(tmp_path, GOOD)).items


def test_trailing_blank_lines_and_bom(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_bytes(b"\xef\xbb\xbf" + ("\n".join(GOOD) + "\n\n\n").encode())
    assert read_waypoints(path).items == read_waypoints(_write(tmp_path, GOOD, "ref.waypoints")).items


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
    assert read_plan(_write_plan(tmp_path, _plan())).items == read_waypoints(_write(tmp_path, GOOD)).items


def test_qgc_null_params_are_nan(tmp_path):
    doc = _plan()
    doc["mission"]["items"][1]["params"][3] = None  # QGC writes yaw NaN as null
    assert math.isnan(read_plan(_write_plan(tmp_path, doc)).items[2].param4)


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
    ((), "fileType"), ((), "mission"), (("mission",), "items"),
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
    (4, True, ("mission.items[1].params[4] (latitude)", "true is not a number")),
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


@pytest.mark.parametrize("kind", ["survey", "StructureScan", "fwLandingPattern"])
def test_plan_complex_item_without_its_items_is_an_error_naming_it(tmp_path, kind):
    doc = _plan()
    doc["mission"]["items"].insert(1, {"type": "ComplexItem", "complexItemType": kind,
                                       "version": 5})
    _plan_fails(tmp_path, doc, "mission.items[1]", f"ComplexItem {kind!r} has no expanded items")


@pytest.mark.parametrize("version", [1, 9])
def test_plan_survey_of_a_version_qgc_does_not_read_is_an_error(tmp_path, version):
    # MAVSDK's qgroundcontrol_sample_with_survey_wrong_version.plan has version 9.
    doc = _plan()
    doc["mission"]["items"].insert(1, {"type": "ComplexItem", "complexItemType": "survey",
                                       "version": version,
                                       "TransectStyleComplexItem": {"Items": []}})
    _plan_fails(tmp_path, doc, "mission.items[1].version", f"survey version {version}",
                "2 to 5")


@pytest.mark.parametrize("kind", ["survey", "CorridorScan"])
def test_plan_complex_item_is_read_as_its_expanded_items(tmp_path, kind):
    doc = _plan()
    leg = [{"autoContinue": True, "command": 16, "doJumpId": 3 + k, "frame": 3,
            "params": [0, 0, 0, None, 33.221 + k * 1e-3, -98.152, 50], "type": "SimpleItem"}
           for k in range(3)]
    cam = {"autoContinue": True, "command": 206, "doJumpId": 6, "frame": 2,
           "params": [25, 0, 1, 0, 0, 0, 0], "type": "SimpleItem"}
    doc["mission"]["items"].insert(2, {
        "type": "ComplexItem", "complexItemType": kind, "version": 5,
        "TransectStyleComplexItem": {"Items": leg[:1] + [cam] + leg[1:], "CameraCalc": {}},
        "polygonGrid": [[33.22, -98.15]]})
    doc["mission"]["items"][-1]["doJumpId"] = 7
    read = read_plan(_write_plan(tmp_path, doc))
    assert [it.command for it in read.items] == [16, 22, 16, 16, 206, 16, 16, 20]
    assert [it.seq for it in read.items] == list(range(8))
    _warned(read, f"ComplexItem {kind!r} read as its 4 expanded items")


def test_plan_variants_qgc_loads(tmp_path):
    """Null home altitude, older item layouts, AltitudeMode 0, no fence/rally, extra keys."""
    doc = _plan()
    del doc["geoFence"], doc["rallyPoints"], doc["groundStation"]
    doc["mission"]["plannedHomePosition"][2] = None
    doc["extra"] = {"by": "another tool"}
    take, wp = doc["mission"]["items"][0], doc["mission"]["items"][1]
    take["coordinate"] = take["params"][4:]     # QGC 3.1: 4 params + coordinate
    take["params"] = take["params"][:4]
    wp.update({f"param{k + 1}": v for k, v in enumerate(wp.pop("params")[:4])},
              coordinate=[33.2201234, -98.1512345, 42.5], type="missionItem")
    wp["AltitudeMode"] = 0
    wp["params"] = None
    del wp["params"]
    doc["mission"]["items"][2]["params"] = [None] * 7  # RTL with null params
    read = read_plan(_write_plan(tmp_path, doc))
    assert not read.home_in_file and read.items[0].frame == 3 and read.items[0].alt_m == 0
    assert [it.command for it in read.items] == [16, 22, 16, 20]
    assert read.items[2].lat_deg == 33.2201234 and read.items[2].alt_m == 42.5
    assert math.isnan(read.items[3].param1) and read.fence.empty and not read.rally
    _warned(read, "plannedHomePosition has no altitude", "AltitudeMode 0")


def test_plan_wrong_version_is_an_error(tmp_path):
    doc = _plan()
    doc["version"] = 2
    _plan_fails(tmp_path, doc, "version", "2, expected 1")


def test_plan_rally_points_and_vehicle_type(tmp_path):
    doc = _plan()
    doc["rallyPoints"]["points"] = [[33.219, -98.157, 30], [33.22, -98.156, 45.5]]
    doc["mission"]["vehicleType"] = 1
    read = read_plan(_write_plan(tmp_path, doc))
    assert [(p.lat_deg, p.lon_deg, p.alt_m) for p in read.rally] == [
        (33.219, -98.157, 30.0), (33.22, -98.156, 45.5)]
    assert read.vehicle_type == 1 and read.firmware == "ardupilot"
    doc["rallyPoints"]["points"] = [[33.2, -98.1]]
    _plan_fails(tmp_path, doc, "rallyPoints.points[0]", "is not [latitude, longitude, altitude]")


def _legacy(version: int) -> dict:
    """QGroundControl's legacy .mission JSON (before .plan) with the same mission as GOOD."""
    plan = _plan()["mission"]
    items = plan["items"]
    if version == 2:
        return {"fileType": "Mission", "version": 2, "groundStation": "QGroundControl",
                **{k: plan[k] for k in ("firmwareType", "plannedHomePosition", "items")}}
    home = {"autoContinue": True, "command": 16, "coordinate": plan["plannedHomePosition"],
            "frame": 0, "id": 0, "param1": 0, "param2": 0, "param3": 0, "param4": 0,
            "type": "missionItem"}
    old = [{"autoContinue": it["autoContinue"], "command": it["command"],
            "coordinate": it["params"][4:], "frame": it["frame"], "id": k + 1,
            **{f"param{p + 1}": it["params"][p] for p in range(4)}, "type": "missionItem"}
           for k, it in enumerate(items)]
    return {"fileType": "Mission", "version": 1, "groundStation": "QGroundControl",
            "MAV_AUTOPILOT": 3, "complexItems": [], "plannedHomePosition": home, "items": old}


@pytest.mark.parametrize("version", [1, 2])
def test_legacy_qgc_mission_json(tmp_path, version):
    path = tmp_path / "old.mission"
    path.write_text(json.dumps(_legacy(version)))
    read = read_mission_file(path)
    assert read.format == "mission" and read.firmware == "ardupilot"
    assert read.items == read_waypoints(_write(tmp_path, GOOD)).items
    doc = _legacy(version)
    doc["version"] = 3
    path.write_text(json.dumps(doc))
    _fails(path, "version", "expected 1 or 2", reader=read_mission_file)


def test_legacy_mission_without_file_type_or_with_a_string_version(tmp_path):
    # QGroundControl's own oldest files: no fileType (its loader adds it), or version "1.0".
    path = tmp_path / "oldest.mission"
    doc = _legacy(2)
    del doc["fileType"]
    path.write_text(json.dumps(doc))
    read = read_mission_file(path)
    assert read.format == "mission" and read.firmware == "ardupilot"
    assert read.items == read_waypoints(_write(tmp_path, GOOD)).items
    assert any("no 'fileType' key" in w for w in read.warnings)
    doc = _legacy(1)
    doc["version"] = "1.0"
    path.write_text(json.dumps(doc))
    assert read_mission_file(path).items == read.items
    # A plan still needs its fileType (QGroundControl refuses a .plan without it).
    plan = _plan()
    del plan["fileType"]
    _plan_fails(tmp_path, plan, "top level", "missing key 'fileType'")


def test_plan_altitude_keys_that_disagree_with_params_are_warnings(tmp_path):
    # QGroundControl loads and uploads frame and params[6]; its editor shows AltitudeMode /
    # Altitude (PX4's own test plans carry a DO_LAND_START in frame 2 with AltitudeMode 1).
    good = read_plan(_write_plan(tmp_path, _plan())).items
    doc = _plan()
    doc["mission"]["items"][1]["Altitude"] = 80
    read = read_plan(_write_plan(tmp_path, doc))
    assert read.items == good
    assert any("mission.items[1].Altitude 80 differs from params[6]" in w for w in read.warnings)
    doc = _plan()
    doc["mission"]["items"][1]["AltitudeMode"] = 2  # absolute, but frame 3 is relative
    read = read_plan(_write_plan(tmp_path, doc))
    assert read.items == good
    assert any("mission.items[1].AltitudeMode 2 does not match frame 3" in w
               for w in read.warnings)


def test_plan_do_jump_translated_from_jump_id(tmp_path):
    doc = _plan()
    for obj in doc["mission"]["items"]:
        obj["doJumpId"] += 10
    doc["mission"]["items"].insert(2, {"autoContinue": True, "command": 177, "doJumpId": 99,
                                       "frame": 2, "params": [12, 2, 0, 0, 0, 0, 0],
                                       "type": "SimpleItem"})
    items = read_plan(_write_plan(tmp_path, doc)).items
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
    fence = read_plan(_write_plan(tmp_path, doc)).fence
    square = tuple(tuple(v) for v in SQUARE)
    # Vertices may carry an altitude and close the ring explicitly; both are dropped.  The
    # breach return point is kept (uploaded as NAV_FENCE_RETURN_POINT, as QGroundControl does).
    assert fence == GeoFence((FencePolygon(False, square), FencePolygon(True, square)),
                             (FenceCircle(True, (33.22, -98.155), 150.5),), False,
                             (33.2185, -98.1565))
    assert fence_items(fence)[0].command == 5000 and len(fence_items(fence)) == 10
    assert read_mission_file(tmp_path / "m.plan").fence == fence
    # The mission items are untouched by the fence.
    assert read_plan(tmp_path / "m.plan").items == read_waypoints(_write(tmp_path, GOOD)).items


def test_px4_inclusion_zones_form_a_union(tmp_path):
    doc = _fenced(polygons=[{"inclusion": True, "polygon": SQUARE, "version": 1}])
    doc["mission"]["firmwareType"] = 12
    assert read_plan(_write_plan(tmp_path, doc)).fence.inclusion_union


def test_old_or_missing_fence_is_empty_as_in_qgc_and_waypoints_have_none(tmp_path):
    for fence in ({}, {"version": 1, "polygon": [[1, 2]]}):
        doc = _plan()
        doc["geoFence"] = fence
        assert read_plan(_write_plan(tmp_path, doc)).fence.empty
    assert read_mission_file(_write(tmp_path, GOOD)).fence == GeoFence()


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
    _fails(_write_plan(tmp_path, doc), *fragments, reader=read_plan)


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
    assert read_mission_file(w).items == read_mission_file(p).items == read_waypoints(w).items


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
        read_mission_file(path).items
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


# --------------------------------------------- fuzzing: a report or a one-line error, end to end

from gcs_planner.checks import VehicleMission, run_checks  # noqa: E402
from gcs_planner.errors import GcsPlannerError  # noqa: E402

_SPECIAL = st.sampled_from(["nan", "NaN", "inf", "-inf", "1e308", "-1e400", "99999999999",
                            "1" + "0" * 30, "-0", "0x10", "", "  ", "#", "\t", "é", "null"])


def _read_and_check(path: Path) -> None:
    """What ``gcs-planner check FILE`` does without a DEM: a report, or one error line."""
    try:
        read = read_mission_file(path)
    except MissionFileError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
        return
    try:
        report = run_checks([VehicleMission("v", read.items, fence=read.fence,
                                            warnings=read.warnings)], None, None)
    except GcsPlannerError as exc:
        assert "\n" not in str(exc)
        return
    assert report.to_text().splitlines()[-1].startswith(("PASS", "FAIL"))


_ROWS = [HOME, TAKEOFF, WP, RTL,
         "4\t0\t3\t18\t2\t0\t25\t0\t33.2210\t-98.1510\t45\t1",
         "5\t0\t2\t177\t2\t3\t0\t0\t0\t0\t0\t1",
         "6\t0\t3\t82\t0\t0\t0\t0\t33.2220\t-98.1500\t50\t1"]


@settings(max_examples=120, deadline=None)
@given(st.data())
def test_fuzzed_waypoints_files_give_a_report_or_one_line(tmp_path_factory, data):
    rows = [r.split("\t") for r in data.draw(st.lists(st.sampled_from(_ROWS), min_size=0,
                                                      max_size=8))]
    rare = st.integers(0, 3).map(lambda k: k == 0)  # each mutation on a quarter of rows
    for cols in rows:
        if data.draw(rare):
            i, j = data.draw(st.integers(0, 11)), data.draw(st.integers(0, 11))
            cols[i], cols[j] = cols[j], cols[i]          # swapped columns
        if data.draw(rare):
            cols[data.draw(st.integers(0, 11))] = data.draw(_SPECIAL)  # NaN, huge, garbage
    text = "\n".join(["QGC WPL 110"] + ["\t".join(c) for c in rows])
    cut = len(text) if not data.draw(rare) else data.draw(st.integers(0, len(text)))
    tail = data.draw(st.binary(max_size=6)) if data.draw(rare) else b""
    raw = text[:cut].encode() + tail                     # truncation, garbage bytes
    path = tmp_path_factory.mktemp("fz") / "f.waypoints"
    path.write_bytes(raw)
    _read_and_check(path)


_JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=4),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=3), kids,
                                                              max_size=3),
    max_leaves=6)
_PLAN_PATHS = [("fileType",), ("version",), ("mission",), ("mission", "version"),
               ("mission", "firmwareType"), ("mission", "vehicleType"),
               ("mission", "plannedHomePosition"), ("mission", "plannedHomePosition", 2),
               ("mission", "items"), ("mission", "items", 0), ("mission", "items", 1, "params"),
               ("mission", "items", 1, "params", 4), ("mission", "items", 1, "frame"),
               ("mission", "items", 1, "command"), ("mission", "items", 1, "AltitudeMode"),
               ("mission", "items", 2, "doJumpId"), ("geoFence",), ("geoFence", "polygons"),
               ("rallyPoints",), ("rallyPoints", "points")]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(_PLAN_PATHS), _JSON_VALUES), max_size=3),
       st.booleans())
def test_fuzzed_plans_with_wrong_types_give_a_report_or_one_line(tmp_path_factory, edits,
                                                                 truncate):
    doc = _plan()
    doc["rallyPoints"]["points"] = [[33.22, -98.15, 30]]
    doc["geoFence"]["polygons"] = [{"inclusion": False, "version": 1,
                                    "polygon": [[33.219, -98.157], [33.219, -98.152],
                                                [33.221, -98.152]]}]
    for keys, value in edits:
        obj = doc
        try:
            for k in keys[:-1]:
                obj = obj[k]
            obj[keys[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    text = json.dumps(doc)
    path = tmp_path_factory.mktemp("fp") / "f.plan"
    path.write_text(text[: len(text) * 2 // 3] if truncate else text)
    _read_and_check(path)


# -- MAVProxy fence / rally files, PX4's comment above the header, JSON comments ---------------

FENCE_PTS = ["# saved by MAVProxy", "33.2180 -98.1570", "33.2100 -98.1650", "33.2100 -98.1500",
             "33.2250 -98.1500", "", "33.2250 -98.1650", "33.2100 -98.1650"]


def test_mavproxy_fence_file_is_a_return_point_and_a_closed_inclusion_polygon(tmp_path):
    read = read_mission_file(_write(tmp_path, FENCE_PTS, "fence.txt"))
    assert not read.has_mission and len(read.items) == 1
    ring = ((33.21, -98.165), (33.21, -98.15), (33.225, -98.15), (33.225, -98.165))
    assert read.fence == GeoFence((FencePolygon(True, ring),), (), False, (33.218, -98.157))
    assert [it.command for it in fence_items(read.fence)] == [5000] + [5001] * 4
    assert any("return point" in w for w in read.warnings)
    _fails(_write(tmp_path, FENCE_PTS[:4], "short.txt"), "3 fence points", "5 points",
           reader=read_mission_file)
    _fails(_write(tmp_path, FENCE_PTS[:3] + ["33.2 -98.1 12"], "bad.txt"), "bad.txt:4",
           "3 fields", reader=read_mission_file)
    _fails(_write(tmp_path, FENCE_PTS[:3] + ["95.0 -98.1"] + FENCE_PTS[4:], "lat.txt"),
           "lat.txt:4", reader=read_mission_file)


def test_mavproxy_rally_file_gives_rally_points_only(tmp_path):
    path = _write(tmp_path, ["RALLY 33.2190 -98.1560 60 40 0 0", "rally 33.2200 -98.1550 70 40 "
                             "90 1"], "rally.txt")
    read = read_mission_file(path)
    assert not read.has_mission and [(r.lat_deg, r.lon_deg, r.alt_m) for r in read.rally] == \
        [(33.219, -98.156, 60.0), (33.22, -98.155, 70.0)]
    _fails(_write(tmp_path, ["RALLY 33.2 -98.1 60"], "r2.txt"), "r2.txt:1", "7 fields",
           reader=read_mission_file)


def test_a_wpl_of_fence_items_only_is_a_fence_file(tmp_path):
    rows = [f"{k}\t0\t0\t5001\t4\t0\t0\t0\t{a}\t{b}\t0\t1" for k, (a, b) in enumerate(
        [(33.21, -98.165), (33.21, -98.15), (33.225, -98.15), (33.225, -98.165)])]
    read = read_waypoints(_write(tmp_path, ["QGC WPL 110"] + rows))
    assert not read.has_mission and len(read.fence.polygons) == 1
    assert any("a fence or rally file" in w for w in read.warnings)


def test_px4_comment_above_the_header_and_a_null_island_home(tmp_path):
    # PX4's integration-test missions start with a comment; Mission Planner writes home at
    # 0, 0 when the vehicle is to set its own.
    lines = ["# PX4 test mission", _with(HOME, 8, "0.0").replace("-98.15678910", "0.0")]
    read = read_waypoints(_write(tmp_path, lines[:1] + GOOD[:1] + lines[1:] + GOOD[2:]))
    assert read.items[0].lat_deg == pytest.approx(33.2183472)  # taken at the first position
    assert read.items[0].alt_m == 0.0 and not read.home_in_file
    assert any("1 comment or blank line(s) before the header" in w for w in read.warnings)
    assert any("0, 0" in w for w in read.warnings)
    _fails(_write(tmp_path, ["# only a comment", "1 2 3"], "x.waypoints"), "x.waypoints:2",
           "wrong header")


def test_plan_with_comments_is_read_with_a_warning(tmp_path):
    text = json.dumps(_plan(), indent=1)
    commented = ("// written by hand\n" + text.replace('"mission": {', '"mission": { /* the '
                                                       'items */', 1))
    path = tmp_path / "c.plan"
    path.write_text(commented)
    read = read_plan(path)
    assert read.items == read_plan(_write_plan(tmp_path, _plan())).items
    assert any("comments in the JSON skipped" in w for w in read.warnings)
    path.write_text("// a comment\n{\"fileType\": \"Plan\",")  # still broken without them
    _fails(path, "invalid JSON", reader=read_plan)

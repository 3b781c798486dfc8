"""plan.json as one record: what plan writes, check and upload read, and what they refuse."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from gcs_planner.cli import main
from gcs_planner.errors import MissionFileError
from gcs_planner.plan_record import (PLAN_FORMAT, PLAN_VERSION, ChecksRecord, PlanRecord,
                                     VehicleRecord)


def doc(**top) -> dict:
    """A minimal valid plan.json document with ``top`` keys replaced (None: removed)."""
    d = {"format": PLAN_FORMAT, "version": PLAN_VERSION, "mission": "../m.yaml",
         "dem": "../dem.tif", "vehicles": [{"name": "uav1", "waypoints": "uav1.waypoints"}]}
    d.update(top)
    return {k: v for k, v in d.items() if v is not None}


def parse(d: dict, source: str = "out/plan.json") -> PlanRecord:
    return PlanRecord.from_json(json.dumps(d), source)


def test_a_full_record_round_trips_through_its_json():
    record = PlanRecord(
        name="demo", mission="../m.yaml", dem=("a.hgt", "b.hgt"), method="exchange",
        alpha=0.5, seed=3, closed=False, home_leg="appended for RTL", frame="relative",
        end="rtl", J=1234.5, total_m=2000.0, makespan_m=800.25,
        checks=ChecksRecord(passed=False, forced=True), timings_s={"load": 0.5},
        vehicles=(VehicleRecord("uav1", sysid=7, firmware="px4", waypoints="uav1.waypoints",
                                plan="uav1.plan", tasks=("t1", "t2"), length_m=10.5,
                                planned_length_m=9.0, waypoint_count=4, item_count=7,
                                min_clearance_m=None, max_agl_m=80.0, flight_time_s=60.0,
                                start_delay_s=10.0, layer_m=20.0),))
    text = record.to_json()
    again = PlanRecord.from_json(text, "x/plan.json")
    assert again == record and again.to_json() == text
    assert json.loads(text)["dem"] == ["a.hgt", "b.hgt"]          # a mosaic: its tiles
    assert list(json.loads(text)) == ["format", "version", "name", "mission", "dem", "method",
                                      "alpha", "seed", "closed", "home_leg", "frame", "end",
                                      "J", "total_m", "makespan_m", "checks", "timings_s",
                                      "vehicles"]


def test_a_replans_keys_round_trip_and_are_written_only_when_set():
    from gcs_planner.plan_record import TaskRecord
    from gcs_planner.flight import Resume

    v = VehicleRecord("uav1", tasks=("t2",), changed=True, set_current=2,
                      resume=Resume(2, 33.1, -98.2, 400.0, 12.0))
    record = PlanRecord(vehicles=(v, VehicleRecord("uav2", changed=False)), mission="../m.yaml",
                        time_limit_s=2.0, parent="../out", tasks=(TaskRecord("t2", 33.2, -98.1),))
    text = record.to_json()
    assert PlanRecord.from_json(text, "r1/plan.json") == record
    d = json.loads(text)
    assert (d["parent"], d["tasks"], d["time_limit_s"]) == (
        "../out", [{"name": "t2", "lat": 33.2, "lon": -98.1}], 2.0)
    assert "resume" not in d["vehicles"][1] and "set_current" not in d["vehicles"][1]
    plain = json.loads(PlanRecord(vehicles=(VehicleRecord("uav1"),)).to_json())
    assert not {"parent", "tasks", "time_limit_s"} & set(plain)
    assert not {"changed", "set_current", "resume"} & set(plain["vehicles"][0])
    with pytest.raises(MissionFileError, match=r"vehicles\[0\].resume: needs seq"):
        parse(doc(vehicles=[{"name": "uav1", "resume": {"seq": 4}}]))
    with pytest.raises(MissionFileError, match=r"vehicles\[0\].resume.lat_deg is 'x', expected "
                                               r"a number; re-run gcs-planner replan"):
        parse(doc(vehicles=[{"name": "uav1", "resume": {"seq": 4, "lat_deg": "x",
                                                        "lon_deg": 1.0, "alt_amsl_m": 2.0}}]))
    with pytest.raises(MissionFileError, match=r"tasks\[0\] needs name, lat and lon"):
        parse(doc(tasks=[{"name": "t1"}]))


def test_paths_resolve_against_the_plan_directory(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "plan.json").write_text(json.dumps(doc(dem=str(tmp_path / "abs.tif"))))
    (out / "uav1.plan").write_text("{}")
    record = PlanRecord.read(out)
    assert record.mission_path == out / "../m.yaml"
    assert record.dem_paths == [tmp_path / "abs.tif"]             # absolute: as written
    # The waypoints entry is missing on disk: the .plan beside it is the vehicle's file.
    assert record.mission_file(record.vehicles[0]) == out / "uav1.plan"
    assert record.sysid(0) == 1                                   # none recorded: index + 1
    (out / "uav1.plan").unlink()
    with pytest.raises(MissionFileError, match=r"vehicle uav1 has no uav1.waypoints or "
                                               r"uav1.plan in .*re-run gcs-planner plan"):
        record.mission_file(record.vehicles[0])


def test_keys_added_later_may_be_missing_and_unknown_ones_are_ignored():
    # ("resume" and "parent" were such keys until the re-plan's record named them.)
    record = parse(doc(vehicles=[{"name": "uav1", "sysid": 3, "later": {"seq": 4}}],
                       lineage="../out", checks=None))
    v = record.vehicles[0]
    assert (v.sysid, v.firmware, v.start_delay_s, v.tasks) == (3, None, None, ())
    assert record.checks is None and record.J is None


@pytest.mark.parametrize("change, message", [
    (dict(format=None), "out/plan.json: has no 'format', not 'gcs-planner-plan': not a plan "
                        "written by gcs-planner; re-run gcs-planner plan"),
    (dict(format="qgc-plan"), "has format 'qgc-plan'"),
    (dict(version=PLAN_VERSION + 1), f"version {PLAN_VERSION + 1} was written by a newer "
                                     "gcs-planner (this one reads up to 1); upgrade"),
    (dict(version="1"), "'version' is '1', expected a whole number"),
    (dict(vehicles=None), "no 'vehicles' list"),
    (dict(vehicles=[]), "no 'vehicles' list"),
    (dict(vehicles=[{"waypoints": "a.waypoints"}]), "vehicles[0] has no name"),
    (dict(vehicles=[{"name": "a", "sysid": 300}]),
     "vehicles[0].sysid is 300, expected a whole number in 1..255"),
    (dict(vehicles=[{"name": "a", "firmware": "inav"}]),
     "vehicles[0].firmware 'inav' is not one of ardupilot, px4"),
    (dict(vehicles=[{"name": "a", "start_delay_s": -5}]),
     "vehicles[0].start_delay_s is -5, expected a number >= 0"),
    (dict(vehicles=[{"name": "a", "tasks": "t1"}]), "vehicles[0].tasks is 't1', expected a list"),
    (dict(dem=3), "dem is 3, expected a path or a list of paths"),
    (dict(mission=["m.yaml"]), "mission is ['m.yaml'], expected text"),
    (dict(checks=[]), "checks is [], expected an object"),
])
def test_a_bad_plan_json_is_one_line_naming_the_file_and_the_key(change, message):
    with pytest.raises(MissionFileError) as info:
        parse(doc(**change))
    text = str(info.value)
    assert message in text and "\n" not in text and text.startswith("out/plan.json")
    assert "re-run gcs-planner plan" in text


def test_text_that_is_not_json_is_refused():
    with pytest.raises(MissionFileError, match="plan.json: not valid JSON"):
        PlanRecord.from_json("{", "plan.json")
    with pytest.raises(MissionFileError, match="not a plan.json"):
        PlanRecord.from_json("[]", "plan.json")


@pytest.mark.parametrize("command", ["check", "upload"])
def test_check_and_upload_refuse_a_newer_plan_json_with_one_line(tmp_path, command):
    out = tmp_path / "out"
    out.mkdir()
    (out / "plan.json").write_text(json.dumps(doc(version=PLAN_VERSION + 1)))
    (out / "uav1.waypoints").write_text("QGC WPL 110\n")
    args = {"check": ["check", str(out), "--no-plots"],
            "upload": ["upload", str(out), "--link", "udpout:127.0.0.1:9"]}[command]
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        assert main(args) == 2
    line = err.getvalue().strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert str(Path(out) / "plan.json") in line and "newer gcs-planner" in line

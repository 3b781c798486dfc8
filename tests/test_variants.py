"""Every file variant of issue 16, end to end: read, checked, uploaded and read back.

Each variant is a file as another tool writes it (our own fixtures, made to reproduce what
QGroundControl, Mission Planner, MAVProxy, ArduPilot's autotest and PX4/MAVSDK write).  Each
reads with at most warnings, gets a check report without a DEM, and uploads to a fake
autopilot of the file's firmware (which keeps each item as that firmware stores it) and to
MAVSDK's MissionRawServer (which holds it as sent).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs_planner import storage
from gcs_planner.checks import VehicleMission, run_checks
from gcs_planner.items import Firmware
from gcs_planner.mavlink import (FakeAutopilot, Timing, UploadJob, UploadOptions, prepare_items,
                                 upload_all)
from gcs_planner.mavlink.link import compare_items
from gcs_planner.missionfiles import fence_items, rally_items, read_mission_file

LAT, LON = 47.3977, 8.5456
HOME = f"0\t1\t0\t16\t0\t0\t0\t0\t{LAT}\t{LON}\t488.0\t1"
BODY = [f"1\t0\t3\t22\t15\t0\t0\t0\t{LAT}\t{LON}\t30\t1",
        f"2\t0\t3\t16\t0\t0\t0\t0\t{LAT + 1e-3}\t{LON}\t30\t1",
        "3\t0\t3\t189\t0\t0\t0\t0\t0\t0\t0\t1",
        f"4\t0\t3\t31\t0\t40\t0\t0\t{LAT + 2e-3}\t{LON}\t20\t1",
        f"5\t0\t3\t21\t0\t0\t0\t0\t{LAT + 2e-3}\t{LON + 1e-3}\t0\t1"]
CAMERA = ["6\t0\t2\t206\t25\t0\t1\t0\t0\t0\t0\t1", "7\t0\t2\t203\t0\t0\t0\t0\t1\t0\t0\t1",
          "8\t0\t2\t115\t90\t20\t1\t0\t0\t0\t0\t1", "9\t0\t2\t218\t9\t2\t0\t0\t0\t0\t0\t1",
          "10\t0\t2\t93\t5\t-1\t-1\t-1\t0\t0\t0\t1", "11\t0\t2\t211\t1\t0\t0\t0\t0\t0\t0\t1",
          "12\t0\t2\t2000\t0\t0\t1\t0\t0\t0\t0\t1", "13\t0\t2\t530\t0\t1\t0\t0\t0\t0\t0\t1"]
FENCE = [f"{14 + k}\t0\t0\t5001\t4\t0\t0\t0\t{a}\t{b}\t0\t1" for k, (a, b) in
         enumerate([(LAT - 0.01, LON - 0.01), (LAT - 0.01, LON + 0.01),
                    (LAT + 0.01, LON + 0.01), (LAT + 0.01, LON - 0.01)])]


def _plan(**mission) -> dict:
    items = [{"AMSLAltAboveTerrain": None, "Altitude": 30, "AltitudeMode": 1, "autoContinue": True,
              "command": 22, "doJumpId": 1, "frame": 3,
              "params": [15, 0, 0, None, LAT, LON, 30], "type": "SimpleItem"},
             {"autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
              "params": [0, 0, 0, None, LAT + 1e-3, LON, 30], "type": "SimpleItem"},
             {"autoContinue": True, "command": 206, "doJumpId": 3, "frame": 2,
              "params": [25, 0, 1, 0, 0, 0, 0], "type": "SimpleItem"},
             {"autoContinue": True, "command": 20, "doJumpId": 4, "frame": 2,
              "params": [None] * 7, "type": "SimpleItem"}]
    doc = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
           "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "items": items,
                       "plannedHomePosition": [LAT, LON, 488], **mission},
           "geoFence": {"version": 2, "circles": [{"circle": {"center": [LAT, LON + 5e-3],
                                                              "radius": 40},
                                                   "inclusion": False, "version": 1}],
                        "polygons": []},
           "rallyPoints": {"version": 2, "points": [[LAT + 5e-4, LON, 25]]}}
    return doc


def _text(lines: list[str], sep: str = "\n", end: str = "\n") -> str:
    return sep.join(lines) + end


VARIANTS: dict[str, tuple[str, str]] = {
    "ardupilot autotest (comments, blank lines)": (
        ".txt", _text(["QGC WPL 110", "# home", HOME, "", "# the mission"] + BODY)),
    "mission planner (CRLF, command-0 home, no final newline)": (
        ".waypoints", _text(["QGC WPL 110", HOME.replace("\t16\t", "\t0\t", 1)] + BODY,
                            "\r\n", "")),
    "mavproxy spaces": (".txt", _text(["QGC WPL 110", HOME] + [b.replace("\t", " ")
                                                              for b in BODY])),
    "px4 / mavsdk: no home row, seq 0 a take-off": (
        ".waypoints", _text(["QGC WPL 110"] + [f"{i}\t" + b.split("\t", 1)[1]
                                                for i, b in enumerate(BODY)])),
    "qgc wpl 120": (".waypoints", _text(["QGC WPL 120"] + [f"{i}\t" + b.split("\t", 1)[1]
                                                            for i, b in enumerate(BODY)])),
    "camera, yaw, aux, delay, gripper commands": (
        ".waypoints", _text(["QGC WPL 110", HOME] + BODY[:2] + CAMERA)),
    "fence items in a wpl": (".waypoints", _text(["QGC WPL 110", HOME] + BODY + FENCE)),
    "header only": (".waypoints", "QGC WPL 110\n"),
    "qgc plan (nulls, fence circle, rally point, px4)": (".plan", json.dumps(_plan())),
    "qgc plan, null home altitude": (".plan", json.dumps(
        _plan(plannedHomePosition=[LAT, LON, None]))),
}


@pytest.fixture(scope="module")
def mavsdk_vehicle():
    pytest.importorskip("mavsdk.plugins.mission_raw_server")
    from gcs_planner.mavlink.mavsdk_ref import MavsdkVehicle

    with MavsdkVehicle() as vehicle:
        yield vehicle


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_variant_reads_checks_and_uploads(tmp_path: Path, name: str, mavsdk_vehicle):
    suffix, text = VARIANTS[name]
    path = tmp_path / f"variant{suffix}"
    path.write_bytes(text.encode())
    read = read_mission_file(path)
    report = run_checks([VehicleMission("v", read.items, fence=read.fence,
                                        warnings=read.warnings)], None, None)
    assert report.to_text().startswith("TERRAIN NOT CHECKED")
    assert report.passed, report.to_text()
    if len(read.items) == 1:
        return  # an empty mission: nothing to upload
    opt = UploadOptions(ack_timeout_s=0.3, heartbeat_timeout_s=5)
    fence, rally = tuple(fence_items(read.fence)), tuple(rally_items(read.rally))
    # To a fake of the firmware the file names (a PX4 plan's NaN params are refused by
    # ArduPilot), which stores the items as that firmware does.
    firmware = (read.firmware or Firmware.ARDUPILOT).value
    with FakeAutopilot(timing=Timing(0.2, 1.6, 0.2), firmware=firmware) as fake:
        (r,) = upload_all([UploadJob("v", fake.gcs_url, 1, tuple(read.items), fence=fence,
                                     rally=rally)], opt)
        assert r.ok and r.verified, r.error
        kept = storage.stored_items(prepare_items(read.items, firmware), firmware)
        assert [compare_items(a, b) for a, b in zip(kept, fake.mission)] == [None] * len(kept)
        assert len(fake.fence) == len(fence) and len(fake.rally) == len(rally)
    (r,) = upload_all([UploadJob("v", mavsdk_vehicle.gcs_url, 1, tuple(read.items))], opt)
    assert r.ok and r.verified, r.error
    wire = prepare_items(read.items, "generic")
    assert [compare_items(a, b) for a, b in zip(wire, mavsdk_vehicle.missions[-1])] == \
        [None] * len(wire)

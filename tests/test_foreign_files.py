"""A representative subset of the issue-16 sweep of other projects' mission files, end to end
through the CLI: ``check`` without a DEM and over a DEM gives a report (exit 0 or 1, never 2),
and ``upload`` to a fake autopilot of the file's own firmware and vehicle type is verified,
the fake holding each item as that firmware stores it.

The files are ours, written in the shapes those tools write (the sweep itself, over 50 real
files, is recorded in the project notes): an ArduCopter autotest mission with arcs and a
DO_JUMP, an ArduPlane QuadPlane landing sequence, a MAVProxy plane mission with comments
between the rows, a Mission Planner file with renumbered rows and a home at 0, 0, MAVProxy's
fence and rally files, a PX4 integration-test WPL with a comment above the header, a
QGroundControl legacy ``.mission`` without ``fileType``, and a PX4 VTOL ``.plan`` whose
DO_LAND_START sits in frame 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gcs_planner import storage
from gcs_planner.cli import main
from gcs_planner.mavlink import FakeAutopilot, Timing, prepare_items
from gcs_planner.mavlink.link import compare_items
from gcs_planner.missionfiles import read_mission_file

LAT, LON, GROUND = 33.2185, -98.158, 330.0


def _row(seq, cmd, p=(0, 0, 0, 0), lat=0.0, lon=0.0, alt=0.0, frame=3, current=0, sep="\t"):
    return sep.join(str(v) for v in (seq, current, frame, cmd, *(f"{x:.6f}" for x in p),
                                     f"{lat:.8f}", f"{lon:.8f}", f"{alt:.6f}", 1))


def _at(dn: float, de: float) -> tuple[float, float]:
    """A point dn metres north and de metres east of LAT, LON."""
    return LAT + dn / 111_000.0, LON + de / (111_000.0 * math.cos(math.radians(LAT)))


HOME = _row(0, 16, lat=LAT, lon=LON, alt=GROUND, frame=0, current=1)
FILES: dict[str, tuple[str, str, str, int]] = {
    # name: (suffix, text, firmware, MAV_TYPE)
    "ardupilot copter arcs and a jump": (".txt", "\n".join([
        "QGC WPL 110", HOME, _row(1, 22, alt=30),
        _row(2, 16, lat=_at(200, 0)[0], lon=_at(200, 0)[1], alt=40),
        _row(3, 36, (90, 0, 0, 0), *_at(200, 200), 40),
        _row(4, 36, (-180, 0, 0, 0), *_at(0, 200), 45),
        _row(5, 177, (2, 2, 0, 0), frame=2), _row(6, 20, frame=2)]) + "\n", "ardupilot", 2),
    "arduplane quadplane landing sequence": (".txt", "\n".join([
        "QGC WPL 110", _row(0, 16, lat=LAT, lon=LON, alt=GROUND, frame=0),
        _row(1, 84, lat=LAT, lon=LON, alt=30), _row(2, 16, (0, 0, 0, 0), *_at(600, 0), 80),
        _row(3, 31, (0, -100, 0, 1), *_at(600, 600), 60),
        _row(4, 189, (0, 0, 0, 0), *_at(300, 600), 50),
        _row(5, 16, (0, 0, 0, 0), *_at(100, 300), 30),
        _row(6, 85, (0, 0, 0, 0), *_at(0, 50), 0)]) + "\n", "ardupilot", 20),
    "mavproxy plane mission with comments between rows": (".txt", "\n".join([
        "QGC WPL 110", "# a plane mission", HOME, "# climb out",
        _row(1, 22, (15, 0, 0, 0), *_at(300, 0), 100), "# three turns, ccw, a big radius",
        _row(2, 18, (3, 0, -437, 1), *_at(1500, 0), 150),
        _row(3, 16, (0, 0, 0, 0), *_at(1500, 1500), 200, frame=10),
        _row(4, 19, (45, 0, 0, 0), *_at(0, 1500), 120),
        _row(5, 17, (0, 0, 80, 0), *_at(-500, 0), 90)]) + "\n", "ardupilot", 1),
    "mission planner renumbered rows, home at 0, 0": (".waypoints", "\r\n".join([
        "QGC WPL 110", _row(0, 16, frame=0, current=1), _row(1, 22, alt=25),
        _row(1, 178, (1, 8.5, -1, 0), frame=2), _row(1, 16, (2.5, 0, 0, 0), *_at(150, 0), 30),
        _row(4, 16, (0, 0, 0, 0), *_at(150, 150), 30), _row(4, 21, (0, 0, 0, 0), *_at(0, 0), 0)
    ]), "ardupilot", 2),
    "mavproxy fence file": (".txt", "# fence for the field\n" + "\n".join(
        f"{a:.6f} {b:.6f}" for a, b in [_at(0, 0), _at(-800, -800), _at(-800, 800),
                                         _at(800, 800), _at(800, -800), _at(-800, -800)]) + "\n",
        "ardupilot", 2),
    "mavproxy rally file": (".txt", "RALLY {:.6f}\t{:.6f}\t60.000000\t40.000000\t0.000000\t0\n"
                            .format(*_at(100, -100)), "ardupilot", 1),
    "px4 integration test wpl (comment above header, no home row)": (".txt", "\n".join([
        "# vtol mission: transitions by command", "QGC WPL 110",
        _row(0, 22, (15, 0, 0, 0), LAT, LON, 12, current=1),
        _row(1, 3000, (4, 0, 0, 0), *_at(10, 10), 12, frame=2),
        _row(2, 16, (0, 0, 0, 0), *_at(400, 0), 40),
        _row(3, 3000, (3, 0, 0, 0), *_at(400, 10), 40, frame=2),
        _row(4, 21, (25, 0, 0, 0), *_at(400, 20), 12)]) + "\n", "px4", 22),
}


def _legacy_mission() -> str:
    """QGroundControl's oldest .mission: no fileType, items with 4 params and a coordinate."""
    items = [{"autoContinue": True, "command": 22, "coordinate": [*_at(0, 0), 30],
              "doJumpId": 1, "frame": 3, "params": [0, 0, 0, 0], "type": "SimpleItem"},
             {"autoContinue": True, "command": 18, "coordinate": [*_at(200, 0), 40],
              "doJumpId": 2, "frame": 3, "params": [2, 0, 30, 0], "type": "SimpleItem"},
             {"autoContinue": True, "command": 20, "coordinate": [0, 0, 0], "doJumpId": 3,
              "frame": 2, "params": [0, 0, 0, 0], "type": "SimpleItem"}]
    return json.dumps({"firmwareType": 3, "groundStation": "QGroundControl", "items": items,
                       "plannedHomePosition": [LAT, LON, GROUND], "version": 2}, indent=4)


def _px4_vtol_plan() -> str:
    def item(jump, cmd, frame, params, lat_lon, alt, mode=1):
        return {"AMSLAltAboveTerrain": alt, "Altitude": alt, "AltitudeMode": mode,
                "autoContinue": True, "command": cmd, "doJumpId": jump, "frame": frame,
                "params": [*params, *lat_lon, alt], "type": "SimpleItem"}
    items = [item(1, 84, 3, (0, 0, 0, None), _at(100, 0), 20),
             item(2, 16, 3, (0, 0, 0, None), _at(700, 0), 40),
             item(3, 189, 2, (0, 0, 0, None), _at(400, 300), 15),   # frame 2, mode 1: warned
             item(4, 31, 3, (1, -40, 0, None), _at(400, 300), 15),
             item(5, 85, 3, (0, 0, 15, None), _at(50, 0), 0)]
    return json.dumps({"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
                       "geoFence": {"circles": [], "polygons": [{"inclusion": True, "version": 1,
                                    "polygon": [list(_at(-900, -900)), list(_at(-900, 900)),
                                                list(_at(900, 900)), list(_at(900, -900))]}],
                                    "version": 2},
                       "mission": {"cruiseSpeed": 15, "firmwareType": 12, "hoverSpeed": 5,
                                   "globalPlanAltitudeMode": 1, "items": items,
                                   "plannedHomePosition": [LAT, LON, GROUND],
                                   "vehicleType": 20, "version": 2},
                       "rallyPoints": {"points": [[*_at(50, 50), 30]], "version": 2}}, indent=4)


FILES["qgc legacy .mission without fileType"] = (".mission", _legacy_mission(), "ardupilot", 2)
FILES["px4 vtol plan, DO_LAND_START in frame 2"] = (".plan", _px4_vtol_plan(), "px4", 20)


@pytest.fixture(scope="module")
def flat_dem(tmp_path_factory) -> Path:
    import rasterio
    from rasterio.transform import from_origin

    path = tmp_path_factory.mktemp("dem") / "flat.tif"
    res, n = 1 / 3600, 360                       # 0.1 degree square at 1 arc second
    with rasterio.open(path, "w", driver="GTiff", width=n, height=n, count=1, dtype="float32",
                       crs="EPSG:4326", transform=from_origin(LON - 0.05, LAT + 0.05, res, res),
                       nodata=-9999) as ds:
        ds.write(np.full((1, n, n), GROUND - 20.0, dtype="float32"))
    return path


@pytest.mark.parametrize("name", sorted(FILES))
def test_foreign_file_gets_a_report_and_uploads_verified(tmp_path, name, flat_dem, capsys):
    suffix, text, firmware, mav_type = FILES[name]
    path = tmp_path / f"m{suffix}"
    path.write_bytes(text.encode())
    read = read_mission_file(path)
    assert main(["check", str(path), "--no-plots"]) in (0, 1)
    out = capsys.readouterr().out
    assert out.startswith("TERRAIN NOT CHECKED") and "Traceback" not in out
    kind = "plane" if mav_type == 1 else "vtol" if mav_type >= 19 else "copter"
    code = main(["check", str(path), "--dem", str(flat_dem), "--no-plots", "--vehicle-type", kind])
    out = capsys.readouterr().out
    assert code in (0, 1) and not out.startswith("TERRAIN NOT CHECKED"), out
    with FakeAutopilot(firmware=firmware, mav_type=mav_type, timing=Timing(0.2, 1.6, 0.2)) as v:
        assert main(["upload", str(path), "--link", v.gcs_url, "--ack-timeout", "0.3",
                     "--heartbeat-timeout", "3"]) == 0
        line = capsys.readouterr().out
        assert "verified" in line, line
        if read.has_mission:
            wire = prepare_items(read.items, firmware)
            kept = storage.stored_items(wire, firmware, storage.is_plane(mav_type))
            skip = firmware == "ardupilot"   # item 0: the vehicle's own home
            assert [compare_items(a, b, skip_position=skip and a.seq == 0)
                    for a, b in zip(kept, v.mission, strict=True)] == [None] * len(kept)
        assert len(v.fence) == sum(1 for _ in read.fence.polygons for _ in _.polygon) + \
            len(read.fence.circles) + (read.fence.return_point is not None)
        assert len(v.rally) == len(read.rally)


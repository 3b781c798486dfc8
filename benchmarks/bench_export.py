"""Mission file I/O speed: our strict readers/writers against pymavlink's mavwp and MAVSDK.

Reference in the same run: pymavlink ``MAVWPLoader.load`` on the same ``.waypoints`` file and
MAVSDK ``import_qgroundcontrol_mission`` on the same ``.plan``.  Usage::

    .venv/bin/python benchmarks/bench_export.py [--items 10000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from benchlib import best_of

from gcs_planner.missionfiles import (read_plan, read_waypoints, route_items, write_plan,
                                      write_waypoints)


@dataclass
class _Wp:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    ground_m: float
    task: str | None = None


def _mavsdk_importer():
    import mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from pymavlink.dialects.v20 import common as mav

    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    sdk.add_any_connection("raw://")
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = enc.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                              0, 0, 0).pack(enc)
    while not sdk.system_count():
        sdk.pass_received_raw_bytes(hb)
        time.sleep(0.01)
    return sdk, MissionRaw(sdk.get_systems()[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    from pymavlink import mavwp

    n = args.items
    wps = [_Wp(36.5 + 0.1 * math.sin(i / 50), -84.2 + 0.1 * math.cos(i / 70),
               500.0 + 40.0 + 30.0 * math.sin(i / 9), 500.0 + 30.0 * math.sin(i / 9))
           for i in range(n)]
    items = route_items(wps, speed_mps=12.0)
    sdk, importer = _mavsdk_importer()
    with tempfile.TemporaryDirectory() as d:
        w, p = Path(d) / "m.waypoints", Path(d) / "m.plan"
        rows = [
            ("write .waypoints", lambda: write_waypoints(w, items)),
            ("write .plan", lambda: write_plan(p, items)),
            ("read_waypoints (strict)", lambda: read_waypoints(w).items),
            ("  ref: pymavlink mavwp load", lambda: mavwp.MAVWPLoader().load(str(w))),
            ("read_plan (strict)", lambda: read_plan(p).items),
            ("  ref: MAVSDK import_qgroundcontrol_mission",
             lambda: importer.import_qgroundcontrol_mission(str(p))),
        ]
        rows = [(name, best_of(args.repeat, fn)[0]) for name, fn in rows]
        print(f"{len(items)} items, .waypoints {w.stat().st_size / 1e6:.2f} MB, "
              f".plan {p.stat().st_size / 1e6:.2f} MB; best of {args.repeat}")
        for name, t in rows:
            print(f"{name:45s} {t * 1e3:8.1f} ms  {len(items) / t / 1e3:8.0f} k items/s")
    sdk.destroy()


if __name__ == "__main__":
    main()

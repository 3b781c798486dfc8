"""Re-planning in flight on the demo (4 vehicles, 40 tasks): how long it takes, and why.

The demo is planned once (its oracle lands in the disk cache); then each vehicle is put in
the air where the checker's flight model has it ``--at`` (default halfway) through its flight
(current item, tasks behind it visited, the battery that flight has used), ``--drop``
(default uav1) is dropped, and :func:`gcs_planner.fleet.replan.replan` re-allocates the rest
from those positions (``--partial``: leaving out what the batteries cannot last).  Side by
side, in the same run:

* ``replan``: the oracle from the cache, extended by the searches from the vehicles' positions;
* ``replan, cold``: the same with an empty oracle cache (every search again);
* ``plan``: the plan itself, with its oracle cached (the reference for "as fast as planning").

Each figure is the median of ``--repeats`` alternated runs, with the stage times of
``replan``.  Usage::

    .venv/bin/python benchmarks/bench_replan.py [--repeats 5] [--at 0.5] [--drop uav1] [--partial]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def states_at(plan, terrain, fraction: float):
    """Every vehicle in the air ``fraction`` into its flight, as the flight model flies it,
    with the battery that much flight has used (``max_flight_time_s`` per 100 %)."""
    from gcs_planner.fleet.replan import VehicleNow
    from gcs_planner.flight import VehicleMission, fly_mission

    vehicles = {v.name: v for v in plan.mission.vehicles}
    out = {}
    for pv in plan.vehicles:
        path = fly_mission(VehicleMission(pv.name, pv.items), terrain, vehicles[pv.name])
        t = fraction * path.duration_s
        k = int(np.searchsorted(path.t_s, t))
        lat, lon = terrain.to_latlon(np.array([path.x_m[k]]), np.array([path.y_m[k]]))
        current = int(path.seg_item[path.seg[k]])
        out[pv.name] = VehicleNow(
            pv.name, "benchmark", airborne=True, armed=True, mode="AUTO", behaviour="mission",
            lat_deg=float(lat[0]), lon_deg=float(lon[0]), alt_amsl_m=float(path.z_m[k]),
            current=current, item_count=len(pv.items),
            battery_pct=100.0 * (1.0 - t / vehicles[pv.name].max_flight_time_s))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--at", type=float, default=0.5, help="share of each flight flown")
    parser.add_argument("--drop", default="uav1", help="the vehicle dropped")
    parser.add_argument("--partial", action="store_true",
                        help="leave out the tasks the batteries cannot last")
    args = parser.parse_args()

    from gcs_planner.fleet.plandir import load_plan_dir
    from gcs_planner.fleet.replan import Changes, replan, write_replan_dir
    from gcs_planner.mission import load_mission
    from gcs_planner.pipeline import plan_mission, write_plan_dir
    from gcs_planner.terrain import load_terrain

    work = Path(tempfile.mkdtemp(prefix="bench-replan-"))
    try:
        mission = load_mission(ROOT / "missions/jacksboro_demo.yaml")
        result = plan_mission(mission)          # fills the oracle cache
        out = work / "out"
        write_plan_dir(result, out, result.record(out))
        plan = load_plan_dir(out)
        terrain = load_terrain(mission.dem_files)
        states = states_at(plan, terrain, args.at)
        changes = Changes(drop=(args.drop,))
        warm = replan(plan, states, changes, partial=args.partial)   # compile and load once
        times: dict[str, list[float]] = {"replan": [], "replan, cold": [], "plan": []}
        stages: list[dict[str, float]] = []
        cache = os.environ.get("GCS_PLANNER_CACHE")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            r = replan(plan, states, changes, partial=args.partial)
            times["replan"].append(time.perf_counter() - t0)
            stages.append(r.timings_s)
            os.environ["GCS_PLANNER_CACHE"] = str(work / f"empty-{len(stages)}")
            t0 = time.perf_counter()
            replan(plan, states, changes, partial=args.partial)
            times["replan, cold"].append(time.perf_counter() - t0)
            if cache is None:
                os.environ.pop("GCS_PLANNER_CACHE")
            else:
                os.environ["GCS_PLANNER_CACHE"] = cache
            t0 = time.perf_counter()
            plan_mission(mission)
            times["plan"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        write_replan_dir(warm, work / "r1")
        write_s = time.perf_counter() - t0
        print(f"demo: {len(plan.vehicles)} vehicles, {len(plan.tasks)} tasks; re-plan at "
              f"{args.at:.0%} of the flight, {args.drop} dropped: {len(warm.visited)} visited, "
              f"{len(warm.remaining)} re-allocated to {len(warm.vehicles)} vehicles "
              f"({len(warm.changed)} changed), checks {'passed' if warm.report.passed else 'FAILED'}"
              + (f"; left out {', '.join(warm.left_out)}" if warm.left_out else "")
              + (f"; fits without {', '.join(warm.fits_without)}" if warm.fits_without
                 and not warm.left_out else ""))
        print(f"{'':<14} {'median s':>9} {'min s':>7} {'max s':>7}   (of {args.repeats} runs)")
        for name, ts in times.items():
            print(f"{name:<14} {statistics.median(ts):>9.2f} {min(ts):>7.2f} {max(ts):>7.2f}")
        keys = stages[0].keys()
        print("replan stages (median s): " + ", ".join(
            f"{k} {statistics.median(s[k] for s in stages):.2f}" for k in keys))
        print(f"writing the re-plan directory (missions, checks, replan.png): {write_s:.2f} s")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()

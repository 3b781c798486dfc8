"""``gcs-planner plan``: mission file + DEM -> checked, terrain-safe missions for every vehicle.

::

    gcs-planner plan missions/jacksboro_demo.yaml --out out/ [--method exchange] [--seed 0]

Plans with :func:`gcs_planner.pipeline.plan_mission`, refuses to write when a pre-flight
check fails (unless ``--force``), writes the output directory atomically
(:func:`gcs_planner.pipeline.write_plan_dir`: the files listed there) and prints a table of
the vehicles (``--json``: the plan.json document) on stdout.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import CheckFailed
from .pipeline import log

if TYPE_CHECKING:
    from .plan_record import PlanRecord

HELP = ("plan terrain-safe missions for every vehicle of a mission file and write "
        ".waypoints/.plan files, plan.json, routes.geojson, routes.kml and routes.png")


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner plan``."""
    from .missionfiles.layout import ENDS, FRAMES

    parser.add_argument("mission", type=Path, help="mission file (YAML)")
    parser.add_argument("--out", type=Path, required=True,
                        help="output directory (created, or replaced if it holds an earlier plan)")
    parser.add_argument("--method", default="exchange",
                        help="planner (default: exchange, the paper's Iterative Exchange)")
    parser.add_argument("--alpha", type=float, default=None,
                        help="weight of total length vs makespan, 0..1 (default: the mission's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of randomised planners")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="seconds for the planner's whole search (default: its budget "
                             "rule, counted in iterations, so the same mission and seed give "
                             "the same plan on any machine; 0: the paper's plain Algorithm 1)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="threads for the distance oracle and the search (default: the "
                             "usable cores; the plan does not depend on it)")
    parser.add_argument("--frame", choices=tuple(FRAMES), default="relative",
                        help="altitude frame of the mission items (default: relative to home)")
    parser.add_argument("--end", choices=ENDS, default="rtl",
                        help="last mission item: return to launch (the flight home is then "
                             "stitched as safe waypoints too), land, or nothing")
    parser.add_argument("--return-home", action="store_true",
                        help="plan closed routes: the flight home is planned like any leg")
    parser.add_argument("--deconflict", choices=("layers", "delay"), default=None,
                        help="resolve separation conflicts by altitude layers or start delays")
    parser.add_argument("--oracle", choices=("auto", "exact", "coarse"), default="auto",
                        help="distance oracle: exact shortest paths between every pair, or "
                             "estimates from a coarse grid with exact paths for the legs "
                             "flown (default auto: exact while it is cheap)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run the distance oracle's searches on this Dask distributed "
                             "scheduler (pip install 'gcs-planner[dask]'; the same plan)")
    parser.add_argument("--force", action="store_true",
                        help="write the plan even if a pre-flight check fails (exit 1)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


#: plan.json's ``home_leg`` -> the legend line under the table.
_LENGTHS_LEGEND = {
    "planned": "planned km: what J counts, the flight home included; flown km: the waypoints "
               "flown after take-off",
    "appended for RTL": "planned km: what J counts (open routes); flown km: the waypoints "
                        "flown after take-off, RTL home leg included",
    "none": "planned km: what J counts (open routes); flown km: the waypoints flown after "
            "take-off",
}


def _table(record: PlanRecord) -> str:
    """The human summary printed on stdout (from the plan.json record)."""
    header = (f"{'vehicle':<12} {'autopilot':<10} {'tasks':>5} {'planned km':>10} "
              f"{'flown km':>8} {'flight min':>10} {'waypoints':>9} {'min clearance m':>15}")
    lines = [header]
    for v in record.vehicles:
        clear = "-" if v.min_clearance_m is None else f"{v.min_clearance_m:.1f}"
        minutes = "-" if v.flight_time_s is None else f"{v.flight_time_s / 60:.1f}"
        lines.append(f"{v.name:<12} {v.firmware:<10} {len(v.tasks):>5} "
                     f"{v.planned_length_m / 1000:>10.2f} {v.length_m / 1000:>8.2f} "
                     f"{minutes:>10} {v.waypoint_count:>9} {clear:>15}")
    lines.append(f"J = {record.J:.0f} m  total = {record.total_m / 1000:.2f} km  "
                 f"makespan = {record.makespan_m / 1000:.2f} km  (of planned km; "
                 f"{record.method}, alpha {record.alpha:g})")
    lines.append(_LENGTHS_LEGEND[record.home_leg])
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Plan, check, write; returns the exit code (0, or 1 when a check failed)."""
    from .mission import load_mission
    from .pipeline import check_out_dir, plan_mission, write_plan_dir

    out = Path(args.out)
    mission = load_mission(args.mission)
    check_out_dir(out, (mission.path, *mission.dem_files))
    result = plan_mission(mission, method=args.method, alpha=args.alpha, seed=args.seed,
                          time_limit=args.time_limit, frame=args.frame, end=args.end,
                          return_home=args.return_home, deconflict_mode=args.deconflict,
                          oracle_method=args.oracle, threads=args.threads,
                          scheduler=args.scheduler)
    passed = result.report.passed
    record = result.record(out, forced=args.force and not passed)
    if not passed and not args.force:
        sys.stdout.write(result.report.to_json() if args.json else result.report.to_text())
        n = len(result.report.failed())
        raise CheckFailed(f"{n} pre-flight check failure(s) (report above); nothing written "
                          f"to {out}; fix the mission, try --deconflict, or --force to write "
                          "it anyway")
    write_plan_dir(result, out, record)
    if args.json:
        sys.stdout.write(record.to_json())
    else:
        sys.stdout.write(_table(record))
        if not passed:
            sys.stdout.write(result.report.to_text())
    log(f"wrote {out}/ ({', '.join(f'{k} {v:.2f} s' for k, v in result.timings_s.items())})")
    if not passed:
        log("pre-flight checks FAILED; written anyway because of --force")
        return 1
    return 0


__all__ = ["HELP", "configure", "run"]

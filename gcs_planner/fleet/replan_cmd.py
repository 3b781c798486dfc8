"""``gcs-planner replan``: re-allocate what is left of a plan, from where the vehicles are.

::

    gcs-planner replan out/ --out out-r1/ --drop uav3 --link uav1=udpout:127.0.0.1:14550 ... --upload
    gcs-planner replan out/ --out out-r2/ --add-tasks new.yaml --cancel t07,t08   # progress.json

The vehicles' positions, current items and batteries come from the vehicles (``--link``,
as ``upload``) or, for those without a link, from the ``progress.json`` that ``monitor``
keeps (in OUT_DIR or a parent plan's directory); the tasks visited from both.  Every
unvisited task is re-allocated with the plan's planner and objective, the routes stitched
and checked as the vehicles will fly them, and NEW_DIR written (plan.json names OUT_DIR as
its parent).  ``--upload`` then sends only the missions that changed, each followed by a
set-current so that the vehicle carries on without landing; nothing is uploaded when a
check fails.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..errors import CheckFailed, GcsPlannerError, LinkError, MissionError

HELP = ("re-plan in flight: hand the unvisited tasks (and added ones) to the vehicles from "
        "where they are; check; write a new plan; upload only what changed")


def _names(values: list[str]) -> tuple[str, ...]:
    """``--drop a,b --drop c`` -> ("a", "b", "c")."""
    return tuple(n.strip() for v in values for n in v.split(",") if n.strip())


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner replan``."""
    parser.add_argument("plan", type=Path, metavar="OUT_DIR",
                        help="the plan the vehicles fly (plan or replan output directory)")
    parser.add_argument("--out", type=Path, required=True, metavar="NEW_DIR",
                        help="the new plan directory (created, or replaced if it holds an "
                             "earlier plan)")
    parser.add_argument("--drop", action="append", default=[], metavar="VEHICLE[,VEHICLE]",
                        help="vehicles that fly no more of the plan (lost, recalled); their "
                             "unvisited tasks go to the others; nothing is sent to them")
    parser.add_argument("--add-tasks", type=Path, metavar="FILE",
                        help="new tasks: YAML (a mission file's tasks: forms) or a GIS file "
                             "(GeoJSON, KML, Shapefile, GeoPackage, CSV)")
    parser.add_argument("--cancel", action="append", default=[], metavar="TASK[,TASK]",
                        help="tasks no longer to visit")
    parser.add_argument("--link", action="append", default=[], metavar="[VEHICLE=]CONN",
                        help="read the vehicles' state from them (and upload to them), as "
                             "gcs-planner upload; vehicles without one come from "
                             "progress.json")
    parser.add_argument("--sysid", action="append", default=[], metavar="VEHICLE=N",
                        help="MAVLink system id of a vehicle (default: plan.json's)")
    parser.add_argument("--progress", type=Path, metavar="FILE",
                        help="the monitor's progress.json (default: OUT_DIR's, or a parent "
                             "plan's)")
    parser.add_argument("--upload", action="store_true",
                        help="upload the changed missions with a set-current (needs --link)")
    parser.add_argument("--heartbeat-timeout", type=float, default=5.0, metavar="S",
                        help="seconds to wait for each linked vehicle's state (default 5)")
    parser.add_argument("--partial", action="store_true",
                        help="when the batteries left cannot last every remaining task, fly "
                             "without those that cost most to reach (listed; they stay "
                             "unvisited) instead of failing the endurance check")
    parser.add_argument("--force", action="store_true",
                        help="write NEW_DIR even if a check fails (exit 1; nothing uploaded)")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="MAVLink 2 signing secret (32 bytes, raw or 64 hex digits)")
    parser.add_argument("--gcs-sysid", type=int, default=255,
                        help="our own MAVLink system id (default 255)")
    parser.add_argument("--json", action="store_true", help="print the new plan.json, with replan.json under 'replan'")


def _table(result) -> str:
    """The human summary: one line per vehicle, then what happened."""
    lines = [f"{'vehicle':<10} {'state':<9} {'tasks':>5} {'before':>6} {'changed':<7} "
             f"{'set current':>11} {'flight min':>10} {'endurance min':>13}  note"]
    for v in result.vehicles:
        path = result.report.paths.get(v.name)
        flight = "-" if path is None else f"{path.duration_s / 60:.1f}"
        left = "-" if v.endurance_left_s is None else f"{v.endurance_left_s / 60:.1f}"
        state = "flying" if v.now.airborne else "ground"
        current = "-" if v.set_current is None else str(v.set_current)
        lines.append(f"{v.name:<10} {state:<9} {len(v.tasks):>5} {len(v.remaining_before):>6} "
                     f"{'yes' if v.changed else 'no':<7} {current:>11} {flight:>10} "
                     f"{left:>13}  {v.note}")
    for name, why in result.dropped.items():
        lines.append(f"{name:<10} {'out':<9} {'-':>5} {'-':>6} {'-':<7} {'-':>11} {'-':>10} "
                     f"{'-':>13}  {why}")
    out = f", {len(result.left_out)} left out ({', '.join(result.left_out)})" \
        if result.left_out else ""
    lines.append(f"{len(result.visited)} tasks visited, "
                 f"{len(result.remaining) - len(result.left_out)} re-allocated "
                 f"({result.changes.describe()}){out}; J = {result.objective['J']:.0f} m, "
                 f"makespan {result.objective['makespan_m'] / 1000:.2f} km of what is left")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Re-plan, check, write, upload; the exit code (0, 1 a check or upload failed)."""
    from ..mavlink.link import load_signing_key
    from ..mavlink.upload import UploadOptions
    from ..mavlink.upload_cmd import resolve_jobs
    from ..mission import load_tasks
    from ..pipeline import check_out_dir
    from .plandir import find_progress, load_plan_dir, read_progress
    from .replan import (
        Changes,
        replan,
        replan_summary,
        state_from_progress,
        state_from_telemetry,
        upload_changed,
        write_replan_dir,
    )
    from .telemetry import snapshot

    t_start = time.perf_counter()
    if args.upload and not args.link:
        raise GcsPlannerError("--upload needs --link (where to reach the vehicles)")
    plan = load_plan_dir(args.plan)
    if args.out.resolve() == args.plan.resolve():
        raise MissionError(f"--out {args.out}: is the plan being re-planned; give a new "
                           "directory")
    check_out_dir(args.out, (args.plan, plan.mission.path, *plan.mission.dem_files))
    changes = Changes(drop=_names(args.drop), cancel=_names(args.cancel),
                      add_tasks=tuple(load_tasks(args.add_tasks)) if args.add_tasks else ())
    progress_path = args.progress or find_progress(plan)
    states = {}
    visited: dict[str, set[str]] = {}
    if progress_path is not None:
        for entry in read_progress(progress_path):
            now = state_from_progress(entry)
            states[now.name] = now
            visited[now.name] = now.visited
    links: dict[str, tuple[str, int]] = {}
    if args.link:
        jobs, _ = resolve_jobs(args.plan, args.link, args.sysid)
        links = {j.vehicle: (j.link, j.sysid) for j in jobs}
        live = [(name, device, sysid) for name, (device, sysid) in links.items()
                if name not in changes.drop]
        key = load_signing_key(args.signing_key) if args.signing_key else None
        options = UploadOptions(gcs_sysid=args.gcs_sysid, signing_key=key)
        telemetry = snapshot(live, options, timeout_s=args.heartbeat_timeout)
        now_s = time.monotonic()
        for name, tel in telemetry.items():
            state = state_from_telemetry(tel, now_s, lost_after_s=args.heartbeat_timeout)
            state.visited = visited.get(name, set())
            if name in states:
                state.plan = states[name].plan
            states[name] = state
    elif progress_path is None:
        raise GcsPlannerError(f"{plan.path}: no progress.json here or in a parent plan, and "
                              "no --link: run 'gcs-planner monitor' while the vehicles fly, "
                              "or give --link to read them")
    gathered = time.perf_counter()
    result = replan(plan, states, changes, partial=args.partial)
    planned = time.perf_counter()
    passed = result.report.passed
    if not passed and not args.force:
        sys.stdout.write(result.report.to_text())
        hint = ""
        if set(result.fits_without) == set(result.remaining):
            hint = (f"; the batteries left last none of the {len(result.remaining)} tasks "
                    "left: bring the vehicles home (--partial sends them home)")
        elif result.fits_without:
            left = ",".join(result.fits_without)
            hint = (f"; the batteries left do not last every task: without {left} every "
                    f"check passes (--cancel {left}, or --partial)")
        raise CheckFailed(f"{len(result.report.failed())} check failure(s) (report above); "
                          f"nothing written to {args.out} and nothing uploaded{hint}; "
                          "--force to write it anyway")
    record = write_replan_dir(result, args.out)
    sys.stdout.write(json.dumps({**record.to_dict(), "replan": replan_summary(result)}, indent=2)
                     + "\n" if args.json else _table(result))
    for f in result.traffic:
        print(f"gcs-planner replan: WARNING: {f.message}", file=sys.stderr)
    if result.left_out:
        print(f"gcs-planner replan: left out (no battery for them): "
              f"{', '.join(result.left_out)}; they stay unvisited", file=sys.stderr)
    print(f"gcs-planner replan: wrote {args.out}/ (state {gathered - t_start:.2f} s, re-plan "
          f"{planned - gathered:.2f} s: "
          + ", ".join(f"{k} {v:.2f} s" for k, v in result.timings_s.items()) + ")",
          file=sys.stderr, flush=True)
    if not passed:
        print("gcs-planner replan: checks FAILED; written because of --force, not uploaded",
              file=sys.stderr)
        return 1
    if not args.upload:
        return 0
    missing = [v.name for v in result.changed if v.name not in links]
    if missing:
        print(f"gcs-planner replan: not uploading {', '.join(missing)} (no --link for them)",
              file=sys.stderr)
    key = load_signing_key(args.signing_key) if args.signing_key else None
    results = upload_changed(result, args.out, links,
                             UploadOptions(gcs_sysid=args.gcs_sysid, signing_key=key))
    for r in results:
        print(r.line())
    failed = [r.vehicle for r in results if not r.ok]
    if failed:
        raise LinkError(f"upload failed for {', '.join(failed)}; the others carry on with "
                        f"their new missions ({args.out}/upload.json)")
    return 0

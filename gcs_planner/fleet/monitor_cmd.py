"""``gcs-planner monitor``: watch the vehicles fly a plan, alarm, keep ``progress.json``.

::

    gcs-planner monitor out/ --link uav1=udpout:127.0.0.1:14550 --link uav2=udpout:127.0.0.1:14560
    gcs-planner monitor out/ --link udpin:0.0.0.0:14550 --json --until-done

Links and system ids as ``gcs-planner upload``.  On a terminal: one live line per vehicle,
redrawn, with the events above it; into a file or a pipe: one line per event; ``--json``:
one JSON object per event.  ``OUT_DIR/progress.json`` is rewritten (atomically) every
second: what each vehicle has visited, where it was last, its state.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..errors import GcsPlannerError

HELP = ("watch the vehicles fly a plan: live status, events, alarms (lost, stuck, off "
        "route, battery, separation), progress.json")

#: Wall seconds between progress.json rewrites and between redraws of the live lines.
PROGRESS_EVERY_S = 1.0
REDRAW_EVERY_S = 0.5
STEP_S = 0.05


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner monitor``."""
    parser.add_argument("plan", type=Path, metavar="OUT_DIR",
                        help="the plan the vehicles fly (a plan or replan output directory)")
    parser.add_argument("--link", action="append", default=[], metavar="[VEHICLE=]CONN",
                        required=True,
                        help="pymavlink connection string, for one vehicle (VEHICLE=CONN) or "
                             "for all others (repeatable; as gcs-planner upload)")
    parser.add_argument("--sysid", action="append", default=[], metavar="VEHICLE=N",
                        help="MAVLink system id of a vehicle (default: plan.json's)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object per event instead of lines")
    parser.add_argument("--lost-after", type=float, default=5.0, metavar="S",
                        help="a vehicle silent this long is lost (default 5 s)")
    parser.add_argument("--stuck-after", type=float, default=30.0, metavar="S",
                        help="in the air and not 10 m further in S s of flight (vehicle "
                             "clock) outside a planned hold: stuck (default 30)")
    parser.add_argument("--max-cross-track", type=float, default=50.0, metavar="M",
                        help="farther than this from the leg being flown: off route "
                             "(default 50 m)")
    parser.add_argument("--conflict-horizon", type=float, default=30.0, metavar="S",
                        help="look this far ahead (vehicle seconds) for separation "
                             "conflicts at the present velocities (default 30)")
    parser.add_argument("--task-radius", type=float, default=5.0, metavar="M",
                        help="a reported position this close to a task visits it (default 5)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="stop after S seconds (default: Ctrl-C or --until-done)")
    parser.add_argument("--until-done", action="store_true",
                        help="stop once every vehicle has flown and landed or is lost; exit "
                             "1 if a task was left unvisited")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="MAVLink 2 signing secret (32 bytes, raw or 64 hex digits)")
    parser.add_argument("--gcs-sysid", type=int, default=255,
                        help="our own MAVLink system id (default 255)")


class _Screen:
    """The live lines on a terminal: events scroll above, the block is redrawn in place."""

    def __init__(self, stream) -> None:
        self.stream, self.drawn = stream, 0

    def clear(self) -> None:
        if self.drawn:
            self.stream.write(f"\x1b[{self.drawn}F\x1b[J")
            self.drawn = 0

    def event(self, line: str) -> None:
        self.clear()
        self.stream.write(line + "\n")

    def draw(self, lines: list[str]) -> None:
        self.clear()
        self.stream.write("".join(line + "\n" for line in lines))
        self.stream.flush()
        self.drawn = len(lines)


def run(args: argparse.Namespace) -> int:
    """Monitor until Ctrl-C, ``--duration`` or ``--until-done``."""
    from ..mavlink.link import load_signing_key
    from ..mavlink.upload import UploadOptions
    from ..mavlink.upload_cmd import resolve_jobs
    from ..terrain import load_terrain
    from .monitor import Monitor, MonitorOptions
    from .plandir import load_plan_dir
    from .telemetry import FleetLinks

    if args.duration is not None and not args.duration > 0:
        raise GcsPlannerError(f"--duration {args.duration}: give a positive number of seconds")
    options = MonitorOptions(lost_after_s=args.lost_after, stuck_after_s=args.stuck_after,
                             max_cross_track_m=args.max_cross_track,
                             conflict_horizon_s=args.conflict_horizon,
                             task_radius_m=args.task_radius)
    plan = load_plan_dir(args.plan)
    jobs, skipped = resolve_jobs(args.plan, args.link, args.sysid)
    if skipped:
        print(f"gcs-planner monitor: not watching {', '.join(skipped)} (no --link for them)",
              file=sys.stderr)
    key = load_signing_key(args.signing_key) if args.signing_key else None
    link_options = UploadOptions(gcs_sysid=args.gcs_sysid, signing_key=key)
    terrain = load_terrain(plan.mission.dem_files)
    screen = _Screen(sys.stdout) if sys.stdout.isatty() and not args.json else None

    def emit(event) -> None:
        if args.json:
            sys.stdout.write(json.dumps(event.to_json()) + "\n")
            sys.stdout.flush()
        elif screen is not None:
            screen.event(event.line())
        else:
            sys.stdout.write(event.line() + "\n")
            sys.stdout.flush()

    with FleetLinks([(j.vehicle, j.link, j.sysid) for j in jobs], link_options,
                    lost_after_s=args.lost_after) as links:
        monitor = Monitor(plan, links, terrain, options, emit)
        print(f"gcs-planner monitor: watching {len(monitor.tracks)} vehicles of {plan.path}; "
              f"progress in {plan.path / 'progress.json'}", file=sys.stderr, flush=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        next_progress = next_draw = 0.0
        try:
            while end is None or time.monotonic() < end:
                now = time.monotonic()
                monitor.step(now)
                if now >= next_progress:
                    monitor.write_progress(now)
                    next_progress = now + PROGRESS_EVERY_S
                if screen is not None and now >= next_draw:
                    screen.draw(monitor.status_lines(now))
                    next_draw = now + REDRAW_EVERY_S
                if args.until_done and monitor.done():
                    break
                time.sleep(STEP_S)
        except KeyboardInterrupt:
            pass
        monitor.step()
        monitor.write_progress()
        if screen is not None:
            screen.draw(monitor.status_lines())
    unvisited = monitor.unvisited()
    lost = [n for n, t in monitor.tracks.items() if t.state == "lost"]
    verdict = (f"{len(monitor.tasks) - len(unvisited)}/{len(monitor.tasks)} tasks visited"
               + (f"; not visited: {', '.join(unvisited)}" if unvisited else "")
               + (f"; lost: {', '.join(lost)}" if lost else ""))
    print(f"gcs-planner monitor: {verdict}", file=sys.stderr, flush=True)
    return 1 if args.until_done and unvisited else 0

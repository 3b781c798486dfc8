"""The ``gcs-planner`` command: one entry point, one subcommand per job.

Each subcommand lives in its own module exposing ``HELP`` (one line), ``configure(parser)``
(adds its arguments) and ``run(args) -> int`` (the exit code).  Command modules import their
heavy dependencies inside ``run`` so that ``gcs-planner --help`` stays fast.

Exit codes: 0 success; 1 a check or upload failed; 2 bad input or usage.  User errors
(:class:`~gcs_planner.errors.GcsPlannerError`) become one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import GcsPlannerError

# (subcommand, module) in the order shown by --help.
COMMANDS: tuple[tuple[str, str], ...] = (
    ("plan", "gcs_planner.plan_cmd"),
    ("check", "gcs_planner.check_cmd"),
    ("upload", "gcs_planner.mavlink.upload_cmd"),
    ("fake-autopilot", "gcs_planner.mavlink.fake_cmd"),
    ("monitor", "gcs_planner.fleet.monitor_cmd"),
    ("replan", "gcs_planner.fleet.replan_cmd"),
    ("bench", "gcs_planner.bench"),
    ("prepare", "gcs_planner.prepare_cmd"),
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand configured."""
    parser = argparse.ArgumentParser(
        prog="gcs-planner",
        description="Terrain-aware mission planning for teams of UAVs.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS:
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.configure(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except GcsPlannerError as exc:
        print(f"gcs-planner {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"gcs-planner {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""``gcs-planner check``: pre-flight safety checks of what is about to be flown.

::

    gcs-planner check out/                       # every vehicle of a planned mission
    gcs-planner check survey.waypoints --dem dem/jacksboro.tif [--mission missions/x.yaml]
    gcs-planner check survey.plan                 # no DEM: every check that needs no terrain

Prints one line per finding and a verdict on stdout (``--json`` for machines), writes an
altitude profile PNG per vehicle (terrain under the path, flight altitude, clearance floor)
next to the mission files or into ``--plots DIR``, and exits 0 only when every check passes
(1 when one fails, 2 on bad input).  Without ``--mission`` the clearance floor is
:data:`~gcs_planner.checks.DEFAULT_MIN_CLEARANCE_M`; without a DEM the report's first line
says that the terrain was not checked (and no profile is drawn).
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import MissionError, MissionFileError
from .items import FLIGHT_MODELS, Firmware

if TYPE_CHECKING:
    from .checks import CheckReport
    from .mission import Mission
    from .flight import FlownPath, Resume, VehicleMission
    from .plan_record import TaskRecord
    from .terrain import Terrain

HELP = "pre-flight checks of planned or foreign missions (.waypoints / .plan) over a DEM"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner check``."""
    parser.add_argument("targets", nargs="+", metavar="TARGET",
                        help="an output directory of `gcs-planner plan` (read through its "
                             "plan.json), or .waypoints / .plan files (one per vehicle)")
    parser.add_argument("--dem", type=Path, help="the DEM (default: the mission's, or the "
                        "one plan.json names; none: the terrain is not checked)")
    parser.add_argument("--mission", type=Path, help="the mission YAML: safety height, "
                        "ceiling, no-fly zones, tasks, vehicle limits, separation minima")
    parser.add_argument("--vehicle", help="the mission's vehicle flying a single file "
                        "(default: the file name without its suffix)")
    parser.add_argument("--vehicle-type", choices=FLIGHT_MODELS,
                        help="the flight model (ArduCopter, ArduPlane, QuadPlane semantics); "
                             "default: the file's vehicle type (a .plan's vehicleType), else "
                             "copter")
    parser.add_argument("--firmware", choices=Firmware.names(),
                        help="whose rules the flight model follows (ArduPilot, PX4); default: "
                             "the file's (a .plan's firmwareType), else ardupilot")
    parser.add_argument("--min-clearance", type=float, metavar="M",
                        help="minimum terrain clearance (default: the mission's "
                             "safety_height_m minus --tolerance, else 20 m)")
    parser.add_argument("--tolerance", type=float, default=1.0, metavar="M",
                        help="slack under the safety height for the default minimum (1 m)")
    parser.add_argument("--task-radius", type=float, default=5.0, metavar="M",
                        help="a task is visited by a waypoint this close (5 m)")
    parser.add_argument("--time-step", type=float, default=0.5, metavar="S",
                        help="clock step of the separation check (0.5 s)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    plots = parser.add_mutually_exclusive_group()
    plots.add_argument("--plots", type=Path, metavar="DIR",
                       help="write the altitude profile PNGs here (default: beside the files)")
    plots.add_argument("--no-plots", action="store_true", help="write no PNG")


def run(args: argparse.Namespace) -> int:
    """Run the checks; 0 when all pass, 1 when one fails (GcsPlannerError -> 2)."""
    from .checks import run_checks
    from .mission import load_mission

    for name, zero_ok in (("min_clearance", True), ("tolerance", True),
                          ("task_radius", False), ("time_step", False)):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and (value > 0 or zero_ok and value == 0)):
            raise MissionError(f"--{name.replace('_', '-')} {value}: give a positive number "
                               "of metres (seconds for --time-step)")
    targets = [Path(t) for t in args.targets]
    if len(targets) == 1 and targets[0].is_dir():
        # plan.json carries the start delays of `plan --deconflict delay`; a re-plan's, the
        # tasks left to visit and where each vehicle picks its new mission up in the air.
        files, dem, mission_path, delays, resumes, tasks = _read_plan_json(targets[0])
    else:
        for t in targets:
            if t.is_dir():
                raise MissionFileError(f"{t}: a directory among several targets; give one "
                                       "output directory, or mission files only")
        files, dem, mission_path = [(t.stem, t) for t in targets], None, None
        delays, resumes, tasks = {}, {}, None
    mission_path = args.mission or mission_path
    mission = load_mission(mission_path) if mission_path is not None else None
    if mission is not None and tasks is not None:
        from dataclasses import replace

        from .mission import Task

        mission = replace(mission, tasks=tuple(Task(t.name, t.lat, t.lon) for t in tasks))
    dem = args.dem or dem or (mission.dem_files if mission is not None else None)
    if args.vehicle is not None:
        if len(files) != 1:
            raise MissionError("--vehicle names the vehicle of a single mission file; "
                               f"{len(files)} were given")
        files = [(args.vehicle, files[0][1])]
    missions = _read_missions(files, mission, delays, args.vehicle_type, resumes,
                              args.firmware)
    terrain = _flown_area(dem, missions, mission) if dem is not None else None
    report = run_checks(missions, terrain, mission, min_clearance_m=args.min_clearance,
                        tolerance_m=args.tolerance, task_radius_m=args.task_radius,
                        time_step_s=args.time_step)
    if not args.no_plots and terrain is not None:
        written = write_profiles(report, missions, mission, args.plots)
        for path in written:
            print(f"gcs-planner check: wrote {path}", file=sys.stderr)
    sys.stdout.write(report.to_json() if args.json else report.to_text())
    return 0 if report.passed else 1


def _flown_area(dem: Path | list[Path] | tuple[Path, ...], missions: list[VehicleMission],
                mission: Mission | None) -> Terrain:
    """The DEM around what is checked (the items' positions and the mission's points, with
    the planner's margin): a flight in a corner of a tile, or of a mosaic, reads that corner."""
    import numpy as np

    from .area import points_bounds
    from .terrain import open_dem

    source = open_dem(dem)
    points = [(it.lat_deg, it.lon_deg) for vm in missions for it in vm.items
              if it.has_position]
    if mission is not None:
        points += [(p.lat_deg, p.lon_deg) for p in (*mission.vehicles, *mission.tasks)]
    lat, lon = np.array(points, dtype=float).reshape(-1, 2).T
    return source.read(points_bounds(source, lat, lon))[0]


def _read_plan_json(out_dir: Path) -> tuple[list[tuple[str, Path]], Path | list[Path] | None,
                                             Path | None, dict[str, float],
                                             dict[str, Resume], tuple[TaskRecord, ...] | None]:
    """(vehicle, file) pairs, DEM (a list: its tiles), mission, start delays, resume points
    and tasks (a re-plan's: those it visits; None: the mission's) named by
    ``out_dir/plan.json``."""
    from .plan_record import PLAN_JSON, PlanRecord

    if not (out_dir / PLAN_JSON).is_file():
        raise MissionFileError(f"{out_dir}: no {PLAN_JSON}; give a directory written by "
                               "`gcs-planner plan`, or mission files with --dem")
    record = PlanRecord.read(out_dir)
    files = [(v.name, record.mission_file(v)) for v in record.vehicles]
    delays = {v.name: float(v.start_delay_s) for v in record.vehicles
              if v.start_delay_s is not None}
    resumes = {v.name: v.resume for v in record.vehicles if v.resume is not None}
    dem = record.dem_paths
    return (files, dem[0] if len(dem) == 1 else dem or None, record.mission_path, delays,
            resumes, record.tasks)


def _read_missions(files: list[tuple[str, Path]], mission: Mission | None,
                   delays: dict[str, float], model: str | None = None,
                   resumes: dict[str, Resume] | None = None,
                   firmware: str | None = None) -> list[VehicleMission]:
    from dataclasses import replace

    from .missionfiles import read_mission_file
    from .flight import VehicleMission, flight_model_of

    known = {v.name: v for v in mission.vehicles} if mission is not None else {}
    missions = []
    for name, path in files:
        vehicle = known.get(name)
        if mission is not None and vehicle is None:
            print(f"gcs-planner check: {path}: vehicle '{name}' is not in {mission.path}: "
                  "default speeds and no endurance limits (use --vehicle NAME)", file=sys.stderr)
        if vehicle is not None and name in delays:
            vehicle = replace(vehicle, start_delay_s=delays[name])
        # A .plan's own geofence is checked with (not instead of) the mission's zones.
        read = read_mission_file(path)
        missions.append(VehicleMission(name, read.items, vehicle=vehicle, source=path,
                                       fence=read.fence, warnings=read.warnings,
                                       model=model or flight_model_of(read.vehicle_type),
                                       resume=(resumes or {}).get(name),
                                       firmware=firmware or (read.firmware.value
                                                             if read.firmware else None)))
    return missions


def write_profiles(report: CheckReport, missions: list[VehicleMission], mission: Mission | None,
                   plots_dir: Path | None) -> list[Path]:
    """One altitude profile PNG per flown vehicle; returns the files written.

    Parameters
    ----------
    report : CheckReport
        Its flown paths and clearance floor.
    missions : list of VehicleMission
        Their ``source`` decides where a PNG goes when ``plots_dir`` is None.
    mission : Mission, optional
        Adds the ceiling and the max-AGL line.
    plots_dir : Path, optional
        Directory for the PNGs (created); default beside each mission file.
    """
    if plots_dir is not None:
        plots_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for vm in missions:
        path = report.paths.get(vm.name)
        if path is None:
            continue
        folder = plots_dir if plots_dir is not None else (
            vm.source.parent if vm.source is not None else Path.cwd())
        dest = folder / f"{vm.name}.profile.png"
        written.append(_plot_profile(path, report, mission, dest))
    return written


def _plot_profile(path: FlownPath, report: CheckReport, mission: Mission | None,
                  dest: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .atomic import write_bytes_atomic
    from .flight import CRUISE

    step = np.hypot(np.diff(path.x_m), np.diff(path.y_m))
    dist_km = np.concatenate(([0.0], np.cumsum(step))) / 1000.0
    ground = path.ground_m
    floor = ground + report.min_clearance_m
    fig, ax = plt.subplots(figsize=(12.5, 4.5), dpi=110)
    base = np.nanmin(ground) - 20 if np.isfinite(ground).any() else np.nanmin(path.z_m) - 20
    ax.fill_between(dist_km, base, ground, color="#b08d57", alpha=0.6, label="terrain (DEM)")
    ax.plot(dist_km, floor, "--", color="#d2691e", lw=1,
            label=f"clearance floor ({report.min_clearance_m:.0f} m above ground)")
    if mission is not None:
        ax.plot(dist_km, ground + mission.max_agl_m, ":", color="grey", lw=1,
                label=f"max AGL {mission.max_agl_m:.0f} m")
        if mission.ceiling_amsl_m is not None:
            ax.axhline(mission.ceiling_amsl_m, color="purple", lw=1, ls="-.",
                       label=f"ceiling {mission.ceiling_amsl_m:.0f} m AMSL")
    ax.plot(dist_km, path.z_m, color="#1f5fbf", lw=1.6, label="flight altitude")
    low = (path.z_m < floor) & np.isin(path.seg_kind[path.seg], (CRUISE,))
    if low.any():
        ax.plot(dist_km[low], path.z_m[low], ".", color="red", ms=3, label="below the floor")
    ends = path.seg_ends()[path.seg_kind == CRUISE]
    ax.plot(dist_km[ends], path.z_m[ends], "o", color="#1f5fbf", ms=3)
    for k in ends[:: max(1, ends.size // 40)]:
        ax.annotate(str(path.seg_item[path.seg[k]]), (dist_km[k], path.z_m[k]), fontsize=6,
                    xytext=(0, 4), textcoords="offset points", ha="center")
    clear = path.agl_m[np.isin(path.seg_kind[path.seg], (CRUISE,))]
    lowest = np.nanmin(clear) if np.isfinite(clear).any() else math.nan
    ax.set_title(f"{path.name}: altitude profile ({path.length_m / 1000:.2f} km, "
                 f"{path.duration_s / 60:.1f} min, lowest clearance {lowest:.1f} m)")
    ax.set_xlabel("distance flown over the ground (km)")
    ax.set_ylabel("altitude AMSL (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0))
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return write_bytes_atomic(dest, buf.getvalue())

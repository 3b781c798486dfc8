"""``gcs-planner plan``: mission file + DEM -> checked, terrain-safe missions for every vehicle.

The whole chain of docs/architecture.md, in one direction: load the mission, the terrain and
the configuration space, place the points, compute the distance oracle, solve the allocation
and ordering (the paper's Iterative Exchange by default), stitch each route into safe
waypoints, turn them into mission items, run the pre-flight checks, and only then write the
output directory -- atomically, so that a failed run leaves a previous output untouched.

Written into ``--out``::

    <vehicle>.waypoints   QGC WPL 110 mission (home, takeoff, waypoints, RTL/LAND)
    <vehicle>.plan        QGroundControl plan with the no-fly zones as exclusion fences
                          (items and firmwareType for the vehicle's ``firmware``)
    plan.json             what was planned from what (read by ``gcs-planner check out/``)
    checks.txt/.json      the pre-flight check report
    routes.geojson        routes and tasks for any GIS viewer
    routes.kml            the same for Google Earth: a folder per vehicle, 3D routes, no-fly zones
    routes.png            bird's-eye map over a hillshade of the DEM
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import CheckFailed, MissionError

if TYPE_CHECKING:
    from .checks import CheckReport, VehicleMission
    from .mission import Mission
    from .oracle import DistanceOracle
    from .planners import Solution
    from .space import ConfigSpace
    from .stitch import StitchedRoute
    from .terrain import Terrain

HELP = ("plan terrain-safe missions for every vehicle of a mission file and write "
        ".waypoints/.plan files, plan.json, routes.geojson, routes.kml and routes.png")

#: How much longer than the shortest the flight home of an open route (flown for its RTL,
#: counted in no length) may be, when a coarse oracle computes it: a weighted A* search that
#: is hundreds of times smaller on a leg across a whole tile.
HOME_LEG_SLACK = 0.05

PLAN_FORMAT = "gcs-planner-plan"
PLAN_VERSION = 1


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner plan``."""
    parser.add_argument("mission", type=Path, help="mission file (YAML)")
    parser.add_argument("--out", type=Path, required=True,
                        help="output directory (created, or replaced if it holds an earlier plan)")
    parser.add_argument("--method", default="exchange",
                        help="planner (default: exchange, the paper's Iterative Exchange)")
    parser.add_argument("--alpha", type=float, default=None,
                        help="weight of total length vs makespan, 0..1 (default: the mission's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of randomised planners")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="seconds the planner may keep improving after its local optimum")
    parser.add_argument("--frame", choices=("relative", "amsl", "terrain"), default="relative",
                        help="altitude frame of the mission items (default: relative to home)")
    parser.add_argument("--end", choices=("rtl", "land", "none"), default="rtl",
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
    parser.add_argument("--force", action="store_true",
                        help="write the plan even if a pre-flight check fails (exit 1)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


@dataclass
class PlanResult:
    """Everything :func:`plan_mission` computed, before anything is written."""

    mission: Mission
    terrain: Terrain                # what the legs were checked against (native DEM)
    space: ConfigSpace              # the planning grid
    oracle: DistanceOracle
    solution: Solution
    routes: list[StitchedRoute]
    missions: list[VehicleMission]
    delays_s: dict[str, float]
    layers_m: dict[str, float]      # altitude layer of each deconflicted vehicle
    report: CheckReport
    closed: bool
    fly_home: bool
    timings_s: dict[str, float]


def _log(message: str) -> None:
    print(f"gcs-planner plan: {message}", file=sys.stderr, flush=True)


def plan_mission(mission: Mission, *, method: str = "exchange", alpha: float | None = None,
                 seed: int = 0, time_limit: float | None = None, frame: str = "relative",
                 end: str = "rtl", return_home: bool = False,
                 deconflict_mode: str | None = None, oracle_method: str = "auto") -> PlanResult:
    """Run the planning chain on a mission file (nothing is written).

    Parameters
    ----------
    mission : Mission
        The loaded mission file (:func:`gcs_planner.mission.load_mission`).
    method, alpha, seed, time_limit
        As :func:`gcs_planner.planners.solve` (``alpha`` defaults to the mission's).
    frame, end
        As :func:`gcs_planner.missionfiles.route_items`.  The ``terrain`` frame also stitches
        terrain-following legs (far fewer waypoints); PX4 vehicles refuse it.
    return_home : bool
        Closed routes (also when the mission sets ``return_home: true``).
    deconflict_mode : {"layers", "delay"}, optional
        Applied when the separation check fails; the checks are then run again.
    oracle_method : {"auto", "exact", "coarse"}
        As :func:`gcs_planner.oracle.compute_oracle`; with estimated distances the legs
        flown get exact paths and J is recomputed on them.

    Returns
    -------
    PlanResult

    Raises
    ------
    MissionError
        A bad option, or ``frame="terrain"`` with a PX4 vehicle (checked before anything
        is loaded or planned).
    GcsPlannerError
        Any other bad input or infeasible plan, with a one-line message.
    """
    from .checks import VehicleMission, deconflict, run_checks
    from .missionfiles import route_items
    from .mission import locate_points, no_fly_xy
    from .oracle import UnreachableError, compute_oracle, flown_pairs
    from .planners import solve
    from .planners.objective import evaluate
    from .space import build_space
    from .stitch import stitch_routes
    from .area import AreaOfInterest
    from .terrain import open_dem

    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal t0
        now = time.perf_counter()
        timings[stage] = timings.get(stage, 0.0) + now - t0
        t0 = now

    if alpha is not None and not (math.isfinite(alpha) and 0.0 <= alpha <= 1.0):
        raise MissionError(f"--alpha {alpha}: must be a number in 0..1")
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise MissionError(f"--time-limit {time_limit}: must be a positive number of seconds")
    px4 = [v.name for v in mission.vehicles if v.firmware == "px4"]
    if frame == "terrain" and px4:
        # PX4 rejects MAV_FRAME_GLOBAL_TERRAIN_ALT items on upload (missionfiles.layout, "Frames").
        who = f"vehicle {px4[0]} runs" if len(px4) == 1 else f"vehicles {', '.join(px4)} run"
        raise MissionError(f"--frame terrain: {mission.path}: {who} PX4 (firmware: px4), which "
                           "rejects terrain-frame mission items; use --frame relative or amsl")
    alpha = mission.alpha if alpha is None else float(alpha)
    labels = ([f"start of vehicle {v.name}" for v in mission.vehicles]
              + [f"task {t.name}" for t in mission.tasks])
    closed = bool(return_home or mission.return_home)
    # RTL flies straight home at the current altitude, over whatever lies between: a mission
    # ending in RTL gets the terrain-safe home leg as waypoints even when the routes were
    # optimised open (it then just does not count in J).
    fly_home = closed or end == "rtl"
    # Only the mission's area of the DEM is read (gcs_planner.area), larger if a path needs.
    area = AreaOfInterest(open_dem(mission.dem_files), mission)
    while True:
        # Legs are checked against the DEM at its native resolution, as `check` does; a
        # coarser planning grid is derived from the same read (its peaks from that grid).
        terrain, native = area.read(mission.resolution_m)
        space = build_space(terrain, safety_height_m=mission.safety_height_m,
                            no_fly=no_fly_xy(mission, terrain),
                            ceiling_amsl_m=mission.ceiling_amsl_m)
        points_xy, _ = locate_points(mission, terrain, space)
        lap("load")
        _log(f"{mission.name}: {len(mission.vehicles)} vehicles, {len(mission.tasks)} tasks on "
             f"{terrain}")
        try:
            oracle = compute_oracle(space, points_xy, labels, method=oracle_method)
        except UnreachableError:
            if not area.widen(terrain):
                raise
            _log("points are not joined in the area read: reading a larger one")
            continue
        finally:
            lap("oracle")
        if area.fits(terrain, oracle.reach_m()):
            solution = solve(oracle.dist, len(mission.vehicles), alpha=alpha, method=method,
                             seed=seed, time_limit=time_limit, closed=closed)
            lap("solve")
            # A coarse oracle's D holds estimates: the legs flown get exact paths, and J the
            # lengths of those (the plan's J is then what is flown).
            oracle.make_exact(flown_pairs(solution.routes, closed=closed))
            if fly_home and not closed:  # flown home for the RTL, counted nowhere
                oracle.make_paths([(r[-1], k) for k, r in enumerate(solution.routes) if r],
                                  within=HOME_LEG_SLACK)
            lap("oracle")
            if area.fits(terrain, oracle.reach_m()):
                break
        _log("a shortest path reaches the edge of the area read: reading a larger one")
    if not oracle.exact:
        J, total, makespan, lengths = evaluate(oracle.dist, solution.routes, alpha, closed)
        solution = replace(solution, objective=J, total=total, makespan=makespan,
                           lengths=lengths)
    _log(f"{method}: J = {solution.objective:.0f} m in {timings['solve']:.2f} s")

    def stitched(layers_m: dict[str, float] | None = None) -> tuple[list, list]:
        routes = stitch_routes(oracle, space, solution, mission, closed=fly_home,
                               terrain=native, follow_terrain=frame == "terrain",
                               layers_m=layers_m)
        missions = [VehicleMission(name=r.vehicle.name, vehicle=r.vehicle,
                                   items=route_items(r.waypoints, frame=frame, end=end,
                                                     speed_mps=r.vehicle.speed_mps,
                                                     firmware=r.vehicle.firmware))
                    for r in routes]
        return routes, missions

    routes, missions = stitched()
    lap("stitch")
    report = run_checks(missions, native, mission)
    delays = {v.name: float(v.start_delay_s) for v in mission.vehicles}
    layers: dict[str, float] = {}
    if deconflict_mode is not None and report.failed("separation"):
        _log(f"separation conflicts: deconflicting by {deconflict_mode}")
        resolved, delays = deconflict(missions, native, mission, deconflict_mode)
        if deconflict_mode == "layers":
            # A layer shifts every altitude, which may break max_agl_m where the route was
            # already high over a valley: re-stitch those vehicles on their layer instead.
            layers = layer_offsets(missions, resolved)
            routes, missions = stitched(layers)
        else:
            missions = resolved
        report = run_checks(missions, native, mission)
    lap("checks")
    return PlanResult(mission=mission, terrain=native, space=space, oracle=oracle,
                      solution=solution, routes=routes,
                      missions=missions, delays_s=delays, layers_m=layers, report=report,
                      closed=closed, fly_home=fly_home, timings_s=timings)


def layer_offsets(before: Sequence[VehicleMission],
                  after: Sequence[VehicleMission]) -> dict[str, float]:
    """Altitude layer (m) that :func:`gcs_planner.checks.deconflict` gave each vehicle.

    Read from the first go-to item (take-off or waypoint) after home, which ``layers``
    raises like every flown altitude.
    """
    from . import items as mi

    def first_alt(vm: VehicleMission) -> float | None:
        for it in vm.items[1:]:
            if it.command in (mi.Command.NAV_TAKEOFF, mi.Command.NAV_WAYPOINT):
                return float(it.alt_m)
        return None

    out = {}
    for old, new in zip(before, after):
        a, b = first_alt(old), first_alt(new)
        if a is not None and b is not None and abs(b - a) > 1e-3:
            out[new.name] = round(b - a, 3)
    return out


def _summary(result: PlanResult, out: Path, *, method: str, seed: int, frame: str, end: str,
             forced: bool) -> dict[str, Any]:
    """The plan.json document (paths relative to the output directory).

    Two lengths per vehicle: ``planned_length_m`` is the route in the distance oracle D,
    what ``J``, ``total_m`` and ``makespan_m`` add up (open routes unless ``closed``);
    ``length_m`` is the 3D length of the written waypoints, i.e. what the vehicle flies
    after its take-off climb, the home leg stitched for RTL included.  ``flight_time_s`` is
    the checker's flight model (:func:`gcs_planner.separation.fly_mission`): take-off to the
    end of the last item, without the start delay.
    """
    m = result.mission
    sol = result.solution

    def rel(p: Path) -> str:
        return os.path.relpath(Path(p).resolve(), out)

    vehicles = []
    for route, vm, planned in zip(result.routes, result.missions, sol.lengths):
        v = route.vehicle
        flown = result.report.paths.get(v.name)
        vehicles.append({
            "name": v.name, "sysid": v.sysid, "firmware": v.firmware,
            "waypoints": f"{v.name}.waypoints",
            "plan": f"{v.name}.plan", "tasks": list(route.tasks),
            "length_m": round(route.length_m, 2), "planned_length_m": round(float(planned), 2),
            "waypoint_count": len(route.waypoints), "item_count": len(vm.items),
            "min_clearance_m": _num(route.min_clearance_m), "max_agl_m": _num(route.max_agl_m),
            "flight_time_s": None if flown is None else _num(flown.duration_s),
            "start_delay_s": result.delays_s.get(v.name, 0.0),
            "layer_m": result.layers_m.get(v.name, 0.0),
        })
    return {
        "format": PLAN_FORMAT, "version": PLAN_VERSION, "name": m.name,
        "mission": rel(m.path),
        "dem": rel(m.dem_path) if len(m.dem_files) == 1 else [rel(p) for p in m.dem_files],
        "method": method, "alpha": sol.alpha, "seed": seed, "closed": result.closed,
        "home_leg": ("planned" if result.closed else "appended for RTL" if result.fly_home
                     else "none"),
        "frame": frame, "end": end,
        "J": round(sol.objective, 3), "total_m": round(sol.total, 3),
        "makespan_m": round(sol.makespan, 3),
        "checks": {"passed": result.report.passed, "forced": forced,
                   "report": "checks.txt", "json": "checks.json"},
        "timings_s": {k: round(v, 3) for k, v in result.timings_s.items()},
        "vehicles": vehicles,
    }


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 2)


#: plan.json's ``home_leg`` -> the legend line under the table.
_LENGTHS_LEGEND = {
    "planned": "planned km: what J counts, the flight home included; flown km: the waypoints "
               "flown after take-off",
    "appended for RTL": "planned km: what J counts (open routes); flown km: the waypoints "
                        "flown after take-off, RTL home leg included",
    "none": "planned km: what J counts (open routes); flown km: the waypoints flown after "
            "take-off",
}


def _table(summary: dict[str, Any]) -> str:
    """The human summary printed on stdout (from the plan.json document)."""
    header = (f"{'vehicle':<12} {'autopilot':<10} {'tasks':>5} {'planned km':>10} "
              f"{'flown km':>8} {'flight min':>10} {'waypoints':>9} {'min clearance m':>15}")
    lines = [header]
    for v in summary["vehicles"]:
        clear = "-" if v["min_clearance_m"] is None else f"{v['min_clearance_m']:.1f}"
        minutes = "-" if v["flight_time_s"] is None else f"{v['flight_time_s'] / 60:.1f}"
        lines.append(f"{v['name']:<12} {v['firmware']:<10} {len(v['tasks']):>5} "
                     f"{v['planned_length_m'] / 1000:>10.2f} {v['length_m'] / 1000:>8.2f} "
                     f"{minutes:>10} {v['waypoint_count']:>9} {clear:>15}")
    lines.append(f"J = {summary['J']:.0f} m  total = {summary['total_m'] / 1000:.2f} km  "
                 f"makespan = {summary['makespan_m'] / 1000:.2f} km  (of planned km; "
                 f"{summary['method']}, alpha {summary['alpha']:g})")
    lines.append(_LENGTHS_LEGEND[summary["home_leg"]])
    return "\n".join(lines) + "\n"


def _check_out_dir(out: Path, mission: Mission) -> None:
    """Refuse an output directory whose replacement would destroy something else."""
    if out.exists() and not out.is_dir():
        raise MissionError(f"--out {out}: exists and is not a directory; choose a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / "plan.json").is_file():
        raise MissionError(f"--out {out}: exists, is not empty and holds no plan.json from an "
                           "earlier plan; choose a new or empty directory (it is replaced whole)")
    for p in (mission.path, *mission.dem_files):
        if Path(p).resolve().is_relative_to(out.resolve()):
            raise MissionError(f"--out {out}: contains the input {p}, which replacing it would "
                               "delete; choose another directory")


def write_plan_dir(result: PlanResult, out: Path, summary: dict[str, Any]) -> None:
    """Write every output file into ``out`` atomically (a temporary sibling, then a rename)."""
    from .atomic import atomic_directory
    from .missionfiles import write_plan, write_routes_geojson, write_routes_kml, write_waypoints
    from .plots import save_routes_png

    m = result.mission
    with atomic_directory(out) as tmp:
        for route, vm in zip(result.routes, result.missions):
            v = route.vehicle
            write_waypoints(tmp / f"{v.name}.waypoints", vm.items)
            write_plan(tmp / f"{v.name}.plan", vm.items, no_fly=m.no_fly,
                       firmware=v.firmware, cruise_speed_mps=v.speed_mps)
        (tmp / "plan.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        (tmp / "checks.txt").write_text(result.report.to_text(), encoding="utf-8")
        (tmp / "checks.json").write_text(result.report.to_json(), encoding="utf-8")
        write_routes_geojson(tmp / "routes.geojson", result.routes)
        write_routes_kml(tmp / "routes.kml", result.routes, m.no_fly, name=m.name)
        save_routes_png(tmp / "routes.png", result.space.terrain, result.routes, m,
                        closed_mask=result.space.above_ceiling,
                        title=f"{m.name}: J = {summary['J'] / 1000:.2f} km "
                              f"({summary['method']}, alpha {summary['alpha']:g})")


def run(args: argparse.Namespace) -> int:
    """Plan, check, write; returns the exit code (0, or 1 when a check failed)."""
    from .mission import load_mission

    out = Path(args.out)
    mission = load_mission(args.mission)
    _check_out_dir(out, mission)
    result = plan_mission(mission, method=args.method, alpha=args.alpha, seed=args.seed,
                          time_limit=args.time_limit, frame=args.frame, end=args.end,
                          return_home=args.return_home, deconflict_mode=args.deconflict,
                          oracle_method=args.oracle)
    passed = result.report.passed
    summary = _summary(result, out.resolve(), method=args.method, seed=args.seed,
                       frame=args.frame, end=args.end, forced=args.force and not passed)
    if not passed and not args.force:
        sys.stdout.write(result.report.to_json() if args.json else result.report.to_text())
        n = len(result.report.failed())
        raise CheckFailed(f"{n} pre-flight check failure(s) (report above); nothing written "
                          f"to {out}; fix the mission, try --deconflict, or --force to write "
                          "it anyway")
    write_plan_dir(result, out, summary)
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
    else:
        sys.stdout.write(_table(summary))
        if not passed:
            sys.stdout.write(result.report.to_text())
    _log(f"wrote {out}/ ({', '.join(f'{k} {v:.2f} s' for k, v in result.timings_s.items())})")
    if not passed:
        _log("pre-flight checks FAILED; written anyway because of --force")
        return 1
    return 0


__all__ = ["HELP", "PlanResult", "configure", "plan_mission", "run", "write_plan_dir"]

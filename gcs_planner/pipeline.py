"""The planning chain of ``gcs-planner plan``, as a library (the command is :mod:`.plan_cmd`).

The whole chain of docs/architecture.md, in one direction: load the mission, the terrain and
the configuration space, place the points, compute the distance oracle, solve the allocation
and ordering (the paper's Iterative Exchange by default), stitch each route into safe
waypoints, turn them into mission items and run the pre-flight checks
(:func:`plan_mission`); then write the output directory -- atomically, so that a failed run
leaves a previous output untouched (:func:`write_plan_dir`).

Written into the output directory::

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

import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import MissionError
from .items import Firmware

if TYPE_CHECKING:
    import numpy as np

    from .area import AreaOfInterest
    from .checks import CheckReport, VehicleMission
    from .mission import Mission
    from .oracle import DistanceOracle
    from .plan_record import PlanRecord
    from .planners import Solution
    from .space import ConfigSpace
    from .stitch import StitchedRoute
    from .terrain import Terrain

#: How much longer than the shortest the flight home of an open route (flown for its RTL,
#: counted in no length) may be, when a coarse oracle computes it: a weighted A* search that
#: is hundreds of times smaller on a leg across a whole tile.
HOME_LEG_SLACK = 0.05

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
    seed: int                       # what was asked for (the method is the solution's)
    frame: str
    end: str
    time_limit_s: float | None = None

    def record(self, out: Path, *, forced: bool = False) -> PlanRecord:
        """The plan.json record of this plan written into ``out`` (paths relative to it).

        Two lengths per vehicle: ``planned_length_m`` is the route in the distance oracle
        D, what ``J``, ``total_m`` and ``makespan_m`` add up (open routes unless
        ``closed``); ``length_m`` is the 3D length of the written waypoints, i.e. what the
        vehicle flies after its take-off climb, the home leg stitched for RTL included.
        ``flight_time_s`` is the checker's flight model
        (:func:`gcs_planner.flight.fly_mission`): take-off to the end of the last
        item, without the start delay.  ``forced``: written by ``--force`` although a check
        failed.
        """
        from .plan_record import ChecksRecord, PlanRecord, VehicleRecord

        m, sol, out = self.mission, self.solution, Path(out).resolve()

        def rel(p: Path) -> str:
            return os.path.relpath(Path(p).resolve(), out)

        vehicles = []
        for route, vm, planned in zip(self.routes, self.missions, sol.lengths):
            v = route.vehicle
            flown = self.report.paths.get(v.name)
            vehicles.append(VehicleRecord(
                name=v.name, sysid=v.sysid, firmware=v.firmware,
                waypoints=f"{v.name}.waypoints", plan=f"{v.name}.plan", tasks=tuple(route.tasks),
                length_m=round(route.length_m, 2), planned_length_m=round(float(planned), 2),
                waypoint_count=len(route.waypoints), item_count=len(vm.items),
                min_clearance_m=_num(route.min_clearance_m), max_agl_m=_num(route.max_agl_m),
                flight_time_s=None if flown is None else _num(flown.duration_s),
                start_delay_s=self.delays_s.get(v.name, 0.0),
                layer_m=self.layers_m.get(v.name, 0.0)))
        return PlanRecord(
            name=m.name, mission=rel(m.path),
            dem=(rel(m.dem_path),) if len(m.dem_files) == 1 else tuple(rel(p) for p in m.dem_files),
            method=sol.method, alpha=sol.alpha, seed=self.seed, closed=self.closed,
            home_leg=("planned" if self.closed else "appended for RTL" if self.fly_home
                      else "none"),
            frame=self.frame, end=self.end, J=round(sol.objective, 3),
            total_m=round(sol.total, 3), makespan_m=round(sol.makespan, 3),
            checks=ChecksRecord(passed=self.report.passed, forced=forced),
            timings_s={k: round(t, 3) for k, t in self.timings_s.items()},
            time_limit_s=self.time_limit_s, vehicles=tuple(vehicles))


def log(message: str) -> None:
    """A progress line of ``gcs-planner plan`` on stderr."""
    print(f"gcs-planner plan: {message}", file=sys.stderr, flush=True)


def plan_mission(mission: Mission, *, method: str = "exchange", alpha: float | None = None,
                 seed: int = 0, time_limit: float | None = None, frame: str = "relative",
                 end: str = "rtl", return_home: bool = False,
                 deconflict_mode: str | None = None, oracle_method: str = "auto",
                 threads: int | None = None, progress: bool | None = None,
                 scheduler: str | None = None) -> PlanResult:
    """Run the planning chain on a mission file (nothing is written).

    Parameters
    ----------
    mission : Mission
        The loaded mission file (:func:`gcs_planner.mission.load_mission`).
    method, alpha, seed, time_limit, threads, progress
        As :func:`gcs_planner.planners.solve` (``alpha`` defaults to the mission's; the
        oracle runs on ``threads`` too).  A vehicle whose mission then fails its endurance
        check is planned again with its route length limited (:data:`ENDURANCE_ROUNDS`).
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
    scheduler : str, optional
        A Dask scheduler address: the oracle's searches run on that cluster (the same D).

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
    from .oracle import compute_oracle, flown_pairs
    from .planners import prepare_in_background, solve, takes_length_limits
    from .planners.objective import evaluate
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
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit >= 0):
        raise MissionError(f"--time-limit {time_limit}: must be a number of seconds >= 0 "
                           "(0: the paper's plain algorithm)")
    if threads is not None and threads < 1:
        raise MissionError(f"--threads {threads}: must be at least 1")
    px4 = [v.name for v in mission.vehicles if v.firmware == Firmware.PX4]
    if frame == "terrain" and px4:
        # PX4 rejects MAV_FRAME_GLOBAL_TERRAIN_ALT items on upload (missionfiles.layout, "Frames").
        who = f"vehicle {px4[0]} runs" if len(px4) == 1 else f"vehicles {', '.join(px4)} run"
        raise MissionError(f"--frame terrain: {mission.path}: {who} PX4 (firmware: px4), which "
                           "rejects terrain-frame mission items; use --frame relative or amsl")
    alpha = mission.alpha if alpha is None else float(alpha)
    prepare_in_background(method)   # the planner's kernels load while the terrain does
    labels = _labels(mission)
    closed = bool(return_home or mission.return_home)
    # RTL flies straight home at the current altitude, over whatever lies between: a mission
    # ending in RTL gets the terrain-safe home leg as waypoints even when the routes were
    # optimised open (it then just does not count in J).
    fly_home = closed or end == "rtl"
    def flown_exact(sol: Solution) -> None:
        """Exact paths for the legs ``sol`` flies (a coarse oracle's D holds estimates), the
        flight home of open routes (for the RTL, counted nowhere) included."""
        oracle.make_exact(flown_pairs(sol.routes, closed=closed))
        if fly_home and not closed:
            oracle.make_paths([(r[-1], k) for k, r in enumerate(sol.routes) if r],
                              within=HOME_LEG_SLACK)

    # Only the mission's area of the DEM is read (gcs_planner.area), larger if a path needs.
    area = AreaOfInterest(open_dem(mission.dem_files), mission)
    while True:
        terrain, native, space, points_xy = _area_space(area, mission, lap, log)
        oracle = _searched(area, terrain, lap, log, lambda: compute_oracle(
            space, points_xy, labels, method=oracle_method, workers=threads,
            scheduler=scheduler))
        if oracle is None:
            continue
        if area.fits(terrain, oracle.reach_m()):
            solution = solve(oracle.dist, len(mission.vehicles), alpha=alpha, method=method,
                             seed=seed, time_limit=time_limit, closed=closed,
                             threads=threads, progress=progress)
            lap("solve")
            flown_exact(solution)
            lap("oracle")
            if area.fits(terrain, oracle.reach_m()):
                break
        log("a shortest path reaches the edge of the area read: reading a larger one")

    def exact_J(sol: Solution) -> Solution:
        """``sol`` with J and the lengths of the flown legs' exact paths (a coarse oracle's
        D holds estimates: the plan's J is then what is flown)."""
        if oracle.exact:
            return sol
        J, total, makespan, lengths = evaluate(oracle.dist, sol.routes, alpha, closed)
        return replace(sol, objective=J, total=total, makespan=makespan, lengths=lengths)

    solution = exact_J(solution)
    iterations = solution.stats.get("ils_iterations")
    search = "" if iterations is None else f" (search: {iterations:,} iterations)"
    log(f"{method}: J = {solution.objective:.0f} m in {timings['solve']:.2f} s{search}")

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
    lap("checks")
    # The planner sees distances, not batteries: a vehicle whose mission fails its endurance
    # check is planned again with its route capped at the share of its length that fits.
    caps = [math.inf] * len(mission.vehicles)
    for _ in range(ENDURANCE_ROUNDS if takes_length_limits(method) else 0):
        if not cap_over_endurance(report, mission, solution.lengths, caps):
            break
        log("endurance: planning again with the route length of "
            + ", ".join(f"{v.name} at most {c / 1000:.2f} km"
                        for v, c in zip(mission.vehicles, caps) if math.isfinite(c)))
        solution = solve(oracle.dist, len(mission.vehicles), alpha=alpha, method=method,
                         seed=seed, time_limit=time_limit, closed=closed, threads=threads,
                         progress=progress, max_lengths=caps)
        lap("solve")
        flown_exact(solution)
        solution = exact_J(solution)
        lap("oracle")
        log(f"{method}: J = {solution.objective:.0f} m")
        routes, missions = stitched()
        lap("stitch")
        report = run_checks(missions, native, mission)
        lap("checks")
    delays = {v.name: float(v.start_delay_s) for v in mission.vehicles}
    layers: dict[str, float] = {}
    if deconflict_mode is not None and report.failed("separation"):
        log(f"separation conflicts: deconflicting by {deconflict_mode}")
        resolved = deconflict(missions, native, mission, deconflict_mode)
        delays, layers = resolved.delays_s, resolved.layers_m
        if layers:
            # A layer shifts every altitude, which may break max_agl_m where the route was
            # already high over a valley: re-stitch those vehicles on their layer instead.
            routes, missions = stitched(layers)
        else:
            missions = resolved.missions
        report = run_checks(missions, native, mission)
    lap("checks")
    return PlanResult(mission=mission, terrain=native, space=space, oracle=oracle,
                      solution=solution, routes=routes,
                      missions=missions, delays_s=delays, layers_m=layers, report=report,
                      closed=closed, fly_home=fly_home, timings_s=timings, seed=seed,
                      frame=frame, end=end, time_limit_s=time_limit)


def _labels(mission: Mission) -> list[str]:
    """The oracle's names of a mission's points (starts, then tasks), for its messages."""
    return ([f"start of vehicle {v.name}" for v in mission.vehicles]
            + [f"task {t.name}" for t in mission.tasks])


def _area_space(area: AreaOfInterest, mission: Mission, lap: Callable[[str], None],
                log: Callable[[str], None],
                ) -> tuple[Terrain, Terrain, ConfigSpace, np.ndarray]:
    """Read the area's window: planning grid, native DEM, space and the mission's points."""
    from .mission import locate_points, no_fly_xy
    from .space import build_space

    # Legs are checked against the DEM at its native resolution, as `check` does; a coarser
    # planning grid is derived from the same read (its peaks from that grid).
    terrain, native = area.read(mission.resolution_m)
    space = build_space(terrain, safety_height_m=mission.safety_height_m,
                        no_fly=no_fly_xy(mission, terrain), ceiling_amsl_m=mission.ceiling_amsl_m)
    points_xy, _ = locate_points(mission, terrain, space)
    lap("load")
    log(f"{mission.name}: {len(mission.vehicles)} vehicles, {len(mission.tasks)} tasks on "
        f"{terrain}")
    return terrain, native, space, points_xy


def _searched(area: AreaOfInterest, terrain: Terrain, lap: Callable[[str], None],
              log: Callable[[str], None], search: Callable[[], Any]) -> Any | None:
    """``search()``'s oracle for the area read; None when its points are not joined in it
    and the area was widened (read it again)."""
    from .oracle import UnreachableError

    try:
        return search()
    except UnreachableError:
        if not area.widen(terrain):
            raise
        log("points are not joined in the area read: reading a larger one")
        return None
    finally:
        lap("oracle")


def mission_space(mission: Mission, *, extend: Callable[[Any, Terrain, ConfigSpace], Any],
                  among: Sequence[int] | None = None, method: str = "auto",
                  lap: Callable[[str], None] = lambda stage: None,
                  log: Callable[[str], None] = log) -> tuple[Terrain, Terrain, ConfigSpace, Any]:
    """Planning grid, native DEM, space and oracle of a mission, with points added to it.

    What a re-plan (``gcs_planner.fleet``) plans on: the area of the DEM ``plan`` read for
    the mission (:mod:`gcs_planner.area`; the same windows, so the mission's own oracle comes
    from the disk cache), the oracle of its points extended by ``extend(oracle, terrain,
    space)`` (where the vehicles are now, added tasks), the area grown while points are not
    joined in it or a shortest path reaches its edge: one between the mission's points (so
    that the area is ``plan``'s), or one between points ``among`` of the extended oracle
    (those a re-plan flies between; default all).  ``lap(stage)`` is called after the
    "load" and "oracle" stages; ``log`` gets the progress lines.

    Raises
    ------
    MissionError
        A point outside the DEM, on nodata or blocked.
    PlanningError
        Points no path joins in the whole DEM.
    """
    from .area import AreaOfInterest
    from .oracle import compute_oracle
    from .terrain import open_dem

    area = AreaOfInterest(open_dem(mission.dem_files), mission)
    while True:
        terrain, native, space, points_xy = _area_space(area, mission, lap, log)
        oracle = _searched(area, terrain, lap, log, lambda: extend(
            compute_oracle(space, points_xy, _labels(mission), method=method), terrain, space))
        if oracle is None:
            continue
        if area.fits(terrain, _reach(oracle, len(points_xy), among)):
            return terrain, native, space, oracle
        log("a shortest path reaches the edge of the area read: reading a larger one")


#: Re-plans at most for vehicles over their endurance, and the share of the length that
#: fits kept for each (a margin for what does not scale with it: the climb, the home leg).
ENDURANCE_ROUNDS = 3
ENDURANCE_MARGIN = 0.99


def _reach(oracle: Any, base: int, among: Sequence[int] | None
           ) -> tuple[float, float, float, float]:
    """Where the paths between the first ``base`` points and those between ``among`` (all
    the points when None) may go (``reach_m``)."""
    if among is None:
        return oracle.reach_m()
    boxes = [oracle.reach_m(range(base)), oracle.reach_m(among)]
    return (min(b[0] for b in boxes), min(b[1] for b in boxes),
            max(b[2] for b in boxes), max(b[3] for b in boxes))


def cap_over_endurance(report: CheckReport, mission: Mission, lengths: Sequence[float],
                       caps: list[float]) -> bool:
    """Lower ``caps`` (planned route length limits, one per vehicle) for every vehicle whose
    range or flight time failed the endurance check, in proportion to what fits; returns
    whether any was lowered."""
    fits: dict[str, float] = {}
    for f in report.failed("endurance"):
        if f.vehicle is not None and f.value and f.limit is not None:
            fits[f.vehicle] = min(fits.get(f.vehicle, 1.0), f.limit / f.value)
    lowered = False
    for k, v in enumerate(mission.vehicles):
        if v.name in fits:
            cap = float(lengths[k]) * fits[v.name] * ENDURANCE_MARGIN
            if cap < caps[k]:
                caps[k] = cap
                lowered = True
    return lowered


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 2)


def check_out_dir(out: Path, inputs: Sequence[Path | str]) -> None:
    """Refuse an output directory (``--out``) whose replacement would destroy something else.

    ``out`` is replaced whole (:func:`write_plan_dir`, a re-plan's writer): it must be new,
    empty or an earlier plan directory (it holds a ``plan.json``), and must not contain any of
    ``inputs`` (the mission file, the DEM files, the plan being re-planned).

    Raises
    ------
    MissionError
        Naming ``--out`` and what to do.
    """
    from .plan_record import PLAN_JSON

    if out.exists() and not out.is_dir():
        raise MissionError(f"--out {out}: exists and is not a directory; choose a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / PLAN_JSON).is_file():
        raise MissionError(f"--out {out}: exists, is not empty and holds no {PLAN_JSON} from "
                           "an earlier plan; choose a new or empty directory (it is replaced "
                           "whole)")
    for p in inputs:
        if Path(p).resolve().is_relative_to(out.resolve()):
            raise MissionError(f"--out {out}: contains the input {p}, which replacing it would "
                               "delete; choose another directory")


def write_plan_dir(result: PlanResult, out: Path, record: PlanRecord) -> None:
    """Write every output file into ``out`` atomically (a temporary sibling, then a rename);
    ``record`` is its plan.json (:meth:`PlanResult.record`)."""
    from .atomic import atomic_directory
    from .missionfiles import write_plan, write_routes_geojson, write_routes_kml, write_waypoints
    from .plan_record import PLAN_JSON
    from .plots import save_routes_png

    m = result.mission
    with atomic_directory(out) as tmp:
        for route, vm in zip(result.routes, result.missions):
            v = route.vehicle
            write_waypoints(tmp / f"{v.name}.waypoints", vm.items)
            write_plan(tmp / f"{v.name}.plan", vm.items, no_fly=m.no_fly,
                       firmware=v.firmware, cruise_speed_mps=v.speed_mps)
        (tmp / PLAN_JSON).write_text(record.to_json(), encoding="utf-8")
        (tmp / "checks.txt").write_text(result.report.to_text(), encoding="utf-8")
        (tmp / "checks.json").write_text(result.report.to_json(), encoding="utf-8")
        write_routes_geojson(tmp / "routes.geojson", result.routes)
        write_routes_kml(tmp / "routes.kml", result.routes, m.no_fly, name=m.name)
        save_routes_png(tmp / "routes.png", result.space.terrain, result.routes, m,
                        closed_mask=result.space.above_ceiling,
                        title=f"{m.name}: J = {record.J / 1000:.2f} km "
                              f"({record.method}, alpha {record.alpha:g})")


__all__ = ["PlanResult", "cap_over_endurance", "log", "mission_space", "plan_mission",
           "write_plan_dir"]

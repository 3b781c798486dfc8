"""Re-planning in flight: what is left of a plan, re-allocated from where the vehicles are.

:func:`replan` takes a plan directory, where its vehicles are now (:class:`VehicleNow`: from
their telemetry or from ``progress.json``) and what changed (:class:`Changes`: vehicles
dropped, tasks added or cancelled), and plans again with the same planner, objective and
settings as the plan (its ``plan.json``):

1. **What is done**: every task a vehicle has visited (``progress.json``), and every task
   at an item before a vehicle's current one (its MISSION_CURRENT).
2. **Who flies**: the plan's vehicles less the dropped ones and those on their way home
   (RTL / LAND in the air: a failsafe or the pilot took them off the mission; their tasks
   are handed on too).  A vehicle nobody can hear must be dropped explicitly.
3. **Distances from where they are**: the plan's oracle (from the disk cache) extended with
   one exact search from each vehicle's position and each added task
   (:func:`gcs_planner.oracle.extend_oracle`); homes stay the routes' ends.
4. **Allocation**: open routes from the current positions over every task left
   (``planners.solve``), or routes back home when the plan is closed; as ``plan`` does, a
   vehicle whose new mission fails its endurance check (here against what its battery has
   left) is planned again with its route capped at the share of it that fits.
5. **Stitch and check**: each changed route becomes terrain-safe waypoints, with the
   vehicle's position as its first waypoint (it turns back there, a few metres at real
   speed, and flies on along checked legs); the checks fly every vehicle as it will fly,
   from where it is (:class:`~gcs_planner.flight.Resume`), against the endurance its
   battery has left.  A vehicle whose remaining tasks come out unchanged keeps its mission.

The result is written as a new plan directory (``plan.json`` naming its ``parent``, the
tasks it visits and what changed per vehicle; ``replan.json`` with what the re-plan did; the
missions, the check report, ``replan.png`` with the old and new routes);
:func:`upload_changed` puts only the changed missions on the vehicles, each followed by a
set-current to its first new item so that it carries on without landing.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import items as mi
from ..errors import MissionError, PlanningError
from ..mission import Task
from ..flight import Resume, VehicleMission
from .plandir import REPLAN_JSON, UPLOAD_JSON, PlanDir, PlanVehicle

if TYPE_CHECKING:
    from ..checks import CheckReport, Finding
    from ..mavlink.upload import UploadOptions, UploadResult
    from ..mission import Mission, Vehicle
    from ..oracle import DistanceOracle
    from ..plan_record import PlanRecord
    from ..space import ConfigSpace
    from ..stitch import StitchedRoute
    from ..terrain import Terrain
    from .telemetry import Telemetry

__all__ = ["Changes", "ReplanResult", "ReplannedVehicle", "VehicleNow", "replan",
           "replan_record", "replan_summary", "state_from_progress", "state_from_telemetry",
           "upload_changed", "write_replan_dir"]

REPLAN_PNG = "replan.png"
#: Times the allocation is run again without legs the stitcher cannot fly.
_REPAIRS = 3
#: A vehicle this far below its reserve cannot be given more to do.
_MIN_LEFT_S = 1.0
#: A vehicle on the ground this close to its start is at its start.
_AT_START_M = 10.0


@dataclass(frozen=True)
class Changes:
    """What the operator changes: vehicles dropped, tasks added, tasks cancelled."""

    drop: tuple[str, ...] = ()
    add_tasks: tuple[Task, ...] = ()
    cancel: tuple[str, ...] = ()

    def describe(self) -> str:
        parts = [f"dropped {', '.join(self.drop)}" if self.drop else "",
                 f"added {', '.join(t.name for t in self.add_tasks)}" if self.add_tasks else "",
                 f"cancelled {', '.join(self.cancel)}" if self.cancel else ""]
        return "; ".join(p for p in parts if p) or "no change but where the vehicles are"


@dataclass
class VehicleNow:
    """Where one vehicle is and what it has done, as a re-plan sees it.

    ``current`` and ``item_count`` are numbered as the mission files (home at 0);
    ``behaviour`` is the flight mode's (:mod:`gcs_planner.mavlink.modes`); ``plan`` is the
    directory of the mission it flies (``progress.json``), None when unknown; ``silent_s``
    the vehicle seconds since it was last heard (wall seconds times its clock rate).
    """

    name: str
    source: str
    lost: bool = False
    airborne: bool = False
    armed: bool = False
    mode: str | None = None
    behaviour: str | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    current: int | None = None
    item_count: int | None = None
    battery_pct: float | None = None
    visited: set[str] = field(default_factory=set)
    plan: str | None = None
    silent_s: float | None = None


def state_from_telemetry(tel: Telemetry, now: float, lost_after_s: float) -> VehicleNow:
    """What a vehicle's live telemetry says (``lost`` when not heard for ``lost_after_s``)."""
    mode = tel.mode
    return VehicleNow(
        name=tel.name, source="link", lost=tel.age_s(now) > lost_after_s,
        airborne=tel.airborne, armed=tel.armed, mode=tel.mode_name,
        behaviour=mode.behaviour if mode is not None else None, lat_deg=tel.lat_deg,
        lon_deg=tel.lon_deg, alt_amsl_m=tel.alt_amsl_m, current=tel.current,
        item_count=tel.item_count, battery_pct=tel.battery_pct,
        silent_s=None if tel.heard_s is None else (now - tel.heard_s) * tel.clock_rate)


def state_from_progress(entry: dict[str, Any], now_unix: float | None = None) -> VehicleNow:
    """What ``progress.json`` (written by ``monitor``) last said of a vehicle; how long ago
    it was heard is measured to ``now_unix`` (default now)."""
    from datetime import datetime

    from ..mavlink.modes import modes

    pos = entry.get("position") or {}
    mode = entry.get("mode")
    behaviour = None
    for firmware in ("ardupilot", "px4"):
        known = modes(firmware).get(str(mode))
        if known is not None:
            behaviour = known.behaviour
            break
    silent = None
    heard, rate = entry.get("last_heard_utc"), entry.get("clock_rate")
    if isinstance(heard, str):
        try:
            wall = (time.time() if now_unix is None else now_unix) \
                - datetime.fromisoformat(heard).timestamp()
        except ValueError:
            wall = None
        if wall is not None:
            silent = max(wall, 0.0) * (float(rate) if isinstance(rate, (int, float))
                                       and rate > 0 else 1.0)
    return VehicleNow(
        name=str(entry.get("name")), source="progress.json",
        lost=entry.get("state") == "lost", airborne=bool(entry.get("airborne")),
        armed=bool(entry.get("armed")), mode=mode, behaviour=behaviour,
        lat_deg=pos.get("lat_deg"), lon_deg=pos.get("lon_deg"), alt_amsl_m=pos.get("alt_amsl_m"),
        current=entry.get("current"), item_count=entry.get("items_on_vehicle"),
        battery_pct=entry.get("battery_pct"),
        visited={v["task"] for v in entry.get("visited", []) if isinstance(v, dict)},
        plan=entry.get("plan"), silent_s=silent)


@dataclass
class ReplannedVehicle:
    """One vehicle of a re-plan.

    ``items`` is what it flies from now on (its old mission when ``changed`` is False);
    ``set_current`` the item made current after the upload; ``resume`` where the checks
    pick it up (None: from the ground); ``vehicle`` carries the endurance its battery has
    left (``max_flight_time_s``, ``max_range_m`` and the reserve, rescaled).
    """

    name: str
    vehicle: Vehicle
    plan_vehicle: PlanVehicle
    now: VehicleNow
    tasks: list[str]
    remaining_before: list[str]
    items: list[mi.MissionItem]
    changed: bool
    set_current: int | None
    resume: Resume | None
    route: StitchedRoute | None
    endurance_left_s: float | None
    note: str = ""


@dataclass
class ReplanResult:
    """Everything :func:`replan` computed; nothing is written yet."""

    plan: PlanDir
    mission: Mission                # the plan's mission: available vehicles, remaining tasks
    terrain: Terrain                # native DEM (checks)
    space: ConfigSpace
    oracle: DistanceOracle          # the plan's oracle, extended
    vehicles: list[ReplannedVehicle]
    dropped: dict[str, str]         # vehicle -> why it flies no more of the plan
    last_seen: dict[str, tuple[float, float]]   # dropped vehicle -> its last known lat, lon
    visited: list[str]
    remaining: list[str]
    tasks: list[Task]               # every task of the plan now (added in, cancelled out)
    changes: Changes
    objective: dict[str, float]
    report: CheckReport
    timings_s: dict[str, float]
    left_out: list[str] = field(default_factory=list)      # by ``partial``: not flown
    fits_without: list[str] = field(default_factory=list)  # leaving these out passes
    traffic: list[Finding] = field(default_factory=list)   # dropped vehicles still flying

    @property
    def changed(self) -> list[ReplannedVehicle]:
        return [v for v in self.vehicles if v.changed]



def _visited(plan: PlanDir, states: dict[str, VehicleNow]) -> set[str]:
    """Tasks visited: by ``progress.json``, and at items before each vehicle's current one."""
    done: set[str] = set()
    for name, now in states.items():
        done |= now.visited
        pv = plan.vehicle(name)
        if pv is None or now.current is None:
            continue
        if now.item_count is not None and now.item_count != len(pv.items):
            continue  # another mission: its numbers say nothing of this one
        done |= {task for seq, task in pv.task_at.items() if seq < now.current}
    return done


def _endurance(vehicle: Vehicle, battery_pct: float | None) -> tuple[Vehicle, float | None]:
    """The vehicle with the endurance its battery has left (the same absolute reserve)."""
    if battery_pct is None or not (vehicle.max_flight_time_s or vehicle.max_range_m):
        return vehicle, None
    frac = max(min(battery_pct / 100.0, 1.0), 0.0)
    if frac <= vehicle.reserve:
        return vehicle, 0.0
    reserve = vehicle.reserve / frac
    left_s = vehicle.max_flight_time_s * frac if vehicle.max_flight_time_s else None
    return replace(vehicle, reserve=reserve, start_delay_s=0.0,
                   max_flight_time_s=left_s,
                   max_range_m=vehicle.max_range_m * frac if vehicle.max_range_m else None), \
        left_s


class _View:
    """An oracle seen through a selection of its points (what stitching reads)."""

    def __init__(self, oracle: DistanceOracle, sel: np.ndarray) -> None:
        self.oracle, self.sel = oracle, np.asarray(sel, dtype=np.int64)
        self.dist = oracle.dist[np.ix_(self.sel, self.sel)]
        self.points_xy = oracle.points_xy[self.sel]
        self.names = [oracle.names[i] for i in self.sel]

    def path(self, i: int, j: int) -> np.ndarray:
        return self.oracle.path(int(self.sel[i]), int(self.sel[j]))


def _away(now: VehicleNow, vehicle: Vehicle) -> bool:
    """In the air, or on the ground more than a few metres from its start: its routes
    start where it is, not at the start."""
    if now.lat_deg is None:
        return False
    if now.airborne:
        return True
    north = (now.lat_deg - vehicle.lat_deg) * 111_320.0
    east = (now.lon_deg - vehicle.lon_deg) * 111_320.0 * math.cos(math.radians(vehicle.lat_deg))
    return math.hypot(north, east) > _AT_START_M


def _home_of(pv: PlanVehicle) -> tuple[float, float, float]:
    home = pv.items[0]
    return home.lat_deg, home.lon_deg, home.alt_m


def _takeoff_alt(pv: PlanVehicle, default: float) -> float:
    it = pv.items[1] if len(pv.items) > 1 else None
    if it is not None and it.command == mi.Command.NAV_TAKEOFF and it.frame in mi.RELATIVE_FRAMES:
        return float(it.alt_m)
    return default


def replan(plan: PlanDir, states: dict[str, VehicleNow], changes: Changes = Changes(), *,
           partial: bool = False, progress: bool | None = None) -> ReplanResult:
    """Re-allocate every unvisited task of ``plan`` from where its vehicles are (module notes).

    Parameters
    ----------
    plan : PlanDir
        The plan the vehicles fly.
    states : dict of str to VehicleNow
        Each vehicle's state; a vehicle without one is treated as lost.
    changes : Changes
    partial : bool
        When the batteries left cannot last every remaining task however they are shared,
        fly without the tasks that cost most to reach (``left_out``) instead of returning
        the failing plan (whose ``fits_without`` then names them).
    progress : bool, optional
        The oracle's progress bar (default: on a terminal).

    Returns
    -------
    ReplanResult

    Raises
    ------
    MissionError
        An unknown vehicle or task named, a duplicate added task, a vehicle lost but not
        dropped, no vehicle left for the tasks, a vehicle flying another mission.
    PlanningError
        A position or added task the vehicles cannot reach.
    """
    from ..checks import run_checks
    from ..mission import locate_points
    from ..oracle import extend_oracle
    from ..pipeline import ENDURANCE_ROUNDS, cap_over_endurance, mission_space
    from ..planners import solve, takes_length_limits

    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal t0
        now = time.perf_counter()
        timings[stage] = round(timings.get(stage, 0.0) + now - t0, 3)
        t0 = now

    mission, record = plan.mission, plan.record
    names = [v.name for v in plan.vehicles]
    where = f"plan {plan.path}"
    for name in changes.drop:
        if plan.vehicle(name) is None:
            raise MissionError(f"--drop {name}: {where} has no such vehicle; its vehicles are "
                               f"{', '.join(names)}")
    tasks = {t.name: t for t in plan.tasks}
    for name in changes.cancel:
        if name not in tasks:
            raise MissionError(f"--cancel {name}: {where} has no such task")
    for t in changes.add_tasks:
        if t.name in tasks or t.name in names:
            raise MissionError(f"added task {t.name}: the plan already has a task or vehicle "
                               "of that name; give it another name")
    visited = _visited(plan, states)
    all_tasks = [t for t in plan.tasks if t.name not in changes.cancel] + list(changes.add_tasks)
    remaining = [t for t in all_tasks if t.name not in visited]

    # Who flies on.
    dropped: dict[str, str] = {n: "dropped (--drop)" for n in changes.drop}
    flyers: list[tuple[PlanVehicle, VehicleNow, Vehicle, float | None]] = []
    by_name = {v.name: v for v in mission.vehicles}
    for pv in plan.vehicles:
        if pv.name in dropped:
            continue
        now = states.get(pv.name)
        if now is None or now.lost:
            raise MissionError(f"vehicle {pv.name} is lost (no heartbeat): give --drop "
                               f"{pv.name} to hand its tasks to the others")
        if now.plan is not None and Path(now.plan).resolve() != plan.path:
            raise MissionError(f"vehicle {pv.name} flies the mission of {now.plan}, not of "
                               f"{plan.path}: re-plan from {now.plan}")
        if now.item_count is not None and now.item_count != len(pv.items):
            raise MissionError(f"vehicle {pv.name} holds a {now.item_count}-item mission, "
                               f"{pv.path} has {len(pv.items)}: re-plan from the plan it flies")
        if now.airborne and now.behaviour in ("return", "land"):
            dropped[pv.name] = f"on its way down (mode {now.mode}): keeps flying home"
            continue
        if now.airborne and now.lat_deg is None:
            raise MissionError(f"vehicle {pv.name} is in the air but has reported no position; "
                               "wait for its GLOBAL_POSITION_INT or drop it")
        vehicle, left_s = _endurance(by_name[pv.name], now.battery_pct)
        if left_s is not None and left_s < _MIN_LEFT_S:
            dropped[pv.name] = f"battery at its reserve ({now.battery_pct:.0f} %)"
            continue
        flyers.append((pv, now, vehicle, left_s))
    if not flyers:
        if remaining:
            raise MissionError(f"no vehicle left to fly the {len(remaining)} remaining tasks "
                               f"({', '.join(f'{n}: {w}' for n, w in dropped.items())})")

    # Distances: the plan's oracle (cached) and searches from what is new.
    base_tasks = {t.name: i for i, t in enumerate(mission.tasks, start=len(mission.vehicles))}
    start_of = {v.name: i for i, v in enumerate(mission.vehicles)}
    moved = [(pv.name, now) for pv, now, _, _ in flyers if _away(now, by_name[pv.name])]
    extra = [t for t in remaining if t.name not in base_tasks]

    def extend(base: DistanceOracle, grid: Terrain, space: ConfigSpace) -> DistanceOracle:
        x, y = grid.to_xy(np.array([n.lat_deg for _, n in moved], dtype=float),
                          np.array([n.lon_deg for _, n in moved], dtype=float))
        points = [np.column_stack([x, y])]
        if extra:  # MissionError naming an added task outside the area or blocked
            probe = replace(mission, vehicles=mission.vehicles[:1], tasks=tuple(extra))
            points.append(locate_points(probe, grid, space)[0][1:])
        return extend_oracle(base, np.vstack(points),
                             [f"position of vehicle {name}" for name, _ in moved]
                             + [f"task {t.name}" for t in extra], progress=progress)

    # The extended oracle's points the re-plan flies between: the vehicles' starts (where
    # they are), the tasks left, their homes.  Only their paths must fit the area read, so
    # that the plan's area (and its cached oracle) does for the positions on its routes.
    m = len(mission.vehicles) + len(mission.tasks)
    node_of_task = dict(base_tasks)
    node_of_task.update({t.name: m + len(moved) + j for j, t in enumerate(extra)})
    position_node = {name: m + i for i, (name, _) in enumerate(moved)}
    starts = [position_node.get(pv.name, start_of[pv.name]) for pv, *_ in flyers]
    K = len(flyers)
    homes = [start_of[pv.name] for pv, *_ in flyers]

    def selection(left: list[Task]) -> np.ndarray:
        return np.array(starts + [node_of_task[t.name] for t in left] + homes, dtype=np.int64)

    def log(text: str) -> None:
        print(f"gcs-planner replan: {text}", file=sys.stderr, flush=True)

    grid, native, space, oracle = mission_space(
        mission, lap=lap, extend=extend, among=np.unique(selection(remaining)), log=log)

    closed = bool(record.closed)
    method = record.method or "exchange"
    fly_home = closed or (record.end or "rtl") == "rtl"
    remaining_names = [t.name for t in remaining]

    def allocate(left: list[Task], quick: bool = False) -> _Allocation:
        """Routes over the tasks ``left`` with the plan's planner and objective, stitched
        and checked.  As ``plan`` does, a vehicle whose new mission fails its endurance
        check (here: what its battery has left) is planned again with its route capped at
        the share of it that fits.  ``quick``: ``exchange`` without its search (the
        paper's Algorithm 1: deterministic, milliseconds), for trials."""
        time_limit = 0.0 if quick and method == "exchange" else record.time_limit_s
        N = len(left)
        sel = selection(left)
        view = _View(oracle, sel)
        left_names = [t.name for t in left]
        replanned = replace(mission, vehicles=tuple(v for _, _, v, _ in flyers),
                            tasks=tuple(left))
        dist = view.dist[:K + N, :K + N].copy()
        if closed:  # a closed route ends at home, not at the position it starts from
            dist[K:, :K] = view.dist[K:K + N, K + N:]
        # Legs the stitcher found no safe way to fly (see _unflyable), kept out of the routes.
        forbidden: set[tuple[int, int]] = set()
        caps = [math.inf] * K
        rounds = ENDURANCE_ROUNDS if N and K and takes_length_limits(method) else 0
        round_ = repairs = 0
        while True:
            if N and K:
                solution = solve(_penalised(dist, forbidden, K, closed), K,
                                 alpha=mission.alpha if record.alpha is None else record.alpha,
                                 method=method, seed=record.seed or 0,
                                 time_limit=time_limit,
                                 closed=closed or any(b >= K + N for _, b in forbidden),
                                 max_lengths=caps if round_ else None)
                routes, lengths = solution.routes, solution.lengths
                objective = {"J": solution.objective, "total_m": solution.total,
                             "makespan_m": solution.makespan}
            else:
                routes, lengths = [[] for _ in range(K)], [0.0] * K
                objective = {"J": 0.0, "total_m": 0.0, "makespan_m": 0.0}
            lap("solve")
            if not getattr(oracle, "exact", True):
                view = _exact_legs(oracle, sel, routes, starts, homes, fly_home, progress)
                lap("oracle")
            try:
                out = _missions(view, space, native, routes, flyers, replanned, record,
                                left_names, remaining_names, visited, K, N)
            except PlanningError:
                bad = _unflyable(view, space, native, routes, replanned, record, K, N,
                                 fly_home) - forbidden
                if not bad or repairs == _REPAIRS:
                    raise
                repairs += 1
                forbidden |= bad
                names = [*(f"position of {v.name}" for v in replanned.vehicles), *left_names,
                         *(f"home of {v.name}" for v in replanned.vehicles)]
                log("no safe straight legs along "
                    + ", ".join(f"{names[a]} -> {names[b]}" for a, b in sorted(bad))
                    + ": planning again without them")
                lap("stitch")
                continue
            lap("stitch")
            report = run_checks([VehicleMission(v.name, v.items, vehicle=v.vehicle,
                                                resume=v.resume) for v in out],
                                native, replanned)
            lap("checks")
            if round_ == rounds or not cap_over_endurance(report, replanned, lengths, caps):
                return _Allocation(replanned, view, routes, out, report, objective)
            round_ += 1
            log("endurance: planning again with the route length of "
                + ", ".join(f"{v.name} at most {c / 1000:.2f} km"
                            for v, c in zip(replanned.vehicles, caps) if math.isfinite(c)))

    alloc = allocate(remaining)
    # The batteries left may not last every task, however they are shared: find the tasks
    # whose leaving out lets every vehicle through (those that cost most to reach first),
    # and fly without them (partial) or name them to the operator.
    shed: list[str] = []
    trial = alloc
    while _short_of_battery(trial.report) and len(shed) < len(remaining):
        more = _to_leave_out(trial, fly_home, K)
        if not more:
            break
        shed += more
        log(f"endurance: the batteries left do not last every task; trying without "
            f"{', '.join(shed)}")
        trial = allocate([t for t in remaining if t.name not in shed], quick=True)
    if trial.report.passed:
        # Each round leaves out a rough estimate's worth: put back, cheapest first, what
        # still fits once the routes are shared out again; then the plan's full search on
        # what is kept (the trial's routes if that comes out worse).
        for name in reversed(shed[:]):
            kept = [t for t in remaining if t.name not in shed or t.name == name]
            again = allocate(kept, quick=True)
            if again.report.passed:
                shed.remove(name)
                trial = again
        best = allocate([t for t in remaining if t.name not in shed])
        trial = best if best.report.passed else trial
    fits_without = shed if shed and trial.report.passed else []
    left_out: list[str] = []
    if fits_without and partial:
        alloc, left_out = trial, fits_without
    report = alloc.report
    traffic = _possible_traffic(plan, states, dropped, by_name, report, native,
                                alloc.mission)
    report.findings.extend(traffic)
    return ReplanResult(plan=plan, mission=alloc.mission, terrain=native, space=space,
                        oracle=oracle, vehicles=alloc.vehicles, dropped=dropped,
                        last_seen={n: (states[n].lat_deg, states[n].lon_deg) for n in dropped
                                   if n in states and states[n].lat_deg is not None},
                        visited=sorted(visited & {t.name for t in all_tasks}),
                        remaining=remaining_names, tasks=all_tasks, changes=changes,
                        objective=alloc.objective, report=report, timings_s=timings,
                        left_out=left_out, fits_without=fits_without, traffic=traffic)


@dataclass
class _Allocation:
    """One allocation of :func:`replan`: the mission it flies (the vehicles, the tasks),
    the view of the oracle its routes index, the missions and their check report."""

    mission: Mission
    view: _View
    routes: list[list[int]]
    vehicles: list[ReplannedVehicle]
    report: CheckReport
    objective: dict[str, float]


def _short_of_battery(report: CheckReport) -> bool:
    """Only endurance fails (what leaving tasks out can mend)."""
    failed = report.failed()
    return bool(failed) and all(f.check == "endurance" for f in failed)


def _to_leave_out(alloc: _Allocation, fly_home: bool, K: int) -> list[str]:
    """Tasks to leave out so that each vehicle over its endurance saves at least its excess
    (seconds at its cruise speed, or metres of range), greedily: each time the task on its
    route whose removal shortens the route the most."""
    excess: dict[str, float] = {}
    speed = {v.name: v.speed_mps for v in alloc.mission.vehicles}
    for f in alloc.report.failed("endurance"):
        if f.vehicle in speed and f.value is not None and f.limit is not None:
            over = (f.value - f.limit) * (speed[f.vehicle] if f.unit == "s" else 1.0)
            excess[f.vehicle] = max(excess.get(f.vehicle, 0.0), over)
    d = alloc.view.dist
    N = len(alloc.mission.tasks)
    out: list[str] = []
    for k, v in enumerate(alloc.mission.vehicles):
        if v.name not in excess:
            continue
        nodes = [k, *alloc.routes[k], *([K + N + k] if fly_home else [])]
        saved = 0.0
        while saved < excess[v.name] and len(nodes) > (2 if fly_home else 1):
            last = len(nodes) - (1 if fly_home else 0)
            gains = [d[nodes[i - 1], nodes[i]]
                     + (d[nodes[i], nodes[i + 1]] - d[nodes[i - 1], nodes[i + 1]]
                        if i + 1 < len(nodes) else 0.0)
                     for i in range(1, last)]
            i = 1 + int(np.argmax(gains))
            saved += gains[i - 1]
            out.append(alloc.mission.tasks[nodes.pop(i) - K].name)
    return out


def _possible_traffic(plan: PlanDir, states: dict[str, VehicleNow], dropped: dict[str, str],
                      vehicles: dict[str, Vehicle], report: CheckReport, terrain: Terrain,
                      mission: Mission) -> list[Finding]:
    """Separation warnings for the vehicles that fly no more of the plan but may still be in
    the air: nothing is sent to them, so a lost one in AUTO flies on with its mission
    (ArduPilot's GCS failsafe is off by default) or, with its failsafe set, returns home;
    one in RTL flies home, one in LAND comes down, one holding stays there.  Each is flown
    from where and when it was last heard against the new missions (their clock starts
    now), and every loss of separation on the way is a warning naming both vehicles."""
    from ..checks import Finding
    from ..flight import fly_mission
    from ..separation import find_conflicts

    sep, vert = float(mission.min_separation_m), float(mission.min_vertical_m)
    out: list[Finding] = []
    for name, why in dropped.items():
        now, pv = states.get(name), plan.vehicle(name)
        if now is not None and now.lat_deg is not None and not now.airborne:
            continue                       # on the ground when last heard
        if now is None or now.lat_deg is None:
            out.append(Finding("separation", "warn", name, None, None, None, None, None, "",
                               f"{name} ({why}): where it is is not known (no link, no "
                               "progress.json): if it is in the air it may still fly its "
                               "mission across the new routes"))
            continue
        here = Resume(1, now.lat_deg, now.lon_deg, now.alt_amsl_m, vehicles[name].speed_mps)
        home = pv.items[0]
        rtl = mi.MissionItem(1, mi.Frame.MISSION, mi.Command.NAV_RETURN_TO_LAUNCH)
        down = mi.MissionItem(1, mi.Frame.GLOBAL_RELATIVE_ALT, mi.Command.NAV_LAND,
                              now.lat_deg, now.lon_deg, 0.0)
        hold = mi.MissionItem(1, mi.Frame.GLOBAL, mi.Command.NAV_LOITER_UNLIM, now.lat_deg,
                              now.lon_deg, now.alt_amsl_m)
        if now.behaviour in (None, "mission"):
            ways = [("flies on with its mission", pv.items,
                     replace(here, seq=max(now.current or 1, 1))),
                    ("returns home (GCS failsafe RTL)", [home, rtl], here)]
        else:
            ways = [{"return": ("flies home", [home, rtl], here),
                     "land": ("lands where it is", [home, down], here)}.get(
                now.behaviour, ("holds where it is", [home, hold], here))]
        ago = now.silent_s or 0.0
        for doing, items, resume in ways:
            path = fly_mission(VehicleMission(name, list(items), resume=resume), terrain,
                               vehicles[name])
            for other in report.paths.values():
                for c in find_conflicts([path, other], [-ago, 0.0], min_separation_m=sep,
                                        min_vertical_m=vert):
                    lat, lon = terrain.to_latlon(np.array([c.x_m]), np.array([c.y_m]))
                    out.append(Finding(
                        "separation", "warn", other.name, c.seq_b, float(lat[0]),
                        float(lon[0]), c.horizontal_m, sep, "m",
                        f"if {name} ({why}; last heard {ago:.0f} s ago in "
                        f"{now.mode or 'an unknown mode'}) {doing}, it comes "
                        f"{c.horizontal_m:.0f} m / {c.vertical_m:.0f} m from {other.name} "
                        f"(to item {c.seq_b}) {c.t_closest_s:.0f} s from now: watch for it, "
                        "and bring it home or down when its link comes back",
                        other=name, time_s=c.t_closest_s))
    return out


def _penalised(dist: np.ndarray, forbidden: set[tuple[int, int]], K: int,
               closed: bool) -> np.ndarray:
    """``dist`` with the forbidden legs made too long to take.

    A leg home (node ``K + N + k``: vehicle k's home) of an open route counts nowhere in
    the objective; it is forbidden through a closed problem whose legs home are free but
    for the forbidden ones (the same objective otherwise).
    """
    if not forbidden:
        return dist
    out = dist.copy()
    n = dist.shape[0]
    big = 1e3 * max(float(dist.max()), 1.0)
    if not closed and any(b >= n for _, b in forbidden):
        out[K:, :K] = 0.0
    for a, b in forbidden:
        if b >= n:          # home of vehicle b - n
            out[a, b - n] = out[a, b - n] + big
        else:
            out[a, b] += big
    return out


def _unflyable(view: _View, space: ConfigSpace, native: Terrain, routes: list[list[int]],
               mission: Mission, record: PlanRecord, K: int, N: int,
               fly_home: bool) -> set[tuple[int, int]]:
    """The legs (view nodes; ``K + N + k``: vehicle k's home) of the routes that stitching
    finds no safe straight leg for, each tried on its own.

    The planning grid may join two points through a gap the stitcher cannot fly (a shortest
    path squeezing past a peak at the ceiling, say): ``plan`` meets it only if its routes
    use that pair; a re-plan, with new pairs from where the vehicles are, may.
    """
    from ..stitch import stitch_routes

    frame = record.frame or "relative"
    layers = {v.name: v.layer_m or 0.0 for v in record.vehicles}
    bad = set()
    for k, vehicle in enumerate(mission.vehicles):
        nodes = [k, *routes[k], *([K + N + k] if fly_home else [])]
        one = replace(mission, vehicles=(vehicle,), tasks=())
        for a, b in zip(nodes[:-1], nodes[1:]):
            try:  # the leg as a route of its own: from a to b as its home
                stitch_routes(_View(view.oracle, view.sel[[a, b]]), space, _Routes([[]]), one,
                              closed=True, terrain=native, follow_terrain=frame == "terrain",
                              layers_m=layers, ends=[1])
            except PlanningError:
                bad.add((a, b))
    return bad


def _exact_legs(oracle: Any, sel: np.ndarray, routes: list[list[int]], starts: list[int],
                homes: list[int], fly_home: bool, progress: bool | None) -> _View:
    """Exact paths for the legs ``routes`` fly (a coarse oracle's D holds estimates, as in
    ``plan``), and the view of the oracle again."""
    legs = []
    for k, r in enumerate(routes):
        nodes = [starts[k], *(int(sel[t]) for t in r), *([homes[k]] if fly_home else [])]
        legs += list(zip(nodes[:-1], nodes[1:]))
    oracle.make_exact(legs, progress=progress)
    return _View(oracle, sel)


def _missions(view: _View, space: ConfigSpace, native: Terrain, routes: list[list[int]],
              flyers: list[tuple[PlanVehicle, VehicleNow, Vehicle, float | None]],
              replanned_mission: Mission, record: PlanRecord, names: list[str],
              remaining_names: list[str], visited: set[str], K: int,
              N: int) -> list[ReplannedVehicle]:
    """Stitch the routes (over the tasks ``names``) and make each vehicle's items: what it
    will fly from where it is (a vehicle whose tasks left, of all ``remaining_names``, come
    out unchanged keeps its mission)."""
    from ..missionfiles import route_items
    from ..stitch import Waypoint, stitch_routes

    closed = bool(record.closed)
    frame, end = record.frame or "relative", record.end or "rtl"
    fly_home = closed or end == "rtl"
    layers = {v.name: v.layer_m or 0.0 for v in record.vehicles}
    stitched = stitch_routes(view, space, _Routes(routes), replanned_mission, closed=fly_home,
                             terrain=native, follow_terrain=frame == "terrain",
                             layers_m=layers, ends=list(range(K + N, K + N + K)))
    out: list[ReplannedVehicle] = []
    for k, ((pv, now, vehicle, left_s), route) in enumerate(zip(flyers, stitched)):
        before = [t for t in pv.tasks if t not in visited and t in remaining_names]
        after = [names[t - K] for t in routes[k]]
        changed = after != before
        resume = None
        if now.airborne:
            resume = Resume(now.current if not changed and now.current else 1,
                            now.lat_deg, now.lon_deg, now.alt_amsl_m, vehicle.speed_mps)
        note = ""
        if now.airborne and now.behaviour == "hold":
            note = f"holds in {now.mode}: it flies the new mission once back in AUTO"
        elif not now.airborne and changed and after:
            note = "on the ground: arm it and start the mission (AUTO) to fly its new tasks"
        if not changed:
            out.append(ReplannedVehicle(pv.name, vehicle, pv, now, after, before, pv.items,
                                        False, None, resume, route, left_s, note))
            continue
        if not now.airborne and not after:
            # Nothing left for it on the ground: its mission is cleared to home alone, so
            # that no one starts it on tasks the others now fly.
            out.append(ReplannedVehicle(pv.name, vehicle, pv, now, after, before,
                                        [replace(pv.items[0], seq=0)], True, None, None,
                                        route, left_s, "no tasks left: its mission is "
                                        "cleared (home only); it stays on the ground"))
            continue
        hlat, hlon, halt = _home_of(pv)
        wps = list(route.waypoints)
        if now.airborne:
            # The vehicle's position as a waypoint of its own: it turns back to where the
            # re-plan found it and flies the checked legs from there.
            start = wps[0]
            home_wp = Waypoint(start.x_m, start.y_m, hlat, hlon, halt, halt, "home")
            wps = [home_wp, replace(start, task=None)] + wps[1:]
        items = route_items(wps, home_lat_deg=hlat, home_lon_deg=hlon, home_amsl_m=halt,
                            frame=frame, end=end, speed_mps=vehicle.speed_mps,
                            firmware=vehicle.firmware,
                            takeoff_alt_m=_takeoff_alt(pv, replanned_mission.safety_height_m))
        first = next(i for i, it in enumerate(items) if i > 1
                     and it.command in (mi.Command.DO_CHANGE_SPEED, mi.Command.NAV_WAYPOINT,
                                        mi.Command.NAV_RETURN_TO_LAUNCH, mi.Command.NAV_LAND))
        set_current = first if now.airborne else 0
        if resume is not None:
            resume = replace(resume, seq=first)
        out.append(ReplannedVehicle(pv.name, vehicle, pv, now, after, before, items, True,
                                    set_current, resume, route, left_s, note))
    return out


@dataclass
class _Routes:
    """The routes in the form ``stitch_routes`` reads (a Solution's ``routes``)."""

    routes: list[list[int]]


# -- the new plan directory ------------------------------------------------------------------

def replan_record(result: ReplanResult, out: Path) -> PlanRecord:
    """The ``plan.json`` of a re-plan written into ``out``: the plan's record, the new
    missions, ``parent``, the tasks it visits and per vehicle what changed."""
    from ..plan_record import ChecksRecord, TaskRecord, VehicleRecord

    plan, record, out = result.plan, result.plan.record, Path(out).resolve()

    def rel(p: Path) -> str:
        return os.path.relpath(Path(p).resolve(), out)

    before = {v.name: v for v in record.vehicles}
    flown = result.report.paths
    vehicles = []
    for v in result.vehicles:
        path, old = flown.get(v.name), before[v.name]
        vehicles.append(VehicleRecord(
            name=v.name, sysid=v.plan_vehicle.sysid, firmware=v.plan_vehicle.firmware,
            waypoints=f"{v.name}.waypoints", plan=f"{v.name}.plan", tasks=tuple(v.tasks),
            length_m=None if path is None else round(path.length_m, 2),
            waypoint_count=None if v.route is None else len(v.route.waypoints),
            item_count=len(v.items),
            flight_time_s=None if path is None else round(path.duration_s, 2),
            start_delay_s=0.0, layer_m=old.layer_m or 0.0, changed=v.changed,
            set_current=v.set_current, resume=v.resume))
    return replace(
        record, vehicles=tuple(vehicles), mission=rel(record.mission_path),
        dem=tuple(rel(p) for p in record.dem_paths),
        J=round(result.objective["J"], 3), total_m=round(result.objective["total_m"], 3),
        makespan_m=round(result.objective["makespan_m"], 3),
        checks=ChecksRecord(passed=result.report.passed),
        timings_s=dict(result.timings_s), parent=rel(plan.path),
        tasks=tuple(TaskRecord(t.name, t.lat_deg, t.lon_deg) for t in result.mission.tasks),
        source=None)


def replan_summary(result: ReplanResult) -> dict[str, Any]:
    """``replan.json``: what the re-plan did, beside its ``plan.json``
    (:data:`~gcs_planner.fleet.plandir.REPLAN_JSON`)."""
    return {
        "changes": result.changes.describe(),
        "dropped": result.dropped,
        "added": [{"name": t.name, "lat": t.lat_deg, "lon": t.lon_deg}
                  for t in result.changes.add_tasks],
        "cancelled": list(result.changes.cancel),
        "visited": result.visited, "remaining": result.remaining,
        "left_out": result.left_out,
        "possible_traffic": [f.message for f in result.traffic],
        "changed": [v.name for v in result.changed],
        "sources": {v.name: v.now.source for v in result.vehicles},
        "vehicles": {v.name: {"endurance_left_s": None if v.endurance_left_s is None
                              else round(v.endurance_left_s, 1),
                              "battery_pct": v.now.battery_pct, "note": v.note}
                     for v in result.vehicles},
        # every task of the lineage (visited ones too): what monitor counts
        "tasks": [{"name": t.name, "lat": t.lat_deg, "lon": t.lon_deg} for t in result.tasks],
    }


def write_replan_dir(result: ReplanResult, out: Path) -> PlanRecord:
    """Write the re-plan into ``out`` atomically; returns its ``plan.json`` record."""
    from ..atomic import atomic_directory
    from ..missionfiles import write_plan, write_routes_geojson, write_waypoints
    from ..plan_record import PLAN_JSON

    record = replan_record(result, out)
    with atomic_directory(out) as tmp:
        for v in result.vehicles:
            write_waypoints(tmp / f"{v.name}.waypoints", v.items)
            write_plan(tmp / f"{v.name}.plan", v.items, no_fly=result.mission.no_fly,
                       firmware=v.vehicle.firmware, cruise_speed_mps=v.vehicle.speed_mps)
        (tmp / PLAN_JSON).write_text(record.to_json(), encoding="utf-8")
        (tmp / REPLAN_JSON).write_text(json.dumps(replan_summary(result), indent=2) + "\n",
                                       encoding="utf-8")
        (tmp / "checks.txt").write_text(result.report.to_text(), encoding="utf-8")
        (tmp / "checks.json").write_text(result.report.to_json(), encoding="utf-8")
        write_routes_geojson(tmp / "routes.geojson",
                             [v.route for v in result.vehicles if v.route is not None])
        save_replan_png(tmp / REPLAN_PNG, result)
    return record


def save_replan_png(path: Path, result: ReplanResult) -> Path:
    """Old routes (as planned, the vehicles where they were) beside the new ones."""
    import io
    from types import SimpleNamespace

    from ..atomic import write_bytes_atomic
    from ..plots import colours, draw_routes, use_file_backend
    from ..stitch import Waypoint

    use_file_backend()
    import matplotlib.pyplot as plt

    terrain, plan = result.space.terrain, result.plan
    xmin, ymin = terrain.bounds[:2]

    def as_route(name: str, items: list[mi.MissionItem], tasks: dict[int, str],
                 now: VehicleNow | None = None) -> Any:
        """A drawable route of a mission's waypoints; from where the vehicle is now when
        ``now`` is given (what is left of it)."""
        first = 1 if now is None or now.current is None else now.current
        pts = [items[0]] + [it for it in items[first:] if it.command in (
            mi.Command.NAV_WAYPOINT, mi.Command.NAV_LAND) and it.has_position]
        if now is not None and now.lat_deg is not None:
            pts[0] = replace(items[0], lat_deg=now.lat_deg, lon_deg=now.lon_deg)
        x, y = terrain.to_xy(np.array([p.lat_deg for p in pts]), np.array([p.lon_deg for p in pts]))
        wps = [Waypoint(float(a), float(b), p.lat_deg, p.lon_deg, 0.0, 0.0,
                        "home" if k == 0 else tasks.get(p.seq))
               for k, (a, b, p) in enumerate(zip(x, y, pts))]
        return SimpleNamespace(vehicle=name, waypoints=wps,
                               tasks=[w.task for w in wps[1:] if w.task])

    old = [as_route(v.name, v.items, v.task_at) for v in plan.vehicles]
    new = [v.route if v.changed else as_route(v.name, v.items, v.plan_vehicle.task_at, v.now)
           for v in result.vehicles if v.route is not None]
    rows, cols = terrain.shape
    # Each vehicle keeps its colour in both panels (the re-plan has fewer vehicles).
    palette = dict(zip([v.name for v in plan.vehicles], colours(len(plan.vehicles))))
    fig, axes = plt.subplots(1, 2, figsize=(16.0, 8.0 * rows / cols + 0.8))
    try:
        draw_routes(axes[0], terrain, old, result.mission,
                    title=f"{plan.path.name}: the routes as planned")
        draw_routes(axes[1], terrain, new, result.mission,
                    title=f"re-plan: {result.changes.describe()}; "
                          f"{len(result.remaining)} tasks left, {len(result.changed)} missions "
                          "changed",
                    palette=[palette[r.vehicle if isinstance(r.vehicle, str) else r.vehicle.name]
                             for r in new])
        for v in result.vehicles:
            if v.now.lat_deg is not None:
                x, y = terrain.to_xy(np.array([v.now.lat_deg]), np.array([v.now.lon_deg]))
                for ax in axes:
                    ax.plot((x - xmin) / 1e3, (y - ymin) / 1e3, "D", ms=8,
                            color=palette[v.name], mec="black")
        visited = [t for t in result.tasks if t.name in set(result.visited)]
        if visited:
            x, y = terrain.to_xy(np.array([t.lat_deg for t in visited]),
                                 np.array([t.lon_deg for t in visited]))
            axes[1].plot((x - xmin) / 1e3, (y - ymin) / 1e3, "o", ms=6, mfc="lightgrey",
                         mec="dimgrey", label="visited")
        for name, why in result.dropped.items():
            last = result.last_seen.get(name)
            if last is not None:
                x, y = terrain.to_xy(np.array([last[0]]), np.array([last[1]]))
                for ax in axes:
                    ax.plot((x - xmin) / 1e3, (y - ymin) / 1e3, "X", ms=11,
                            color=palette.get(name, "k"), mec="black")
            axes[0].plot([], [], "X", color=palette.get(name, "k"), mec="black",
                         label=f"{name}: {why}" + (" (last seen)" if last else ""))
        axes[0].legend(loc="upper right", fontsize=7, framealpha=0.85)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
    finally:
        plt.close(fig)
    return write_bytes_atomic(path, buf.getvalue())


# -- upload ------------------------------------------------------------------------------

def upload_changed(result: ReplanResult, out: Path, links: dict[str, tuple[str, int]],
                   options: UploadOptions) -> list[UploadResult]:
    """Upload the changed missions only, each followed by its set-current; record the
    results in ``out/upload.json`` (which ``monitor`` follows)."""
    from ..atomic import write_text_atomic
    from ..mavlink.upload import UploadJob, upload_all

    jobs = []
    for v in result.changed:
        if v.name not in links:
            continue
        device, sysid = links[v.name]
        jobs.append(UploadJob(v.name, device, sysid, tuple(v.items), v.plan_vehicle.firmware,
                              set_current=v.set_current))
    results = upload_all(jobs, options) if jobs else []
    doc = {"time_unix": round(time.time(), 3),
           "vehicles": [{"vehicle": r.vehicle, "ok": r.ok, "items": r.items,
                         "set_current": next(j.set_current for j in jobs if j.vehicle == r.vehicle),
                         "elapsed_s": round(r.elapsed_s, 3), "error": r.error}
                        for r in results]}
    write_text_atomic(out / UPLOAD_JSON, json.dumps(doc, indent=2) + "\n")
    return results


"""Watching a team fly its plan: tracking, alarms, events and ``progress.json``.

:class:`Monitor` reads each vehicle's telemetry (:class:`~gcs_planner.fleet.telemetry.FleetLinks`)
against the mission it flies (:mod:`~gcs_planner.fleet.plandir`) and turns it into
:class:`Event` records:

* what happens: heard, mode changes, armed / disarmed, take-off, landing, items reached,
  **tasks visited** (MISSION_ITEM_REACHED at a task's waypoint, or a reported position
  within ``task_radius_m`` of a task), mission complete, STATUSTEXT, the switch to a re-plan's
  mission once ``replan --upload`` has put it on the vehicle (found through the plan
  lineage: a sibling directory whose ``plan.json`` names this one as parent, with its
  ``upload.json``);
* **alarms**, raised once and cleared when the condition goes: ``lost`` (no HEARTBEAT for
  ``lost_after_s`` of wall time), ``stuck`` (in the air and not 10 m further in
  ``stuck_after_s`` of the vehicle's clock, outside a planned hold), ``off_route``
  (cross-track error from the leg being flown over ``max_cross_track_m``; the leg starts at
  the previous waypoint, or where the vehicle was when its current item changed otherwise),
  ``battery`` (what is left, less the vehicle's reserve, will not fly the rest of the
  mission: at the planned rate, ``max_flight_time_s`` per 100 %, or at the rate measured
  since the end of the take-off climb if that is higher), ``conflict`` (two airborne vehicles closer than
  the mission's ``min_separation_m`` horizontally while closer than ``min_vertical_m``
  vertically) and ``conflict_ahead`` (the same within ``conflict_horizon_s`` at their
  present velocities).

Distances to go and ETAs are the checker's flight model
(:func:`gcs_planner.flight.fly_mission`) of the rest of the mission from the current
item; ETAs are shown on the wall clock, scaled by the vehicle clock's measured rate (a
simulator's speed-up).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import items as mi
from ..atomic import write_text_atomic
from ..mavlink.link import mavlink
from ..flight import VehicleMission, fly_mission
from .plandir import (PROGRESS_FORMAT, PROGRESS_JSON, PROGRESS_VERSION, PlanDir, PlanVehicle,
                      child_plans, load_plan_dir)
from .telemetry import FleetLinks, Note, Telemetry

if TYPE_CHECKING:
    from ..mission import Vehicle
    from ..terrain import Terrain

__all__ = ["ALARMS", "Event", "Monitor", "MonitorOptions", "PROGRESS_FORMAT", "utc"]

ALARMS = ("lost", "stuck", "off_route", "battery", "conflict", "conflict_ahead")
#: Vertical movement that counts as progress against the stuck alarm (climbs, descents).
_STUCK_VERTICAL_M = 5.0
#: Consecutive evaluations a battery or predicted-conflict condition must hold (noise).
_DEBOUNCE = 2
#: Battery drain is measured from the end of the take-off climb, once this much has been
#: flown and used; the percentage comes in whole units, so a point less is counted (the
#: rate is then a lower bound: ten points used, it is within a tenth of the true one).
_DRAIN_MIN_M, _DRAIN_MIN_PCT = 2000.0, 10.0
#: A battery alarm clears once the margin over the reserve is back above this (points).
_BATTERY_HYSTERESIS_PCT = 2.0
#: A vehicle whose mission is not the one tracked: re-plans are looked for this often, and
#: after this long the mismatch is an event (a re-plan's upload.json comes after the upload).
_MISMATCH_LOOK_S, _MISMATCH_TELL_S = 0.25, 10.0
#: A stuck vehicle has also been seen still for this long on the wall clock (telemetry of a
#: fast simulator lags its clock: a landing is reported a heartbeat after it happened).
_STUCK_MIN_WALL_S = 2.5


def utc(t: float) -> str:
    """ISO 8601 UTC time of a Unix time, to the millisecond."""
    return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class MonitorOptions:
    """Alarm thresholds of :class:`Monitor` (see the module notes)."""

    lost_after_s: float = 5.0
    stuck_after_s: float = 30.0
    stuck_radius_m: float = 10.0
    max_cross_track_m: float = 50.0
    conflict_horizon_s: float = 30.0
    task_radius_m: float = 5.0
    plans_every_s: float = 2.0

    def __post_init__(self) -> None:
        from ..errors import GcsPlannerError

        for name in ("lost_after_s", "stuck_after_s", "stuck_radius_m", "max_cross_track_m",
                     "conflict_horizon_s", "task_radius_m", "plans_every_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise GcsPlannerError(f"--{name.rsplit('_', 1)[0].replace('_', '-')} {v}: "
                                      "give a positive number")


@dataclass(frozen=True)
class Event:
    """One thing that happened (``kind``) to a vehicle (None: the team), at Unix ``time``.

    ``alarm`` is set for the alarm kinds (:data:`ALARMS`), True when raised and False when
    cleared; ``data`` holds the numbers behind the message.
    """

    time: float
    vehicle: str | None
    kind: str
    message: str
    alarm: bool | None = None
    data: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        """``12:03:04.120 uav3 LOST: no heartbeat for 5.0 s ...``."""
        clock = datetime.fromtimestamp(self.time).strftime("%H:%M:%S.%f")[:-3]
        kind = self.kind.upper() if self.alarm else self.kind
        if self.alarm is False:
            kind += " cleared"
        return f"{clock} {self.vehicle or '-':<8} {kind}: {self.message}"

    def to_json(self) -> dict[str, Any]:
        out = {"time_utc": utc(self.time), "time_unix": round(self.time, 3),
               "vehicle": self.vehicle, "kind": self.kind, "message": self.message}
        if self.alarm is not None:
            out["alarm"] = self.alarm
        out.update(self.data)
        return out


class _Track:
    """One vehicle as the monitor follows it."""

    def __init__(self, plan: PlanDir, pv: PlanVehicle, tel: Telemetry, vehicle: Vehicle,
                 terrain: Terrain) -> None:
        self.tel, self.vehicle, self.terrain = tel, vehicle, terrain
        self.visited: list[dict[str, Any]] = []
        self.alarms: dict[str, dict[str, Any]] = {}
        self.pending: dict[str, int] = {}
        self.flown = False
        self.was_airborne = False
        self.complete = False
        self.xyz: tuple[float, float, float] | None = None
        self.flown_m = 0.0
        self.drain_ref: tuple[float, float] | None = None   # (battery %, flown_m)
        self.stuck_ref: tuple[float, float, float, float, float] | None = None
        # x, y, z, vehicle clock and wall clock where it was last seen moving
        self.mismatch_told = False
        self.mismatch_since: float | None = None
        self.current_seen = False
        self.follow(plan, pv)

    def follow(self, plan: PlanDir, pv: PlanVehicle) -> None:
        """Track this mission from now on (the plan's, or a re-plan's after its upload)."""
        self.plan, self.pv = plan, pv
        if not self.tel.airborne:   # on the ground: it has this mission still to fly
            self.flown = self.complete = False
        items = pv.items
        self.takeoff_seq = next((it.seq for it in items if it.command in (
            mi.Command.NAV_TAKEOFF, mi.Command.NAV_VTOL_TAKEOFF)), 0)
        lat = np.array([it.lat_deg if it.has_position else np.nan for it in items])
        lon = np.array([it.lon_deg if it.has_position else np.nan for it in items])
        x, y = self.terrain.to_xy(np.nan_to_num(lat, nan=items[0].lat_deg),
                                  np.nan_to_num(lon, nan=items[0].lon_deg))
        self.item_xy = np.column_stack([x, y])
        self.positional = np.isfinite(lat)
        self.positional[0] = True
        # The rest of the mission after each item, as the checker flies it.
        path = fly_mission(VehicleMission(pv.name, items, resume=pv.resume), self.terrain,
                           self.vehicle)
        step = np.hypot(np.hypot(np.diff(path.x_m), np.diff(path.y_m)), np.diff(path.z_m))
        cum = np.concatenate(([0.0], np.cumsum(step)))
        self.rest_m: dict[int, float] = {}
        self.rest_s: dict[int, float] = {}
        self.arrive_z: dict[int, float] = {}
        for g, end in enumerate(path.seg_ends()):
            seq = int(path.seg_item[g])
            if seq not in self.rest_m:
                self.rest_m[seq] = float(cum[-1] - cum[end])
                self.rest_s[seq] = float(path.t_s[-1] - path.t_s[end])
                self.arrive_z[seq] = float(path.z_m[end])
        self.speed_mps = float(self.vehicle.speed_mps)
        # A new mission is flown from where the vehicle is (a set-current follows its upload).
        self.origin: np.ndarray | None = None if self.xyz is None else np.array(self.xyz[:2])
        self.origin_seq: int | None = self.tel.current

    # -- geometry of the leg being flown ---------------------------------------------------

    def target(self, seq: int) -> np.ndarray | None:
        """Where item ``seq`` goes (RTL: home; no position: None)."""
        if not 0 < seq < len(self.pv.items):
            return None
        it = self.pv.items[seq]
        if it.command == mi.Command.NAV_RETURN_TO_LAUNCH:
            return self.item_xy[0]
        return self.item_xy[seq] if self.positional[seq] else None

    def previous_target(self, seq: int) -> np.ndarray | None:
        """Position of the last positional item before ``seq`` (home for the first)."""
        for s in range(seq - 1, -1, -1):
            t = self.item_xy[s] if s == 0 else self.target(s)
            if t is not None and self.pv.items[s].command != mi.Command.NAV_TAKEOFF:
                return t
        return self.item_xy[0]

    def on_current(self, seq: int, previous: int | None) -> None:
        """The current item changed: where its leg starts."""
        if self.xyz is None:
            return
        if previous is not None and seq == previous + 1 or previous is None:
            self.origin = self.previous_target(seq)  # normal progression
        else:
            self.origin = np.array(self.xyz[:2])     # a set-current: from where it was
        self.origin_seq = seq

    def cross_track_m(self) -> float | None:
        """Horizontal distance from the leg being flown (None when not on a leg)."""
        cur = self.tel.current
        if self.xyz is None or cur is None:
            return None
        b = self.target(cur)
        if b is None or self.pv.items[cur].command == mi.Command.NAV_TAKEOFF:
            return None
        a = self.origin if self.origin_seq == cur and self.origin is not None \
            else self.previous_target(cur)
        p = np.array(self.xyz[:2])
        d = b - a
        dd = float(d @ d)
        u = 0.0 if dd == 0 else float(np.clip((p - a) @ d / dd, 0.0, 1.0))
        return float(np.hypot(*(p - (a + u * d))))

    def to_go(self) -> tuple[float, float] | None:
        """(metres, vehicle seconds) left: to the current item, then the rest as planned."""
        cur = self.tel.current
        if self.xyz is None or cur is None or cur not in self.rest_m:
            return None
        b = self.target(cur)
        here = 0.0
        if b is not None:
            dz = self.arrive_z.get(cur, self.xyz[2]) - self.xyz[2]
            here = math.hypot(math.hypot(*(b - np.array(self.xyz[:2]))), dz)
        speed = max(self.speed_mps, 0.1)
        return here + self.rest_m[cur], here / speed + self.rest_s[cur]

    @property
    def state(self) -> str:
        if "lost" in self.alarms:
            return "lost"
        if self.tel.airborne:
            return "flying"
        if self.flown:
            return "landed"
        return "armed" if self.tel.armed else "waiting"


class Monitor:
    """Follows a team against its plan (module notes).

    Parameters
    ----------
    plan : PlanDir
        The plan the vehicles fly (``progress.json`` is kept in its directory).
    links : FleetLinks
        The vehicles, by the plan's vehicle names.
    terrain : Terrain
        The mission's DEM (metric positions, terrain-frame items).
    options : MonitorOptions
    emit : callable, optional
        Called with each :class:`Event` as it happens.
    clock : callable
        Wall clock (``time.monotonic``); Unix time is derived from it.
    """

    def __init__(self, plan: PlanDir, links: FleetLinks, terrain: Terrain,
                 options: MonitorOptions = MonitorOptions(),
                 emit: Callable[[Event], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.plan, self.links, self.terrain, self.options = plan, links, terrain, options
        self.emit = emit or (lambda e: None)
        self.clock = clock
        self._unix_offset = time.time() - clock()
        self.started = clock()
        self._next_plans = self.started + options.plans_every_s
        self._plans: dict[Path, PlanDir] = {plan.path: plan}
        self.tasks = {t.name: t for t in plan.tasks}
        self._task_xy = self._tasks_xy()
        mission = plan.mission
        vehicles = {v.name: v for v in mission.vehicles}
        self.tracks: dict[str, _Track] = {}
        for name, tel in links.telemetry.items():
            pv = plan.vehicle(name)
            if pv is None:
                continue
            self.tracks[name] = _Track(plan, pv, tel, vehicles[name], terrain)
        self.events: list[Event] = []

    # -- the loop ---------------------------------------------------------------------------

    def unix(self, now: float) -> float:
        return now + self._unix_offset

    def step(self, now: float | None = None) -> list[Event]:
        """Read what came in, update every vehicle, raise and clear alarms."""
        now = self.clock() if now is None else now
        out: list[Event] = []
        notes = self.links.poll(now)
        for name, track in self.tracks.items():
            self._positions(track, now, out)
        for note in notes:
            if note.vehicle in self.tracks:
                self._note(self.tracks[note.vehicle], note, now, out)
        for track in self.tracks.values():
            self._states(track, now, out)
        self._separation(now, out)
        if now >= self._next_plans:
            self._next_plans = now + self.options.plans_every_s
            self._follow_replans(now, out)
        for e in out:
            self.emit(e)
        self.events += out
        return out

    def done(self) -> bool:
        """Every vehicle has flown and landed, or is lost; and one has flown."""
        tracks = self.tracks.values()
        return any(t.flown for t in tracks) and all(
            t.state == "lost" or (t.flown and not t.tel.airborne) for t in tracks)

    def unvisited(self) -> list[str]:
        seen = {v["task"] for t in self.tracks.values() for v in t.visited}
        return [name for name in self.tasks if name not in seen]

    # -- per vehicle --------------------------------------------------------------------------

    def _event(self, out: list[Event], now: float, vehicle: str | None, kind: str,
               message: str, alarm: bool | None = None, **data: Any) -> None:
        out.append(Event(self.unix(now), vehicle, kind, message, alarm, data))

    def _alarm(self, track: _Track, out: list[Event], now: float, kind: str, raised: bool,
               message: str, **data: Any) -> None:
        """Raise (once) or clear an alarm of a vehicle."""
        active = kind in track.alarms
        if raised and not active:
            track.alarms[kind] = {"message": message, "since_utc": utc(self.unix(now)), **data}
            self._event(out, now, track.tel.name, kind, message, True, **data)
        elif raised:
            track.alarms[kind].update(message=message, **data)
        elif active:
            del track.alarms[kind]
            self._event(out, now, track.tel.name, kind, message, False)

    def _debounced(self, track: _Track, key: str, condition: bool) -> bool:
        n = track.pending.get(key, 0) + 1 if condition else 0
        track.pending[key] = n
        return n >= _DEBOUNCE

    def _positions(self, track: _Track, now: float, out: list[Event]) -> None:
        """Every position reported since the last step: distance flown, task visits."""
        tel = track.tel
        reports, tel.positions = tel.positions, []
        if not reports:
            return
        lat, lon, alt = (np.array(c) for c in zip(*reports))
        x, y = self.terrain.to_xy(lat, lon)
        if tel.airborne:
            xs = np.concatenate(([track.xyz[0]], x)) if track.xyz is not None else x
            ys = np.concatenate(([track.xyz[1]], y)) if track.xyz is not None else y
            track.flown_m += float(np.hypot(np.diff(xs), np.diff(ys)).sum())
        track.xyz = (float(x[-1]), float(y[-1]), float(alt[-1]))
        if track.origin is None and tel.current is not None:
            track.on_current(tel.current, None)
        # A reported position this close to a task visits it.
        if self._task_xy.size and tel.airborne:
            d = np.hypot(self._task_xy[:, 0, None] - x[None, :],
                         self._task_xy[:, 1, None] - y[None, :]).min(axis=1)
            for k in np.flatnonzero(d <= self.options.task_radius_m):
                self._visit(track, self._task_names[k], now, out, how="position",
                            distance_m=round(float(d[k]), 1))

    def _visit(self, track: _Track, task: str, now: float, out: list[Event], *,
               how: str, **data: Any) -> None:
        """Record a vehicle's visit of a task; an event when no vehicle had visited it."""
        if any(v["task"] == task for v in track.visited):
            return
        first = task in self.unvisited()
        track.visited.append({"task": task, "time_utc": utc(self.unix(now)), "how": how,
                              **data})
        if first:
            mine = sum(1 for v in track.visited if v["task"] in track.pv.tasks)
            done = len(self.tasks) - len(self.unvisited())
            self._event(out, now, track.tel.name, "visited",
                        f"task {task} ({how}; {mine}/{len(track.pv.tasks)} of its tasks, "
                        f"{done}/{len(self.tasks)} in all)", task=task, how=how, **data)

    def _note(self, track: _Track, note: Note, now: float, out: list[Event]) -> None:
        name, tel = note.vehicle, track.tel
        if note.kind == "heard":
            self._event(out, now, name, "heard", f"sysid {tel.sysid}, {tel.firmware}, "
                        f"mode {tel.mode_name}", sysid=tel.sysid, firmware=tel.firmware)
        elif note.kind == "mode":
            self._event(out, now, name, "mode", f"mode {note.value}", mode=note.value)
        elif note.kind == "armed":
            self._event(out, now, name, "armed" if note.value else "disarmed",
                        "armed" if note.value else "disarmed")
        elif note.kind == "current":
            previous = track.origin_seq
            track.on_current(int(note.value), previous)
            if not track.current_seen and tel.item_count in (None, len(track.pv.items)):
                # Heard first in the middle of its mission: what lies behind it is done.
                for seq, task in sorted(track.pv.task_at.items()):
                    if seq < int(note.value):
                        self._visit(track, task, now, out, how="before the monitor", item=seq)
            track.current_seen = True
        elif note.kind == "reached":
            seq = int(note.value)
            task = track.pv.task_at.get(seq)
            n = len(track.pv.items) - 1
            self._event(out, now, name, "reached", f"item {seq}/{n}"
                        + (f" (task {task})" if task else ""), item=seq)
            if task is not None:
                self._visit(track, task, now, out, how="item", item=seq)
        elif note.kind == "text":
            self._event(out, now, name, "statustext", str(note.value), severity=note.severity)

    def _states(self, track: _Track, now: float, out: list[Event]) -> None:
        tel, name, opt = track.tel, track.tel.name, self.options
        age = tel.age_s(now)
        silent = age > opt.lost_after_s if tel.heard_s is not None else \
            now - self.started > opt.lost_after_s
        where = ""
        if tel.lat_deg is not None:
            where = f"; last at {tel.lat_deg:.6f}, {tel.lon_deg:.6f}, item {tel.current}"
        if silent:
            said = ("nothing heard since the monitor started" if tel.heard_s is None
                    else f"no heartbeat for {age:.1f} s")
            self._alarm(track, out, now, "lost", True, said + where,
                        limit_s=opt.lost_after_s)
            return
        self._alarm(track, out, now, "lost", False, f"heard again after {age:.1f} s")
        if tel.airborne and not track.was_airborne:
            track.flown = True
            self._event(out, now, name, "takeoff", f"in the air, mode {tel.mode_name}")
        elif track.was_airborne and not tel.airborne:
            self._event(out, now, name, "landed", "on the ground" + where)
        track.was_airborne = tel.airborne
        complete = tel.mission_state == mavlink.MISSION_STATE_COMPLETE and track.flown
        if complete and not track.complete:
            self._event(out, now, name, "mission_complete", f"{len(track.visited)} tasks "
                        f"visited ({len(track.pv.tasks)} planned)")
        track.complete = complete
        self._stuck(track, now, out)
        if tel.item_count is not None and tel.item_count != len(track.pv.items):
            # A new mission on the vehicle: a re-plan's upload (look for it now), or another
            # ground station's.  Until it is known, its legs and distances are not.
            track.mismatch_since = track.mismatch_since or now
            self._next_plans = min(self._next_plans, now + _MISMATCH_LOOK_S)
            if now - track.mismatch_since > _MISMATCH_TELL_S and not track.mismatch_told:
                track.mismatch_told = True
                self._event(out, now, name, "mission_mismatch",
                            f"the vehicle holds {tel.item_count} items, {track.pv.path} has "
                            f"{len(track.pv.items)}, and no re-plan of {track.plan.path} was "
                            "uploaded to it: another ground station changed its mission; no "
                            "route or battery alarms until it is known")
            return
        track.mismatch_since = None
        self._route(track, now, out)
        self._battery(track, now, out)

    def _stuck(self, track: _Track, now: float, out: list[Event]) -> None:
        tel, opt = track.tel, self.options
        if not tel.airborne or track.xyz is None or tel.boot_s is None:
            track.stuck_ref = None
            self._alarm(track, out, now, "stuck", False, "on the ground")
            return
        x, y, z = track.xyz
        ref = track.stuck_ref
        if (ref is None or math.hypot(x - ref[0], y - ref[1]) > opt.stuck_radius_m
                or abs(z - ref[2]) > _STUCK_VERTICAL_M or tel.boot_s < ref[3]):
            track.stuck_ref = (x, y, z, tel.boot_s, now)
            self._alarm(track, out, now, "stuck", False, "moving again")
            return
        held = tel.boot_s - ref[3]
        if now - ref[4] < _STUCK_MIN_WALL_S:
            return
        cur = tel.current
        it = track.pv.items[cur] if cur is not None and 0 < cur < len(track.pv.items) else None
        planned = 0.0
        if it is not None and tel.mode is not None and tel.mode.behaviour == "mission":
            if it.command == mi.Command.NAV_LOITER_UNLIM:
                planned = math.inf
            elif it.command in (mi.Command.NAV_WAYPOINT, mi.Command.NAV_LOITER_TIME):
                planned = max(it.param1, 0.0) if math.isfinite(it.param1) else 0.0
        if held > opt.stuck_after_s + planned:
            self._alarm(track, out, now, "stuck", True,
                        f"not {opt.stuck_radius_m:.0f} m further in {held:.0f} s of flight "
                        f"(mode {tel.mode_name}, item {cur}) at {tel.lat_deg:.6f}, "
                        f"{tel.lon_deg:.6f}", held_s=round(held, 1))

    def _route(self, track: _Track, now: float, out: list[Event]) -> None:
        tel, opt = track.tel, self.options
        flying_mission = tel.airborne and tel.mode is not None and tel.mode.behaviour == "mission"
        xte = track.cross_track_m() if flying_mission else None
        if xte is None:
            self._alarm(track, out, now, "off_route", False, "not flying a leg of its mission")
            return
        if xte > opt.max_cross_track_m:
            self._alarm(track, out, now, "off_route", True,
                        f"{xte:.0f} m off the leg to item {tel.current} (limit "
                        f"{opt.max_cross_track_m:.0f} m) at {tel.lat_deg:.6f}, "
                        f"{tel.lon_deg:.6f}", cross_track_m=round(xte, 1))
        else:
            self._alarm(track, out, now, "off_route", False,
                        f"back on its route ({xte:.0f} m off)")

    def _battery(self, track: _Track, now: float, out: list[Event]) -> None:
        tel, v = track.tel, track.vehicle
        left = tel.battery_pct
        togo = track.to_go()
        if left is None or togo is None or not tel.airborne:
            track.drain_ref = None
            track.pending["battery"] = 0
            return
        metres, seconds = togo
        # The rate is measured from the end of the take-off climb (which burns more than
        # cruise: measured from the ground, it would call a good battery short), or a new pack.
        climbing = tel.current is not None and tel.current <= track.takeoff_seq
        if track.drain_ref is None or left > track.drain_ref[0] or climbing:
            track.drain_ref = (left, track.flown_m)
        need = []
        if v.max_flight_time_s:
            need.append(100.0 * seconds / v.max_flight_time_s)
        used, flown = track.drain_ref[0] - left, track.flown_m - track.drain_ref[1]
        if used >= _DRAIN_MIN_PCT and flown >= _DRAIN_MIN_M:
            need.append(metres * (used - 1.0) / flown)
        if not need:
            return
        needed, reserve = max(need), 100.0 * v.reserve
        margin = left - needed - reserve
        if self._debounced(track, "battery", margin < 0):
            self._alarm(track, out, now, "battery", True,
                        f"{left:.0f} % left will not last: the remaining "
                        f"{metres / 1000:.1f} km needs {needed:.0f} % (+{reserve:.0f} % "
                        "reserve)", battery_pct=left, needed_pct=round(needed, 1),
                        reserve_pct=reserve, to_go_m=round(metres))
        elif self._debounced(track, "battery_ok", margin >= _BATTERY_HYSTERESIS_PCT):
            self._alarm(track, out, now, "battery", False,
                        f"{left:.0f} % left, {needed:.0f} % needed")

    # -- the team ------------------------------------------------------------------------------

    def _separation(self, now: float, out: list[Event]) -> None:
        m = self.plan.mission
        sep, vert, horizon = m.min_separation_m, m.min_vertical_m, self.options.conflict_horizon_s
        flying = [t for t in self.tracks.values()
                  if t.tel.airborne and t.xyz is not None and "lost" not in t.alarms]
        for i, a in enumerate(flying):
            for b in flying[i + 1:]:
                pa, va = self._now_state(a, now)
                pb, vb = self._now_state(b, now)
                r, w = pb - pa, vb - va
                h, dz = math.hypot(r[0], r[1]), abs(r[2])
                key = f"conflict:{b.tel.name}"
                close = h < sep and dz < vert
                self._pair_alarm(a, b, out, now, "conflict", close,
                                 f"{b.tel.name} {h:.0f} m away horizontally, {dz:.0f} m "
                                 f"vertically (minima {sep:.0f} / {vert:.0f} m)", key,
                                 horizontal_m=round(h, 1), vertical_m=round(dz, 1))
                # Closest horizontal approach at the present velocities, within the horizon.
                ww = w[0] ** 2 + w[1] ** 2
                t = 0.0 if ww == 0 else min(max(-(r[0] * w[0] + r[1] * w[1]) / ww, 0.0),
                                             horizon)
                q = r + t * w
                ahead = (not close and math.hypot(q[0], q[1]) < sep and abs(q[2]) < vert
                         and t > 0)
                self._pair_alarm(a, b, out, now, "conflict_ahead",
                                 self._debounced(a, "ahead:" + b.tel.name, ahead),
                                 f"{b.tel.name} within {math.hypot(q[0], q[1]):.0f} m in "
                                 f"{t:.0f} s at the present velocities",
                                 f"conflict_ahead:{b.tel.name}", in_s=round(t, 1))

    def _pair_alarm(self, a: _Track, b: _Track, out: list[Event], now: float, kind: str,
                    raised: bool, message: str, key: str, **data: Any) -> None:
        active = key in a.alarms
        if raised and not active:
            a.alarms[key] = {"message": message, "other": b.tel.name, **data}
            self._event(out, now, a.tel.name, kind, message, True, other=b.tel.name, **data)
        elif not raised and active:
            del a.alarms[key]
            self._event(out, now, a.tel.name, kind, f"{b.tel.name} clear", False,
                        other=b.tel.name)

    def _now_state(self, track: _Track, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Position extrapolated to ``now`` (metres) and velocity (m per vehicle second)."""
        tel = track.tel
        v = np.array(tel.velocity_mps)
        age = (now - tel.position_s) * tel.clock_rate if tel.position_s is not None else 0.0
        return np.array(track.xyz) + v * age, v

    # -- re-plans ----------------------------------------------------------------------------

    def _tasks_xy(self) -> np.ndarray:
        self._task_names = list(self.tasks)
        if not self._task_names:
            return np.empty((0, 2))
        lat = np.array([t.lat_deg for t in self.tasks.values()])
        lon = np.array([t.lon_deg for t in self.tasks.values()])
        x, y = self.terrain.to_xy(lat, lon)
        return np.column_stack([x, y])

    def _load(self, path: Path) -> PlanDir | None:
        if path not in self._plans:
            try:
                self._plans[path] = load_plan_dir(path)
            except Exception:  # a half-written or foreign directory: look again later
                return None
        return self._plans[path]

    def _follow_replans(self, now: float, out: list[Event]) -> None:
        """Switch vehicles to a re-plan's mission once ``replan --upload`` put it there."""
        for track in self.tracks.values():
            for child_path in child_plans(track.plan.path):
                child = self._load(child_path)
                if child is None:
                    continue
                result = child.uploaded().get(track.tel.name)
                pv = child.vehicle(track.tel.name)
                if pv is None or not result or not result.get("ok"):
                    continue
                # The vehicle holds that mission: uploaded since the monitor started, or the
                # vehicle's mission has the re-plan's length and not this one's (a monitor
                # restarted on an older plan; an old re-plan directory left beside it).
                count = track.tel.item_count
                recent = float(child.uploaded_at or 0.0) >= self.unix(self.started)
                if not recent and (count is None or count != len(pv.items)
                                   or count == len(track.pv.items)):
                    continue
                track.follow(child, pv)
                track.mismatch_since, track.mismatch_told = None, False
                for kind in ("off_route", "battery"):  # judged again against the new mission
                    self._alarm(track, out, now, kind, False, "its mission changed")
                known = len(self.tasks)
                self.tasks = {t.name: t for t in child.tasks}
                self._task_xy = self._tasks_xy()
                self._event(out, now, track.tel.name, "mission_changed",
                            f"flies {pv.path} now (re-plan of {child.parent}): "
                            f"{len(pv.tasks)} tasks" + (f"; {len(self.tasks) - known:+d} "
                                                        "tasks in the plan" if
                                                        len(self.tasks) != known else ""),
                            plan=str(child.path))
                break

    # -- what it writes ------------------------------------------------------------------------

    def progress(self, now: float | None = None) -> dict[str, Any]:
        """The ``progress.json`` document (module notes, docs/operations.md)."""
        now = self.clock() if now is None else now
        vehicles = []
        for name, t in self.tracks.items():
            tel = t.tel
            togo = t.to_go()
            vehicles.append({
                "name": name, "sysid": tel.sysid, "plan": str(t.plan.path),
                "mission": t.pv.path.name, "state": t.state, "mode": tel.mode_name,
                "armed": tel.armed, "airborne": tel.airborne,
                "last_heard_utc": None if tel.heard_s is None else utc(self.unix(tel.heard_s)),
                "age_s": None if tel.heard_s is None else round(now - tel.heard_s, 2),
                "position": None if tel.lat_deg is None else {
                    "lat_deg": tel.lat_deg, "lon_deg": tel.lon_deg,
                    "alt_amsl_m": tel.alt_amsl_m, "relative_alt_m": tel.relative_alt_m},
                "current": tel.current, "items": len(t.pv.items),
                "items_on_vehicle": tel.item_count, "mission_state": tel.mission_state,
                "battery_pct": tel.battery_pct, "voltage_v": tel.voltage_v,
                "visited": t.visited, "tasks": list(t.pv.tasks),
                "distance_to_go_m": None if togo is None else round(togo[0], 1),
                "eta_s": None if togo is None else round(togo[1], 1),
                "clock_rate": round(tel.clock_rate, 3),
                "alarms": sorted(t.alarms),
            })
        unvisited = self.unvisited()
        return {"format": PROGRESS_FORMAT, "version": PROGRESS_VERSION,
                "plan": str(self.plan.path), "updated_utc": utc(self.unix(now)),
                "tasks": {"total": len(self.tasks),
                          "visited": [n for n in self.tasks if n not in unvisited],
                          "unvisited": unvisited},
                "vehicles": vehicles}

    def write_progress(self, now: float | None = None) -> Path:
        """Write ``progress.json`` into the plan directory, atomically."""
        import json

        return write_text_atomic(self.plan.path / PROGRESS_JSON,
                                 json.dumps(self.progress(now), indent=2) + "\n")

    def status_lines(self, now: float | None = None) -> list[str]:
        """One live line per vehicle (docs/operations.md explains the columns)."""
        now = self.clock() if now is None else now
        lines = []
        for name, t in self.tracks.items():
            tel = t.tel
            n = len(t.pv.items) - 1
            cur = "-" if tel.current is None else str(tel.current)
            mine = sum(1 for v in t.visited if v["task"] in t.pv.tasks)
            pos = ("-" if tel.lat_deg is None else
                   f"{tel.lat_deg:.5f},{tel.lon_deg:.5f} {tel.relative_alt_m:4.0f}m")
            togo = t.to_go()
            if togo is None:
                dist = eta = "-"
            else:
                dist = f"{togo[0] / 1000:.1f}km"
                wall = togo[1] / max(tel.clock_rate, 1e-3)
                eta = datetime.fromtimestamp(self.unix(now) + wall).strftime("%H:%M:%S")
            bat = "-" if tel.battery_pct is None else f"{tel.battery_pct:.0f}%"
            if tel.voltage_v is not None:
                bat += f" {tel.voltage_v:.1f}V"
            seen = "never" if tel.heard_s is None else f"{now - tel.heard_s:.1f}s"
            flags = " ".join(k.upper() for k in sorted(t.alarms))
            lines.append(f"{name:<8} {t.state:<7} {tel.mode_name:<9} "
                         f"{'armed' if tel.armed else 'disarm':<6} item {cur:>3}/{n:<3} "
                         f"tasks {mine:>2}/{len(t.pv.tasks):<2} {pos:<27} to go {dist:>7} "
                         f"ETA {eta:>8} bat {bat:<10} seen {seen:>6} {flags}".rstrip())
        return lines

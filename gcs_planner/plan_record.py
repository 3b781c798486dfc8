"""``plan.json``: what a plan directory holds and what it was planned from, as one record.

``gcs-planner plan`` builds it (:meth:`gcs_planner.pipeline.PlanResult.record`) and writes it
beside the mission files; ``check DIR`` and ``upload DIR`` read it back
(:meth:`PlanRecord.read`).  This module is the one place that knows its keys: writers fill a
:class:`PlanRecord`, readers get one, nobody indexes the JSON by string.

The document (``version`` 1)::

    {"format": "gcs-planner-plan", "version": 1, "name": ..., "mission": path, "dem": path
     or [tile paths], "method", "alpha", "seed", "closed", "home_leg", "frame", "end",
     "J", "total_m", "makespan_m", "checks": {"passed", "forced", "report", "json"},
     "timings_s": {stage: s}, "vehicles": [{"name", "sysid", "firmware", "waypoints",
     "plan", "tasks", "length_m", "planned_length_m", "waypoint_count", "item_count",
     "min_clearance_m", "max_agl_m", "flight_time_s", "start_delay_s", "layer_m"}, ...]}

A re-plan (``gcs-planner replan``, :mod:`gcs_planner.fleet`) adds ``time_limit_s`` (the
planner's, as asked), ``parent`` (the plan directory it was made from), ``tasks`` (the tasks
it visits, ``[{"name", "lat", "lon"}]``, when they are not the mission file's: what is left,
added ones included) and per vehicle ``changed`` (its mission differs from the parent's),
``set_current`` (the item made current after the upload, home at 0) and ``resume`` (where it
picks the mission up in the air, :class:`gcs_planner.flight.Resume`); they are written
only when set, so a plan's ``plan.json`` is as before.

Paths are relative to the directory holding ``plan.json`` (absolute ones are kept).  A
reader needs ``format``, ``version`` and each vehicle's ``name``; every other key may be
missing (a plan.json from before it was recorded, e.g. ``firmware``) and is then None.
Keys this version does not know are ignored, so that a newer minor addition still loads.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import MissionFileError

if TYPE_CHECKING:
    from .flight import Resume

__all__ = ["PLAN_FORMAT", "PLAN_JSON", "PLAN_VERSION", "ChecksRecord", "PlanRecord",
           "TaskRecord", "VehicleRecord"]

PLAN_JSON = "plan.json"
PLAN_FORMAT = "gcs-planner-plan"
#: The version written; a reader takes it and every older one.
PLAN_VERSION = 1
#: Mission file suffixes a vehicle's file is looked for with, in order of preference.
MISSION_SUFFIXES = (".waypoints", ".plan")
_RERUN = "re-run gcs-planner plan"
_RERUN_REPLAN = "re-run gcs-planner replan"
#: Vehicle keys only a re-plan writes: left out of the JSON when None.
_OPTIONAL = frozenset({"changed", "set_current", "resume"})


@dataclass(frozen=True)
class ChecksRecord:
    """The pre-flight checks of a plan: verdict, whether ``--force`` wrote it anyway, files."""

    passed: bool
    forced: bool = False
    report: str = "checks.txt"
    json: str = "checks.json"


@dataclass(frozen=True)
class TaskRecord:
    """A task a plan visits (``tasks``: a re-plan's own list)."""

    name: str
    lat: float
    lon: float


@dataclass(frozen=True)
class VehicleRecord:
    """One vehicle of a plan (every field but ``name``: None when the file does not say)."""

    name: str
    sysid: int | None = None             # MAVLink system id; None: index + 1 in the plan
    firmware: str | None = None          # planned for (gcs_planner.items.Firmware name)
    waypoints: str | None = None         # its mission files: <name>.waypoints ...
    plan: str | None = None              # ... and <name>.plan
    tasks: tuple[str, ...] = ()          # the tasks it visits, in order
    length_m: float | None = None        # 3D, written waypoints after take-off (+ RTL leg)
    planned_length_m: float | None = None  # the route in the oracle D: what J counts
    waypoint_count: int | None = None
    item_count: int | None = None
    min_clearance_m: float | None = None  # over the stitched legs (None: no leg)
    max_agl_m: float | None = None
    flight_time_s: float | None = None   # the checker's flight model, without start delay
    start_delay_s: float | None = None   # --deconflict delay; None: the mission's
    layer_m: float | None = None         # the altitude layer of --deconflict layers
    changed: bool | None = None          # a re-plan's: its mission differs from the parent's
    set_current: int | None = None       # a re-plan's: made current after the upload
    resume: Resume | None = None         # a re-plan's: picked up in the air there

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: every field, in the order declared (a re-plan's only when set)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _OPTIONAL and value is None:
                continue
            out[f.name] = (list(value) if f.name == "tasks" else
                           asdict(value) if f.name == "resume" else value)
        return out


@dataclass(frozen=True)
class PlanRecord:
    """The whole of ``plan.json`` (see the module docstring for the keys).

    ``source`` is the file it was read from (None for a record built in memory): relative
    paths resolve against its directory, and messages name it.
    """

    vehicles: tuple[VehicleRecord, ...]
    name: str | None = None              # the mission's
    mission: str | None = None           # the mission file planned from
    dem: tuple[str, ...] = ()            # its DEM: one file, or the tiles of a mosaic
    method: str | None = None            # planner, alpha and seed of planners.solve
    alpha: float | None = None
    seed: int | None = None
    closed: bool | None = None           # routes optimised back home
    home_leg: str | None = None          # "planned", "appended for RTL" or "none"
    frame: str | None = None             # --frame and --end of the mission items
    end: str | None = None
    J: float | None = None               # objective, total and makespan over the oracle
    total_m: float | None = None
    makespan_m: float | None = None
    checks: ChecksRecord | None = None
    timings_s: Mapping[str, float] = field(default_factory=dict)
    time_limit_s: float | None = None    # the planner's time limit, as asked
    parent: str | None = None            # a re-plan's: the plan it was made from
    tasks: tuple[TaskRecord, ...] | None = None  # a re-plan's: the tasks it visits
    version: int = PLAN_VERSION
    source: Path | None = field(default=None, compare=False, repr=False)

    # -- writing ---------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The JSON document: one DEM file as a string, the tiles of a mosaic as a list."""
        return {
            "format": PLAN_FORMAT, "version": self.version, "name": self.name,
            "mission": self.mission,
            "dem": (None if not self.dem else self.dem[0] if len(self.dem) == 1
                    else list(self.dem)),
            "method": self.method, "alpha": self.alpha, "seed": self.seed,
            "closed": self.closed, "home_leg": self.home_leg, "frame": self.frame,
            "end": self.end, "J": self.J, "total_m": self.total_m,
            "makespan_m": self.makespan_m,
            "checks": None if self.checks is None else asdict(self.checks),
            "timings_s": dict(self.timings_s),
            **({} if self.time_limit_s is None else {"time_limit_s": self.time_limit_s}),
            **({} if self.parent is None else {"parent": self.parent}),
            **({} if self.tasks is None else {"tasks": [asdict(t) for t in self.tasks]}),
            "vehicles": [v.to_dict() for v in self.vehicles],
        }

    def to_json(self) -> str:
        """``plan.json``'s text (indented, one trailing newline)."""
        return json.dumps(self.to_dict(), indent=2) + "\n"

    # -- reading ---------------------------------------------------------------------------

    @classmethod
    def from_json(cls, text: str, source: Path | str = PLAN_JSON) -> PlanRecord:
        """Parse and validate ``plan.json`` text.

        Raises
        ------
        MissionFileError
            Not JSON, another format, a version newer than :data:`PLAN_VERSION`, or a key of
            the wrong type: one line naming ``source`` and the key, and what to do.
        """
        source = Path(source)
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise MissionFileError(f"{source}: not valid JSON ({exc}); {_RERUN}") from None
        if not isinstance(doc, dict):
            raise MissionFileError(f"{source}: not a plan.json (a JSON object); {_RERUN}")
        fmt = doc.get("format")
        if fmt != PLAN_FORMAT:
            what = "has no 'format'" if fmt is None else f"has format {fmt!r}"
            raise MissionFileError(f"{source}: {what}, not {PLAN_FORMAT!r}: not a plan "
                                   f"written by gcs-planner; {_RERUN}")
        version = doc.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            raise MissionFileError(f"{source}: 'version' is {version!r}, expected a whole "
                                   f"number 1..{PLAN_VERSION}; {_RERUN}")
        if version > PLAN_VERSION:
            raise MissionFileError(f"{source}: version {version} was written by a newer "
                                   f"gcs-planner (this one reads up to {PLAN_VERSION}); "
                                   f"upgrade gcs-planner or {_RERUN}")
        get = _Fields(doc, f"{source}: ")
        entries = doc.get("vehicles")
        if not isinstance(entries, list) or not entries:
            raise MissionFileError(f"{source}: no 'vehicles' list; {_RERUN}")
        vehicles = tuple(_vehicle(e, f"{source}: vehicles[{i}]") for i, e in enumerate(entries))
        checks = doc.get("checks")
        if checks is not None:
            c = _Fields(checks, f"{source}: checks.")
            checks = ChecksRecord(passed=bool(c.flag("passed")), forced=bool(c.flag("forced")),
                                  report=c.text("report") or "checks.txt",
                                  json=c.text("json") or "checks.json")
        dem = doc.get("dem")
        if isinstance(dem, list) and all(isinstance(d, str) for d in dem):
            dems = tuple(dem)  # the tiles of a mosaic
        elif isinstance(dem, str) or dem is None:
            dems = () if dem is None else (dem,)
        else:
            raise get._fail("dem", dem, "a path or a list of paths")
        timings = doc.get("timings_s") or {}
        if not isinstance(timings, dict) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in timings.values()):
            raise MissionFileError(f"{source}: 'timings_s' is {timings!r}, expected seconds "
                                   f"by stage; {_RERUN}")
        tasks = doc.get("tasks")
        if tasks is not None:
            if not isinstance(tasks, list):
                raise get._fail("tasks", tasks, "a list of {name, lat, lon}")
            tasks = tuple(_task(t, f"{source}: tasks[{i}]") for i, t in enumerate(tasks))
        return cls(vehicles=vehicles, name=get.text("name"), mission=get.text("mission"),
                   dem=dems, method=get.text("method"), alpha=get.number("alpha"),
                   seed=get.whole("seed"), closed=get.flag("closed"),
                   home_leg=get.text("home_leg"), frame=get.text("frame"), end=get.text("end"),
                   J=get.number("J"), total_m=get.number("total_m"),
                   makespan_m=get.number("makespan_m"), checks=checks, timings_s=timings,
                   time_limit_s=get.number("time_limit_s"), parent=get.text("parent"),
                   tasks=tasks, version=version, source=source)

    @classmethod
    def read(cls, directory: Path | str) -> PlanRecord:
        """The ``plan.json`` of a plan directory.

        Raises
        ------
        MissionFileError
            No plan.json there, or one :meth:`from_json` refuses.
        """
        index = Path(directory) / PLAN_JSON
        try:
            text = index.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise MissionFileError(f"{directory}: no {PLAN_JSON}; give a directory written "
                                   "by gcs-planner plan") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise MissionFileError(f"{index}: cannot read it ({exc}); {_RERUN}") from None
        return cls.from_json(text, index)

    # -- paths ------------------------------------------------------------------------------

    @property
    def directory(self) -> Path:
        """The directory relative paths resolve against (the current one without a source)."""
        return self.source.parent if self.source is not None else Path(".")

    def path(self, value: str) -> Path:
        """A path of the document: absolute as written, else relative to :attr:`directory`."""
        p = Path(value)
        return p if p.is_absolute() else self.directory / p

    @property
    def mission_path(self) -> Path | None:
        """The mission file it was planned from."""
        return None if self.mission is None else self.path(self.mission)

    @property
    def dem_paths(self) -> list[Path]:
        """The DEM file, or the tiles of a mosaic (empty: none named)."""
        return [self.path(d) for d in self.dem]

    def mission_file(self, vehicle: VehicleRecord) -> Path:
        """The mission file of one vehicle: its ``waypoints`` or ``plan`` entry, else
        ``<name>.waypoints`` or ``<name>.plan`` in the directory (the first that exists).

        Raises
        ------
        MissionFileError
            None of them exists.
        """
        named = [vehicle.waypoints, vehicle.plan,
                 *(f"{vehicle.name}{suffix}" for suffix in MISSION_SUFFIXES)]
        for candidate in named:
            if candidate is not None and self.path(candidate).is_file():
                return self.path(candidate)
        raise MissionFileError(f"{self.source or PLAN_JSON}: vehicle {vehicle.name} has no "
                               f"{vehicle.name}.waypoints or {vehicle.name}.plan in "
                               f"{self.directory}; {_RERUN}")

    def sysid(self, index: int) -> int:
        """The system id of vehicle ``index``: its own, else ``index + 1`` (the plan's rule)."""
        own = self.vehicles[index].sysid
        return own if own is not None else index + 1


class _Fields:
    """Typed access to the keys of one JSON object, each wrong type a one-line error."""

    def __init__(self, doc: Any, where: str, remedy: str = _RERUN) -> None:
        if not isinstance(doc, dict):
            raise MissionFileError(f"{where.rstrip('. ')} is {doc!r}, expected an object; "
                                   f"{remedy}")
        self.doc, self.where, self.remedy = doc, where, remedy

    def _fail(self, key: str, value: Any, expected: str) -> MissionFileError:
        return MissionFileError(f"{self.where}{key} is {value!r}, expected {expected}; "
                                f"{self.remedy}")

    def text(self, key: str) -> str | None:
        value = self.doc.get(key)
        if value is not None and not isinstance(value, str):
            raise self._fail(key, value, "text")
        return value

    def number(self, key: str, *, minimum: float | None = None) -> float | None:
        value = self.doc.get(key)
        if value is None:
            return None
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value) or (minimum is not None and value < minimum)):
            raise self._fail(key, value, "a number" if minimum is None
                             else f"a number >= {minimum:g}")
        return value

    def whole(self, key: str, lo: int | None = None, hi: int | None = None) -> int | None:
        value = self.doc.get(key)
        if value is None:
            return None
        if (isinstance(value, bool) or not isinstance(value, int)
                or (lo is not None and value < lo) or (hi is not None and value > hi)):
            raise self._fail(key, value, "a whole number" if lo is None else
                             f"a whole number in {lo}..{hi}")
        return value

    def flag(self, key: str) -> bool | None:
        value = self.doc.get(key)
        if value is not None and not isinstance(value, bool):
            raise self._fail(key, value, "true or false")
        return value


def _vehicle(entry: Any, where: str) -> VehicleRecord:
    """One ``vehicles[i]`` object."""
    from .items import Firmware

    if not isinstance(entry, dict) or not isinstance(entry.get("name"), str) or not entry["name"]:
        raise MissionFileError(f"{where} has no name; {_RERUN}")
    get = _Fields(entry, f"{where}.")
    firmware = get.text("firmware")
    if firmware is not None and firmware not in Firmware.names():
        raise MissionFileError(f"{where}.firmware {firmware!r} is not one of "
                               f"{', '.join(Firmware.names())}; {_RERUN}")
    tasks = entry.get("tasks") or []
    if not isinstance(tasks, list) or not all(isinstance(t, str) for t in tasks):
        raise get._fail("tasks", tasks, "a list of task names")
    return VehicleRecord(
        name=entry["name"], sysid=get.whole("sysid", 1, 255), firmware=firmware,
        waypoints=get.text("waypoints"), plan=get.text("plan"), tasks=tuple(tasks),
        length_m=get.number("length_m"), planned_length_m=get.number("planned_length_m"),
        waypoint_count=get.whole("waypoint_count"), item_count=get.whole("item_count"),
        min_clearance_m=get.number("min_clearance_m"), max_agl_m=get.number("max_agl_m"),
        flight_time_s=get.number("flight_time_s"),
        start_delay_s=get.number("start_delay_s", minimum=0.0), layer_m=get.number("layer_m"),
        changed=get.flag("changed"), set_current=get.whole("set_current"),
        resume=None if entry.get("resume") is None else _resume(entry["resume"],
                                                                 f"{where}.resume."))


def _resume(entry: Any, where: str) -> Resume:
    """One ``vehicles[i].resume`` object (:class:`gcs_planner.flight.Resume`'s fields)."""
    from .flight import Resume

    get = _Fields(entry, where, remedy=_RERUN_REPLAN)
    seq, speed = get.whole("seq", 0), get.number("speed_mps")
    lat, lon, alt = get.number("lat_deg"), get.number("lon_deg"), get.number("alt_amsl_m")
    if seq is None or lat is None or lon is None or alt is None:
        raise MissionFileError(f"{where.rstrip('.')}: needs seq, lat_deg, lon_deg and "
                               f"alt_amsl_m; {_RERUN_REPLAN}")
    return Resume(seq, lat, lon, alt, speed)


def _task(entry: Any, where: str) -> TaskRecord:
    """One ``tasks[i]`` object of a re-plan."""
    get = _Fields(entry, f"{where}.")
    name, lat, lon = get.text("name"), get.number("lat"), get.number("lon")
    if not name or lat is None or lon is None:
        raise MissionFileError(f"{where} needs name, lat and lon; re-run gcs-planner replan")
    return TaskRecord(name, lat, lon)

"""The mission file (YAML): schema, validation, and placing its points on the terrain.

Everything a user can get wrong in a mission file is checked here, once, and reported as one
line naming the file and the field, e.g.
``missions/demo.yaml: tasks[3].lat: 95.2 is not a latitude (-90..90 degrees)``.

:func:`load_mission` checks the file on its own (no DEM access beyond "does the file exist");
:func:`locate_points` then places the starts and tasks on a :class:`~gcs_planner.terrain.Terrain`
(and optionally a configuration space) and rejects points outside the DEM, on nodata, in a
no-fly zone or above the ceiling.

Format (README, "Mission file")::

    name: jacksboro-survey
    dem: ../dem/jacksboro.tif          # relative to this file; or a list of tiles, or a glob
    alpha: 0.5                         # weight of total length vs makespan, 0..1
    safety_height_m: 40                # H_safety above ground
    ceiling_amsl_m: 1000               # optional
    vehicles:
      - {name: uav1, lat: 36.60, lon: -84.30, speed_mps: 12, max_flight_time_s: 2400}
      - {name: uav2, lat: 36.55, lon: -84.20, firmware: px4}   # default ardupilot
    tasks:                             # or  tasks: {csv: tasks.csv}  (name,lat,lon header)
      - {name: t01, lat: 36.62, lon: -84.25}
    no_fly:
      - {name: quarry, polygon: [[36.58, -84.28], [36.59, -84.28], [36.59, -84.27]]}
"""

from __future__ import annotations

import csv
import difflib
import glob
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from .errors import MissionError
from .gis import warn
from .items import Firmware
from .polygons import PolygonXY, segments_touch

if TYPE_CHECKING:
    from .gis import Feature, GisLayer
    from .space import ConfigSpace
    from .terrain import Terrain

__all__ = [
    "Mission", "NoFlyZone", "Task", "Vehicle", "load_mission", "load_tasks", "locate_points",
    "no_fly_xy", "read_task_file",
]


@dataclass(frozen=True)
class Vehicle:
    """One UAV: its start (= home) and performance limits.

    ``reserve`` is the fraction of endurance (time and range) kept back, ``capacity`` the
    number of mission items its autopilot stores, ``sysid`` its MAVLink system id.
    ``source`` names the GIS feature it came from, for messages (not compared).
    ``firmware`` is its autopilot, a key of :class:`gcs_planner.items.Firmware`
    (``"ardupilot"`` or ``"px4"``): it decides the yaw parameter of the mission items and
    the ``firmwareType`` of its ``.plan``, and PX4 refuses terrain-frame items.
    """

    name: str
    lat_deg: float
    lon_deg: float
    speed_mps: float = 12.0
    climb_rate_mps: float = 3.0
    max_flight_time_s: float | None = None
    max_range_m: float | None = None
    reserve: float = 0.2
    start_delay_s: float = 0.0
    sysid: int | None = None
    capacity: int | None = None
    firmware: str = "ardupilot"
    source: str | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Task:
    """A point to visit; ``source`` names the GIS feature it came from (not compared)."""

    name: str
    lat_deg: float
    lon_deg: float
    source: str | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class NoFlyZone:
    """A polygon no vehicle may enter, less its holes (a hole is flyable).

    Vertices are ``(lat, lon)`` degrees; rings are not closed (the first vertex is not
    repeated).  ``source`` says where the zone came from, for messages (not compared).
    """

    name: str
    polygon: tuple[tuple[float, float], ...]
    holes: tuple[tuple[tuple[float, float], ...], ...] = ()
    source: str | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Mission:
    """A validated mission file.

    ``path`` is the mission file as given; ``dem_path`` the DEM resolved against the
    file's directory (its first tile when ``dem:`` names several: ``dem_files`` lists them
    all).  Heights are metres (``ceiling_amsl_m`` above mean sea level,
    ``safety_height_m`` and ``max_agl_m`` above ground).
    """

    path: Path
    name: str
    dem_path: Path
    alpha: float
    safety_height_m: float
    ceiling_amsl_m: float | None
    resolution_m: float | None
    vehicles: tuple[Vehicle, ...]
    tasks: tuple[Task, ...]
    no_fly: tuple[NoFlyZone, ...] = ()
    max_agl_m: float = 120.0
    return_home: bool = False
    min_separation_m: float = 30.0
    min_vertical_m: float = 15.0
    dem_tiles: tuple[Path, ...] = ()  # every file of a tiled DEM; () = dem_path alone

    @property
    def dem_files(self) -> tuple[Path, ...]:
        """Every file of the DEM: ``dem_path`` alone, or the tiles of a mosaic."""
        return self.dem_tiles or (self.dem_path,)

    @property
    def names(self) -> list[str]:
        """Vehicle names then task names: the node order of the distance matrix."""
        return [v.name for v in self.vehicles] + [t.name for t in self.tasks]


# -- schema ----------------------------------------------------------------------------------

_REQUIRED = object()
Rule = Callable[[Any], "str | None"]


@dataclass(frozen=True)
class _Field:
    kind: str                        # "number" | "int" | "bool" | "str" | "name" | "vname"
                                     # | "word" (text compared case-insensitively)
    default: Any = _REQUIRED
    rule: Rule | None = None
    nullable: bool = False           # an explicit `null` is allowed (means "not set")


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be positive"


def _non_negative(v: float) -> str | None:
    return None if v >= 0 else "must not be negative"


def _between(lo: float, hi: float, what: str, hi_open: bool = False) -> Rule:
    def rule(v: float) -> str | None:
        ok = lo <= v < hi if hi_open else lo <= v <= hi
        return None if ok else f"is not {what}"
    return rule


def _one_of(choices: Sequence[str], what: str) -> Rule:
    def rule(v: str) -> str | None:
        return None if v in choices else f"is not {what} (use {' or '.join(choices)})"
    return rule


_LAT = _between(-90.0, 90.0, "a latitude (-90..90 degrees)")
_LON = _between(-180.0, 180.0, "a longitude (-180..180 degrees)")

_TOP: dict[str, _Field] = {
    "name": _Field("name", None),
    "alpha": _Field("number", 0.5, _between(0.0, 1.0, "a weight in 0..1")),
    "safety_height_m": _Field("number", rule=_positive),
    "ceiling_amsl_m": _Field("number", None, nullable=True),
    "resolution_m": _Field("number", None, _positive, nullable=True),
    "max_agl_m": _Field("number", 120.0, _positive),
    "return_home": _Field("bool", False),
    "min_separation_m": _Field("number", 30.0, _non_negative),
    "min_vertical_m": _Field("number", 15.0, _non_negative),
}
_SECTIONS = ("vehicles", "tasks", "no_fly")

_VEHICLE: dict[str, _Field] = {
    "name": _Field("vname"),
    "lat": _Field("number", rule=_LAT),
    "lon": _Field("number", rule=_LON),
    "speed_mps": _Field("number", 12.0, _positive),
    "climb_rate_mps": _Field("number", 3.0, _positive),
    "max_flight_time_s": _Field("number", None, _positive, nullable=True),
    "max_range_m": _Field("number", None, _positive, nullable=True),
    "reserve": _Field("number", 0.2, _between(0.0, 1.0, "a fraction in 0..1 (exclusive)", True)),
    "start_delay_s": _Field("number", 0.0, _non_negative),
    "sysid": _Field("int", None, _between(1, 254, "a MAVLink vehicle system id (1..254)"), True),
    "capacity": _Field("int", None, _between(2, 1_000_000, "a mission item capacity (>= 2)"), True),
    "firmware": _Field("word", "ardupilot", _one_of(Firmware.names(), "a supported autopilot")),
}
_TASK: dict[str, _Field] = {
    "name": _Field("name"),
    "lat": _Field("number", rule=_LAT),
    "lon": _Field("number", rule=_LON),
}
_NOFLY_KEYS = ("name", "polygon", "holes")

# Vehicle names become output file names: keep them portable.
_VEHICLE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


class _Loader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys and reads ``5e3`` as a number (YAML 1.2)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, (str, int, float, bool)) and key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})",
                    key_node.start_mark)
            if isinstance(key, (str, int, float, bool)):
                seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


class _Checker:
    """Turns raw YAML/CSV values into typed ones; every failure names file and field."""

    def __init__(self, path: Path | str) -> None:
        self.path = path  # a file, or a feature of one (gis.GisLayer.where)

    def fail(self, where: str, message: str) -> MissionError:
        return MissionError(f"{self.path}: {where}: {message}" if where else f"{self.path}: {message}")

    def value(self, raw: Any, spec: _Field, where: str) -> Any:
        if raw is None:
            if spec.nullable:
                return None
            raise self.fail(where, "is empty; give a value or remove the key")
        kind = spec.kind
        if kind == "number":
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise self.fail(where, f"{_show(raw)} is not a number")
            value: Any = float(raw)
            if not math.isfinite(value):
                raise self.fail(where, f"{_show(raw)} is not a finite number")
        elif kind == "int":
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise self.fail(where, f"{_show(raw)} is not a whole number")
            value = raw
        elif kind == "bool":
            if not isinstance(raw, bool):
                raise self.fail(where, f"{_show(raw)} is not true or false")
            value = raw
        else:
            if not isinstance(raw, str):
                raise self.fail(where, f"{_show(raw)} is not text (quote it: \"{raw}\")")
            value = raw.strip()
            if kind in ("name", "vname") and not value:
                raise self.fail(where, "is empty; give a name")
            if kind == "word":
                value = value.lower()
            if kind == "vname" and not _VEHICLE_NAME.fullmatch(value):
                raise self.fail(where, f"{_show(raw)} is not a valid vehicle name "
                                "(letters, digits, '_', '.', '-'; it names output files)")
        if spec.rule is not None:
            problem = spec.rule(value)
            if problem:
                raise self.fail(where, f"{_show(raw)} {problem}")
        return value

    def record(self, raw: Any, schema: Mapping[str, _Field], where: str, sep: str = ".") -> dict:
        """Validate one mapping against ``schema``; returns {key: typed value or default}."""
        if not isinstance(raw, dict):
            raise self.fail(where, f"expected a mapping of {', '.join(schema)}, got {_show(raw)}")
        self.unknown_keys(raw, schema, where, sep)
        out = {}
        for key, spec in schema.items():
            if key in raw:
                out[key] = self.value(raw[key], spec, f"{where}{sep}{key}" if where else key)
            elif spec.default is _REQUIRED:
                raise self.fail(where, f"missing field '{key}'")
            else:
                out[key] = spec.default
        return out

    def unknown_keys(self, raw: Mapping, known: Sequence[str], where: str, sep: str = ".") -> None:
        for key in raw:
            if key not in known:
                close = difflib.get_close_matches(str(key), [str(k) for k in known], n=1, cutoff=0.6)
                hint = f"did you mean '{close[0]}'?" if close else f"known keys: {', '.join(known)}"
                loc = f"{where}{sep}{key}" if where else str(key)
                raise self.fail(loc, f"unknown key ({hint})")

    def sequence(self, raw: Any, where: str, what: str) -> list:
        if raw is None:
            raise self.fail(where, f"is empty; list at least one {what}")
        if not isinstance(raw, list):
            raise self.fail(where, f"expected a list of {what}s, got {_show(raw)}")
        if not raw:
            raise self.fail(where, f"the list is empty; a mission needs at least one {what}")
        return raw


def _show(raw: Any) -> str:
    """A value as the user wrote it, shortened for a one-line message."""
    text = repr(raw) if isinstance(raw, str) else str(raw)
    text = text.replace("\n", " ")
    return text if len(text) <= 40 else text[:37] + "..."


# -- loading ---------------------------------------------------------------------------------

def _read_yaml(path: Path, what: str) -> Any:
    """A YAML file's content; MissionError naming the file (and the line) otherwise."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError(f"{path}: {what} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(f"{path}: cannot read the {what} ({exc})") from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f"line {mark.line + 1}: " if mark is not None else ""
        problem = " ".join(str(exc.problem or exc.context or "invalid YAML").split())
        ctx = exc.context_mark
        if exc.problem and exc.context and ctx is not None and mark is not None and ctx.line != mark.line:
            problem += f" ({' '.join(exc.context.split())} on line {ctx.line + 1})"
        raise MissionError(f"{path}: {line}YAML syntax error: {problem}") from None
    except yaml.YAMLError as exc:
        raise MissionError(f"{path}: YAML syntax error: {' '.join(str(exc).split())}") from None


def load_tasks(path: str | os.PathLike[str]) -> list[Task]:
    """Tasks from a file of their own (``gcs-planner replan --add-tasks``).

    A YAML file holds a ``tasks:`` section in any form a mission file takes (a list of
    ``{name, lat, lon}``, file references, ``{csv: ...}``), or is that list itself; any other
    file is read as :func:`read_task_file` reads GIS files (GeoJSON, KML/KMZ, Shapefile,
    GeoPackage, CSV).

    Raises
    ------
    MissionError
        One line naming the file and the field.
    """
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        return read_task_file(path)
    raw = _read_yaml(path, "task file")
    if isinstance(raw, dict):
        _Checker(path).unknown_keys(raw, ["tasks"], "")
        raw = raw.get("tasks")
    return _tasks(_Checker(path), raw, path.parent)


def load_mission(path: str | os.PathLike[str]) -> Mission:
    """Read and validate a mission file (schema only; the DEM is not opened).

    Parameters
    ----------
    path : path-like
        The YAML mission file.  ``dem`` and a tasks CSV are resolved against its directory.

    Returns
    -------
    Mission

    Raises
    ------
    MissionError
        One line naming the file and the field: YAML syntax (with its line), an empty file,
        unknown keys (with the closest known one), missing fields, wrong types, NaN/inf,
        latitudes/longitudes out of range, an unknown vehicle firmware, duplicate names, no vehicle or no task, alpha
        outside [0, 1], non-positive heights, a degenerate or self-intersecting no-fly
        polygon, a missing DEM or tasks CSV.
    """
    path = Path(path)
    check = _Checker(path)
    raw = _read_yaml(path, "mission file")
    if raw is None:
        raise check.fail("", "the file is empty; see README.md, 'Mission file', for the format")
    if not isinstance(raw, dict):
        raise check.fail("", f"expected a mapping of mission fields at the top, got {_show(raw)}")

    check.unknown_keys(raw, [*_TOP, "dem", *_SECTIONS], "")
    top = check.record({k: v for k, v in raw.items() if k in _TOP}, _TOP, "")
    for section in ("dem", "vehicles", "tasks"):
        if section not in raw:
            raise check.fail("", f"missing field '{section}'")

    base = path.parent
    dem_files = _dem_files(check, raw["dem"], base)

    vehicles = tuple(_vehicles(check, raw["vehicles"], base))
    tasks = tuple(_tasks(check, raw["tasks"], base))
    no_fly = tuple(_no_fly(check, raw.get("no_fly"), base))
    _unique_across(check, vehicles, tasks)

    if top["safety_height_m"] > top["max_agl_m"]:
        raise check.fail("safety_height_m", f"{top['safety_height_m']:g} m is above max_agl_m "
                         f"{top['max_agl_m']:g} m; lower it or raise max_agl_m")
    return Mission(
        path=path,
        name=top["name"] or path.stem,
        dem_path=dem_files[0],
        dem_tiles=dem_files if len(dem_files) > 1 else (),
        alpha=top["alpha"],
        safety_height_m=top["safety_height_m"],
        ceiling_amsl_m=top["ceiling_amsl_m"],
        resolution_m=top["resolution_m"],
        vehicles=vehicles,
        tasks=tasks,
        no_fly=no_fly,
        max_agl_m=top["max_agl_m"],
        return_home=top["return_home"],
        min_separation_m=top["min_separation_m"],
        min_vertical_m=top["min_vertical_m"],
    )


def _dem_files(check: _Checker, raw: Any, base: Path) -> tuple[Path, ...]:
    """The DEM's files: ``dem:`` is a file, a glob (``tiles/*.hgt``) or a list of either,
    resolved against the mission file's directory; every file named once, in order."""
    entries = raw if isinstance(raw, list) else [raw]
    if not entries:
        raise check.fail("dem", "the list is empty; name the DEM file or its tiles")
    files: list[Path] = []
    for i, entry in enumerate(entries):
        where = f"dem[{i}]" if isinstance(raw, list) else "dem"
        name = check.value(entry, _Field("str"), where)
        if glob.has_magic(name):
            found = sorted(Path(p).resolve() for p in glob.glob(str(base / name)))
            found = [p for p in found if p.is_file()]
            if not found:
                raise check.fail(where, f"no DEM file matches {name} (looked in {base.resolve()})")
        else:
            found = [(base / name).resolve()]
            if not found[0].is_file():
                raise check.fail(where, f"DEM file {name} not found (looked for {found[0]})")
        files.extend(p for p in found if p not in files)
    return tuple(files)


@dataclass(frozen=True)
class _Item:
    """One validated vehicle or task record and how messages name it."""

    fields: dict[str, Any]
    check: _Checker      # raises with the item's location
    name_at: str         # where its name is: "tasks[2].name", or the feature's name property
    label: str           # how other messages refer to it: "tasks[2]", or the feature
    source: str | None   # the feature (file, layer, index), for Task/Vehicle.source


def _entries(check: _Checker, raw: Any, section: str, what: str) -> list[tuple[str, Any]]:
    """The items of a section with their field names: a list (records and file references
    mixed) or one file reference (``{file: ...}``)."""
    if isinstance(raw, dict) and "file" in raw:
        return [(section, raw)]
    return [(f"{section}[{i}]", item) for i, item in enumerate(check.sequence(raw, section, what))]


def _is_file_ref(item: Any) -> bool:
    return isinstance(item, dict) and "file" in item


def _items(check: _Checker, raw: Any, section: str, what: str, schema: Mapping[str, _Field],
           base: Path) -> list[_Item]:
    """The records of a vehicles or tasks section, from the YAML and the files it names;
    names unique across all of them."""
    items: list[_Item] = []
    for where, item in _entries(check, raw, section, what):
        if _is_file_ref(item):
            items += _file_items(check, item, where, base, section, schema)
        else:
            items.append(_Item(check.record(item, schema, where), check, f"{where}.name",
                               where, None))
    seen: dict[str, str] = {}
    for it in items:
        _no_duplicate(it.check, it.fields["name"], seen, it.label, it.name_at)
    return items


def _vehicles(check: _Checker, raw: Any, base: Path) -> list[Vehicle]:
    out: list[Vehicle] = []
    sysids: dict[int, str] = {}
    for it in _items(check, raw, "vehicles", "vehicle", _VEHICLE, base):
        f = it.fields
        if f["sysid"] is not None:
            if f["sysid"] in sysids:
                at = "sysid" if it.source else f"{it.label}.sysid"
                raise it.check.fail(at, f"{f['sysid']} is already the sysid of "
                                    f"{sysids[f['sysid']]}; each vehicle needs its own")
            sysids[f["sysid"]] = it.label
        out.append(Vehicle(
            name=f["name"], lat_deg=f["lat"], lon_deg=f["lon"], speed_mps=f["speed_mps"],
            climb_rate_mps=f["climb_rate_mps"], max_flight_time_s=f["max_flight_time_s"],
            max_range_m=f["max_range_m"], reserve=f["reserve"], start_delay_s=f["start_delay_s"],
            sysid=f["sysid"], capacity=f["capacity"], firmware=f["firmware"], source=it.source,
        ))
    return out


def _tasks(check: _Checker, raw: Any, base: Path) -> list[Task]:
    if isinstance(raw, dict) and "file" not in raw:
        check.unknown_keys(raw, ["file", "csv"], "tasks")
        if "csv" not in raw:
            raise check.fail("tasks", "missing field 'file' (or give a list of tasks)")
        csv_name = check.value(raw["csv"], _Field("str"), "tasks.csv")
        return _tasks_csv(check, base / csv_name)
    return [Task(it.fields["name"], it.fields["lat"], it.fields["lon"], source=it.source)
            for it in _items(check, raw, "tasks", "task", _TASK, base)]


def _tasks_csv(mission_check: _Checker, csv_path: Path) -> list[Task]:
    """Tasks from a CSV with a ``name,lat,lon`` header (blank and ``#`` lines skipped)."""
    try:
        text = csv_path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise mission_check.fail("tasks.csv", f"file {csv_path} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise mission_check.fail("tasks.csv", f"cannot read {csv_path} ({exc})") from None
    check = _Checker(csv_path)
    rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), start=1)
            if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    if not rows:
        raise check.fail("", "the file is empty; expected a name,lat,lon header and one task a line")
    header_line, header = rows[0]
    columns = [c.strip() for c in header]
    check.unknown_keys(dict.fromkeys(columns), list(_TASK), f"line {header_line}", sep=": column ")
    for key in _TASK:
        if key not in columns:
            raise check.fail(f"line {header_line}", f"missing column '{key}' (header must be name,lat,lon)")
    out: list[Task] = []
    seen: dict[str, str] = {}
    for n, row in rows[1:]:
        where = f"line {n}"
        if len(row) != len(columns):
            raise check.fail(where, f"{len(row)} values for {len(columns)} columns")
        cells = {c: v if c == "name" else _csv_number(v) for c, v in zip(columns, row)}
        f = check.record(cells, _TASK, where, sep=": ")
        _no_duplicate(check, f["name"], seen, where, f"{where}: name")
        out.append(Task(f["name"], f["lat"], f["lon"]))
    if not out:
        raise check.fail("", "no tasks; a mission needs at least one task")
    return out


def _csv_number(cell: str) -> Any:
    """A CSV cell as a number where it reads as one (so type errors read as in YAML)."""
    text = cell.strip()
    try:
        return float(text)
    except ValueError:
        return text


def _no_fly(check: _Checker, raw: Any, base: Path) -> list[NoFlyZone]:
    """Inline zones (names unique) and the zones of the files named (names as they come:
    airspace files repeat them)."""
    if raw is None:
        return []
    if _is_file_ref(raw):
        return _file_zones(check, raw, "no_fly", base)
    if not isinstance(raw, list):
        raise check.fail("no_fly", f"expected a list of zones, got {_show(raw)}")
    out: list[NoFlyZone] = []
    seen: dict[str, str] = {}
    for i, item in enumerate(raw):
        where = f"no_fly[{i}]"
        if _is_file_ref(item):
            out += _file_zones(check, item, where, base)
            continue
        if not isinstance(item, dict):
            raise check.fail(where, f"expected a mapping of name, polygon, got {_show(item)}")
        check.unknown_keys(item, _NOFLY_KEYS, where)
        for key in ("name", "polygon"):
            if key not in item:
                raise check.fail(where, f"missing field '{key}'")
        name = check.value(item["name"], _Field("name"), f"{where}.name")
        _no_duplicate(check, name, seen, where, f"{where}.name")
        outer = _polygon(check, item["polygon"], f"{where}.polygon")
        raw_holes = item.get("holes") or []
        if not isinstance(raw_holes, list):
            raise check.fail(f"{where}.holes", f"expected a list of rings, got {_show(raw_holes)}")
        holes = tuple(_polygon(check, h, f"{where}.holes[{j}]") for j, h in enumerate(raw_holes))
        _zone_layout(check, outer, holes, where)
        out.append(NoFlyZone(name, outer, holes))
    return out


def _polygon(check: _Checker, raw: Any, where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(raw, list):
        raise check.fail(where, f"expected a list of [lat, lon] vertices, got {_show(raw)}")
    vertices: list[tuple[float, float]] = []
    for j, vertex in enumerate(raw):
        loc = f"{where}[{j}]"
        if not isinstance(vertex, list) or len(vertex) != 2:
            raise check.fail(loc, f"{_show(vertex)} is not a [lat, lon] pair")
        lat = check.value(vertex[0], _Field("number", rule=_LAT), loc)
        lon = check.value(vertex[1], _Field("number", rule=_LON), loc)
        vertices.append((lat, lon))
    if len(vertices) > 1 and vertices[0] == vertices[-1]:
        vertices.pop()  # a closed ring (GeoJSON style): the closing vertex is implied
    if len(vertices) < 3:
        raise check.fail(where, f"has {len(vertices)} distinct vertices; a zone needs at least 3")
    pts = np.array([(lon, lat) for lat, lon in vertices])
    crossing = _self_intersection(pts)
    if crossing is not None:
        a, b = crossing
        raise check.fail(where, f"edges {a}-{a + 1} and {b}-{(b + 1) % len(pts)} cross or touch; "
                         "list the vertices in order around the zone")
    if abs(_signed_area(pts)) < 1e-14:
        raise check.fail(where, "has no area (its vertices are on one line)")
    return tuple(vertices)


def _zone_layout(check: _Checker, outer: Sequence[tuple[float, float]],
                 holes: Sequence[Sequence[tuple[float, float]]], where: str,
                 rings_checked: bool = True) -> None:
    """A zone's rings together: not across the antimeridian, a valid polygon (OGC: rings
    simple, every hole inside the exterior, holes apart).  ``rings_checked``: each ring was
    already found simple (:func:`_polygon`), so a zone without holes is valid."""
    lons = [lon for ring in (outer, *holes) for _, lon in ring]
    if max(lons) - min(lons) > 180.0:
        raise check.fail(where, f"spans longitudes {min(lons):g} to {max(lons):g}: it crosses "
                         "the antimeridian (180 degrees); split it there into two zones")
    if not holes and rings_checked:
        return
    import shapely

    polygon = shapely.Polygon([(lon, lat) for lat, lon in outer],
                              [[(lon, lat) for lat, lon in h] for h in holes])
    reason = shapely.is_valid_reason(polygon)
    if reason != "Valid Geometry":
        what = "its holes do not fit its exterior" if holes and rings_checked else \
            "is not a valid polygon"
        raise check.fail(where, f"{what}: {_validity(reason)}")


def _validity(reason: str) -> str:
    """A GEOS validity reason ("Hole lies outside shell[-84.2 36.6]") as a message part,
    its location as (lat, lon)."""
    what, _, at = reason.partition("[")
    parts = at.rstrip("]").split()
    if len(parts) >= 2:
        try:
            lon, lat = float(parts[0]), float(parts[1])
        except ValueError:
            return what.lower()
        return f"{what.lower()} at ({lat:.6f}, {lon:.6f})"
    return what.lower()


def _signed_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _self_intersection(pts: np.ndarray) -> tuple[int, int] | None:
    """The first pair (i, j) of non-adjacent polygon edges that touch or cross, if any
    (every pair at once: polygons are small)."""
    n = len(pts)
    p, q = pts, np.roll(pts, -1, axis=0)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # first and last edges share a vertex
    i, j = i[keep], j[keep]
    k = np.flatnonzero(segments_touch(p[i], q[i], p[j], q[j]))
    return (int(i[k[0]]), int(j[k[0]])) if k.size else None


def _no_duplicate(check: _Checker, name: str, seen: dict[str, str], label: str,
                  where: str) -> None:
    """``seen`` maps each name to how messages refer to its first holder (``label``)."""
    if name in seen:
        raise check.fail(where, f"duplicate name {name!r} (also {seen[name]}); names must be unique")
    seen[name] = label


def _unique_across(check: _Checker, vehicles: Sequence[Vehicle], tasks: Sequence[Task]) -> None:
    vnames = {v.name: v.source or f"vehicles[{i}]" for i, v in enumerate(vehicles)}
    for i, t in enumerate(tasks):
        if t.name in vnames:
            where = f"{t.source} ({t.name})" if t.source else f"{check.path}: tasks[{i}].name"
            raise MissionError(f"{where}: {t.name!r} is also the name of {vnames[t.name]}; "
                               "vehicle and task names must differ")


# -- GIS files: tasks, vehicles and zones from features ---------------------------------------

#: Keys of a file reference (``tasks: {file: poles.geojson, name: pole_id}``): the file, its
#: layer, the property the names come from, the CRS of files that declare none (or a wrong
#: one), a CSV's latitude and longitude columns.
_REF_KEYS = ("file", "layer", "name", "crs", "lat", "lon")
#: Fields every KML placemark has (GDAL's LIBKML driver): never mistaken for vehicle fields.
_KML_FIELDS = frozenset({"id", "name", "description", "timestamp", "begin", "end",
                         "altitudemode", "tessellate", "extrude", "visibility", "draworder",
                         "icon", "snippet"})


def read_task_file(path: str | os.PathLike[str], *, name: str | None = None,
                   layer: str | None = None, crs: str | None = None) -> list[Task]:
    """The tasks of a GIS file, as a mission file's ``tasks: {file: ...}`` reads them.

    Parameters
    ----------
    path : path-like
        GeoJSON, KML/KMZ, Shapefile, GeoPackage or CSV (lat/lon columns) of Point or
        MultiPoint features (a MultiPoint gives one task per point, ``<name>-1``, ...).
    name : str, optional
        The property the task names come from; default the features' ``name`` (any case),
        else ``<layer>-<index>``.
    layer, crs
        As :func:`gcs_planner.gis.read_layers`.

    Returns
    -------
    list of Task
        In file order, each with its ``source`` (file, layer, feature) for messages.

    Raises
    ------
    MissionError
        One line naming the file, layer, feature and field.
    """
    path = Path(path)
    ref = {"file": path.name, **{k: v for k, v in (("name", name), ("layer", layer),
                                                      ("crs", crs)) if v is not None}}
    items = _file_items(_Checker(path), ref, "", path.parent, "tasks", _TASK)
    seen: dict[str, str] = {}
    for it in items:
        _no_duplicate(it.check, it.fields["name"], seen, it.label, it.name_at)
    return [Task(it.fields["name"], it.fields["lat"], it.fields["lon"], source=it.source)
            for it in items]


def _open_ref(check: _Checker, ref: dict, where: str, base: Path,
              extra: Sequence[str] = ()) -> tuple[list[GisLayer], str | None]:
    """The layers a file reference names, and its ``name`` property."""
    from .gis import read_layers

    check.unknown_keys(ref, [*_REF_KEYS, *extra], where)
    opt = {k: check.value(ref[k], _Field("str"), f"{where}.{k}" if where else k)
           for k in _REF_KEYS if k in ref}
    if not opt["file"]:
        raise check.fail(f"{where}.file" if where else "file", "is empty; give a file name")
    layers = read_layers(base / opt["file"], layer=opt.get("layer"), crs=opt.get("crs"),
                         lat_column=opt.get("lat"), lon_column=opt.get("lon"))
    return layers, opt.get("name")


def _name_field(layer: GisLayer, prop: str | None) -> str | None:
    """The field a layer's names come from: ``prop`` (which must exist), else its name field."""
    field_name = layer.field(prop or "name")
    if prop and field_name is None:
        raise MissionError(f"{layer.path}: layer '{layer.name}': no property '{prop}' to name "
                           f"the features (its properties: {', '.join(layer.fields) or 'none'})")
    return field_name


def _feature_name(layer: GisLayer, feature: Feature, field_name: str | None,
                  required: bool) -> str:
    """A feature's name: its ``field_name`` value, else ``<layer>-<index>`` (unless required)."""
    value = feature.properties.get(field_name) if field_name else None
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    text = "" if value is None else str(value).strip()
    if text:
        return text
    if required:
        raise MissionError(f"{layer.where(feature)}: {field_name}: is empty; every feature "
                           "needs a name (or leave out name: to number them)")
    return f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', layer.name).strip('_') or 'feature'}-{feature.index}"


def _feature_points(layer: GisLayer, feature: Feature, name: str,
                    section: str) -> list[tuple[float, float]]:
    """(lat, lon) of each point of a Point / MultiPoint feature."""
    import shapely

    g = feature.geometry
    where = layer.where(feature, name)
    if g is None or g.is_empty:
        hint = (" (no latitude/longitude columns found: name them with lat: and lon:)"
                if layer.driver == "CSV" else "")
        raise MissionError(f"{where}: has no geometry{hint}; {section} need Point features")
    parts = list(shapely.get_parts(g)) if g.geom_type in ("MultiPoint", "GeometryCollection") else [g]
    if not parts or any(p.geom_type != "Point" for p in parts):
        raise MissionError(f"{where}: is a {g.geom_type}; {section} need Point or MultiPoint "
                           "features")
    return [(float(p.y), float(p.x)) for p in parts]


def _file_value(value: Any, spec: _Field) -> Any:
    """A property value for a schema field, None where the file leaves it empty.

    Files type their columns loosely: KML and CSV values are text, Shapefile and GeoPackage
    numbers may be reals.  Text that reads as a number counts as one, and a whole real as
    a whole number; anything else is validated as the YAML would be.
    """
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if spec.kind in ("number", "int") and isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            return value
    if spec.kind == "int" and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _file_items(check: _Checker, ref: dict, where: str, base: Path, section: str,
                schema: Mapping[str, _Field]) -> list[_Item]:
    """Vehicle or task records from the Point features of a file reference.

    The schema's other fields (a vehicle's speed_mps, sysid, firmware...) come from the
    properties of the same names (any case; a Shapefile's 10-character cuts too), else from
    the reference itself (``vehicles: {file: launch.kml, firmware: px4}``), else their
    defaults; validated as the YAML fields are.
    """
    extra = {k: v for k, v in schema.items() if k not in ("name", "lat", "lon")}
    layers, prop = _open_ref(check, ref, where, base, list(extra))
    defaults = {k: check.value(ref[k], spec, f"{where}.{k}" if where else k)
                for k, spec in extra.items() if k in ref}
    items: list[_Item] = []
    for layer in layers:
        name_field = _name_field(layer, prop)
        columns = {k: c for k in extra if (c := layer.field(k)) is not None}
        _warn_near_misses(layer, extra, set(columns.values()) | {name_field})
        for feature in layer.features:
            name = _feature_name(layer, feature, name_field, required=prop is not None)
            points = _feature_points(layer, feature, name, section)
            values = dict(defaults)
            for key, column in columns.items():
                value = _file_value(feature.properties.get(column), extra[key])
                if value is not None:
                    values[key] = value
            for j, (lat, lon) in enumerate(points):
                part = name if len(points) == 1 else f"{name}-{j + 1}"
                source = layer.where(feature, part)
                fcheck = _Checker(source)
                name_at = name_field or "name"
                fcheck.value(part, schema["name"], name_at)
                record = fcheck.record({**values, "name": part, "lat": lat, "lon": lon},
                                       schema, "", sep=": ")
                items.append(_Item(record, fcheck, name_at, source, source))
    return items


def _warn_near_misses(layer: GisLayer, known: Mapping[str, _Field], used: set) -> None:
    """Warn about properties that look like a misspelt field (``speed_mph``): ignored."""
    if not known:
        return
    for f in layer.fields:
        if f in used or f.casefold() in _KML_FIELDS:
            continue
        close = difflib.get_close_matches(f.casefold(), list(known), n=1, cutoff=0.8)
        if close:
            warn(f"{layer.path}: layer '{layer.name}': property '{f}' is not a vehicle field "
                 f"(did you mean '{close[0]}'?); it is ignored")


def _file_zones(check: _Checker, ref: dict, where: str, base: Path) -> list[NoFlyZone]:
    """No-fly zones from the Polygon / MultiPolygon features of a file reference (a
    MultiPolygon gives one zone per part, ``<name>-1``, ...)."""
    import shapely

    layers, prop = _open_ref(check, ref, where, base)
    out: list[NoFlyZone] = []
    for layer in layers:
        name_field = _name_field(layer, prop)
        for feature in layer.features:
            name = _feature_name(layer, feature, name_field, required=prop is not None)
            at = layer.where(feature, name)
            g = feature.geometry
            if g is None or g.is_empty:
                raise MissionError(f"{at}: has no geometry; a no-fly zone needs a Polygon")
            parts = list(shapely.get_parts(g)) if g.geom_type in (
                "MultiPolygon", "GeometryCollection") else [g]
            if not parts or any(p.geom_type != "Polygon" for p in parts):
                hint = " (save a closed outline as a polygon)" if "Line" in g.geom_type else ""
                raise MissionError(f"{at}: is a {g.geom_type}, not a Polygon; a no-fly zone "
                                   f"needs a Polygon or MultiPolygon{hint}")
            for j, poly in enumerate(parts):
                loc = at if len(parts) == 1 else f"{at}: part {j + 1}"
                outer = tuple((float(y), float(x)) for x, y in poly.exterior.coords[:-1])
                holes = tuple(tuple((float(y), float(x)) for x, y in ring.coords[:-1])
                              for ring in poly.interiors)
                _zone_layout(_Checker(loc), outer, holes, "", rings_checked=False)
                out.append(NoFlyZone(name if len(parts) == 1 else f"{name}-{j + 1}", outer,
                                     holes, source=loc))
    return out


# -- placing the mission on the terrain ------------------------------------------------------

def locate_points(mission: Mission, terrain: Terrain, space: ConfigSpace | None = None,
                  ) -> tuple[np.ndarray, list[str]]:
    """Metric positions of the starts and tasks, checked against the DEM (and the space).

    Parameters
    ----------
    mission : Mission
    terrain : Terrain
        The mission's DEM on its metric grid.
    space : ConfigSpace, optional
        When given, points in a no-fly zone or above the ceiling are rejected too (its
        ``why_blocked`` says why).

    Returns
    -------
    points_xy : ndarray (K + N, 2)
        x, y metres, starts first, in file order: the node order of the distance oracle.
    names : list of str
        ``mission.names``.

    Raises
    ------
    MissionError
        Naming the field and the point: outside the DEM (saying what the DEM covers), on or
        next to nodata, in a no-fly zone, above the ceiling.
    """
    points = [*mission.vehicles, *mission.tasks]
    fields = [v.source or f"{mission.path}: vehicles[{i}] ({v.name})"
              for i, v in enumerate(mission.vehicles)]
    fields += [t.source or f"{mission.path}: tasks[{i}] ({t.name})"
               for i, t in enumerate(mission.tasks)]
    lat = np.array([p.lat_deg for p in points])
    lon = np.array([p.lon_deg for p in points])
    x, y = terrain.to_xy(lat, lon)
    inside = terrain.contains(x, y)
    row, col = terrain.rowcol(x, y)
    on_data = np.zeros(len(points), dtype=bool)
    on_data[inside] = terrain.valid[row[inside], col[inside]]
    has_height = np.isfinite(terrain.height(x, y))

    def fail(k: int, problem: str, count: int) -> MissionError:
        p = points[k]
        more = f" ({count - 1} more points too)" if count > 1 else ""
        return MissionError(f"{fields[k]}: ({p.lat_deg:.6f}, {p.lon_deg:.6f}) {problem}{more}")

    for bad, problem in (
        (~inside, f"is outside the DEM {terrain.path}, which covers {terrain.describe_extent()}"),
        (~on_data, f"is on a nodata cell of the DEM {terrain.path}; move it onto known ground"),
        (~has_height, f"is next to a nodata cell of the DEM {terrain.path} (no reliable ground "
                      "height); move it away from the hole"),
    ):
        idx = np.flatnonzero(bad)
        if idx.size:
            raise fail(int(idx[0]), problem, idx.size)
    if space is not None:
        reasons = [space.why_blocked(float(xi), float(yi)) for xi, yi in zip(x, y)]
        blocked = [k for k, r in enumerate(reasons) if r]
        if blocked:
            k = blocked[0]
            raise fail(k, f"is {reasons[k]}; move it to a flyable cell", len(blocked))
    return np.column_stack([x, y]), mission.names


def no_fly_xy(mission: Mission, terrain: Terrain) -> list[tuple[str, PolygonXY]]:
    """The no-fly zones in the terrain's metric CRS, holes included, as ``build_space``,
    the stitcher and the checks take them.

    Returns
    -------
    list of (name, PolygonXY of x, y metres)
    """
    def xy(ring: Sequence[tuple[float, float]]) -> np.ndarray:
        lat, lon = np.array(ring, dtype=np.float64).T
        return np.column_stack(terrain.to_xy(lat, lon))

    return [(zone.name, PolygonXY(xy(zone.polygon), tuple(xy(h) for h in zone.holes)))
            for zone in mission.no_fly]

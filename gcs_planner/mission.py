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
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from .errors import MissionError
from .items import Firmware

if TYPE_CHECKING:
    from .space import ConfigSpace
    from .terrain import Terrain

__all__ = [
    "Mission", "NoFlyZone", "Task", "Vehicle", "load_mission", "locate_points", "no_fly_xy",
]


@dataclass(frozen=True)
class Vehicle:
    """One UAV: its start (= home) and performance limits.

    ``reserve`` is the fraction of endurance (time and range) kept back, ``capacity`` the
    number of mission items its autopilot stores, ``sysid`` its MAVLink system id.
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


@dataclass(frozen=True)
class Task:
    """A point to visit."""

    name: str
    lat_deg: float
    lon_deg: float


@dataclass(frozen=True)
class NoFlyZone:
    """A polygon no vehicle may enter; vertices are ``(lat, lon)`` degrees, not closed."""

    name: str
    polygon: tuple[tuple[float, float], ...]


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
_NOFLY_KEYS = ("name", "polygon")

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

    def __init__(self, path: Path) -> None:
        self.path = path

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
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError(f"{path}: mission file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(f"{path}: cannot read the mission file ({exc})") from None
    try:
        raw = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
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

    vehicles = tuple(_vehicles(check, raw["vehicles"]))
    tasks = tuple(_tasks(check, raw["tasks"], base))
    no_fly = tuple(_no_fly(check, raw.get("no_fly")))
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


def _vehicles(check: _Checker, raw: Any) -> list[Vehicle]:
    out: list[Vehicle] = []
    seen: dict[str, int] = {}
    sysids: dict[int, int] = {}
    for i, item in enumerate(check.sequence(raw, "vehicles", "vehicle")):
        where = f"vehicles[{i}]"
        f = check.record(item, _VEHICLE, where)
        _no_duplicate(check, f["name"], seen, i, f"{where}.name", "vehicles")
        if f["sysid"] is not None:
            if f["sysid"] in sysids:
                raise check.fail(f"{where}.sysid", f"{f['sysid']} is already the sysid of "
                                 f"vehicles[{sysids[f['sysid']]}]; each vehicle needs its own")
            sysids[f["sysid"]] = i
        out.append(Vehicle(
            name=f["name"], lat_deg=f["lat"], lon_deg=f["lon"], speed_mps=f["speed_mps"],
            climb_rate_mps=f["climb_rate_mps"], max_flight_time_s=f["max_flight_time_s"],
            max_range_m=f["max_range_m"], reserve=f["reserve"], start_delay_s=f["start_delay_s"],
            sysid=f["sysid"], capacity=f["capacity"], firmware=f["firmware"],
        ))
    return out


def _tasks(check: _Checker, raw: Any, base: Path) -> list[Task]:
    if isinstance(raw, dict):
        check.unknown_keys(raw, ["csv"], "tasks")
        if "csv" not in raw:
            raise check.fail("tasks", "missing field 'csv' (or give a list of tasks)")
        csv_name = check.value(raw["csv"], _Field("str"), "tasks.csv")
        return _tasks_csv(check, base / csv_name)
    out: list[Task] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(check.sequence(raw, "tasks", "task")):
        where = f"tasks[{i}]"
        f = check.record(item, _TASK, where)
        _no_duplicate(check, f["name"], seen, i, f"{where}.name", "tasks")
        out.append(Task(f["name"], f["lat"], f["lon"]))
    return out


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
    seen: dict[str, int] = {}
    for n, row in rows[1:]:
        where = f"line {n}"
        if len(row) != len(columns):
            raise check.fail(where, f"{len(row)} values for {len(columns)} columns")
        cells = {c: v if c == "name" else _csv_number(v) for c, v in zip(columns, row)}
        f = check.record(cells, _TASK, where, sep=": ")
        _no_duplicate(check, f["name"], seen, n, f"{where}: name", "lines", index_is_line=True)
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


def _no_fly(check: _Checker, raw: Any) -> list[NoFlyZone]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise check.fail("no_fly", f"expected a list of zones, got {_show(raw)}")
    out: list[NoFlyZone] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(raw):
        where = f"no_fly[{i}]"
        if not isinstance(item, dict):
            raise check.fail(where, f"expected a mapping of name, polygon, got {_show(item)}")
        check.unknown_keys(item, _NOFLY_KEYS, where)
        for key in _NOFLY_KEYS:
            if key not in item:
                raise check.fail(where, f"missing field '{key}'")
        name = check.value(item["name"], _Field("name"), f"{where}.name")
        _no_duplicate(check, name, seen, i, f"{where}.name", "no_fly")
        out.append(NoFlyZone(name, _polygon(check, item["polygon"], f"{where}.polygon")))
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


def _signed_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _self_intersection(pts: np.ndarray) -> tuple[int, int] | None:
    """The first pair (i, j) of non-adjacent polygon edges that touch or cross, if any.

    Vectorised over all edge pairs with the orientation test (CLRS 33.1); polygons are small.
    """
    n = len(pts)
    p, q = pts, np.roll(pts, -1, axis=0)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # first and last edges share a vertex
    i, j = i[keep], j[keep]
    if i.size == 0:
        return None

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.sign((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                       - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))

    def on_segment(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return ((np.minimum(a[:, 0], b[:, 0]) <= c[:, 0]) & (c[:, 0] <= np.maximum(a[:, 0], b[:, 0]))
                & (np.minimum(a[:, 1], b[:, 1]) <= c[:, 1]) & (c[:, 1] <= np.maximum(a[:, 1], b[:, 1])))

    a, b, c, d = p[i], q[i], p[j], q[j]
    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    hit = ((o1 * o2 < 0) & (o3 * o4 < 0)) \
        | ((o1 == 0) & on_segment(a, b, c)) | ((o2 == 0) & on_segment(a, b, d)) \
        | ((o3 == 0) & on_segment(c, d, a)) | ((o4 == 0) & on_segment(c, d, b))
    k = np.flatnonzero(hit)
    return (int(i[k[0]]), int(j[k[0]])) if k.size else None


def _no_duplicate(check: _Checker, name: str, seen: dict[str, int], index: int, where: str,
                  section: str, index_is_line: bool = False) -> None:
    if name in seen:
        first = f"line {seen[name]}" if index_is_line else f"{section}[{seen[name]}]"
        raise check.fail(where, f"duplicate name {name!r} (also {first}); names must be unique")
    seen[name] = index


def _unique_across(check: _Checker, vehicles: Sequence[Vehicle], tasks: Sequence[Task]) -> None:
    vnames = {v.name: i for i, v in enumerate(vehicles)}
    for i, t in enumerate(tasks):
        if t.name in vnames:
            raise check.fail(f"tasks[{i}].name", f"{t.name!r} is also the name of "
                             f"vehicles[{vnames[t.name]}]; vehicle and task names must differ")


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
    fields = [f"vehicles[{i}]" for i in range(len(mission.vehicles))]
    fields += [f"tasks[{i}]" for i in range(len(mission.tasks))]
    points = [*mission.vehicles, *mission.tasks]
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
        return MissionError(f"{mission.path}: {fields[k]} ({p.name}): ({p.lat_deg:.6f}, "
                            f"{p.lon_deg:.6f}) {problem}{more}")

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


def no_fly_xy(mission: Mission, terrain: Terrain) -> list[tuple[str, np.ndarray]]:
    """The no-fly polygons in the terrain's metric CRS, as ``build_space`` takes them.

    Returns
    -------
    list of (name, ndarray (V, 2) of x, y metres)
    """
    out = []
    for zone in mission.no_fly:
        lat, lon = np.array(zone.polygon).T
        x, y = terrain.to_xy(lat, lon)
        out.append((zone.name, np.column_stack([x, y])))
    return out

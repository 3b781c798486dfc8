"""QGroundControl's JSON ``.plan`` format (mission version 2), written and read.

Layout written (keys sorted, as QGroundControl's QJsonDocument writes them)::

    {"fileType": "Plan", "version": 1, "groundStation": "gcs-planner",
     "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": ...,
                 "hoverSpeed": ..., "globalPlanAltitudeMode": 1,
                 "plannedHomePosition": [lat, lon, alt AMSL],
                 "items": [{"type": "SimpleItem", "command": 22, "frame": 3,
                            "params": [p1, p2, p3, p4, lat, lon, alt],
                            "autoContinue": true, "doJumpId": 1,
                            "AltitudeMode": 1, "Altitude": 30.0,
                            "AMSLAltAboveTerrain": null}, ...]},
     "geoFence": {"version": 2, "circles": [],
                  "polygons": [{"version": 1, "inclusion": false,
                                "polygon": [[lat, lon], ...]}]},
     "rallyPoints": {"version": 2, "points": []}}

The mission items are those of the ``.waypoints`` file after home; home becomes
``plannedHomePosition``.  ``doJumpId`` is the item's sequence number with home as 0, as
QGroundControl writes it.  QGroundControl uploads ``frame`` and ``params[6]`` as loaded and
re-derives them from ``AltitudeMode``/``Altitude`` only when the item is edited, so the writer
keeps them in agreement and the reader warns where a file's disagree.
References: QGroundControl ``MissionController::_loadJsonMissionFileV2``,
``SimpleMissionItem::save/load``, ``MissionItem::save/load``, ``QGCFencePolygon``; MAVSDK
``mission_raw.import_qgroundcontrol_mission``.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..atomic import write_text_atomic
from ..errors import MissionFileError
from ..items import (
    ALTITUDE_FRAMES,
    AMSL_FRAMES,
    POSITIONAL_COMMANDS,
    RELATIVE_FRAMES,
    TERRAIN_FRAMES,
    Command,
    Firmware,
    Frame,
    MissionItem,
    check_items,
    item_problem,
)
from ..polygons import hole_free_pieces
from .record import (
    FenceCircle,
    FencePolygon,
    GeoFence,
    MissionFile,
    RallyPoint,
    after_home,
    made_home,
)
from .waypoints import read_text_file

#: MAV_TYPE_QUADROTOR, QGroundControl's ``vehicleType`` default here.
VEHICLE_TYPE_QUAD = 2

# QGroundControlQmlGlobal::AltMode values stored as "AltitudeMode".
_ALT_MODE_MIXED = 0
_ALT_MODE_RELATIVE = 1
_ALT_MODE_ABSOLUTE = 2
_ALT_MODE_CALC_ABOVE_TERRAIN = 3   # frame 0, params[6] = AMSLAltAboveTerrain
_ALT_MODE_TERRAIN_FRAME = 4

_PARAM_FIELDS = ("param1", "param2", "param3", "param4", "lat_deg", "lon_deg", "alt_m")
_PARAM_NAMES = ("param1", "param2", "param3", "param4", "latitude", "longitude", "altitude")


def _alt_mode(frame: int) -> int:
    if frame in RELATIVE_FRAMES:
        return _ALT_MODE_RELATIVE
    if frame in TERRAIN_FRAMES:
        return _ALT_MODE_TERRAIN_FRAME
    return _ALT_MODE_ABSOLUTE


def _fence_polygons(zone: Any) -> list[list[list[float]]]:
    """The exclusion polygons of a no-fly zone (``mission.NoFlyZone`` or a (lat, lon) vertex
    sequence), as (lat, lon) vertex lists: the zone itself, or, when it has holes, the
    hole-free pieces that cover exactly it (a fence polygon has no holes)."""
    vertices = [[float(lat), float(lon)] for lat, lon in getattr(zone, "polygon", zone)]
    if len(vertices) > 1 and vertices[0] == vertices[-1]:
        vertices.pop()  # QGC polygons are implicitly closed
    if len(vertices) < 3:
        name = getattr(zone, "name", "?")
        raise MissionFileError(f"no-fly zone {name!r} has {len(vertices)} vertices; a "
                               "polygon needs at least 3")
    holes = getattr(zone, "holes", ())
    if not holes:
        return [vertices]
    return [piece.tolist() for piece in hole_free_pieces(vertices, holes)]


def _item_json(it: MissionItem) -> dict[str, Any]:
    params: list[float | None] = [None if math.isnan(v) else v
                                  for v in (it.param1, it.param2, it.param3, it.param4)]
    obj: dict[str, Any] = {
        "autoContinue": bool(it.autocontinue),
        "command": it.command,
        "doJumpId": it.seq,
        "frame": it.frame,
        "params": params + [None if math.isnan(v) else v
                            for v in (it.lat_deg, it.lon_deg, it.alt_m)],
        "type": "SimpleItem",
    }
    # A positional command in frame 2 (MISSION, e.g. LAND "here") has no altitude reference,
    # so QGroundControl writes no altitude keys for it either.
    if it.command in POSITIONAL_COMMANDS and it.frame in ALTITUDE_FRAMES:
        obj.update({"AMSLAltAboveTerrain": None, "Altitude": it.alt_m,
                    "AltitudeMode": _alt_mode(it.frame)})
    return obj


def plan_dict(
    items: Sequence[MissionItem],
    *,
    no_fly: Sequence[Any] = (),
    firmware: str = "ardupilot",
    vehicle_type: int = VEHICLE_TYPE_QUAD,
    cruise_speed_mps: float = 15.0,
    hover_speed_mps: float = 5.0,
    where: str = "mission",
) -> dict[str, Any]:
    """The ``.plan`` JSON object for ``items`` (see :func:`write_plan`; ``where`` names the
    destination in messages)."""
    if firmware not in Firmware.names():
        raise MissionFileError(f"{where}: unknown firmware {firmware!r}; use one of "
                               f"{', '.join(Firmware.names())}")
    check_items(items, where)
    if firmware == Firmware.PX4 and any(it.frame in TERRAIN_FRAMES for it in items):
        raise MissionFileError(f"{where}: PX4 rejects terrain-frame (10) mission items; use "
                               "the relative or amsl altitude frame for PX4 vehicles")
    home, rest = items[0], items[1:]
    modes = {_alt_mode(it.frame) for it in rest if it.command in POSITIONAL_COMMANDS}
    return {
        "fileType": "Plan",
        "geoFence": {
            "circles": [],
            "polygons": [{"inclusion": False, "polygon": piece, "version": 1}
                         for z in no_fly for piece in _fence_polygons(z)],
            "version": 2,
        },
        "groundStation": "gcs-planner",
        "mission": {
            "cruiseSpeed": float(cruise_speed_mps),
            "firmwareType": Firmware(firmware).qgc_code,
            "globalPlanAltitudeMode": modes.pop() if len(modes) == 1 else _ALT_MODE_MIXED,
            "hoverSpeed": float(hover_speed_mps),
            "items": [_item_json(it) for it in rest],
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
            "vehicleType": int(vehicle_type),
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_plan(
    path: str | os.PathLike[str],
    items: Sequence[MissionItem],
    *,
    no_fly: Sequence[Any] = (),
    firmware: str = "ardupilot",
    vehicle_type: int = VEHICLE_TYPE_QUAD,
    cruise_speed_mps: float = 15.0,
    hover_speed_mps: float = 5.0,
) -> Path:
    """Write ``items`` as a QGroundControl ``.plan``, atomically.

    Parameters
    ----------
    path : path-like
        Destination (conventionally ``<vehicle>.plan``); its directory must exist.
    items : sequence of MissionItem
        Home (seq 0) first, as for :func:`~gcs_planner.missionfiles.waypoints.write_waypoints`;
        home becomes ``plannedHomePosition``, the others the mission's SimpleItems.
    no_fly : sequence
        No-fly zones written as exclusion polygons (``inclusion: false``): objects with a
        ``polygon`` of (lat, lon) vertices and optional ``holes`` (``mission.NoFlyZone``),
        or such vertex sequences.  A zone with holes becomes the hole-free polygons that
        cover it (:func:`gcs_planner.polygons.hole_free_pieces`): the holes stay flyable.
    firmware : {"ardupilot", "px4"}
        ``firmwareType`` 3 (ArduPilot) or 12 (PX4); PX4 refuses terrain-frame items.
    vehicle_type : int
        MAV_TYPE (2 quadrotor).
    cruise_speed_mps, hover_speed_mps : float
        Speeds QGroundControl uses for its time estimates.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    MissionFileError
        Invalid items (the same rules as the readers), an unknown firmware, PX4 with
        terrain frames, a degenerate no-fly polygon.
    """
    doc = plan_dict(items, no_fly=no_fly, firmware=firmware, vehicle_type=vehicle_type,
                    cruise_speed_mps=cruise_speed_mps, hover_speed_mps=hover_speed_mps,
                    where=str(path))
    return write_text_atomic(path, json.dumps(doc, indent=4, sort_keys=True,
                                              allow_nan=False) + "\n")


# ---------------------------------------------------------------------------------- reader


class _Reader:
    """Strict reader state: the file path for messages and the checks on JSON values."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> MissionFileError:
        return MissionFileError(f"{self.path}: {where}: {what}")

    def get(self, obj: dict[str, Any], key: str, where: str, kind: type | tuple[type, ...],
            required: bool = True) -> Any:
        if key not in obj:
            if required:
                raise self.fail(where, f"missing key {key!r}")
            return None
        value = obj[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        # bool is an int in Python but not a number in JSON.
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            names = " or ".join(_JSON_NAMES[k] for k in kinds)
            raise self.fail(f"{where}.{key}", f"{json.dumps(value)[:40]} is not {names}")
        return value

    def integer(self, obj: dict[str, Any], key: str, where: str,
                required: bool = True) -> int | None:
        value = self.get(obj, key, where, (int, float), required)
        if value is not None and not (math.isfinite(value) and value == int(value)):
            raise self.fail(f"{where}.{key}", f"{value} is not an integer")
        return None if value is None else int(value)


_JSON_NAMES = {dict: "an object", list: "an array", str: "a string", bool: "true/false",
               int: "a number", float: "a number", type(None): "null"}


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not valid JSON (QGroundControl writes null for NaN)")


def _parse_int(text: str) -> int | float:
    # An integer literal beyond int64 is no MAVLink value: as a float it fails the range
    # and finiteness checks with a message instead of overflowing float() later.
    return int(text) if len(text) <= 19 else float(text)


# A JSON string, or a // or /* */ comment outside one.
_STRING_OR_COMMENT = re.compile(r'"(?:\\.|[^"\\])*"|//[^\n]*|/\*.*?\*/', re.DOTALL)


def _load_json(path: Path, text: str, warnings: list[str]) -> Any:
    """The JSON document; ``//`` and ``/* */`` comments are skipped with a warning (MAVSDK's
    jsoncpp reads them, as PX4's test plans have; QGroundControl does not)."""
    try:
        try:
            return json.loads(text, parse_constant=_reject_constant, parse_int=_parse_int)
        except json.JSONDecodeError as exc:
            bare = _STRING_OR_COMMENT.sub(lambda m: m[0] if m[0][0] == '"' else " ", text)
            if bare == text:
                raise
            try:
                doc = json.loads(bare, parse_constant=_reject_constant, parse_int=_parse_int)
            except json.JSONDecodeError:
                raise exc from None
            warnings.append(f"{path}: comments in the JSON skipped (MAVSDK reads them; "
                            "QGroundControl refuses them)")
            return doc
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg} (column "
                               f"{exc.colno}); is this a QGroundControl .plan file?") from None
    except ValueError as exc:
        raise MissionFileError(f"{path}: invalid JSON: {exc}") from None


def _number_or_null(r: _Reader, value: Any, where: str) -> float:
    """A JSON number, or null read as NaN (QGroundControl writes NaN as null)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise r.fail(where, f"{json.dumps(value)[:40]} is not a number")
    return float(value)


def _params(r: _Reader, obj: dict[str, Any], where: str) -> list[Any]:
    """The 7 params of an item in any of QGroundControl's three layouts: ``params`` of 7
    (current), ``params`` of 4 plus ``coordinate`` [lat, lon, alt] (QGC 3.1), or
    ``param1``..``param4`` keys plus ``coordinate`` (the first, ``"type": "missionItem"``)."""
    if "params" in obj or "param1" not in obj:
        params = r.get(obj, "params", where, list)
    else:
        params = [r.get(obj, f"param{k}", where, (int, float, type(None))) for k in (1, 2, 3, 4)]
    if "coordinate" in obj and len(params) == 4:
        coordinate = r.get(obj, "coordinate", where, list)
        if len(coordinate) != 3:
            raise r.fail(f"{where}.coordinate", f"{json.dumps(coordinate)[:60]} is not "
                         "[latitude, longitude, altitude]")
        params = params + coordinate
    if len(params) != 7:
        raise r.fail(f"{where}.params", f"has {len(params)} values, expected 7 "
                     "(param1-4, latitude, longitude, altitude)")
    return params


def _read_item(r: _Reader, obj: Any, where: str, seq: int, warnings: list[str]
               ) -> tuple[MissionItem, int | None]:
    """One SimpleItem (any layout) as a MissionItem, with its ``doJumpId``."""
    if not isinstance(obj, dict):
        raise r.fail(where, "is not an object")
    kind = r.get(obj, "type", where, str)
    if kind not in ("SimpleItem", "missionItem"):
        raise r.fail(f"{where}.type", f"{kind!r}, expected 'SimpleItem'")
    command = r.integer(obj, "command", where)
    frame = r.integer(obj, "frame", where)
    auto = r.get(obj, "autoContinue", where, bool)
    jump_id = r.integer(obj, "doJumpId", where, required=False)
    values = {}
    for i, (field, v) in enumerate(zip(_PARAM_FIELDS, _params(r, obj, where))):
        # The common case first: the key named for a message only when one is needed.
        kind = type(v)
        values[field] = (float(v) if kind is float or kind is int else
                         _number_or_null(r, v, f"{where}.params[{i}] ({_PARAM_NAMES[i]})"))
    item = MissionItem(seq=seq, frame=frame, command=command, autocontinue=int(auto), **values)
    problem = item_problem(item)
    if problem is not None:
        field, what = problem
        if field in _PARAM_FIELDS:
            i = _PARAM_FIELDS.index(field)
            field = f"params[{i}] ({_PARAM_NAMES[i]})"
        raise r.fail(f"{where}.{field}", what)
    _check_altitude_keys(r, obj, item, where, warnings)
    return item, jump_id


def _check_altitude_keys(r: _Reader, obj: dict[str, Any], item: MissionItem, where: str,
                         warnings: list[str]) -> None:
    """AltitudeMode/Altitude are what QGroundControl's editor shows; frame and params[6] are
    what it uploads (it re-derives them from the mode only when the item is edited,
    ``SimpleMissionItem::_altitudeModeChanged``).  When they disagree the file is still
    QGroundControl's to load: a warning names the item, and frame and params[6] are flown.
    A mode that is no per-item mode (0 mixed, 5 none) carries nothing (a warning too).
    """
    if not any(k in obj for k in ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain")):
        return
    mode = r.integer(obj, "AltitudeMode", where)
    altitude = r.get(obj, "Altitude", where, (int, float, type(None)))
    above_terrain = r.get(obj, "AMSLAltAboveTerrain", where, (int, float, type(None)),
                          required=False)
    expected = {_ALT_MODE_RELATIVE: RELATIVE_FRAMES, _ALT_MODE_ABSOLUTE: AMSL_FRAMES,
                _ALT_MODE_CALC_ABOVE_TERRAIN: AMSL_FRAMES,
                _ALT_MODE_TERRAIN_FRAME: TERRAIN_FRAMES}.get(mode)
    if expected is None:
        warnings.append(f"{r.path}: {where}.AltitudeMode {mode} is no per-item altitude mode: "
                        f"frame {item.frame} and params[6] = {item.alt_m:g} are flown")
        return
    if item.frame not in expected:
        warnings.append(f"{r.path}: {where}.AltitudeMode {mode} does not match frame "
                        f"{item.frame}: frame {item.frame} and params[6] = {item.alt_m:g} are "
                        "uploaded and flown (QGroundControl shows the mode's altitude until "
                        "the item is edited)")
        return
    shown = above_terrain if mode == _ALT_MODE_CALC_ABOVE_TERRAIN else altitude
    if shown is not None and abs(float(shown) - item.alt_m) > 1e-3:
        key = "AMSLAltAboveTerrain" if mode == _ALT_MODE_CALC_ABOVE_TERRAIN else "Altitude"
        warnings.append(f"{r.path}: {where}.{key} {shown:g} differs from params[6] = "
                        f"{item.alt_m:g}: params[6] is uploaded and flown (QGroundControl "
                        "shows the former until the item is edited)")


# complexItemType -> where QGroundControl keeps its expanded items (None: it keeps none and
# regenerates them from the pattern when it loads the plan).
_COMPLEX_ITEMS: dict[str, tuple[str, str] | None] = {
    "survey": ("TransectStyleComplexItem", "Items"),
    "CorridorScan": ("TransectStyleComplexItem", "Items"),
    "StructureScan": None,
    "fwLandingPattern": None,
    "vtolLandingPattern": None,
}

_SURVEY_VERSIONS = (2, 5)


def _read_complex(r: _Reader, obj: dict[str, Any], where: str, seq: int,
                  warnings: list[str]) -> list[tuple[MissionItem, int | None]]:
    """The expanded items of a ComplexItem (survey, corridor scan), as QGroundControl saves
    them beside the pattern; a pattern whose items QGroundControl does not save is an error."""
    name = r.get(obj, "complexItemType", where, str)
    if name not in _COMPLEX_ITEMS:
        raise r.fail(f"{where}.complexItemType", f"{name!r} is not a complex item "
                     f"QGroundControl knows ({', '.join(_COMPLEX_ITEMS)})")
    if name == "survey":  # SurveyComplexItem::load reads versions 2 to 5 and no other
        version = r.integer(obj, "version", where)
        if not _SURVEY_VERSIONS[0] <= version <= _SURVEY_VERSIONS[1]:
            raise r.fail(f"{where}.version", f"survey version {version}: QGroundControl reads "
                         f"{_SURVEY_VERSIONS[0]} to {_SURVEY_VERSIONS[1]}; re-save the plan "
                         "with a current QGroundControl")
    place = _COMPLEX_ITEMS[name]
    inner = obj.get(place[0]) if place is not None else None
    expanded = inner.get(place[1]) if isinstance(inner, dict) else None
    if not isinstance(expanded, list):
        raise r.fail(where, f"ComplexItem {name!r} has no expanded items "
                     f"({'.'.join(place) if place else 'QGroundControl does not save them'}); "
                     "in QGroundControl upload the plan, download it from the vehicle and "
                     "save it: that writes its items")
    warnings.append(f"{r.path}: {where}: ComplexItem {name!r} read as its {len(expanded)} "
                    "expanded items")
    return [_read_item(r, value, f"{where}.{'.'.join(place)}[{k}]", seq + k, warnings)
            for k, value in enumerate(expanded)]


def _read_home(r: _Reader, mission: dict[str, Any], where: str, legacy: bool,
               warnings: list[str]) -> MissionItem | None:
    """``plannedHomePosition`` ([lat, lon, alt], or a legacy SimpleItem object); None when it
    has no position or altitude (the caller makes a home from the items)."""
    value = r.get(mission, "plannedHomePosition", where, dict if legacy else list)
    key = f"{where}.plannedHomePosition"
    if legacy:
        item, _ = _read_item(r, value, key, 0, warnings)
        lat, lon, alt = item.lat_deg, item.lon_deg, item.alt_m
    else:
        if len(value) != 3:
            raise r.fail(key, f"{json.dumps(value)[:60]} is not [latitude, longitude, "
                         "altitude AMSL]")
        lat, lon, alt = (_number_or_null(r, v, key) for v in value)
    home = MissionItem(seq=0, frame=Frame.GLOBAL, command=Command.NAV_WAYPOINT, lat_deg=lat,
                       lon_deg=lon, alt_m=alt, current=1)
    problem = item_problem(home)
    if problem is not None:
        raise r.fail(key, problem[1])
    if not all(math.isfinite(v) for v in (lat, lon, alt)) or lat == lon == 0.0:
        what = ("position (0, 0: the vehicle sets its own home)" if lat == lon == 0.0 else
                "altitude" if math.isfinite(lat) else "position")
        warnings.append(f"{r.path}: {key} has no {what}: home taken on the ground at the first "
                        "position")
        return None
    return home


def _read_mission(r: _Reader, mission: dict[str, Any], where: str, legacy: bool,
                  warnings: list[str]) -> list[MissionItem]:
    """The items of a QGroundControl mission object (a plan's ``mission``, a ``.mission``)."""
    home = _read_home(r, mission, where, legacy, warnings)
    if legacy and r.get(mission, "complexItems", where, list, required=False):
        raise r.fail(f"{where}.complexItems", "surveys of a legacy .mission cannot be read; "
                     "open the file in QGroundControl and save it as a .plan")
    rows: list[tuple[MissionItem, int | None]] = []
    for i, obj in enumerate(r.get(mission, "items", where, list)):
        key = f"{where}.items[{i}]".removeprefix(".")
        if isinstance(obj, dict) and obj.get("type") == "ComplexItem":
            rows += _read_complex(r, obj, key, len(rows) + 1, warnings)
        else:
            # A legacy item's sequence number is its "id", which DO_JUMP targets name.
            item, jump_id = _read_item(r, obj, key, len(rows) + 1, warnings)
            rows.append((item, obj.get("id") if legacy else jump_id))
    targets: dict[int, int] = {}
    for k, (_, jump_id) in enumerate(rows):
        if isinstance(jump_id, int) and not isinstance(jump_id, bool):
            targets.setdefault(jump_id, k)
    body = [it for it, _ in rows]
    for k, it in enumerate(body):
        if it.command == Command.DO_JUMP and targets.get(int(it.param1)) is None:
            raise r.fail(f"{where}.items[{k}].params[0]".removeprefix("."),
                         f"DO_JUMP to doJumpId {it.param1:g}, which no item has")
    return after_home(home if home is not None else made_home(body), body, targets)


def _read_doc(path: str | os.PathLike[str], warnings: list[str]
              ) -> tuple[_Reader, dict[str, Any]]:
    p, text = read_text_file(path, "QGroundControl .plan")
    doc = _load_json(p, text, warnings)
    r = _Reader(p)
    if not isinstance(doc, dict):
        raise r.fail("top level", "is not a JSON object; expected a QGroundControl .plan")
    return r, doc


def read_plan(path: str | os.PathLike[str]) -> MissionFile:
    """Read a QGroundControl ``.plan`` (or a legacy ``.mission``) as QGroundControl loads it.

    Accepted, with a warning where QGroundControl interprets: ``null`` for any param (NaN; a
    null home altitude or position: home on the ground at the first position), items with 4
    params plus ``coordinate`` or with ``param1..4`` keys (QGroundControl's older layouts), an
    ``AltitudeMode`` that is no per-item mode (0), no ``rallyPoints`` / ``geoFence`` /
    ``groundStation`` section, extra keys, any command and frame MAVLink can carry, and
    ComplexItems whose expanded items the file holds (survey, corridor scan).  A legacy
    ``.mission`` (``"fileType": "Mission"``, or no ``fileType`` at all as in QGroundControl's
    oldest files; version 1, ``"1.0"`` or 2) is read by
    :func:`_read_mission` likewise.

    Returns
    -------
    MissionFile
        ``plannedHomePosition`` as item 0 (NAV_WAYPOINT, frame 0, current 1), then the items as
        seq 1..n, DO_JUMP targets translated from ``doJumpId`` to sequence numbers as
        QGroundControl does; the geofence, rally points, ``firmwareType`` and ``vehicleType``.

    Raises
    ------
    MissionFileError
        One line naming the file and the JSON key at fault: missing/empty/binary file, invalid
        JSON, a ``fileType`` other than "Plan" / "Mission", a version other than the plan's 1
        (mission 2) or the legacy mission's 1 and 2, missing keys, wrong types, the value rules
        (infinite numbers, lat/lon ranges), a ComplexItem without its expanded items (structure
        scan, landing patterns: QGroundControl does not save them), an unresolvable DO_JUMP,
        a malformed fence or rally point.
    """
    warnings: list[str] = []
    r, doc = _read_doc(path, warnings)
    file_type = r.get(doc, "fileType", "top level", str, required="items" not in doc)
    if file_type is None:
        # QGroundControl's loader adds the fileType that its oldest .mission files lack.
        warnings.append(f"{r.path}: no 'fileType' key: read as a legacy QGroundControl "
                        ".mission, as QGroundControl loads it")
        file_type = "Mission"
    version = _file_version(r, doc)
    if file_type == "Mission":
        if version not in (1, 2):
            raise r.fail("version", f"{version}, expected 1 or 2 (a QGroundControl .mission)")
        items = _read_mission(r, doc, "", version == 1, warnings)
        firmware = doc.get("firmwareType", doc.get("MAV_AUTOPILOT"))
        return MissionFile(r.path, "mission", items, items[0].frame == Frame.GLOBAL,
                           firmware=Firmware.from_qgc(firmware),
                           vehicle_type=_int_or_none(doc.get("vehicleType")),
                           warnings=tuple(warnings))
    if file_type != "Plan":
        raise r.fail("fileType", f"{file_type!r}, expected 'Plan' (a QGroundControl .plan; "
                     "open other QGC files in QGroundControl and save them as a plan)")
    if version != 1:
        raise r.fail("version", f"{version}, expected 1 (the QGroundControl .plan version)")
    mission = r.get(doc, "mission", "top level", dict)
    mversion = r.integer(mission, "version", "mission")
    if mversion != 2:
        raise r.fail("mission.version", f"{mversion}, expected 2; re-save the plan with a "
                     "current QGroundControl")
    firmware = Firmware.from_qgc(r.integer(mission, "firmwareType", "mission", required=False))
    items = _read_mission(r, mission, "mission", False, warnings)
    return MissionFile(
        r.path, "plan", items, items[0].frame == Frame.GLOBAL,
        fence=_read_geofence(r, doc, firmware is Firmware.PX4),
        rally=_read_rally(r, doc), firmware=firmware,
        vehicle_type=r.integer(mission, "vehicleType", "mission", required=False),
        warnings=tuple(warnings))


def _file_version(r: _Reader, doc: dict[str, Any]) -> int:
    """The top-level ``version``: an integer, or the string "1.0" of the first format
    (QGroundControl ``JsonHelper::validateQGCJsonFile`` takes both)."""
    if doc.get("version") == "1.0":
        return 1
    return r.integer(doc, "version", "top level") or 0  # required: never None


def _int_or_none(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


# ------------------------------------------------------------------------ fence and rally


def _latlon_pair(r: _Reader, value: Any, where: str) -> tuple[float, float]:
    """``[lat, lon]`` or ``[lat, lon, alt]`` (QGC ``JsonHelper::loadGeoCoordinate``)."""
    if (not isinstance(value, list) or len(value) not in (2, 3)
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
        raise r.fail(where, f"{json.dumps(value)[:60]} is not [latitude, longitude]")
    lat, lon = float(value[0]), float(value[1])
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise r.fail(where, f"latitude {lat} is outside [-90, 90]")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise r.fail(where, f"longitude {lon} is outside [-180, 180]")
    return lat, lon


def _fence_zone_version(r: _Reader, obj: Any, where: str) -> bool:
    """Check a fence polygon/circle object's shape; returns its ``inclusion``."""
    if not isinstance(obj, dict):
        raise r.fail(where, "is not an object")
    version = r.integer(obj, "version", where)
    if version != 1:
        raise r.fail(f"{where}.version", f"{version}, expected 1; re-save the plan with a "
                     "current QGroundControl")
    return bool(r.get(obj, "inclusion", where, bool))


def _read_geofence(r: _Reader, doc: dict[str, Any], union: bool) -> GeoFence:
    """The ``geoFence`` of a plan: its polygons and circles.

    QGroundControl ignores a ``geoFence`` without a version or of version 1 (its old format),
    and so does this reader (an empty fence); version 2 is read strictly, as QGroundControl
    loads it (``GeoFenceController::load``, ``QGCFencePolygon``, ``QGCFenceCircle``)::

        "geoFence": {"version": 2,
                     "polygons": [{"version": 1, "inclusion": false,
                                   "polygon": [[lat, lon], ...]}, ...],
                     "circles": [{"version": 1, "inclusion": true,
                                  "circle": {"center": [lat, lon], "radius": metres}}, ...],
                     "breachReturn": [lat, lon, alt]}          # optional, not a zone
    """
    fence = r.get(doc, "geoFence", "top level", dict, required=False) or {}
    if fence.get("version") in (None, 1):
        return GeoFence(inclusion_union=union)
    version = r.integer(fence, "version", "geoFence")
    if version != 2:
        raise r.fail("geoFence.version", f"{version}, expected 2 (QGroundControl's geofence "
                     "format)")
    polygons = []
    for i, obj in enumerate(r.get(fence, "polygons", "geoFence", list)):
        where = f"geoFence.polygons[{i}]"
        inclusion = _fence_zone_version(r, obj, where)
        vertices = r.get(obj, "polygon", where, list)
        points = tuple(_latlon_pair(r, v, f"{where}.polygon[{k}]") for k, v in enumerate(vertices))
        if len(points) > 1 and points[0] == points[-1]:
            points = points[:-1]  # an explicitly closed ring
        if len(points) < 3:
            raise r.fail(f"{where}.polygon", f"has {len(points)} vertices; a fence polygon "
                         "needs at least 3")
        polygons.append(FencePolygon(inclusion, points))
    circles = []
    for i, obj in enumerate(r.get(fence, "circles", "geoFence", list)):
        where = f"geoFence.circles[{i}]"
        inclusion = _fence_zone_version(r, obj, where)
        circle = r.get(obj, "circle", where, dict)
        center = _latlon_pair(r, r.get(circle, "center", f"{where}.circle", list),
                              f"{where}.circle.center")
        radius = r.get(circle, "radius", f"{where}.circle", (int, float))
        if not (math.isfinite(radius) and radius > 0):
            raise r.fail(f"{where}.circle.radius", f"{radius} is not a positive number of "
                         "metres")
        circles.append(FenceCircle(inclusion, center, float(radius)))
    breach = (_latlon_pair(r, fence["breachReturn"], "geoFence.breachReturn")
              if "breachReturn" in fence else None)
    return GeoFence(tuple(polygons), tuple(circles), union, breach)


def _read_rally(r: _Reader, doc: dict[str, Any]) -> tuple[RallyPoint, ...]:
    """``rallyPoints.points``: [lat, lon, alt above home] each (``RallyPointController``)."""
    rally = r.get(doc, "rallyPoints", "top level", dict, required=False) or {}
    points = []
    for i, value in enumerate(r.get(rally, "points", "rallyPoints", list, required=False) or []):
        where = f"rallyPoints.points[{i}]"
        lat, lon = _latlon_pair(r, value, where)
        if len(value) != 3 or not math.isfinite(value[2]):
            raise r.fail(where, f"{json.dumps(value)[:60]} is not [latitude, longitude, "
                         "altitude]")
        points.append(RallyPoint(lat, lon, float(value[2])))
    return tuple(points)

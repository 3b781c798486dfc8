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
QGroundControl writes it.  QGroundControl regenerates ``frame`` and ``params[6]`` from
``AltitudeMode``/``Altitude`` when it loads a plan, so the reader insists that they agree.
References: QGroundControl ``MissionController::_loadJsonMissionFileV2``,
``SimpleMissionItem::save/load``, ``MissionItem::save/load``, ``QGCFencePolygon``; MAVSDK
``mission_raw.import_qgroundcontrol_mission``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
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


def _polygon_latlon(zone: Any) -> list[list[float]]:
    """(lat, lon) vertices of a no-fly zone (``mission.NoFlyZone`` or a vertex sequence)."""
    vertices = [[float(lat), float(lon)] for lat, lon in getattr(zone, "polygon", zone)]
    if len(vertices) > 1 and vertices[0] == vertices[-1]:
        vertices.pop()  # QGC polygons are implicitly closed
    if len(vertices) < 3:
        name = getattr(zone, "name", "?")
        raise MissionFileError(f"no-fly zone {name!r} has {len(vertices)} vertices; a "
                               "polygon needs at least 3")
    return vertices


def _item_json(it: MissionItem) -> dict[str, Any]:
    params: list[float | None] = [None if math.isnan(v) else v
                                  for v in (it.param1, it.param2, it.param3, it.param4)]
    obj: dict[str, Any] = {
        "autoContinue": bool(it.autocontinue),
        "command": it.command,
        "doJumpId": it.seq,
        "frame": it.frame,
        "params": params + [it.lat_deg, it.lon_deg, it.alt_m],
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
    if firmware == "px4" and any(it.frame in TERRAIN_FRAMES for it in items):
        raise MissionFileError(f"{where}: PX4 rejects terrain-frame (10) mission items; use "
                               "the relative or amsl altitude frame for PX4 vehicles")
    home, rest = items[0], items[1:]
    modes = {_alt_mode(it.frame) for it in rest if it.command in POSITIONAL_COMMANDS}
    return {
        "fileType": "Plan",
        "geoFence": {
            "circles": [],
            "polygons": [{"inclusion": False, "polygon": _polygon_latlon(z), "version": 1}
                         for z in no_fly],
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
        ``polygon`` of (lat, lon) vertices (``mission.NoFlyZone``) or such sequences.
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


def _load_json(path: Path, text: str) -> Any:
    try:
        return json.loads(text, parse_constant=_reject_constant, parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg} (column "
                               f"{exc.colno}); is this a QGroundControl .plan file?") from None
    except ValueError as exc:
        raise MissionFileError(f"{path}: invalid JSON: {exc}") from None


def _read_item(r: _Reader, obj: Any, where: str, seq: int) -> tuple[MissionItem, int | None]:
    if not isinstance(obj, dict):
        raise r.fail(where, "is not an object")
    kind = r.get(obj, "type", where, str)
    if kind == "ComplexItem":
        name = obj.get("complexItemType", "?")
        raise r.fail(where, f"ComplexItem {name!r} is not supported; only SimpleItem "
                     "missions can be read (in QGroundControl upload the plan, then download "
                     "it from the vehicle and save: that writes SimpleItems)")
    if kind != "SimpleItem":
        raise r.fail(f"{where}.type", f"{kind!r}, expected 'SimpleItem'")
    command = r.integer(obj, "command", where)
    frame = r.integer(obj, "frame", where)
    auto = r.get(obj, "autoContinue", where, bool)
    jump_id = r.integer(obj, "doJumpId", where, required=False)
    params = r.get(obj, "params", where, list)
    if len(params) != 7:
        raise r.fail(f"{where}.params", f"has {len(params)} values, expected 7 "
                     "(param1-4, latitude, longitude, altitude)")
    values: dict[str, float] = {}
    for i, (field, v) in enumerate(zip(_PARAM_FIELDS, params)):
        if v is None and (i < 4 or command not in POSITIONAL_COMMANDS):
            v = math.nan if i < 4 else 0.0  # QGC writes NaN as null
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise r.fail(f"{where}.params[{i}] ({_PARAM_NAMES[i]})",
                         f"{json.dumps(v)[:40]} is not a number")
        values[field] = float(v)
    item = MissionItem(seq=seq, frame=frame, command=command, autocontinue=int(auto),
                       **values)
    problem = item_problem(item)
    if problem is not None:
        field, what = problem
        if field in _PARAM_FIELDS:
            i = _PARAM_FIELDS.index(field)
            field = f"params[{i}] ({_PARAM_NAMES[i]})"
        raise r.fail(f"{where}.{field}", what)
    _check_altitude_keys(r, obj, item, where)
    return item, jump_id


def _check_altitude_keys(r: _Reader, obj: dict[str, Any], item: MissionItem,
                         where: str) -> None:
    """QGroundControl flies AltitudeMode/Altitude, not frame/params[6]: they must agree."""
    if not any(k in obj for k in ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain")):
        return
    mode = r.integer(obj, "AltitudeMode", where)
    altitude = r.get(obj, "Altitude", where, (int, float))
    above_terrain = r.get(obj, "AMSLAltAboveTerrain", where, (int, float, type(None)))
    expected = {_ALT_MODE_RELATIVE: RELATIVE_FRAMES, _ALT_MODE_ABSOLUTE: AMSL_FRAMES,
                _ALT_MODE_CALC_ABOVE_TERRAIN: AMSL_FRAMES,
                _ALT_MODE_TERRAIN_FRAME: TERRAIN_FRAMES}.get(mode)
    if expected is None:
        raise r.fail(f"{where}.AltitudeMode", f"{mode} is not a per-item altitude mode "
                     "(1 relative, 2 absolute, 3 calculated above terrain, 4 terrain frame)")
    if item.frame not in expected:
        raise r.fail(f"{where}.AltitudeMode", f"mode {mode} contradicts frame {item.frame}; "
                     "QGroundControl would fly a different altitude than params[6]")
    flown = above_terrain if mode == _ALT_MODE_CALC_ABOVE_TERRAIN else altitude
    if flown is not None and abs(float(flown) - item.alt_m) > 1e-3:
        key = "AMSLAltAboveTerrain" if mode == _ALT_MODE_CALC_ABOVE_TERRAIN else "Altitude"
        raise r.fail(f"{where}.{key}", f"{flown} differs from params[6] = {item.alt_m}; "
                     "QGroundControl would fly the former")


def _read_plan_doc(path: str | os.PathLike[str]) -> tuple[_Reader, dict[str, Any]]:
    """The top-level JSON object of a ``.plan``, with what QGroundControl insists on checked
    (fileType "Plan", version 1, groundStation, geoFence, rallyPoints)."""
    p, text = read_text_file(path, "QGroundControl .plan")
    doc = _load_json(p, text)
    r = _Reader(p)
    if not isinstance(doc, dict):
        raise r.fail("top level", "is not a JSON object; expected a QGroundControl .plan")
    file_type = r.get(doc, "fileType", "top level", str)
    if file_type != "Plan":
        raise r.fail("fileType", f"{file_type!r}, expected 'Plan' (a QGroundControl .plan; "
                     "open other QGC files in QGroundControl and save them as a plan)")
    version = r.integer(doc, "version", "top level")
    if version != 1:
        raise r.fail("version", f"{version}, expected 1 (the QGroundControl .plan version)")
    # QGroundControl refuses a plan without any of these (PlanMasterController,
    # JsonHelper::validateExternalQGCJsonFile), so a file missing them is not a plan.
    r.get(doc, "groundStation", "top level", str)
    r.get(doc, "geoFence", "top level", dict)
    r.get(doc, "rallyPoints", "top level", dict)
    return r, doc


def read_plan(path: str | os.PathLike[str]) -> list[MissionItem]:
    """Parse a QGroundControl ``.plan`` strictly into mission items, home first.

    Parameters
    ----------
    path : path-like
        The ``.plan`` file.

    Returns
    -------
    list of MissionItem
        ``plannedHomePosition`` as item 0 (NAV_WAYPOINT, frame 0, current 1), then the
        SimpleItems as seq 1..n, so that :func:`read_plan` and
        :func:`~gcs_planner.missionfiles.waypoints.read_waypoints` return the same list for the
        same mission.  DO_JUMP targets are translated from ``doJumpId`` to sequence numbers
        as QGroundControl does.

    Raises
    ------
    MissionFileError
        One line naming the file and the JSON key at fault: missing/empty/binary file,
        invalid JSON, a ``fileType`` other than "Plan", an unsupported version, missing
        keys, wrong types, the value rules of the ``.waypoints`` reader (frames, commands,
        finite numbers, lat/lon ranges), ComplexItems, or an unresolvable DO_JUMP.
    """
    r, doc = _read_plan_doc(path)
    mission = r.get(doc, "mission", "top level", dict)
    mversion = r.integer(mission, "version", "mission")
    if mversion != 2:
        raise r.fail("mission.version", f"{mversion}, expected 2; re-save the plan with a "
                     "current QGroundControl")
    r.integer(mission, "firmwareType", "mission")
    home_pos = r.get(mission, "plannedHomePosition", "mission", list)
    if len(home_pos) != 3 or any(isinstance(v, bool) or not isinstance(v, (int, float))
                                 for v in home_pos):
        raise r.fail("mission.plannedHomePosition", f"{json.dumps(home_pos)[:60]} is not "
                     "[latitude, longitude, altitude AMSL]")
    home = MissionItem(seq=0, frame=Frame.GLOBAL, command=Command.NAV_WAYPOINT,
                       lat_deg=float(home_pos[0]), lon_deg=float(home_pos[1]),
                       alt_m=float(home_pos[2]), current=1)
    problem = item_problem(home)
    if problem is not None:
        raise r.fail("mission.plannedHomePosition", problem[1])
    raw_items = r.get(mission, "items", "mission", list)
    items = [home]
    jump_ids: dict[int, int] = {}
    for i, obj in enumerate(raw_items):
        item, jump_id = _read_item(r, obj, f"mission.items[{i}]", seq=i + 1)
        if jump_id is not None:
            jump_ids[jump_id] = item.seq
        items.append(item)
    for i, it in enumerate(items[1:]):
        if it.command == Command.DO_JUMP:
            target = jump_ids.get(int(it.param1))
            if target is None:
                raise r.fail(f"mission.items[{i}].params[0]",
                             f"DO_JUMP to doJumpId {it.param1:g}, which no item has")
            items[i + 1] = replace(it, param1=float(target))
    return items


# ------------------------------------------------------------------------------- geofence

@dataclass(frozen=True)
class FencePolygon:
    """A geofence polygon of a ``.plan``.

    Attributes
    ----------
    inclusion : bool
        True: the vehicle must stay inside; False: it must stay out (a no-fly zone).
    polygon : tuple of (lat_deg, lon_deg)
        The vertices (implicitly closed), WGS84 degrees.
    """

    inclusion: bool
    polygon: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class FenceCircle:
    """A geofence circle of a ``.plan``: ``inclusion`` as for :class:`FencePolygon`, the
    centre (lat_deg, lon_deg) and the radius in metres."""

    inclusion: bool
    center: tuple[float, float]
    radius_m: float


@dataclass(frozen=True)
class GeoFence:
    """The geofence of a ``.plan`` (QGroundControl ``GeoFenceController``, version 2).

    Attributes
    ----------
    polygons, circles : tuple
        :class:`FencePolygon` and :class:`FenceCircle`, in file order.
    inclusion_union : bool
        How several inclusion zones combine.  PX4 (``firmwareType`` 12): the vehicle must be
        inside at least one (``Geofence::checkPointAgainstAllGeofences``).  ArduPilot, and
        any other firmware: inside every one (``AC_PolyFence_loader::breached``; the
        ``FENCE_OPTIONS`` bit "inclusion union" changes that on the vehicle, the stricter
        default is what is checked).
    """

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()
    inclusion_union: bool = False

    @property
    def empty(self) -> bool:
        """True when the fence has no zone."""
        return not (self.polygons or self.circles)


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


def read_plan_geofence(path: str | os.PathLike[str]) -> GeoFence:
    """The geofence of a QGroundControl ``.plan``: its polygons and circles.

    QGroundControl ignores a ``geoFence`` without a version or of version 1 (its old format),
    and so does this reader (an empty fence); version 2 is read strictly, as QGroundControl
    loads it (``GeoFenceController::load``, ``QGCFencePolygon``, ``QGCFenceCircle``)::

        "geoFence": {"version": 2,
                     "polygons": [{"version": 1, "inclusion": false,
                                   "polygon": [[lat, lon], ...]}, ...],
                     "circles": [{"version": 1, "inclusion": true,
                                  "circle": {"center": [lat, lon], "radius": metres}}, ...],
                     "breachReturn": [lat, lon, alt]}          # optional, not a zone

    Parameters
    ----------
    path : path-like
        The ``.plan`` file.

    Returns
    -------
    GeoFence
        ``inclusion_union`` from the mission's ``firmwareType`` (PX4: union).

    Raises
    ------
    MissionFileError
        What :func:`read_plan` raises for the top level, and a malformed fence: missing
        keys, wrong types, a polygon of fewer than 3 vertices, coordinates out of range, a
        radius that is not a positive number of metres.
    """
    r, doc = _read_plan_doc(path)
    fence = doc["geoFence"]
    mission = doc.get("mission")
    firmware = mission.get("firmwareType") if isinstance(mission, dict) else None
    union = Firmware.from_qgc(firmware) is Firmware.PX4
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
    if "breachReturn" in fence:
        _latlon_pair(r, fence["breachReturn"], "geoFence.breachReturn")
    return GeoFence(tuple(polygons), tuple(circles), union)

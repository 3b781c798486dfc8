"""Mission files, read and written: QGC WPL 110 ``.waypoints``, QGroundControl ``.plan`` and
legacy ``.mission``, ``routes.geojson`` and ``routes.kml``.

One reader per format, each returning a :class:`MissionFile` (items with home first, geofence,
rally points, firmware, warnings), and :func:`read_mission_file` that picks the reader; the
writers take the :class:`~gcs_planner.items.MissionItem` list made by :func:`route_items`, so a
file written here reads back identically.  ``check``, ``upload`` and the tests read through
these readers only.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import MissionFileError
from .geojson import routes_geojson, write_routes_geojson
from .kml import routes_kml, write_routes_kml
from .layout import ENDS, FRAMES, route_items
from .plan import plan_dict, read_plan, write_plan
from .record import (
    FenceCircle,
    FencePolygon,
    GeoFence,
    MissionFile,
    RallyPoint,
    fence_from_items,
    fence_items,
    rally_items,
)
from .waypoints import format_waypoints, read_waypoints, write_waypoints

__all__ = [
    "ENDS",
    "FRAMES",
    "FenceCircle",
    "FencePolygon",
    "GeoFence",
    "MissionFile",
    "RallyPoint",
    "fence_from_items",
    "fence_items",
    "format_waypoints",
    "plan_dict",
    "rally_items",
    "read_mission_file",
    "read_plan",
    "read_waypoints",
    "route_items",
    "routes_geojson",
    "routes_kml",
    "write_plan",
    "write_routes_geojson",
    "write_routes_kml",
    "write_waypoints",
]

#: Suffixes of the JSON formats (QGroundControl ``.plan`` and legacy ``.mission``) and of the
#: text format (``.waypoints``; ArduPilot's autotest missions are ``.txt``).
JSON_SUFFIXES = (".plan", ".mission")
TEXT_SUFFIXES = (".waypoints",)


def read_mission_file(path: str | os.PathLike[str]) -> MissionFile:
    """Read any mission file: the suffix picks the reader (``.plan`` / ``.mission`` ->
    :func:`read_plan`, ``.waypoints`` -> :func:`read_waypoints`); any other name is
    recognised by its first bytes (``{`` for JSON, ``QGC WPL`` for text).

    Raises
    ------
    MissionFileError
        Whatever the reader raises, or an unrecognised file.
    """
    p = Path(path)
    return read_plan(p) if _is_json(p) else read_waypoints(p)


def _is_json(p: Path) -> bool:
    """True for a QGroundControl JSON file, False for a QGC WPL text file."""
    suffix = p.suffix.lower()
    if suffix in JSON_SUFFIXES + TEXT_SUFFIXES:
        return suffix in JSON_SUFFIXES
    try:
        with p.open("rb") as fh:
            head = fh.read(64).lstrip(b"\xef\xbb\xbf \t\r\n")
    except FileNotFoundError:
        raise MissionFileError(f"{p}: no such file; give a .waypoints, .plan or .mission "
                               "file") from None
    except OSError as exc:
        raise MissionFileError(f"{p}: cannot read: {exc.strerror}") from None
    if head.startswith(b"{"):
        return True
    if head.startswith(b"QGC WPL"):
        return False
    raise MissionFileError(f"{p}: neither a QGC WPL 110 .waypoints nor a QGroundControl "
                           ".plan file (name it .waypoints or .plan)")

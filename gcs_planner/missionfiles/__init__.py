"""Mission files, read and written: QGC WPL 110 ``.waypoints``, QGroundControl ``.plan`` and
legacy ``.mission``, ``routes.geojson`` and ``routes.kml``; MAVProxy's fence and rally files
are read.

One reader per format, each returning a :class:`MissionFile` (items with home first, geofence,
rally points, firmware, warnings), and :func:`read_mission_file` that picks the reader; the
writers take the :class:`~gcs_planner.items.MissionItem` list made by :func:`route_items`, so a
file written here reads back identically.  ``check``, ``upload`` and the tests read through
these readers only.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..errors import MissionFileError
from .geojson import routes_geojson, write_routes_geojson
from .kml import routes_kml, write_routes_kml
from .layout import ENDS, FRAMES, route_items
from .mavproxy import read_fence_points, read_rally_points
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
    "read_fence_points",
    "read_plan",
    "read_rally_points",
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
#: QGC WPL text format (``.waypoints``; ArduPilot's autotest missions are ``.txt``).
JSON_SUFFIXES = (".plan", ".mission")
TEXT_SUFFIXES = (".waypoints",)


def read_mission_file(path: str | os.PathLike[str]) -> MissionFile:
    """Read any mission file: ``.plan`` / ``.mission`` -> :func:`read_plan`, ``.waypoints`` ->
    :func:`read_waypoints`; any other name is
    recognised by its first line that is no ``#`` comment: ``{`` (JSON, :func:`read_plan`),
    ``QGC WPL`` (:func:`read_waypoints`), ``RALLY`` (:func:`read_rally_points`) or two numbers
    (a MAVProxy fence file, :func:`read_fence_points`).

    Raises
    ------
    MissionFileError
        Whatever the reader raises, or an unrecognised file.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in JSON_SUFFIXES:
        return read_plan(p)
    if suffix in TEXT_SUFFIXES:
        return read_waypoints(p)
    return _READERS[_sniff(p)](p)


_READERS = {"json": read_plan, "wpl": read_waypoints, "rally": read_rally_points,
            "fence": read_fence_points}
_FENCE_LINE = re.compile(rb"[-+0-9.eE]+\s+[-+0-9.eE]+")


def _sniff(p: Path) -> str:
    """Which reader a file is for, from its first line that is no comment."""
    try:
        with p.open("rb") as fh:
            head = fh.read(4096)
    except FileNotFoundError:
        raise MissionFileError(f"{p}: no such file; give a .waypoints, .plan or .mission "
                               "file") from None
    except IsADirectoryError:
        raise MissionFileError(f"{p}: is a directory, not a mission file") from None
    except OSError as exc:
        raise MissionFileError(f"{p}: cannot read: {exc.strerror}") from None
    lines = head.removeprefix(b"\xef\xbb\xbf").splitlines()
    first = next((line.strip() for line in lines
                  if line.strip() and not line.lstrip().startswith(b"#")), b"")
    if first.startswith(b"{"):
        return "json"
    if first.startswith(b"QGC WPL") or not first:
        return "wpl"  # an empty file: the text reader says so
    if first.upper().startswith(b"RALLY "):
        return "rally"
    if _FENCE_LINE.fullmatch(first):
        return "fence"
    raise MissionFileError(f"{p}: neither a QGC WPL 110 .waypoints, a QGroundControl .plan "
                           "nor a MAVProxy fence or rally file (name a plan .plan)")

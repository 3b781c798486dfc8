"""Mission files: QGroundControl ``.waypoints`` (QGC WPL 110) and ``.plan``, ``routes.geojson``.

Writers take the :class:`~gcs_planner.items.MissionItem` list made by :func:`route_items`
(home first); readers return the same list, so a file written here reads back identically,
and files made by QGroundControl or Mission Planner go through the same strict checks.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import MissionFileError
from ..items import MissionItem
from .geojson import routes_geojson, write_routes_geojson
from .layout import ENDS, FRAMES, route_items
from .plan import (
    FenceCircle,
    FencePolygon,
    GeoFence,
    plan_dict,
    read_plan,
    read_plan_geofence,
    write_plan,
)
from .waypoints import format_waypoints, read_waypoints, write_waypoints

__all__ = [
    "ENDS",
    "FRAMES",
    "FenceCircle",
    "FencePolygon",
    "GeoFence",
    "format_waypoints",
    "plan_dict",
    "read_mission_fence",
    "read_mission_file",
    "read_plan",
    "read_plan_geofence",
    "read_waypoints",
    "route_items",
    "routes_geojson",
    "write_plan",
    "write_routes_geojson",
    "write_waypoints",
]


def read_mission_file(path: str | os.PathLike[str]) -> list[MissionItem]:
    """Read a ``.waypoints`` or ``.plan`` file, whichever it is.

    The suffix decides (``.plan`` -> :func:`read_plan`, ``.waypoints`` ->
    :func:`read_waypoints`); any other name is recognised by its first bytes (``{`` for a
    plan, ``QGC WPL`` for a waypoints file).

    Raises
    ------
    MissionFileError
        Whatever the reader raises, or an unrecognised file.
    """
    p = Path(path)
    return read_plan(p) if _is_plan(p) else read_waypoints(p)


def read_mission_fence(path: str | os.PathLike[str]) -> GeoFence:
    """The geofence of a mission file: a ``.plan``'s (:func:`read_plan_geofence`); a
    ``.waypoints`` file has none (an empty :class:`GeoFence`).

    Raises
    ------
    MissionFileError
        As :func:`read_mission_file`, or a malformed fence.
    """
    p = Path(path)
    return read_plan_geofence(p) if _is_plan(p) else GeoFence()


def _is_plan(p: Path) -> bool:
    """True for a ``.plan``, False for a ``.waypoints`` file (see :func:`read_mission_file`)."""
    suffix = p.suffix.lower()
    if suffix in (".plan", ".waypoints"):
        return suffix == ".plan"
    try:
        with p.open("rb") as fh:
            head = fh.read(64).lstrip(b"\xef\xbb\xbf \t\r\n")
    except FileNotFoundError:
        raise MissionFileError(f"{p}: no such file; give a .waypoints or .plan file") from None
    except OSError as exc:
        raise MissionFileError(f"{p}: cannot read: {exc.strerror}") from None
    if head.startswith(b"{"):
        return True
    if head.startswith(b"QGC WPL"):
        return False
    raise MissionFileError(f"{p}: neither a QGC WPL 110 .waypoints nor a QGroundControl "
                           ".plan file (name it .waypoints or .plan)")

"""``routes.geojson``: the planned routes for any GIS viewer (RFC 7946).

One feature per vehicle: a LineString through its waypoints (a Point when the vehicle has
no task and never leaves its start), properties ``vehicle``, ``length_m``, ``tasks`` (in
visiting order); then one Point per task of ``route.tasks`` (where its waypoint is) with
``name`` and ``vehicle``.  Coordinates are
``[lon, lat, alt AMSL m]`` as RFC 7946 orders them, 8 decimals (~1 mm).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from ..atomic import write_text_atomic
from .layout import LATLON_DECIMALS, WaypointLike


class RouteLike(Protocol):
    """What :func:`routes_geojson` needs of a route (``stitch.StitchedRoute``)."""

    vehicle: Any          # a mission.Vehicle (its .name is used) or a name
    tasks: Sequence[str]
    waypoints: Sequence[WaypointLike]
    length_m: float


def _position(wp: WaypointLike) -> list[float]:
    return [round(float(wp.lon_deg), LATLON_DECIMALS), round(float(wp.lat_deg), LATLON_DECIMALS),
            round(float(wp.alt_amsl_m), 3)]


def routes_geojson(routes: Sequence[RouteLike]) -> dict[str, Any]:
    """The GeoJSON FeatureCollection of ``routes`` (see the module docstring)."""
    features: list[dict[str, Any]] = []
    task_points: list[dict[str, Any]] = []
    for route in routes:
        name = str(getattr(route.vehicle, "name", route.vehicle))
        tasks = set(route.tasks)  # not the start's "home" label
        coords = [_position(wp) for wp in route.waypoints]
        geometry = ({"type": "LineString", "coordinates": coords} if len(coords) > 1
                    else {"type": "Point", "coordinates": coords[0]})
        features.append({"type": "Feature", "geometry": geometry,
                         "properties": {"vehicle": name, "length_m": float(route.length_m),
                                        "tasks": list(route.tasks)}})
        task_points += [{"type": "Feature",
                         "geometry": {"type": "Point", "coordinates": _position(wp)},
                         "properties": {"name": wp.task, "vehicle": name}}
                        for wp in route.waypoints if wp.task in tasks]
    return {"type": "FeatureCollection", "features": features + task_points}


def write_routes_geojson(path: str | os.PathLike[str], routes: Sequence[RouteLike]) -> Path:
    """Write ``routes.geojson`` atomically.

    Parameters
    ----------
    path : path-like
        Destination; its directory must exist.
    routes : sequence of RouteLike
        ``stitch.StitchedRoute`` objects (vehicle, tasks, waypoints, length_m).

    Returns
    -------
    Path
        The written file.
    """
    return write_text_atomic(path, json.dumps(routes_geojson(routes), indent=1,
                                              allow_nan=False) + "\n")

"""MAVProxy's own fence and rally files (``fence save`` / ``rally save`` of its older modules).

Two text formats that ArduPilot's autotest and MAVProxy's field checks still carry, and that
MAVProxy's ``fence load`` / ``rally load`` read (pymavlink ``mavwp.MissionItemProtocol_Fence``
and ``MissionItemProtocol_Rally``; ``#`` comment lines and blank lines skipped):

* a fence file: one ``lat lon`` pair per line; the first is the return point, the rest an
  inclusion polygon whose last point closes it (repeats its first vertex) and is dropped, at
  least 5 points in all;
* a rally file: ``RALLY lat lon alt break_alt land_dir flags`` per line, the altitude above
  home.

Either reads as a :class:`~gcs_planner.missionfiles.MissionFile` without mission items (home
only, made on the ground at the first point) whose geofence or rally points are the file's;
``upload`` then sends only those (mission types FENCE and RALLY), as MAVProxy does.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from ..errors import MissionFileError
from ..items import Command, Frame, MissionItem, item_problem
from .record import FencePolygon, GeoFence, MissionFile, RallyPoint, made_home
from .waypoints import read_text_file

FENCE_FORMAT = "MAVProxy fence"
RALLY_FORMAT = "MAVProxy rally"


def _lines(text: str) -> list[tuple[int, list[str]]]:
    """(line number, fields) of every line that is not blank or a comment."""
    out = []
    for lineno, line in enumerate(text.split("\n"), start=1):
        line = line.strip()
        if line and not line.startswith("#"):
            out.append((lineno, line.split()))
    return out


def _latlon(p: Path, lineno: int, lat_text: str, lon_text: str) -> tuple[float, float]:
    try:
        lat, lon = float(lat_text), float(lon_text)
    except ValueError:
        raise MissionFileError(f"{p}:{lineno}: {lat_text!r} {lon_text!r} is not a latitude and "
                               "longitude") from None
    point = MissionItem(seq=0, frame=Frame.GLOBAL, command=Command.NAV_FENCE_RETURN_POINT,
                        lat_deg=lat, lon_deg=lon)
    problem = item_problem(point)
    if problem is not None or not (math.isfinite(lat) and math.isfinite(lon)):
        raise MissionFileError(f"{p}:{lineno}: {problem[1] if problem else 'not a number'}")
    return lat, lon


def read_fence_points(path: str | os.PathLike[str]) -> MissionFile:
    """Read a MAVProxy fence-points file (see the module docstring).

    Raises
    ------
    MissionFileError
        ``file:line: what is wrong``: a line that is not two numbers, a latitude or longitude
        out of range, fewer than 5 points (a return point and a closed triangle).
    """
    p, text = read_text_file(path, "MAVProxy fence")
    points = []
    for lineno, fields in _lines(text):
        if len(fields) != 2:
            raise MissionFileError(f"{p}:{lineno}: {len(fields)} fields, expected 2 (latitude "
                                   "longitude) in a MAVProxy fence file")
        points.append(_latlon(p, lineno, *fields))
    if len(points) < 5:
        raise MissionFileError(f"{p}: {len(points)} fence points; a MAVProxy fence file needs "
                               "a return point and a polygon of 3 or more vertices closed by "
                               "its first (5 points at least)")
    warnings = [f"{p}: a MAVProxy fence file: point 1 read as the return point, points 2-"
                f"{len(points) - 1} as an inclusion polygon (the last point closes it); no "
                "mission items"]
    if points[-1] != points[1]:
        warnings.append(f"{p}: the last point is not the polygon's first: dropped all the "
                        "same, as MAVProxy does")
    fence = GeoFence((FencePolygon(True, tuple(points[1:-1])),), return_point=points[0])
    home = made_home([MissionItem(seq=0, frame=Frame.GLOBAL, command=Command.NAV_WAYPOINT,
                                  lat_deg=points[1][0], lon_deg=points[1][1])])
    return MissionFile(p, FENCE_FORMAT, [home], home_in_file=False, fence=fence,
                       warnings=tuple(warnings), has_mission=False)


def read_rally_points(path: str | os.PathLike[str]) -> MissionFile:
    """Read a MAVProxy rally file (see the module docstring).

    Raises
    ------
    MissionFileError
        ``file:line: what is wrong``: a line that is not ``RALLY`` and 6 numbers, a latitude or
        longitude out of range, a non-finite altitude, no point at all.
    """
    p, text = read_text_file(path, "MAVProxy rally")
    points = []
    for lineno, fields in _lines(text):
        if len(fields) != 7 or fields[0].lower() != "rally":
            raise MissionFileError(f"{p}:{lineno}: expected 'RALLY lat lon alt break_alt "
                                   "land_dir flags' (7 fields) in a MAVProxy rally file")
        lat, lon = _latlon(p, lineno, fields[1], fields[2])
        try:
            alt = float(fields[3])
        except ValueError:
            alt = math.nan
        if not math.isfinite(alt):
            raise MissionFileError(f"{p}:{lineno}: altitude {fields[3]!r} is not a number")
        points.append(RallyPoint(lat, lon, alt))
    if not points:
        raise MissionFileError(f"{p}: no RALLY line: not a MAVProxy rally file")
    home = made_home([MissionItem(seq=0, frame=Frame.GLOBAL, command=Command.NAV_WAYPOINT,
                                  lat_deg=points[0].lat_deg, lon_deg=points[0].lon_deg)])
    warnings = (f"{p}: a MAVProxy rally file: {len(points)} rally point(s), altitudes above "
                "home; no mission items",)
    return MissionFile(p, RALLY_FORMAT, [home], home_in_file=False, rally=tuple(points),
                       warnings=warnings, has_mission=False)

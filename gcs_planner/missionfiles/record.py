"""What a mission file holds once read, whatever its format: :class:`MissionFile`.

Every reader (``QGC WPL 110/120``, QGroundControl ``.plan``, legacy ``.mission``) returns one,
and ``check``, ``upload`` and the round-trip tests use nothing else: the items (home first),
the geofence and rally points (the other two MAVLink mission types), the firmware and vehicle
type the file was made for, and the warnings about what the reader had to interpret.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..items import Command, Firmware, Frame, MissionItem


@dataclass(frozen=True)
class FencePolygon:
    """A geofence polygon.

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
    """A geofence circle: ``inclusion`` as for :class:`FencePolygon`, the centre
    (lat_deg, lon_deg) and the radius in metres."""

    inclusion: bool
    center: tuple[float, float]
    radius_m: float


@dataclass(frozen=True)
class GeoFence:
    """A geofence (QGroundControl ``GeoFenceController``; MAVLink mission type FENCE).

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
    return_point : (lat_deg, lon_deg) or None
        Where a plane goes on a breach (NAV_FENCE_RETURN_POINT; a ``.plan``'s
        ``breachReturn``, a MAVProxy fence file's first point); no zone.
    """

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()
    inclusion_union: bool = False
    return_point: tuple[float, float] | None = None

    @property
    def empty(self) -> bool:
        """True when the fence has no zone and no return point."""
        return not (self.polygons or self.circles or self.return_point)


@dataclass(frozen=True)
class RallyPoint:
    """A rally point (MAVLink mission type RALLY): where RTL may go instead of home.

    ``alt_m`` is above home (QGroundControl's rally points, frame 3).
    """

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class MissionFile:
    """A mission file as read.

    Attributes
    ----------
    path : Path
    format : str
        ``"QGC WPL 110"``, ``"QGC WPL 120"``, ``"plan"`` or ``"mission"`` (legacy JSON).
    items : list of MissionItem
        Home first (seq 0), then the mission items as seq 1..n, DO_JUMP targets as sequence
        numbers: the same list for the same mission whatever the format.
    home_in_file : bool
        False when the file had no home (a WPL whose seq 0 is not a waypoint, QGC WPL 120, a
        ``.plan`` home without altitude): item 0 was made by the reader at the first position,
        frame relative at 0 m, i.e. on the ground where the vehicle arms.
    fence : GeoFence
    rally : tuple of RallyPoint
    firmware : Firmware or None
        What the file was made for (a ``.plan``'s ``firmwareType`` 3/12); None when unknown.
    vehicle_type : int or None
        MAV_TYPE of a ``.plan`` (``vehicleType``); None when the file does not say.
    warnings : tuple of str
        What the reader interpreted (comments skipped, no home row, ...), one line each.
    has_mission : bool
        False for a fence or rally file (a WPL of fence or rally items only, MAVProxy's fence
        and rally files): ``items`` is a home only, and ``upload`` leaves the vehicle's
        mission as it is.
    """

    path: Path
    format: str
    items: list[MissionItem]
    home_in_file: bool = True
    fence: GeoFence = GeoFence()
    rally: tuple[RallyPoint, ...] = ()
    firmware: Firmware | None = None
    vehicle_type: int | None = None
    warnings: tuple[str, ...] = field(default=())
    has_mission: bool = True


def made_home(items: Sequence[MissionItem]) -> MissionItem:
    """A home for items that come without one: at the first item with a position (0, 0 if
    none), frame relative at 0 m (on the ground where the vehicle arms)."""
    first = next((it for it in items if it.has_position), None)
    lat, lon = (first.lat_deg, first.lon_deg) if first is not None else (0.0, 0.0)
    return MissionItem(seq=0, frame=Frame.GLOBAL_RELATIVE_ALT, command=Command.NAV_WAYPOINT,
                       lat_deg=lat, lon_deg=lon, alt_m=0.0, current=1)


def after_home(home: MissionItem, items: Sequence[MissionItem],
               jump_targets: dict[int, int] | None = None) -> list[MissionItem]:
    """``home`` then ``items`` renumbered 1..n, with DO_JUMP targets mapped.

    ``jump_targets`` maps a target as the file writes it to the index in ``items`` (0-based);
    default: the file numbers ``items`` from 1 (home at 0), as ``QGC WPL 110`` does.
    A target that maps to nothing is left as it is: the checker reports it.
    """
    out = [home if home.seq == 0 else replace(home, seq=0)]
    for i, it in enumerate(items):
        if it.seq != i + 1:  # replace() costs: most files are numbered already
            it = replace(it, seq=i + 1)
        if it.command == Command.DO_JUMP and math.isfinite(it.param1):
            target = int(it.param1)
            index = target - 1 if jump_targets is None else jump_targets.get(target)
            if index is not None:
                it = replace(it, param1=float(index + 1))
        out.append(it)
    return out


# -- the FENCE and RALLY mission types as items ------------------------------------------------

_VERTEX = {True: Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
           False: Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
_CIRCLE = {True: Command.NAV_FENCE_CIRCLE_INCLUSION, False: Command.NAV_FENCE_CIRCLE_EXCLUSION}


def fence_items(fence: GeoFence) -> list[MissionItem]:
    """The geofence as MAVLink FENCE items, seq 0..n-1, as QGroundControl uploads it: the return
    point first (NAV_FENCE_RETURN_POINT), every polygon vertex a NAV_FENCE_POLYGON_VERTEX_* with
    the vertex count in param1, every circle a NAV_FENCE_CIRCLE_* with the radius in param1,
    frame GLOBAL."""
    out: list[MissionItem] = []
    if fence.return_point is not None:
        out.append(MissionItem(seq=0, frame=Frame.GLOBAL, command=Command.NAV_FENCE_RETURN_POINT,
                               lat_deg=fence.return_point[0], lon_deg=fence.return_point[1]))
    for poly in fence.polygons:
        for lat, lon in poly.polygon:
            out.append(MissionItem(seq=len(out), frame=Frame.GLOBAL,
                                   command=_VERTEX[poly.inclusion], lat_deg=lat, lon_deg=lon,
                                   param1=float(len(poly.polygon))))
    for circle in fence.circles:
        out.append(MissionItem(seq=len(out), frame=Frame.GLOBAL, command=_CIRCLE[circle.inclusion],
                               lat_deg=circle.center[0], lon_deg=circle.center[1],
                               param1=float(circle.radius_m)))
    return out


def fence_from_items(items: Sequence[MissionItem], inclusion_union: bool = False
                     ) -> tuple[GeoFence, list[str]]:
    """The geofence that FENCE items describe, and what could not be read of them.

    Consecutive vertices of one command make a polygon of param1 vertices; a circle is one
    item; the (first) return point is kept.  A polygon cut short or of fewer than 3 vertices
    is a problem (the message names its first item's seq).
    """
    polygons: list[FencePolygon] = []
    circles: list[FenceCircle] = []
    problems: list[str] = []
    return_point: tuple[float, float] | None = None
    i = 0
    while i < len(items):
        it = items[i]
        if it.command == Command.NAV_FENCE_RETURN_POINT:
            if return_point is None:
                return_point = (it.lat_deg, it.lon_deg)
            i += 1
        elif it.command in _CIRCLE.values():
            inclusion = it.command == Command.NAV_FENCE_CIRCLE_INCLUSION
            if math.isfinite(it.param1) and it.param1 > 0:
                circles.append(FenceCircle(inclusion, (it.lat_deg, it.lon_deg), it.param1))
            else:
                problems.append(f"fence circle at item {it.seq} has radius {it.param1:g}")
            i += 1
        elif it.command in _VERTEX.values():
            count = int(it.param1) if math.isfinite(it.param1) else 0
            run = items[i:i + max(count, 1)]
            if count < 3 or len(run) < count or any(v.command != it.command for v in run):
                problems.append(f"fence polygon at item {it.seq} announces {it.param1:g} "
                                "vertices but does not have them (3 or more, in a row)")
                i += 1
                continue
            polygons.append(FencePolygon(it.command == Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                         tuple((v.lat_deg, v.lon_deg) for v in run)))
            i += count
        else:
            i += 1
    return GeoFence(tuple(polygons), tuple(circles), inclusion_union, return_point), problems


def rally_items(points: Sequence[RallyPoint]) -> list[MissionItem]:
    """Rally points as MAVLink RALLY items (NAV_RALLY_POINT, frame relative), seq 0..n-1."""
    return [MissionItem(seq=i, frame=Frame.GLOBAL_RELATIVE_ALT, command=Command.NAV_RALLY_POINT,
                        lat_deg=p.lat_deg, lon_deg=p.lon_deg, alt_m=p.alt_m)
            for i, p in enumerate(points)]

"""The area of interest: the part of the DEM a mission needs, grown until every path fits.

A mission uses a small part of the DEM it names (a 10 km survey in a corner of a 1 x 1 degree
tile, or a few tiles of a mosaic), so the planner reads only a window of it
(:meth:`gcs_planner.terrain.Dem.read`): the bounding box of the mission's points (vehicle
starts, tasks and no-fly zones), plus a margin of :data:`MARGIN_FRACTION` of the box's larger
side, and at least :data:`MIN_MARGIN_M`, on every side, clipped to the DEM.

A shortest path may need more than that (a detour around a ridge above the ceiling or a long
no-fly zone).  Any path of length ``d`` between two cell centres lies in the ellipse with those
foci and that sum of distances (every move costs at least its horizontal length), so when
the ellipses of the computed paths (:meth:`DistanceOracle.reach_m`) stay inside the window,
no path through the cells beyond it could be shorter and the distances equal those of the
whole DEM.  When one reaches past an edge that is not the DEM's, the window grows to hold
them all and the caller searches again.  Distances can only shrink in the larger window, so
their ellipses stay inside it: one growth is enough.  Points that no path joins inside the
window may be joined outside it: the window then grows to three times its size (up to the
whole DEM) until they are joined or the DEM has no more to read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .mission import Mission
    from .terrain import Dem, Terrain

#: Margin around the bounding box of the mission's points, as a fraction of its larger side.
MARGIN_FRACTION = 0.25
#: ... and at least this many metres.
MIN_MARGIN_M = 2000.0
#: A grown window takes this much more than the paths need, as a fraction of their extent.
GROWTH_SLACK = 0.1

Bounds = tuple[float, float, float, float]

__all__ = ["MARGIN_FRACTION", "MIN_MARGIN_M", "AreaOfInterest", "grown_bounds",
           "mission_bounds", "points_bounds"]


class AreaOfInterest:
    """The window of a mission's DEM being planned in, and its growth.

    ``read`` the current window, search it, then ask :meth:`fits` with the reach of the
    computed paths (or :meth:`widen` when points are not joined in it); both return whether
    to stop, and otherwise move the window for the next ``read``.

    Attributes
    ----------
    dem : Dem
    bounds : (xmin, ymin, xmax, ymax)
        The window the next :meth:`read` reads (metres in ``dem.metric_crs``).
    reads : int
        How many windows were read.
    """

    def __init__(self, dem: Dem, mission: Mission) -> None:
        self.dem = dem
        self.bounds = mission_bounds(dem, mission)
        self.reads = 0

    def read(self, resolution_m: float | None) -> tuple[Terrain, Terrain]:
        """The planning grid and the native grid of the window (:meth:`Dem.read`)."""
        self.reads += 1
        planning, native = self.dem.read(self.bounds, resolution_m, with_native=True)
        assert native is not None
        return planning, native

    def fits(self, terrain: Terrain, reach: Bounds) -> bool:
        """True when paths reaching ``reach`` fit ``terrain`` (see :func:`grown_bounds`);
        else the window grows to hold them."""
        grown = grown_bounds(terrain, reach)
        if grown is not None:
            self.bounds = grown
        return grown is None

    def widen(self, terrain: Terrain) -> bool:
        """Grow the window to three times ``terrain``'s size (clipped to the DEM); False when
        it already is the whole DEM."""
        assert terrain.dem is self.dem
        if all(self.dem.is_whole(terrain)):
            return False
        self.bounds = _pad(terrain.bounds, 1.0, 0.0)
        return True


def mission_bounds(dem: Dem, mission: Mission) -> Bounds:
    """The first window a mission is planned in: its points plus the margin, in metres.

    Parameters
    ----------
    dem : Dem
        The mission's DEM (its ``metric_crs`` is the planning CRS).
    mission : Mission
        Vehicle starts, tasks and no-fly zone vertices count.

    Returns
    -------
    (xmin, ymin, xmax, ymax) in ``dem.metric_crs``; the caller clips it to the DEM.
    """
    lat = [p.lat_deg for p in (*mission.vehicles, *mission.tasks)]
    lon = [p.lon_deg for p in (*mission.vehicles, *mission.tasks)]
    for zone in mission.no_fly:
        lat.extend(v[0] for v in zone.polygon)
        lon.extend(v[1] for v in zone.polygon)
    bounds = points_bounds(dem, np.array(lat), np.array(lon))
    assert bounds is not None  # a mission has points, and the schema made them finite
    return bounds


def points_bounds(dem: Dem, lat_deg: np.ndarray, lon_deg: np.ndarray) -> Bounds | None:
    """The bounding box of WGS84 points in ``dem.metric_crs`` plus the margin of
    :func:`mission_bounds`; None when no point is finite."""
    from .terrain import WGS84, transform_points

    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    ok = np.isfinite(lat) & np.isfinite(lon)
    if not ok.any():
        return None
    x, y = transform_points(WGS84, dem.metric_crs, lon[ok], lat[ok])
    return _pad((float(x.min()), float(y.min()), float(x.max()), float(y.max())),
                MARGIN_FRACTION, MIN_MARGIN_M)


def grown_bounds(terrain: Terrain, reach: Bounds) -> Bounds | None:
    """A window holding ``reach`` when it pokes out of ``terrain``'s, else None.

    Parameters
    ----------
    terrain : Terrain
        The window searched (read from a :class:`~gcs_planner.terrain.Dem`); sides where it
        already reaches the DEM's edge cannot grow and do not count.
    reach : (xmin, ymin, xmax, ymax)
        Where the computed paths could go (:meth:`DistanceOracle.reach_m`).

    Returns
    -------
    The new window (``terrain``'s extended to ``reach`` plus :data:`GROWTH_SLACK`), or None
    when the distances already equal those of the whole DEM.
    """
    assert terrain.dem is not None, "a window of a DEM"
    edge = terrain.dem.is_whole(terrain)
    xmin, ymin, xmax, ymax = terrain.bounds
    out = (reach[0] <= xmin and not edge[0], reach[1] <= ymin and not edge[1],
           reach[2] >= xmax and not edge[2], reach[3] >= ymax and not edge[3])
    if not any(out):
        return None
    need = _pad(reach, GROWTH_SLACK, 2 * terrain.cell_m)
    return (min(xmin, need[0]), min(ymin, need[1]), max(xmax, need[2]), max(ymax, need[3]))


def _pad(bounds: Bounds, fraction: float, minimum_m: float) -> Bounds:
    xmin, ymin, xmax, ymax = bounds
    m = max(fraction * max(xmax - xmin, ymax - ymin), minimum_m)
    return xmin - m, ymin - m, xmax + m, ymax + m

"""Polygons with holes in the plane: the one shape every no-fly zone use agrees on.

A no-fly zone is an exterior ring with any number of holes (a hole is flyable ground inside
the zone: a landing pad in a restricted area, a field inside a nature reserve).  Every place
that tests something against a zone goes through :class:`PolygonXY`, so that holes are
honoured alike by the configuration space (rasterised), the stitcher and the pre-flight
check (exact segment tests) and the plot:

* point in zone is the even-odd rule over the edges of *all* rings, which is inside the
  exterior and outside every hole (the rings of a valid polygon neither cross nor nest
  holes in holes);
* a segment meets the zone's boundary when it meets an edge of any ring
  (:func:`segments_touch`, the one segment-segment predicate: the stitcher's legs against
  zones, :meth:`PolygonXY.crossed_by`, and the mission file's self-crossing rings).

The pre-flight check (:mod:`gcs_planner.checks`) finds *where* its flown legs cross a ring
with its own parametric intersection, on purpose: it checks what the planner produced, so
the planner's segment test is not the one that verifies it (both read the rings and the
point test from here, so a hole means the same to both).

A ``.plan`` geofence has no holes: :func:`hole_free_pieces` cuts a holed polygon into simple
polygons whose union is exactly the zone, written as one exclusion polygon each.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Union

import numpy as np

__all__ = ["PolygonXY", "ZoneShape", "hole_free_pieces", "segments_touch"]


@dataclass(frozen=True, eq=False)
class PolygonXY:
    """A polygon with holes: open rings of (x, y) vertices (the first vertex not repeated).

    Attributes
    ----------
    exterior : ndarray (V, 2)
    holes : tuple of ndarray (H_i, 2)
    """

    exterior: np.ndarray
    holes: tuple[np.ndarray, ...] = ()

    @classmethod
    def of(cls, shape: ZoneShape) -> PolygonXY:
        """``shape`` itself, or a hole-free polygon of a (V, 2) vertex array (open or closed)."""
        if isinstance(shape, PolygonXY):
            return shape
        return cls(_open_ring(shape))

    @property
    def rings(self) -> tuple[np.ndarray, ...]:
        """The exterior, then the holes."""
        return (self.exterior, *self.holes)

    @cached_property
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and end (E, 2) of every edge of every ring."""
        starts = np.vstack(self.rings)
        ends = np.vstack([np.roll(r, -1, axis=0) for r in self.rings])
        return starts, ends

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min x, min y), (max x, max y) of the exterior."""
        return self.exterior.min(axis=0), self.exterior.max(axis=0)

    def contains(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Whether each point is inside (even-odd over every ring; a hole is outside).

        Points exactly on an edge may go either way: callers that must not touch a zone test
        the boundary itself (segments against :attr:`edges`).
        """
        p, q = self.edges
        x0, y0, x1, y1 = p[:, 0], p[:, 1], q[:, 0], q[:, 1]
        px = np.asarray(px, dtype=np.float64)[..., None]
        py = np.asarray(py, dtype=np.float64)[..., None]
        straddle = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xcross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        return np.count_nonzero(straddle & (px < xcross), axis=-1) % 2 == 1

    def crossed_by(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each segment a->b touches the zone: meets an edge of any ring, or lies
        inside (a segment wholly inside a hole does not touch it).

        Parameters
        ----------
        a, b : ndarray (n, 2)
            Segment ends.

        Returns
        -------
        ndarray of bool (n,)
        """
        a = np.atleast_2d(np.asarray(a, dtype=np.float64))
        b = np.atleast_2d(np.asarray(b, dtype=np.float64))
        p, q = self.edges
        meets = segments_touch(a[:, None, :], b[:, None, :], p[None, :, :], q[None, :, :])
        # A segment that meets no edge is wholly inside or outside, as its start is.
        return meets.any(axis=1) | self.contains(a[:, 0], a[:, 1])

    def geojson(self) -> dict[str, Any]:
        """A GeoJSON-like Polygon (closed rings), as ``rasterio.features`` takes it."""
        return {"type": "Polygon",
                "coordinates": [np.vstack([r, r[:1]]).tolist() for r in self.rings]}


#: What the functions taking a zone accept: a :class:`PolygonXY` or a (V, 2) vertex array.
ZoneShape = Union[PolygonXY, np.ndarray, Sequence[Sequence[float]]]


def segments_touch(a: np.ndarray, b: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whether segment a->b and segment p->q touch: cross, or meet at a point or along a line.

    The orientation test (O'Rourke, *Computational Geometry in C*, 1.5; CLRS 33.1): each
    segment's ends lie on both sides of (or on) the other's line, and for collinear pairs
    the bounding boxes overlap.  Touching counts as meeting.

    Parameters
    ----------
    a, b, p, q : ndarray (..., 2)
        The ends, broadcast against each other (e.g. segments ``(n, 1, 2)`` against edges
        ``(1, m, 2)`` give an ``(n, m)`` answer).

    Returns
    -------
    ndarray of bool
    """
    def orient(o: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - \
               (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

    d1, d2 = orient(p, q, a), orient(p, q, b)
    d3, d4 = orient(a, b, p), orient(a, b, q)
    cross = (d1 * d2 <= 0) & (d3 * d4 <= 0)
    boxes = ((np.minimum(a, b) <= np.maximum(p, q))
             & (np.minimum(p, q) <= np.maximum(a, b))).all(axis=-1)
    return cross & boxes


def _open_ring(vertices: Any) -> np.ndarray:
    ring = np.asarray(vertices, dtype=np.float64)
    if len(ring) > 1 and np.array_equal(ring[0], ring[-1]):
        ring = ring[:-1]
    return ring


def hole_free_pieces(exterior: Sequence[Sequence[float]],
                     holes: Sequence[Sequence[Sequence[float]]] = ()) -> list[np.ndarray]:
    """Simple polygons (no holes) whose union is exactly the holed polygon.

    For a geofence format without holes (QGroundControl ``.plan``, the autopilots' fence
    stores): the polygon is cut along one line of constant first coordinate through each
    hole, so every hole is opened onto a cut and each strip's pieces are simple.  Pieces
    share the cut edges, so the union has no gap; the cuts add vertices only where they
    cross rings.

    Parameters
    ----------
    exterior : sequence of (u, v)
        The exterior ring (open or closed), in any planar coordinates ((lat, lon) or metres).
    holes : sequence of rings

    Returns
    -------
    list of ndarray (V, 2)
        Open rings in the same coordinates; ``[exterior]`` when there is no hole.
    """
    outer = _open_ring(exterior)
    if not len(holes):
        return [outer]
    import shapely

    inner = [_open_ring(h) for h in holes]
    polygon = shapely.Polygon(outer, inner)
    cuts = sorted({float(shapely.Polygon(h).centroid.x) for h in inner})
    ulo, vlo, uhi, vhi = polygon.bounds
    strips = [ulo - 1.0, *cuts, uhi + 1.0]
    pieces: list[np.ndarray] = []
    for a, b in zip(strips[:-1], strips[1:]):
        part = shapely.intersection(polygon, shapely.box(a, vlo - 1.0, b, vhi + 1.0))
        for poly in shapely.get_parts(part):
            if not isinstance(poly, shapely.Polygon) or poly.is_empty or poly.area == 0.0:
                continue  # a cut touching the polygon along a line or at a point
            # Every hole crosses its own cut, so no strip can hold a whole one.
            assert not poly.interiors, "a hole survived the cuts"
            pieces.append(_open_ring(np.asarray(poly.exterior.coords)[:, :2]))
    return pieces

"""The terrain-aware configuration space: flyable cells, flight altitudes and the move graph.

Section III of the paper flies every vehicle at ``z(x, y) = h(x, y) + H_safety`` and runs
A* over a terrain-aware configuration space.  Here that space is the terrain's own grid:

* a cell is *blocked* when a no-fly polygon touches it, when ``peak + H_safety`` is above the
  ceiling, or when the DEM has no data there.  ``peak`` is :attr:`Terrain.peak_m`, the cell's
  highest ground: the highest point of the DEM's own surface anywhere in the cell
  (:meth:`Terrain.above` decides it cheaply), which the centre heights would hide -- on a
  coarser planning grid (``resolution_m``) by tens of metres, at the DEM's own resolution by
  a few.  So a free cell can be crossed anywhere at ``H_safety`` above the DEM without rising
  above the ceiling;
* the flight altitude of a cell is ``h + H_safety`` at its centre.  Not the peak: the path
  only crosses a cell, and the stitcher lifts it exactly over the native DEM under each leg,
  whereas flying the centre over the cell's highest point breaks ``max_agl_m`` over the
  valley cells of steep terrain (benchmark datasets ds01, ds04 at 150 / 200 m: measured);
* moves go to the 8 neighbours (or 16: the 8 plus the knight moves) and cost the 3D length
  ``sqrt(dx^2 + dy^2 + dz^2)`` between the two cells' flight altitudes;
* a move may not cut the corner of a blocked cell: every cell the straight move passes
  through must be free (for a diagonal, both orthogonal neighbours; for a knight move, the two
  cells it crosses).

No-fly polygons are rasterised with ``all_touched=True``: a cell that a polygon covers only
in part is blocked too.  That is conservative on purpose (a path never crosses a corner of a
zone between cell centres), at the cost of up to one cell of margin around each zone.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse

from .errors import MissionError
from .polygons import PolygonXY, ZoneShape

if TYPE_CHECKING:
    from .terrain import Terrain

# (drow, dcol) of each move and the cells the straight move passes through on the way.
_KING_MOVES: tuple[tuple[int, int], ...] = (
    (-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
_KNIGHT_MOVES: tuple[tuple[int, int], ...] = (
    (-2, -1), (-2, 1), (-1, -2), (-1, 2), (1, -2), (1, 2), (2, -1), (2, 1))


def moves(connectivity: int) -> tuple[tuple[int, int], ...]:
    """The ``(drow, dcol)`` moves of an 8- or 16-connected grid."""
    if connectivity == 8:
        return _KING_MOVES
    if connectivity == 16:
        return _KING_MOVES + _KNIGHT_MOVES
    raise ValueError(f"connectivity must be 8 or 16, not {connectivity!r}")


def crossed_cells(drow: int, dcol: int) -> tuple[tuple[int, int], ...]:
    """Cells (relative offsets) a straight move between two cell centres passes through.

    A diagonal touches its two orthogonal neighbours at their shared corner (counted as
    passing through, so that corners are never cut); a knight move ``(1, 2)`` crosses
    ``(0, 1)`` and ``(1, 1)``; a unit move crosses nothing in between.
    """
    if abs(drow) == 1 and abs(dcol) == 1:
        return ((0, dcol), (drow, 0))
    if abs(drow) == 1 and abs(dcol) == 2:
        return ((0, dcol // 2), (drow, dcol // 2))
    if abs(drow) == 2 and abs(dcol) == 1:
        return ((drow // 2, 0), (drow // 2, dcol))
    return ()


@dataclass(eq=False)
class ConfigSpace:
    """Flyable cells of a terrain grid and the weighted move graph between them.

    Build it with :func:`build_space`.  Cell ``(row, col)`` is graph node
    ``row * cols + col``.

    Attributes
    ----------
    terrain : Terrain
        The grid the space lives on (row 0 = north).
    safety_height_m : float
        ``H_safety``: flight altitude above ground.
    connectivity : int
        8 or 16.
    ceiling_amsl_m : float or None
        Highest allowed flight altitude AMSL.
    altitude_m : ndarray (rows, cols)
        Flight altitude AMSL ``h + H_safety`` of each cell centre, NaN on nodata.
    nofly, above_ceiling, nodata : ndarray of bool (rows, cols)
        Why each cell is blocked (a cell may have several reasons); ``above_ceiling``:
        ``terrain.peak_m + H_safety > ceiling_amsl_m``.
    blocked : ndarray of bool (rows, cols)
        ``nofly | above_ceiling | nodata``.
    zone_index : ndarray of int16 (rows, cols)
        Index into ``zone_names`` of the (first) no-fly zone covering a cell, -1 if none.
    zone_names : tuple of str
    """

    terrain: Terrain
    safety_height_m: float
    connectivity: int
    ceiling_amsl_m: float | None
    altitude_m: np.ndarray
    nofly: np.ndarray
    above_ceiling: np.ndarray
    nodata: np.ndarray
    zone_index: np.ndarray
    zone_names: tuple[str, ...]
    blocked: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.blocked = self.nofly | self.above_ceiling | self.nodata

    def __repr__(self) -> str:
        return (f"ConfigSpace({self.terrain!r}, H_safety {self.safety_height_m:g} m, "
                f"{self.connectivity}-connected, {int(self.blocked.sum())} of "
                f"{self.blocked.size} cells blocked)")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return self.altitude_m.shape  # type: ignore[return-value]

    def node(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Graph node index of each cell."""
        return np.asarray(row, dtype=np.int64) * self.shape[1] + np.asarray(col, dtype=np.int64)

    def cell_of(self, node: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of each graph node."""
        return np.divmod(np.asarray(node, dtype=np.int64), self.shape[1])

    def inside(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Whether each (row, col) lies on the grid."""
        rows, cols = self.shape
        row, col = np.asarray(row), np.asarray(col)
        return (row >= 0) & (row < rows) & (col >= 0) & (col < cols)

    def point_altitude_m(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Flight altitude AMSL ``h(x, y) + H_safety`` at exact points.

        ``h`` is the terrain's bilinear height; where that is undefined (next to a nodata
        cell or the DEM edge) the containing cell's altitude is used instead.  Points off
        the grid or on nodata give NaN.  (On a coarse grid the stitcher then lifts legs over
        the native DEM where it is higher.)
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        y = np.atleast_1d(np.asarray(y, dtype=float))
        z = np.asarray(self.terrain.height(x, y), dtype=float) + self.safety_height_m
        row, col = self.terrain.rowcol(x, y)
        row, col = np.asarray(row), np.asarray(col)
        ok = self.inside(row, col)
        cell_z = np.full(x.shape, np.nan)
        cell_z[ok] = self.altitude_m[row[ok], col[ok]]
        return np.where(np.isnan(z) & ok, cell_z, np.where(ok, z, np.nan))

    def why_blocked(self, x: float, y: float) -> str | None:
        """Why a point cannot be flown to, as a human phrase, or None if it can.

        Checks the containing cell (outside the DEM, nodata, no-fly zone, ceiling over its
        highest ground) and the flight altitude at the exact point against the ceiling.
        """
        row, col = (int(v) for v in np.ravel(self.terrain.rowcol(np.array([x]), np.array([y]))))
        if not self.inside(row, col):
            return "outside the DEM"
        if self.nodata[row, col]:
            return "on a DEM nodata hole"
        if self.nofly[row, col]:
            return f"in no-fly zone '{self.zone_names[self.zone_index[row, col]]}'"
        if self.ceiling_amsl_m is not None:
            peak = float(self.terrain.cell_peaks(np.array([row]), np.array([col]))[0])
            over_peak = peak + self.safety_height_m
            z = max(over_peak, float(self.point_altitude_m(x, y)[0]))
            if z > self.ceiling_amsl_m:
                why = (f"above the ceiling: flight altitude {z:.0f} m > ceiling "
                       f"{self.ceiling_amsl_m:.0f} m")
                if over_peak == z and peak > float(self.terrain.elevation_m[row, col]):
                    why += (f" ({self.safety_height_m:g} m over {peak:.0f} m, the highest ground "
                            f"of its {self.terrain.cell_m:g} m planning cell: a finer "
                            "resolution_m may free it)")
                return why
        return None

    @cached_property
    def move_steps(self) -> tuple[np.ndarray, np.ndarray]:
        """Per move k of :func:`moves`: the node offset and the squared horizontal length.

        Returns ``(step, horizontal_sq_m2)``: move k goes from node u to ``u + step[k]`` and
        costs ``sqrt(horizontal_sq_m2[k] + dz^2)``, the 3D length between flight altitudes.
        """
        cols = self.shape[1]
        cell_m = float(self.terrain.cell_m)
        move_list = moves(self.connectivity)
        step = np.array([dr * cols + dc for dr, dc in move_list], dtype=np.int64)
        horizontal_sq = np.array([(dr * dr + dc * dc) * cell_m * cell_m for dr, dc in move_list])
        return step, horizontal_sq

    @cached_property
    def move_mask(self) -> np.ndarray:
        """(rows, cols) uint16: bit k set where move k of :func:`moves` is allowed.

        Allowed = start, end and every crossed cell free (so no corner of a blocked cell is
        cut).  Built with whole-array shifts, one per move direction.  Symmetric: a move is
        allowed exactly when its reverse is, because both cross the same cells.
        """
        rows, cols = self.shape
        pad = 2
        free = np.pad(~self.blocked, pad, constant_values=False)

        def shifted(dr: int, dc: int) -> np.ndarray:
            return free[pad + dr:pad + dr + rows, pad + dc:pad + dc + cols]

        mask = np.zeros((rows, cols), dtype=np.uint16)
        for k, (dr, dc) in enumerate(moves(self.connectivity)):
            ok = shifted(0, 0) & shifted(dr, dc)
            for cr, cc in crossed_cells(dr, dc):
                ok &= shifted(cr, cc)
            mask |= ok.astype(np.uint16) << np.uint16(k)
        return mask

    @cached_property
    def graph(self) -> scipy.sparse.csr_matrix:
        """The move graph as a CSR matrix: entry (u, v) is the 3D length of move u -> v."""
        n = self.altitude_m.size
        step, horizontal_sq = self.move_steps
        bits = (self.move_mask.reshape(n, 1) >> np.arange(step.size, dtype=np.uint16)) & 1
        source, move = np.nonzero(bits)  # row-major: grouped by source node, as CSR wants
        target = source + step[move]
        alt = self.altitude_m.ravel()
        dz = alt[target] - alt[source]
        data = np.sqrt(horizontal_sq[move] + dz * dz)
        indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(bits.sum(axis=1), out=indptr[1:])
        return scipy.sparse.csr_matrix((data, target.astype(np.int32), indptr), shape=(n, n))

    @cached_property
    def fingerprint(self) -> str:
        """Hex digest of everything that determines distances in this space.

        Covers the grid geometry, the flight altitudes (hence the DEM content at the planning
        resolution and ``H_safety``), the blocked mask (no-fly zones, ceiling, nodata) and
        the connectivity: equal fingerprints give equal shortest paths.
        """
        h = hashlib.blake2b(digest_size=20)
        meta = ("space-v2", self.terrain.fingerprint(), float(self.safety_height_m),
                self.connectivity, self.ceiling_amsl_m)
        h.update(repr(meta).encode())
        h.update(np.packbits(self.blocked).tobytes())
        # The flight altitudes themselves (the terrain digest does not pin which of its
        # height arrays they come from).
        h.update(np.ascontiguousarray(self.altitude_m).tobytes())
        return h.hexdigest()


def rasterize_zones(terrain: Terrain,
                    no_fly: Sequence[tuple[str, ZoneShape]]) -> np.ndarray:
    """Index of the first no-fly zone touching each cell (-1 where none does).

    Uses :func:`rasterio.features.rasterize` with ``all_touched=True`` so that any cell a
    polygon reaches, however little, counts as covered.  A hole is not covered, except the
    cells its edge touches (a hole smaller than a cell frees none).

    Raises
    ------
    MissionError
        A ring with fewer than 3 vertices or non-finite coordinates.
    """
    import rasterio.features

    index = np.full(terrain.shape, -1, dtype=np.int16)
    if not no_fly:
        return index
    shapes = []
    for k, (name, shape) in enumerate(no_fly):
        zone = PolygonXY.of(shape)
        for ring in zone.rings:
            if ring.ndim != 2 or ring.shape[1] != 2 or len(ring) < 3 or not np.isfinite(ring).all():
                raise MissionError(f"no-fly zone '{name}': needs at least 3 finite (x, y) "
                                   "vertices in each ring")
        shapes.append((zone.geojson(), k))
    # Painted last-to-first so that where zones overlap the first one named wins.
    return rasterio.features.rasterize(
        shapes[::-1], out_shape=terrain.shape, transform=terrain.transform, fill=-1,
        all_touched=True, dtype="int16")


def build_space(terrain: Terrain, *, safety_height_m: float,
                no_fly: Sequence[tuple[str, np.ndarray]] = (),
                ceiling_amsl_m: float | None = None, connectivity: int = 8) -> ConfigSpace:
    """Build the configuration space of a terrain (paper Section III, ``z = h + H_safety``).

    Parameters
    ----------
    terrain : Terrain
        The planning grid (already at the planning resolution).
    safety_height_m : float
        Flight altitude above ground, ``H_safety``.
    no_fly : sequence of (name, PolygonXY or ndarray (V, 2))
        No-fly polygons (holes are flyable) in x, y metres of the terrain's CRS.
    ceiling_amsl_m : float, optional
        Cells whose highest ground (``terrain.peak_m``, via :meth:`Terrain.above`) plus
        ``H_safety`` exceeds it are blocked.
    connectivity : {8, 16}
        8 neighbours, or 16 with the knight moves (closer to straight lines at any angle).

    Returns
    -------
    ConfigSpace

    Raises
    ------
    MissionError
        A malformed no-fly polygon.
    """
    moves(connectivity)  # validates
    elevation = np.asarray(terrain.elevation_m, dtype=np.float64)
    nodata = ~np.asarray(terrain.valid, dtype=bool) | ~np.isfinite(elevation)
    altitude = np.where(nodata, np.nan, elevation + float(safety_height_m))
    zone_index = rasterize_zones(terrain, no_fly)
    above = np.zeros(elevation.shape, dtype=bool)
    if ceiling_amsl_m is not None:
        above = ~nodata & terrain.above(float(ceiling_amsl_m) - float(safety_height_m))
    return ConfigSpace(
        terrain=terrain, safety_height_m=float(safety_height_m), connectivity=connectivity,
        ceiling_amsl_m=None if ceiling_amsl_m is None else float(ceiling_amsl_m),
        altitude_m=altitude, nofly=zone_index >= 0, above_ceiling=above, nodata=nodata,
        zone_index=zone_index, zone_names=tuple(name for name, _ in no_fly))

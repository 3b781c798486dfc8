"""DEM loading and the metric terrain model ``h(x, y)``.

A DEM -- one rasterio-readable file or a mosaic of tiles, geographic or projected -- is opened
once (:func:`open_dem`) and read by window onto a grid of square cells in the UTM zone of its
centre, so that everything downstream works in metres east/north (paper, Section III: the
flight altitude is ``z(x, y) = h(x, y) + H_safety``).  Each cell centre samples the source's
bilinear surface at its exact position (:meth:`Dem._sample`), so a cell has one value in every
window; :meth:`Terrain.height` between the centres is that source surface itself
(:class:`SourceSurface`), so the limits checked on it are the DEM's (issue 18).  Nodata is kept
as a mask: it never leaks into interpolated values, and ``height`` returns NaN wherever a
bilinear corner is nodata, so that a caller cannot mistake a hole for the ground.

**Coarse planning grids.**  A cell's height is a point sample at its centre, so a planning grid
coarser than the DEM (``resolution_m``) misses the peaks between centres, and even at the DEM's
resolution the source surface rises between them.  A terrain therefore also carries
``peak_m``, the highest ground anywhere in each cell: the exact maximum of the source surface
over the closed cell (:func:`_surface_peaks`, computed only when a ceiling asks for it).
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
import rasterio.errors
import rasterio.merge
import rasterio.transform
import rasterio.warp
from affine import Affine
from numba import njit
from rasterio.crs import CRS
from rasterio.windows import Window

from .errors import DemError

WGS84 = CRS.from_epsg(4326)

# Metres per elevation unit, keyed by the band's unit string (lower case); "" = unspecified.
_UNIT_M: dict[str, float] = {
    "": 1.0, "m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
    "ft": 0.3048, "foot": 0.3048, "feet": 0.3048,
    "us-ft": 1200 / 3937, "us survey foot": 1200 / 3937, "ftus": 1200 / 3937,
}
# Beyond this many cells the planning grid would not fit the oracle: ask for resolution_m.
MAX_CELLS = 25_000_000

__all__ = ["Dem", "SourceSurface", "Terrain", "load_terrain", "load_terrain_and_native",
           "open_dem", "transform_points", "utm_crs"]


def utm_crs(lat_deg: float, lon_deg: float) -> CRS:
    """The WGS84 UTM zone CRS containing a point (EPSG 326zz north, 327zz south).

    Parameters
    ----------
    lat_deg, lon_deg : float
        The point, WGS84 degrees; ``lon_deg`` in -180..180 (wider values are wrapped).

    Returns
    -------
    rasterio.crs.CRS
    """
    lon = (lon_deg + 180.0) % 360.0 - 180.0
    zone = min(int(math.floor((lon + 180.0) / 6.0)) + 1, 60)
    return CRS.from_epsg((32600 if lat_deg >= 0 else 32700) + zone)


class Terrain:
    """A DEM on a metric grid of square cells, row 0 = north.

    Attributes
    ----------
    path : Path or None
        The DEM file it was loaded from, the first tile of a mosaic (None for synthetic
        terrains).
    dem : Dem or None
        The DEM it was read from (a window of its lattice), for reading more of it.
    source : SourceSurface or None
        For a grid resampled from its DEM: the DEM's own surface, which :meth:`height`
        gives between the cell centres (None: the grid is the source, or synthetic).
    crs : rasterio.crs.CRS
        The metric CRS of the grid (the UTM zone of the DEM centre).
    transform : affine.Affine
        Cell (col, row) -> (x, y) of the cell's north-west corner, metres.
    elevation_m : ndarray (rows, cols) float64
        Ground height AMSL, NaN where nodata.
    valid : ndarray (rows, cols) bool
        True where the DEM has data.
    cell_m : float
        Side of a (square) cell in metres.
    peak_m : ndarray (rows, cols) float64
        Highest ground AMSL anywhere in each closed cell, NaN where nodata; ``>= elevation_m``.
        With a :attr:`source` surface, its exact maximum over the cell (:func:`_surface_peaks`,
        computed on first use); on a grid that is its source, or synthetic without
        ``peak_m``, ``elevation_m`` itself (the same array).
    """

    def __init__(
        self,
        elevation_m: np.ndarray,
        valid: np.ndarray,
        transform: Affine,
        crs: CRS | str,
        path: str | os.PathLike[str] | None = None,
        peak_m: np.ndarray | None = None,
        *,
        dem: Dem | None = None,
        source: SourceSurface | None = None,
    ) -> None:
        elevation = np.array(elevation_m, dtype=np.float64)
        if elevation.ndim != 2 or min(elevation.shape) < 1:
            raise ValueError(f"elevation_m must be a non-empty 2-D array, got {elevation.shape}")
        valid = np.asarray(valid, dtype=bool) & np.isfinite(elevation)
        if valid.shape != elevation.shape:
            raise ValueError("valid and elevation_m must have the same shape")
        if transform.b != 0 or transform.d != 0 or not transform.a > 0 or transform.e != -transform.a:
            raise ValueError(f"transform must be north-up with square cells, got {transform!r}")
        elevation[~valid] = np.nan
        self.elevation_m = elevation
        self._peak: np.ndarray | None = None  # with a source: computed when first used
        if peak_m is None and source is None:
            self._peak = elevation
        elif peak_m is not None:
            peak = np.asarray(peak_m, dtype=np.float64)
            if peak.shape != elevation.shape:
                raise ValueError("peak_m and elevation_m must have the same shape")
            # fmax: a peak never below the cell's own height; NaN peaks fall back to it.
            peak = np.where(valid, np.fmax(peak, elevation), np.nan)
            same = np.array_equal(peak, elevation, equal_nan=True)
            self._peak = elevation if same else peak  # same array: the native digest
        self.valid = valid
        self.transform = transform
        self.crs = CRS.from_user_input(crs)
        self.cell_m = float(transform.a)
        self.path = Path(path) if path is not None else None
        self.dem = dem
        self.source = source
        self._x0 = float(transform.c)
        self._y0 = float(transform.f)

    @property
    def peak_m(self) -> np.ndarray:
        """Highest ground in each cell (see the class attributes); with a source surface,
        computed on first use, about 3 us a cell (:meth:`above` and :meth:`cell_peaks`
        are what a ceiling needs, at a fraction of that)."""
        if self._peak is None:
            rows, cols = np.indices(self.shape)
            self._peak = self.cell_peaks(rows, cols).reshape(self.shape)
        return self._peak

    def cell_peaks(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """:attr:`peak_m` of the cells (rows, cols) (NaN on nodata), computed for those
        only when the terrain has a source surface."""
        rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
        if self._peak is not None:
            return self._peak[rows, cols]
        assert self.source is not None
        peak = _surface_peaks(self.source, self.transform, rows, cols).reshape(rows.shape)
        centre = self.elevation_m[rows, cols]
        return np.where(self.valid[rows, cols], np.fmax(peak, centre), np.nan)

    def above(self, level_m: float) -> np.ndarray:
        """Cells (valid ones) whose highest ground rises above ``level_m`` somewhere.

        ``peak_m > level_m``, decided without the exact peak of most cells when the terrain
        has a source surface: a cell whose centre is above is; one whose source pixels
        around are all at or below the level is not (:func:`_upper_bounds`); only the cells
        in between (near the level's contour) get their exact peak.
        """
        if self._peak is not None:
            return self.valid & (self._peak > level_m)
        assert self.source is not None
        out = self.valid & (self.elevation_m > level_m)
        src = self.source
        t = self.transform
        rows, cols = self.shape
        # How far (source pixels) a cell's corners lie from its centre's position: half the
        # cell's diagonal times the most source pixels a metre spans (the node lattice's
        # steps, 5 % more for the shear between the grids).
        node_u, node_v = src._nodes[0], src._nodes[1]
        du = np.hypot(np.diff(node_u, axis=1), np.diff(node_v, axis=1)).max()
        dv = np.hypot(np.diff(node_u, axis=0), np.diff(node_v, axis=0)).max()
        pixels_per_cell = 1.05 * max(du, dv) / (src._nodes[4] * src._lattice[2]) * float(t.a)
        args = (src._zero, src.valid, *src._box, *src._nodes, *src._lattice, float(t.c),
                float(t.f), float(t.a))

        def bounds(reach: float, block: int, br: np.ndarray, bc: np.ndarray) -> np.ndarray:
            found = np.empty(br.size)
            _upper_bounds(*args, reach, rows, cols, block, br.astype(np.int64),
                          bc.astype(np.int64), found)
            return found

        # Blocks of 32 x 32 cells first: on most of a DEM the ground is far below any ceiling.
        block = 32
        br, bc = np.indices((-(-rows // block), -(-cols // block)))
        br, bc = br.ravel(), bc.ravel()
        with np.errstate(invalid="ignore"):
            hot = bounds((0.5 * math.sqrt(2.0) * block + 1) * pixels_per_cell, block,
                         br, bc) > level_m
        cells = np.zeros(self.shape, dtype=bool)
        for r0, c0 in zip(br[hot] * block, bc[hot] * block):
            cells[r0:r0 + block, c0:c0 + block] = True
        r, c = np.nonzero(cells & self.valid & ~out)
        bound = np.full(self.shape, -np.inf)
        bound[r, c] = bounds(0.5 * math.sqrt(2.0) * pixels_per_cell, 1, r, c)
        with np.errstate(invalid="ignore"):
            r, c = np.nonzero(self.valid & ~out & (bound > level_m))
        if r.size:
            out[r, c] = self.cell_peaks(r, c) > level_m
        return out

    @classmethod
    def from_array(
        cls,
        elevation_m: np.ndarray,
        *,
        x0_m: float,
        y0_m: float,
        cell_m: float,
        crs: CRS | str = "EPSG:32616",
        path: str | os.PathLike[str] | None = None,
        peak_m: np.ndarray | None = None,
    ) -> Terrain:
        """A synthetic terrain (tests, examples); NaN cells are nodata.

        Parameters
        ----------
        elevation_m : array (rows, cols)
            Heights AMSL, row 0 = north.
        x0_m, y0_m : float
            The north-west corner of the grid (metres in ``crs``).
        cell_m : float
            Cell side in metres.
        crs : CRS or str
            A metric CRS (default UTM 16N, where the shipped DEM lies).
        path : path-like, optional
            Reported as the terrain's source.
        peak_m : array (rows, cols), optional
            Highest ground in each cell (default: ``elevation_m``).
        """
        if not cell_m > 0:
            raise ValueError(f"cell_m must be positive, got {cell_m}")
        elevation = np.asarray(elevation_m, dtype=np.float64)
        transform = Affine(float(cell_m), 0.0, float(x0_m), 0.0, -float(cell_m), float(y0_m))
        return cls(elevation, np.isfinite(elevation), transform, crs, path, peak_m)

    # -- grid geometry -------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return self.elevation_m.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid's outer cell edges, metres."""
        rows, cols = self.shape
        return (self._x0, self._y0 - rows * self.cell_m, self._x0 + cols * self.cell_m, self._y0)

    def rowcol(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (row, col) of the cell containing each point (may lie outside the grid).

        Parameters
        ----------
        x, y : array-like
            Metres in ``crs``.

        Returns
        -------
        (row, col) : int64 arrays of the broadcast shape of ``x`` and ``y``.
        """
        x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        col = np.floor((x - self._x0) / self.cell_m).astype(np.int64)
        row = np.floor((self._y0 - y) / self.cell_m).astype(np.int64)
        return row, col

    def xy(self, row: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres (x, y) in metres of the cells (row, col)."""
        row, col = np.broadcast_arrays(np.asarray(row), np.asarray(col))
        x = self._x0 + (col + 0.5) * self.cell_m
        y = self._y0 - (row + 0.5) * self.cell_m
        return x.astype(np.float64), y.astype(np.float64)

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where a point lies inside the grid's outer bounds."""
        row, col = self.rowcol(x, y)
        rows, cols = self.shape
        return (row >= 0) & (row < rows) & (col >= 0) & (col < cols)

    # -- heights ---------------------------------------------------------------------------

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground height AMSL at metric points: the DEM's own surface.

        For a grid resampled from its DEM, the source's bilinear surface (:attr:`source`),
        which the cell centres sample; else :meth:`grid_height`.  NaN outside the grid and
        where a source pixel (or cell) carrying weight is nodata.

        Parameters
        ----------
        x, y : array-like
            Metres in ``crs`` (broadcast together).

        Returns
        -------
        ndarray float64 of the broadcast shape.
        """
        if self.source is None:
            return self.grid_height(x, y)
        x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        flat_x, flat_y = x.ravel(), y.ravel()
        h = self.source.height(flat_x, flat_y)
        xmin, ymin, xmax, ymax = self.bounds
        h[~((flat_x >= xmin) & (flat_x < xmax) & (flat_y > ymin) & (flat_y <= ymax))] = np.nan
        return h.reshape(x.shape)

    def grid_height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground height AMSL bilinear between the grid's cell centres.

        Exact at cell centres.  In the outer half cell along the grid border the nearest
        centres' values are extended (no extrapolation).  NaN outside the grid and where any
        corner carrying weight is nodata.  Parameters and result as :meth:`height`.
        """
        x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        h = np.empty(x.shape)
        _bilinear(self._zero_filled_m, self.valid, self._x0, self._y0, self.cell_m,
                  x.ravel(), y.ravel(), h.reshape(-1))
        return h

    def crossings(self, x0: np.ndarray, y0: np.ndarray, x1: np.ndarray,
                  y1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where straight legs cross the lines between which :meth:`height` is quadratic
        along them (the cell-centre lines of the grid, or the source's pixel-centre lines):
        between two consecutive crossings a leg's terrain profile is one quadratic, so its
        extremes there are those of three samples' parabola.

        Parameters
        ----------
        x0, y0, x1, y1 : 1-D arrays
            Leg ends, metres.

        Returns
        -------
        (leg, fraction) : int64 and float64 arrays, unsorted, one entry per crossing.
        """
        x0, y0, x1, y1 = (np.asarray(a, dtype=np.float64).ravel() for a in (x0, y0, x1, y1))
        if self.source is not None:
            return self.source.crossings(x0, y0, x1, y1)
        owners, fracs = [], []
        for a, b, origin, sign in ((x0, x1, self._x0, 1.0), (y0, y1, self._y0, -1.0)):
            ja = sign * (a - origin) / self.cell_m - 0.5  # centre lines at whole numbers
            jb = sign * (b - origin) / self.cell_m - 0.5
            lo = np.ceil(np.minimum(ja, jb)).astype(np.int64)
            count = np.where(ja != jb, np.floor(np.maximum(ja, jb)).astype(np.int64) - lo + 1, 0)
            leg, j = _ramp(lo, count.clip(0))
            owners.append(leg)
            fracs.append((j - ja[leg]) / (jb - ja)[leg])
        return np.concatenate(owners), np.clip(np.concatenate(fracs), 0.0, 1.0)

    @functools.cached_property
    def _zero_filled_m(self) -> np.ndarray:
        """``elevation_m`` with 0 at nodata, built once per terrain (the grids are not
        modified after construction), so that ``height`` costs O(points), not O(grid)."""
        return np.where(self.valid, self.elevation_m, 0.0)

    def profile(self, a_xy: np.ndarray, za: np.ndarray, b_xy: np.ndarray, zb: np.ndarray,
                blocked: tuple[np.ndarray, Affine] | None = None) -> tuple[np.ndarray, ...]:
        """Exact extremes of straight legs flown at linearly interpolated altitude.

        Each leg is cut where it crosses the lines of :meth:`crossings` (and the cell
        edges of ``blocked``'s grid); on each piece ``height - z`` is one quadratic, whose
        extremes are its ends or the vertex of the parabola through its ends and middle.

        Parameters
        ----------
        a_xy, b_xy : ndarray (n, 2)
            Leg ends, metres.
        za, zb : ndarray (n,)
            Altitudes AMSL at the ends.
        blocked : (mask, transform), optional
            A grid of cells no leg may enter or run along (e.g. a configuration space's
            blocked cells); off that grid counts as blocked.

        Returns
        -------
        (clearance_m, clearance_t, agl_m, forbidden) : arrays (n,)
            The lowest height above the ground along each leg and the leg parameter (0..1)
            where it is reached, the highest height above the ground, and whether the leg
            touches nodata (or a blocked or off-grid cell).
        """
        a = np.ascontiguousarray(np.atleast_2d(a_xy), dtype=np.float64)
        b = np.ascontiguousarray(np.atleast_2d(b_xy), dtype=np.float64)
        n = len(a)
        za = np.ascontiguousarray(np.broadcast_to(np.asarray(za, dtype=np.float64), (n,)))
        zb = np.ascontiguousarray(np.broadcast_to(np.asarray(zb, dtype=np.float64), (n,)))
        out = (np.empty(n), np.empty(n), np.empty(n), np.zeros(n, dtype=np.bool_))
        if blocked is None:
            mask, bt = np.zeros((1, 1), dtype=np.bool_), None
        else:
            mask, bt = np.ascontiguousarray(blocked[0], dtype=np.bool_), blocked[1]
        grid = (float(bt.c), float(bt.f), float(bt.a)) if bt is not None else (0.0, 0.0, 0.0)
        src = self.source
        if src is None:
            surface = (self._zero_filled_m, self.valid, 0, 0, 0, 0, _NO_NODES, _NO_NODES, 0, 0,
                       1, self._x0, self._y0, self.cell_m)
        else:
            surface = (src._zero, src.valid, *src._box, *src._nodes, *src._lattice)
        _leg_profiles(src is not None, *surface, mask, bt is not None, *grid, a[:, 0], a[:, 1],
                      za, b[:, 0], b[:, 1], zb, *out)
        return out

    # -- coordinates -----------------------------------------------------------------------

    def to_xy(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 (lat, lon) degrees -> metric (x, y) in ``crs``; vectorised."""
        return transform_points(WGS84, self.crs, lon_deg, lat_deg)

    def to_latlon(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Metric (x, y) in ``crs`` -> WGS84 (lat, lon) degrees; vectorised."""
        lon, lat = transform_points(self.crs, WGS84, x, y)
        return lat, lon

    def latlon_bounds(self) -> tuple[float, float, float, float]:
        """(lat_min, lon_min, lat_max, lon_max) of the cells that hold data, for messages."""
        rows, cols = np.nonzero(self.valid)
        if rows.size == 0:
            return (math.nan,) * 4  # type: ignore[return-value]
        # Corners of the bounding box of valid cells, plus edge midpoints (UTM is curved).
        r = np.array([rows.min(), rows.max() + 1], dtype=np.float64)
        c = np.array([cols.min(), cols.max() + 1], dtype=np.float64)
        ys = self._y0 - np.array([r[0], r.mean(), r[1]]) * self.cell_m
        xs = self._x0 + np.array([c[0], c.mean(), c[1]]) * self.cell_m
        gx, gy = np.meshgrid(xs, ys)
        lat, lon = self.to_latlon(gx.ravel(), gy.ravel())
        return float(lat.min()), float(lon.min()), float(lat.max()), float(lon.max())

    def describe_extent(self) -> str:
        """A short human description of the covered area, e.g. for 'outside the DEM' errors:
        the whole DEM's for a window read from one."""
        lat0, lon0, lat1, lon1 = (self.latlon_bounds() if self.dem is None
                                  else self.dem.latlon_bounds())
        return f"lat {lat0:.5f}..{lat1:.5f}, lon {lon0:.5f}..{lon1:.5f}"

    def fingerprint(self) -> str:
        """A hex digest of the grid (heights, peaks, mask, transform, CRS): a cache key part."""
        h = hashlib.blake2b(digest_size=16)
        h.update(np.ascontiguousarray(self.elevation_m).tobytes())
        if self.source is not None:  # what the heights between the centres are
            h.update(b"source")
            h.update(np.ascontiguousarray(self.source.heights).tobytes())
        elif self._peak is not self.elevation_m:  # explicit peaks (synthetic grids)
            h.update(b"peak")
            h.update(np.ascontiguousarray(self._peak).tobytes())
        h.update(np.packbits(self.valid).tobytes())
        h.update(repr(tuple(self.transform)[:6]).encode())
        h.update(repr(self.shape).encode())
        h.update(self.crs.to_wkt().encode())
        return h.hexdigest()

    def __repr__(self) -> str:
        rows, cols = self.shape
        src = f"{self.path}, " if self.path else ""
        return f"Terrain({src}{rows}x{cols} cells of {self.cell_m:.2f} m, {self.crs})"


def transform_points(src: CRS, dst: CRS, xs: np.ndarray,
                     ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points from ``src`` to ``dst`` (x = longitude in degrees for WGS84): rasterio's
    warp.transform on arrays of any shape (also 0-d), float64 out."""
    xs, ys = np.broadcast_arrays(np.asarray(xs, np.float64), np.asarray(ys, np.float64))
    if xs.size == 0:
        return xs.copy(), ys.copy()
    ox, oy = rasterio.warp.transform(src, dst, xs.ravel(), ys.ravel())
    return np.asarray(ox, np.float64).reshape(xs.shape), np.asarray(oy, np.float64).reshape(xs.shape)


@njit(cache=True, nogil=True)
def _bilinear(z: np.ndarray, valid: np.ndarray, x0: float, y0: float, cell: float,
              xs: np.ndarray, ys: np.ndarray, out: np.ndarray) -> None:
    """Bilinear heights between cell centres (:meth:`Terrain.grid_height`) into ``out``:
    :func:`_grid_at` of each point."""
    for k in range(xs.size):
        out[k] = _grid_at(z, valid, x0, y0, cell, xs[k], ys[k])


@njit(cache=True, nogil=True)
def _grid_at(z, valid, x0, y0, cell, x, y):  # pragma: no cover (compiled)
    """Bilinear height between cell centres at one point.

    ``z`` holds 0 at nodata so that a corner of zero weight adds nothing; a nodata corner of
    positive weight, or a point outside the grid, gives NaN.  Points outside are clamped
    into the border half cells, where the nearest centres' values extend.
    """
    rows, cols = z.shape
    # The grid is a source of its own: pixel coordinates are cell coordinates.
    return _s_at(z, valid, 0, 0, rows, cols, (x - x0) / cell, (y0 - y) / cell)


# -- DEM files: one file or a mosaic of tiles, read by window --------------------------------

#: How far (metres) two overlapping tiles may disagree and still count as one DEM: the shared
#: edge rows of neighbouring SRTM tiles are equal; different products differ by metres.
OVERLAP_TOLERANCE_M = 0.1
#: Lattice step, in cells, of the exact coordinate transforms between which each cell
#: centre's source position is interpolated: under 1 mm of error at one arc-second.
_TRANSFORM_STEP = 8
#: Source pixels read beyond a window's footprint, so that the bilinear kernel of every cell
#: is whole and its value that of a read of the whole DEM.
_READ_PAD = 3
_PIXEL_ALIGN = 1e-3  # tiles count as on one grid when their origins agree to this (pixels)


@dataclass(frozen=True)
class _Tile:
    """One file of a DEM: where it lies in the mosaic grid and how to get metres."""

    path: Path
    row_off: int
    col_off: int
    rows: int
    cols: int
    scale_m: float  # metres per stored unit (band scale x unit)
    offset_m: float


class Dem:
    """A DEM, one file or a mosaic of tiles, opened for windowed reads (no heights read yet).

    Build it with :func:`open_dem`; :meth:`read` returns a :class:`Terrain` for any window of
    the metric grid of the whole DEM (its *lattice*), sampling only the source pixels that
    window needs.  Every cell of the lattice has one value, whatever window it is read in.

    Attributes
    ----------
    paths : tuple of Path
        The files (tiles), in the order given.
    crs : CRS
        The CRS of the tiles.
    transform : Affine
        Pixel (col, row) -> source coordinates of the mosaic grid (longitudes -180..180).
    shape : (rows, cols)
        Of the mosaic grid.
    metric_crs : CRS
        The UTM zone of the mosaic centre: the CRS of every terrain read from it.
    native_cell_m : float
        Cell side of the default lattice: the source's own, or the square cell of the same
        area as the average reprojected source cell.
    """

    def __init__(self, tiles: Sequence[_Tile], crs: CRS, transform: Affine,
                 shape: tuple[int, int], file_transform: Affine) -> None:
        self._tiles = tuple(tiles)
        self.paths = tuple(t.path for t in self._tiles)
        self.crs = crs
        self.transform = transform
        self._file_transform = file_transform  # as in the files (0..360 kept), for reads
        self.shape = shape
        rows, cols = shape
        left, bottom, right, top = rasterio.transform.array_bounds(rows, cols, transform)
        (clon,), (clat,) = rasterio.warp.transform(crs, WGS84, [(left + right) / 2],
                                                   [(bottom + top) / 2])
        self.metric_crs = utm_crs(clat, clon)
        self._on_grid = _already_on_grid(crs, transform, self.metric_crs, None)
        if self._on_grid:
            self.native_cell_m = float(transform.a)
        else:
            t, _, _ = rasterio.warp.calculate_default_transform(
                crs, self.metric_crs, cols, rows, left, bottom, right, top)
            self.native_cell_m = math.sqrt(abs(t.a * t.e))

    @property
    def name(self) -> str:
        """The DEM as messages name it: its file, or its first and last tiles."""
        if len(self.paths) == 1:
            return str(self.paths[0])
        return f"{self.paths[0]} .. {self.paths[-1]} ({len(self.paths)} tiles)"

    def __repr__(self) -> str:
        return f"Dem({self.name}, {self.shape[0]}x{self.shape[1]} cells, {self.crs})"

    def latlon_bounds(self) -> tuple[float, float, float, float]:
        """(lat_min, lon_min, lat_max, lon_max) of the mosaic's outer edges, for messages."""
        rows, cols = self.shape
        r = np.array([0.0, rows / 2, rows])
        c = np.array([0.0, cols / 2, cols])
        gc, gr = np.meshgrid(c, r)
        sx, sy = self.transform * (gc.ravel(), gr.ravel())
        lon, lat = transform_points(self.crs, WGS84, np.asarray(sx), np.asarray(sy))
        return float(lat.min()), float(lon.min()), float(lat.max()), float(lon.max())

    def is_whole(self, terrain: Terrain) -> tuple[bool, bool, bool, bool]:
        """Whether ``terrain`` (read from this DEM) reaches the lattice's west, south, east
        and north edges: the sides on which no more can be read."""
        transform, (rows, cols) = self.lattice(None if math.isclose(
            terrain.cell_m, self.native_cell_m, rel_tol=1e-9) else terrain.cell_m)
        xmin, ymin, xmax, ymax = terrain.bounds
        tol = 0.01 * terrain.cell_m
        return (xmin <= transform.c + tol, ymin <= transform.f - rows * transform.a + tol,
                xmax >= transform.c + cols * transform.a - tol, ymax >= transform.f - tol)

    @functools.lru_cache(maxsize=4)  # noqa: B019 - a handful of resolutions per DEM
    def lattice(self, resolution_m: float | None = None) -> tuple[Affine, tuple[int, int]]:
        """The metric grid over the whole DEM at ``resolution_m`` (default: native).

        North-west corner anchored where GDAL's suggested output for the whole mosaic puts
        it (or the source grid itself when it already is a square grid in ``metric_crs``),
        so that grids of every resolution and every window share their origin.

        Returns
        -------
        (transform, (rows, cols))
        """
        if _already_on_grid(self.crs, self.transform, self.metric_crs, resolution_m):
            return self.transform, self.shape
        cell = self.native_cell_m if resolution_m is None else float(resolution_m)
        rows, cols = self.shape
        bounds = rasterio.transform.array_bounds(rows, cols, self.transform)
        if self._on_grid:  # a metric source read at another resolution: keep its corner
            transform = Affine(cell, 0.0, self.transform.c, 0.0, -cell, self.transform.f)
            return transform, (math.ceil(rows * self.transform.a / cell - 1e-9),
                               math.ceil(cols * self.transform.a / cell - 1e-9))
        transform, width, height = rasterio.warp.calculate_default_transform(
            self.crs, self.metric_crs, cols, rows, *bounds, resolution=(cell, cell))
        return transform, (int(height), int(width))

    def window(self, bounds_m: tuple[float, float, float, float] | None,
               resolution_m: float | None = None) -> tuple[int, int, int, int]:
        """(row_off, col_off, rows, cols) of the lattice cells touching ``bounds_m``
        (xmin, ymin, xmax, ymax in ``metric_crs``), clipped to the lattice; all of it for
        None.  Never empty: a rectangle off the DEM gets the lattice cell nearest to it (so
        that a point there is reported as outside the DEM, not as an empty read)."""
        transform, (rows, cols) = self.lattice(resolution_m)
        if bounds_m is None:
            return 0, 0, rows, cols
        xmin, ymin, xmax, ymax = bounds_m
        cell = transform.a
        c0 = min(max(math.floor((xmin - transform.c) / cell), 0), cols - 1)
        c1 = min(max(math.ceil((xmax - transform.c) / cell), c0 + 1), cols)
        r0 = min(max(math.floor((transform.f - ymax) / cell), 0), rows - 1)
        r1 = min(max(math.ceil((transform.f - ymin) / cell), r0 + 1), rows)
        return r0, c0, r1 - r0, c1 - c0

    def read(self, bounds_m: tuple[float, float, float, float] | None = None,
             resolution_m: float | None = None,
             with_native: bool = False) -> tuple[Terrain, Terrain | None]:
        """The terrain of the lattice cells touching ``bounds_m`` (all of the DEM for None).

        Parameters
        ----------
        bounds_m : (xmin, ymin, xmax, ymax), optional
            Metres in ``metric_crs``.
        resolution_m : float, optional
            Cell side of the planning grid (default native).  Its ``peak_m`` is each cell's
            exact highest point of the source surface (:func:`_surface_peaks`).
        with_native : bool
            Also return the same area at native resolution (from the same source read
            where one was needed anyway); else the second value is None unless built for
            the peaks.

        Returns
        -------
        (Terrain, Terrain or None)
            The planning grid and the native grid (the same object without
            ``resolution_m``).

        Raises
        ------
        DemError
            A planning grid above :data:`MAX_CELLS`, tiles that overlap with different
            heights, a read error, or no data in the window.
        """
        if resolution_m is not None and not (math.isfinite(resolution_m) and resolution_m > 0):
            raise DemError(f"{self.name}: resolution_m must be a positive number of metres, "
                           f"got {resolution_m}")
        win = self.window(bounds_m, resolution_m)
        transform, _ = self.lattice(resolution_m)
        _check_size(win[2], win[3], transform.a, self.name)
        planning = self._grid(resolution_m, win)
        native = planning if resolution_m is None else None
        if resolution_m is not None and with_native:
            native = self._grid(None, self.window(planning.bounds))
        if bounds_m is None and not planning.valid.any():
            raise DemError(f"{self.name}: every cell of the DEM is nodata")
        return planning, native

    def _grid(self, resolution_m: float | None, win: tuple[int, int, int, int]) -> Terrain:
        """The lattice cells ``win`` at ``resolution_m``: source pixels as they are when the
        source is that grid, else each centre sampled exactly (:func:`_sample`)."""
        transform, _ = self.lattice(resolution_m)
        r0, c0, rows, cols = win
        sub = transform * Affine.translation(c0, r0)
        surface = None
        if _already_on_grid(self.crs, self.transform, self.metric_crs, resolution_m):
            elevation = self._read_source(r0, c0, rows, cols)
        else:
            elevation, surface = self._sample(transform, win)
        return Terrain(elevation, np.isfinite(elevation), sub, self.metric_crs,
                       self.paths[0], dem=self, source=surface)

    def _sample(self, transform: Affine, win: tuple[int, int, int, int],
                ) -> tuple[np.ndarray, SourceSurface | None]:
        """Source heights at the centres of the lattice cells ``win`` (NaN: nodata), and the
        source's own surface under them (None where the window lies off the DEM).

        A point's source position is interpolated between exact transforms of the centres
        of every ``_TRANSFORM_STEP``-th row and column of the *native* lattice, whatever the
        grid's resolution; those nodes are fixed, so a cell gets the same position, and the
        same height, in any window (a property GDAL's warper, whose results depend on its
        chunks, lacks), and every grid read from the DEM has the same surface.
        """
        r0, c0, rows, cols = win
        out = np.full((rows, cols), np.nan)
        if rows == 0 or cols == 0:
            return out, None
        native, _ = self.lattice()
        cell, step = native.a, _TRANSFORM_STEP
        # The native rows and columns under the window (one more each side), then their nodes.
        top = (native.f - (transform.f - r0 * transform.a)) / cell
        bottom = (native.f - (transform.f - (r0 + rows) * transform.a)) / cell
        left = (transform.c + c0 * transform.a - native.c) / cell
        right = (transform.c + (c0 + cols) * transform.a - native.c) / cell
        i0, i1 = math.floor((top - 1.5) / step), math.ceil((bottom + 0.5) / step)
        j0, j1 = math.floor((left - 1.5) / step), math.ceil((right + 0.5) / step)
        i1, j1 = max(i1, i0 + 1), max(j1, j0 + 1)
        node_r = np.arange(i0, i1 + 1) * step + 0.5
        node_c = np.arange(j0, j1 + 1) * step + 0.5
        gx, gy = np.meshgrid(native.c + node_c * cell, native.f - node_r * cell)
        sx, sy = transform_points(self.metric_crs, self.crs, gx, gy)
        inv = ~self.transform
        u = inv.a * sx + inv.b * sy + inv.c  # source pixel column, mosaic grid
        v = inv.d * sx + inv.e * sy + inv.f
        if not (np.isfinite(u).all() and np.isfinite(v).all()):
            raise DemError(f"{self.name}: the mission's area cannot be transformed to the "
                           f"DEM's CRS {self.crs}")
        srows, scols = self.shape
        pr0 = min(max(math.floor(v.min()) - _READ_PAD, 0), srows)
        pr1 = min(max(math.ceil(v.max()) + _READ_PAD, pr0), srows)
        pc0 = min(max(math.floor(u.min()) - _READ_PAD, 0), scols)
        pc1 = min(max(math.ceil(u.max()) + _READ_PAD, pc0), scols)
        if pr1 == pr0 or pc1 == pc0:
            return out, None  # the window lies off the DEM
        source = self._read_source(pr0, pc0, pr1 - pr0, pc1 - pc0)
        surface = SourceSurface(source, pr0, pc0, srows, scols, u, v, i0, j0, step, native)
        _sample_cells(source, surface.valid, pr0, pc0, srows, scols, *surface._nodes,
                      *surface._lattice, float(transform.c), float(transform.f),
                      float(transform.a), r0, c0, out)
        return out, surface

    def _read_source(self, r0: int, c0: int, rows: int, cols: int) -> np.ndarray:
        """Heights in metres of the mosaic pixels ``[r0, r0 + rows) x [c0, c0 + cols)`` (NaN
        where no tile has data), merged with :func:`rasterio.merge.merge`."""
        if rows == 0 or cols == 0:
            return np.full((rows, cols), np.nan)
        if len(self._tiles) == 1:
            tile = self._tiles[0]
            try:
                with rasterio.open(tile.path) as ds:
                    band = ds.read(1, window=Window(c0, r0, cols, rows), masked=True)
            except rasterio.errors.RasterioError as exc:
                raise DemError(f"{tile.path}: cannot read the DEM ({_first_line(exc)})") from None
            values = band.data.astype(np.float64) * tile.scale_m + tile.offset_m
            values[np.ma.getmaskarray(band) | ~np.isfinite(values)] = np.nan
            return values
        left, top = self._file_transform * (c0, r0)
        right, bottom = self._file_transform * (c0 + cols, r0 + rows)
        painter = _Painter(self, r0, c0, rows, cols)
        try:
            merged, _ = rasterio.merge.merge([str(t.path) for t in self._tiles],
                                             bounds=(left, bottom, right, top), dtype="float64",
                                             nodata=np.nan, indexes=[1], method=painter)
        except rasterio.errors.RasterioError as exc:
            raise DemError(f"{self.name}: cannot read the DEM tiles ({_first_line(exc)})") from None
        painter.raise_conflicts()
        assert merged.shape == (1, rows, cols), merged.shape
        return merged[0]


class SourceSurface:
    """The source DEM's own bilinear surface under a terrain resampled from it.

    Cell centres of the terrain sample it exactly (:meth:`Dem._sample`); between them it is
    what the DEM defines -- bilinear between the *source* pixel centres, in the source's own
    coordinates -- rather than the bilinear of the resampled centres, which cuts the source's
    ridges and fills its valleys by metres on rough one-arc-second ground (issue 18: a leg
    checked at 119.5 m above the resampled grid was 120.6 m above the source).  A point's
    source position is interpolated between the exact transforms of the same lattice nodes
    as the centres' (:func:`_uv_at`), so centre heights and this surface agree (to 1e-9 m:
    the centres' positions come from their indices, a point's from its coordinates).

    Along a straight leg the surface is quadratic between the crossings of the source's
    pixel-centre lines (:meth:`crossings`), which is what makes exact extremes cheap.  A leg
    straight in metres is very slightly curved in source coordinates (a UTM grid bends by
    about 1e-7 per metre of latitude and longitude); crossings are computed on sub-legs of
    at most :data:`_CROSSING_SUBLEG_M`, where the bend is under a millimetre.
    """

    def __init__(self, heights: np.ndarray, pr0: int, pc0: int, srows: int, scols: int,
                 node_u: np.ndarray, node_v: np.ndarray, i0: int, j0: int, step: int,
                 lattice: Affine) -> None:
        self.heights = heights
        self.valid = np.isfinite(heights)
        self._zero = np.where(self.valid, heights, 0.0)
        self._box = (pr0, pc0, srows, scols)
        self._nodes = (np.ascontiguousarray(node_u), np.ascontiguousarray(node_v), i0, j0, step)
        self._lattice = (float(lattice.c), float(lattice.f), float(lattice.a))

    def uv(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Source pixel coordinates (column, row; pixel centres at k + 0.5) of metric points
        (1-D float64 arrays)."""
        u, v = np.empty(x.shape), np.empty(x.shape)
        _map_uv(*self._nodes, *self._lattice, x, y, u, v)
        return u, v

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Source bilinear heights at metric points (1-D float64 arrays); NaN off the DEM
        and where a corner carrying weight is nodata."""
        u, v = self.uv(x, y)
        out = np.empty(x.shape)
        _bilinear_uv(self._zero, self.valid, *self._box, u, v, out)
        return out

    def crossings(self, x0: np.ndarray, y0: np.ndarray, x1: np.ndarray,
                  y1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where legs cross the source's pixel-centre lines: (leg index, fraction)."""
        length = np.hypot(x1 - x0, y1 - y0)
        n_sub = np.maximum(np.ceil(length / _CROSSING_SUBLEG_M).astype(np.int64), 1)
        leg, k = _ramp(np.zeros(len(x0), dtype=np.int64), n_sub + 1)  # sub-leg ends
        t = k / n_sub[leg]
        u, v = self.uv(x0[leg] + t * (x1 - x0)[leg], y0[leg] + t * (y1 - y0)[leg])
        last = np.cumsum(n_sub + 1) - 1
        start = np.setdiff1d(np.arange(leg.size), last)  # the first end of every sub-leg
        owners, fracs = [], []
        for w in (u, v):
            a, b = w[start] - 0.5, w[start + 1] - 0.5
            lo = np.ceil(np.minimum(a, b)).astype(np.int64)
            count = np.where(a != b, np.floor(np.maximum(a, b)).astype(np.int64) - lo + 1, 0)
            sub, line = _ramp(lo, count.clip(0))
            s = (line - a[sub]) / (b - a)[sub]
            owners.append(leg[start][sub])
            fracs.append(t[start][sub] + s * (t[start + 1] - t[start])[sub])
        return np.concatenate(owners), np.clip(np.concatenate(fracs), 0.0, 1.0)


#: Longest sub-leg on which :meth:`SourceSurface.crossings` takes a leg as straight in source
#: coordinates (its bend there is under a millimetre).
_CROSSING_SUBLEG_M = 250.0


def _ramp(lo: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each k, ``count[k]`` entries ``lo[k], lo[k] + 1, ...``: (k of each, value)."""
    owner = np.repeat(np.arange(lo.size), count)
    first = np.repeat(np.cumsum(count) - count, count)
    return owner, lo[owner] + (np.arange(owner.size) - first)


@njit(cache=True, nogil=True)
def _map_uv(node_u, node_v, i0, j0, step, x0, y0, cell, xs, ys, us, vs):  # pragma: no cover
    """Source pixel coordinates of metric points (:func:`_uv_at` of each)."""
    for k in range(xs.size):
        us[k], vs[k] = _uv_at(node_u, node_v, i0, j0, step, x0, y0, cell, xs[k], ys[k])


@njit(cache=True, nogil=True)
def _bilinear_uv(z, valid, pr0, pc0, srows, scols, us, vs, out):  # pragma: no cover
    """Bilinear between source pixel centres at pixel coordinates (u, v) (:func:`_s_at` of
    each): ``z`` holds the mosaic pixels from (``pr0``, ``pc0``), 0 at nodata; the mosaic's
    outer half pixel takes its border values; NaN off the mosaic, off ``z`` or on a nodata
    corner of weight > 0."""
    for k in range(us.size):
        out[k] = _s_at(z, valid, pr0, pc0, srows, scols, us[k], vs[k])


class _Painter:
    """:func:`rasterio.merge.merge` method: first valid height wins, in metres per tile;
    overlapping valid heights that differ by more than :data:`OVERLAP_TOLERANCE_M` are
    recorded and reported as incompatible tiles."""

    def __init__(self, dem: Dem, r0: int, c0: int, rows: int, cols: int) -> None:
        self.dem = dem
        self.r0, self.c0 = r0, c0
        self.owner = np.full((rows, cols), -1, dtype=np.int32)
        self.conflict: tuple[float, int, int, int, int] | None = None  # diff, a, b, row, col

    def __call__(self, merged_data: np.ndarray, new_data: np.ma.MaskedArray,
                 merged_mask: np.ndarray, new_mask: np.ndarray, index: int | None = None,
                 roff: int | None = None, coff: int | None = None) -> None:
        assert index is not None and roff is not None and coff is not None
        tile = self.dem._tiles[index]
        values = np.ma.getdata(new_data)[0].astype(np.float64) * tile.scale_m + tile.offset_m
        ok = ~np.broadcast_to(new_mask, new_data.shape)[0] & np.isfinite(values)
        free = np.broadcast_to(merged_mask, merged_data.shape)[0]
        h, w = values.shape
        owner = self.owner[roff:roff + h, coff:coff + w]
        both = ok & ~free
        if both.any():
            diff = np.where(both, np.abs(merged_data[0] - values), 0.0)
            k = int(np.argmax(diff))
            worst = float(diff.flat[k])
            if worst > OVERLAP_TOLERANCE_M and (self.conflict is None or worst > self.conflict[0]):
                r, c = divmod(k, w)
                self.conflict = (worst, int(owner[r, c]), index, self.r0 + roff + r,
                                 self.c0 + coff + c)
        paint = ok & free
        merged_data[0][paint] = values[paint]
        owner[paint] = index

    def raise_conflicts(self) -> None:
        if self.conflict is None:
            return
        worst, a, b, row, col = self.conflict
        sx, sy = self.dem.transform * (col + 0.5, row + 0.5)
        (lon,), (lat,) = rasterio.warp.transform(self.dem.crs, WGS84, [sx], [sy])
        paths = self.dem.paths
        raise DemError(f"DEM tiles {paths[a]} and {paths[b]} overlap with different heights "
                       f"({worst:.1f} m apart at lat {lat:.5f}, lon {lon:.5f}): they are not one "
                       "DEM; give tiles of one product")


@njit(cache=True, nogil=True)
def _sample_cells(src, src_ok, pr0, pc0, srows, scols, node_u, node_v, i0, j0, step, lx0, ly0,
                  lcell, gx0, gy0, gcell, r0, c0, out):  # pragma: no cover (compiled)
    """Bilinear source heights at the centres of grid cells into ``out`` (see
    :meth:`Dem._sample`).

    Cell (r, c) of ``out`` is cell (``r0`` + r, ``c0`` + c) of the grid with north-west corner
    (``gx0``, ``gy0``) and cells of ``gcell``; its centre, computed from those global indices,
    is mapped to source pixel coordinates by :func:`_uv_at`.  ``src`` holds the mosaic
    pixels from (``pr0``, ``pc0``).  A cell is nodata when the source pixel under its centre
    is; otherwise its height is bilinear between the source pixel centres around it, over
    the valid ones (weights renormalised), the mosaic's outer half pixel taking its border
    values.  Every step depends on the cell's global indices only, so a cell has the same
    value in every window.
    """
    rows, cols = out.shape
    hr, hc = src.shape
    for r in range(rows):
        y = gy0 - (r0 + r + 0.5) * gcell
        for c in range(cols):
            x = gx0 + (c0 + c + 0.5) * gcell
            u, v = _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell, x, y)
            if not (0.0 <= u < scols and 0.0 <= v < srows):
                continue  # off the DEM (also NaN)
            pc = int(math.floor(u)) - pc0
            pr = int(math.floor(v)) - pr0
            if not (0 <= pr < hr and 0 <= pc < hc) or not src_ok[pr, pc]:
                continue
            fu = min(max(u - 0.5, 0.0), scols - 1.0) - pc0
            fv = min(max(v - 0.5, 0.0), srows - 1.0) - pr0
            a0 = min(max(int(math.floor(fu)), 0), max(hc - 2, 0))
            b0 = min(max(int(math.floor(fv)), 0), max(hr - 2, 0))
            a1 = min(a0 + 1, hc - 1)
            b1 = min(b0 + 1, hr - 1)
            wx = min(max(fu - a0, 0.0), 1.0)
            wy = min(max(fv - b0, 0.0), 1.0)
            total = 0.0
            weight = 0.0
            missing = False
            for rr, cc, w in ((b0, a0, (1 - wx) * (1 - wy)), (b0, a1, wx * (1 - wy)),
                              (b1, a0, (1 - wx) * wy), (b1, a1, wx * wy)):
                if w > 0:
                    if src_ok[rr, cc]:
                        total += w * src[rr, cc]
                        weight += w
                    else:
                        missing = True
            out[r, c] = total / weight if missing else total


def open_dem(paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> Dem:
    """Open a DEM file, or the tiles of one, for windowed reads; no heights are read.

    Parameters
    ----------
    paths : path-like or sequence of path-like
        Any single-band rasters rasterio can read (SRTM ``.hgt``, GeoTIFF, ...), with a CRS
        (geographic or projected; geographic longitudes in 0..360 are normalised to
        -180..180).  Several files are a mosaic: they must share the CRS and the pixel size
        and lie on one pixel grid; where they overlap they must agree (checked on read).
        Band 1 is used; its nodata value and non-finite values are nodata; its scale, offset
        and unit (metres or feet) give metres.

    Returns
    -------
    Dem

    Raises
    ------
    DemError
        Naming the file: missing, unreadable, no band, no CRS, an unknown unit, or tiles
        that cannot be combined (CRS, pixel size, grids, rotation).
    """
    items = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not items:
        raise DemError("no DEM file given")
    metas = [_tile_meta(Path(p)) for p in items]
    first = metas[0]
    crs, t0 = first["crs"], first["transform"]
    if len(metas) > 1:
        for meta in metas:
            t = meta["transform"]
            if not (t.b == 0 and t.d == 0 and t.a > 0 and t.e < 0):
                raise DemError(f"{meta['path']}: a rotated or flipped raster cannot be mosaicked "
                               "with other tiles; give it alone or warp it north-up")
        for meta in metas[1:]:
            t = meta["transform"]
            if meta["crs"] != crs:
                raise DemError(f"DEM tiles {first['path']} and {meta['path']} are in different "
                               f"CRSs ({_crs_name(crs)} and {_crs_name(meta['crs'])}); "
                               "reproject them to one")
            if not (math.isclose(t.a, t0.a, rel_tol=1e-9) and math.isclose(t.e, t0.e, rel_tol=1e-9)):
                raise DemError(f"DEM tiles {first['path']} and {meta['path']} have different "
                               f"pixel sizes ({t0.a:.9g} x {-t0.e:.9g} and {t.a:.9g} x {-t.e:.9g}); "
                               "resample them to one resolution")
            dc, dr = (t.c - t0.c) / t0.a, (t.f - t0.f) / t0.e
            if abs(dc - round(dc)) > _PIXEL_ALIGN or abs(dr - round(dr)) > _PIXEL_ALIGN:
                raise DemError(f"DEM tiles {first['path']} and {meta['path']} are not on one pixel "
                               f"grid (offset by {round(dc - round(dc), 3) + 0.0:+.3f}, "
                               f"{round(dr - round(dr), 3) + 0.0:+.3f} "
                               "pixels); resample one onto the other's grid")
    # The mosaic grid: the union of the tiles, on the first tile's pixel grid.
    offs = [(round((m["transform"].f - t0.f) / t0.e), round((m["transform"].c - t0.c) / t0.a))
            for m in metas]
    row0 = min(r for r, _ in offs)
    col0 = min(c for _, c in offs)
    rows = max(r + m["shape"][0] for (r, _), m in zip(offs, metas)) - row0
    cols = max(c + m["shape"][1] for (_, c), m in zip(offs, metas)) - col0
    file_transform = t0 * Affine.translation(col0, row0)
    transform = file_transform
    if crs.is_geographic:
        # 0..360 longitudes (common in global/ocean products): shift to -180..180.
        centre_lon = (file_transform * (cols / 2, rows / 2))[0]
        if centre_lon > 180.0:
            transform = Affine.translation(-360.0, 0.0) * file_transform
    tiles = [_Tile(m["path"], r - row0, c - col0, *m["shape"], m["scale_m"], m["offset_m"])
             for (r, c), m in zip(offs, metas)]
    return Dem(tiles, crs, transform, (rows, cols), file_transform)


def _tile_meta(path: Path) -> dict:
    """What :func:`open_dem` needs of one file (DemError naming it when it is unusable)."""
    if not path.is_file():
        raise DemError(f"{path}: DEM file not found")
    try:
        with rasterio.open(path) as ds:
            if ds.count < 1:
                raise DemError(f"{path}: the DEM has no raster band")
            if ds.crs is None:
                raise DemError(f"{path}: the DEM has no coordinate reference system; "
                               "assign one (e.g. gdal_edit.py -a_srs EPSG:4326 FILE)")
            meta = {"path": path, "crs": ds.crs, "transform": ds.transform,
                    "shape": (ds.height, ds.width), "scale": ds.scales[0],
                    "offset": ds.offsets[0], "unit": (ds.units[0] or "").strip().lower()}
    except rasterio.errors.RasterioError as exc:
        raise DemError(f"{path}: cannot read the DEM ({_first_line(exc)})") from None
    to_metres = _UNIT_M.get(meta["unit"])
    if to_metres is None:
        raise DemError(f"{path}: unknown elevation unit {meta['unit']!r}; convert the DEM to metres")
    meta["scale_m"] = meta["scale"] * to_metres
    meta["offset_m"] = meta["offset"] * to_metres
    return meta


def _crs_name(crs: CRS) -> str:
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else crs.to_string()[:40]


def load_terrain(path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
                 resolution_m: float | None = None, *,
                 bounds_m: tuple[float, float, float, float] | None = None) -> Terrain:
    """Read a DEM (a file or the tiles of one) onto a square metric grid (UTM of its centre).

    Parameters
    ----------
    path : path-like or sequence of path-like
        As :func:`open_dem`.
    resolution_m : float, optional
        Cell side of the planning grid.  Default: about the source's native cell count
        (the square cell of the same area as the average reprojected source cell).
    bounds_m : (xmin, ymin, xmax, ymax), optional
        Only the cells touching this rectangle (metres in the DEM's UTM zone); default all.

    Returns
    -------
    Terrain
        Heights are the source's bilinear heights at the cell centres (the source pixels
        themselves when the source is already that grid).  ``peak_m`` is each cell's exact
        highest point of the source surface (:func:`_surface_peaks`; ``elevation_m`` itself
        when the grid is its source).

    Raises
    ------
    DemError
        As :func:`open_dem` and :meth:`Dem.read`; every cell nodata.
    """
    return _read(path, resolution_m, bounds_m, with_native=False)[0]


def load_terrain_and_native(path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
                            resolution_m: float | None = None, *,
                            bounds_m: tuple[float, float, float, float] | None = None,
                            ) -> tuple[Terrain, Terrain]:
    """The planning grid of :func:`load_terrain` and the DEM at its native resolution.

    The native grid is what legs are checked against (stitcher, ``check``), read from the
    same window of the same DEM; without ``resolution_m`` both are the same object.  The
    native grid has no size limit.

    Parameters and errors as :func:`load_terrain`.

    Returns
    -------
    (Terrain, Terrain)
        Planning grid, native grid.
    """
    planning, native = _read(path, resolution_m, bounds_m, with_native=True)
    assert native is not None
    return planning, native


def _read(path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
          resolution_m: float | None, bounds_m: tuple[float, float, float, float] | None,
          with_native: bool) -> tuple[Terrain, Terrain | None]:
    dem = open_dem(path)
    return dem.read(bounds_m, resolution_m, with_native)


def _surface_peaks(source: SourceSurface, transform: Affine, rows: np.ndarray,
                   cols: np.ndarray) -> np.ndarray:
    """Exact maximum of the source surface over each closed cell (rows[k], cols[k]).

    The surface is bilinear on each source patch (between four pixel centres), so on the
    part of a cell inside one patch its maximum lies on that part's boundary: on a source
    line (where the surface is linear, so at a pixel centre or where the line meets the
    cell's edge) or on the cell's edge (where it is a quadratic between the crossings of
    source lines).  The candidates are therefore the source pixel centres inside the cell,
    and along each of its four edges the crossings and each piece's turning point
    (:func:`_cell_maxima`).  About 3 us a cell: :meth:`Terrain.above` asks only for the
    cells that a cheap bound cannot decide.  NaN (nodata) values are ignored; a cell with
    none left is NaN.
    """
    from concurrent.futures import ThreadPoolExecutor

    rows = np.ascontiguousarray(rows, dtype=np.int64).ravel()
    cols = np.ascontiguousarray(cols, dtype=np.int64).ravel()
    peak = np.empty(rows.size)
    node_u, node_v, i0, j0, step = source._nodes
    x0, y0, cell = float(transform.c), float(transform.f), float(transform.a)
    chunk = 1 << 16

    def run(k0: int) -> None:
        k1 = min(k0 + chunk, rows.size)
        _cell_maxima(source._zero, source.valid, *source._box, node_u, node_v, i0, j0, step,
                     *source._lattice, x0, y0, cell, rows[k0:k1], cols[k0:k1], peak[k0:k1])

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(run, range(0, rows.size, chunk)))
    return peak


_NO_NODES = np.zeros((2, 2))


@njit(cache=True, nogil=True)
def _height_at(use_source, z, valid, pr0, pc0, srows, scols, node_u, node_v, i0, j0, step,
               lx0, ly0, lcell, x, y):  # pragma: no cover (compiled)
    """:meth:`Terrain.height` of one point: the source surface, or the grid's bilinear
    (``lx0``, ``ly0``, ``lcell`` then its corner and cell; as :func:`_bilinear`)."""
    if use_source:
        u, v = _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell, x, y)
        return _s_at(z, valid, pr0, pc0, srows, scols, u, v)
    return _grid_at(z, valid, lx0, ly0, lcell, x, y)


@njit(cache=True, nogil=True)
def _add_crossings(cuts, n, wa, wb, t0, t1):  # pragma: no cover (compiled)
    """Append to ``cuts[:n]`` the parameters in [t0, t1] where a segment, whose coordinate
    runs linearly from ``wa`` to ``wb``, crosses a whole number (``cuts`` grown x2 as
    needed); returns the array and the new count."""
    if wa != wb:
        for j in range(math.ceil(min(wa, wb)), math.floor(max(wa, wb)) + 1):
            if n == cuts.size:
                grown = np.empty(2 * n)
                grown[:n] = cuts
                cuts = grown
            cuts[n] = t0 + (j - wa) / (wb - wa) * (t1 - t0)
            n += 1
    return cuts, n


@njit(cache=True, nogil=True)
def _leg_profiles(use_source, z, valid, pr0, pc0, srows, scols, node_u, node_v, i0, j0, step,
                  lx0, ly0, lcell, blocked, use_blocked, gx0, gy0, gcell, ax, ay, za, bx, by,
                  zb, clearance, clearance_t, agl, forbidden):  # pragma: no cover (compiled)
    """:meth:`Terrain.profile` of each leg (the same pieces and quadratics as the NumPy
    version it replaced in the stitcher, leg by leg)."""
    brows, bcols = blocked.shape
    cuts = np.empty(256)
    for k in range(ax.size):
        dx, dy = bx[k] - ax[k], by[k] - ay[k]
        n = 0
        # Cut parameters: the terrain's quadratic pieces, then the blocked grid's edges.
        if use_source:
            length = math.hypot(dx, dy)
            n_sub = max(1, int(math.ceil(length / _CROSSING_SUBLEG_M)))
            ua, va = _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell, ax[k], ay[k])
            for q in range(n_sub):
                t0, t1 = q / n_sub, (q + 1) / n_sub
                ub, vb = _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell,
                                ax[k] + t1 * dx, ay[k] + t1 * dy)
                cuts, n = _add_crossings(cuts, n, ua - 0.5, ub - 0.5, t0, t1)
                cuts, n = _add_crossings(cuts, n, va - 0.5, vb - 0.5, t0, t1)
                ua, va = ub, vb
        else:
            cuts, n = _add_crossings(cuts, n, (ax[k] - lx0) / lcell - 0.5,
                                     (bx[k] - lx0) / lcell - 0.5, 0.0, 1.0)
            cuts, n = _add_crossings(cuts, n, (ly0 - ay[k]) / lcell - 0.5,
                                     (ly0 - by[k]) / lcell - 0.5, 0.0, 1.0)
        if use_blocked:
            cuts, n = _add_crossings(cuts, n, (ax[k] - gx0) / gcell, (bx[k] - gx0) / gcell,
                                     0.0, 1.0)
            cuts, n = _add_crossings(cuts, n, (gy0 - ay[k]) / gcell, (gy0 - by[k]) / gcell,
                                     0.0, 1.0)
        if n + 2 > cuts.size:
            grown = np.empty(2 * (n + 2))
            grown[:n] = cuts[:n]
            cuts = grown
        cuts[n] = 0.0
        cuts[n + 1] = 1.0
        t = np.sort(np.minimum(np.maximum(cuts[:n + 2], 0.0), 1.0))
        dz = zb[k] - za[k]
        worst, worst_t = -np.inf, 0.0
        lowest = np.inf
        bad = False
        g0 = g1 = 0.0
        for p in range(t.size):
            tp = t[p]
            if p > 0:
                g0 = g1
            g1 = _height_at(use_source, z, valid, pr0, pc0, srows, scols, node_u, node_v, i0,
                            j0, step, lx0, ly0, lcell, ax[k] + tp * dx,
                            ay[k] + tp * dy) - (za[k] + tp * dz)
            if g1 != g1:
                bad = True
            elif g1 > worst:
                worst, worst_t = g1, tp
            if g1 == g1 and g1 < lowest:
                lowest = g1
            if p == 0:
                continue
            ta = t[p - 1]
            tm = 0.5 * (ta + tp)
            gm = _height_at(use_source, z, valid, pr0, pc0, srows, scols, node_u, node_v, i0,
                            j0, step, lx0, ly0, lcell, ax[k] + tm * dx,
                            ay[k] + tm * dy) - (za[k] + tm * dz)
            if gm != gm or g0 != g0 or g1 != g1:
                bad = True
            else:
                quad = 2.0 * g0 - 4.0 * gm + 2.0 * g1
                lin = -3.0 * g0 + 4.0 * gm - g1
                if abs(quad) > 1e-12:
                    sv = -lin / (2.0 * quad)
                    if 0.0 < sv < 1.0:
                        gv = g0 + lin * sv + quad * sv * sv
                        if quad < 0 and gv > worst:
                            worst, worst_t = gv, ta + sv * (tp - ta)
                        if quad > 0 and gv < lowest:
                            lowest = gv
            if use_blocked and tp > ta:
                # A piece running exactly along a cell edge belongs to both sides: probe both.
                fc = (ax[k] + tm * dx - gx0) / gcell
                fr = (gy0 - (ay[k] + tm * dy)) / gcell
                for rr in (math.floor(fr - 1e-6), math.floor(fr + 1e-6)):
                    for cc in (math.floor(fc - 1e-6), math.floor(fc + 1e-6)):
                        if not (0 <= rr < brows and 0 <= cc < bcols) or blocked[rr, cc]:
                            bad = True
        clearance[k] = -worst
        clearance_t[k] = worst_t
        agl[k] = -lowest
        forbidden[k] = bad


@njit(cache=True, nogil=True)
def _upper_bounds(z, valid, pr0, pc0, srows, scols, node_u, node_v, i0, j0, step, lx0, ly0,
                  lcell, x0, y0, cell, reach, rows, cols, block, brs, bcs,
                  out):  # pragma: no cover (compiled)
    """An upper bound of the source surface over cells (bilinear never exceeds its
    corners): the highest valid source pixel within ``reach`` pixels (in u and in v) of a
    position, whose patches hold the area around it.  For the blocks (brs[k], bcs[k]) of
    ``block`` x ``block`` cells: with ``block`` 1 (cells) ``reach`` is the cell's; else each
    block gets one bound from its centre, its reach widened by the block.  ``out[k]``;
    NaN where no pixel is valid."""
    hr, hc = z.shape
    for k in range(brs.size):
        r0, c0 = brs[k] * block, bcs[k] * block
        rc = 0.5 * (r0 + min(r0 + block, rows))  # the block's middle, in cell units
        cc0 = 0.5 * (c0 + min(c0 + block, cols))
        u, v = _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell, x0 + cc0 * cell,
                      y0 - rc * cell)
        a0 = max(int(math.floor(min(max(u - 0.5 - reach, 0.0), scols - 1.0))) - pc0, 0)
        a1 = min(int(math.ceil(min(max(u - 0.5 + reach, 0.0), scols - 1.0))) - pc0, hc - 1)
        b0 = max(int(math.floor(min(max(v - 0.5 - reach, 0.0), srows - 1.0))) - pr0, 0)
        b1 = min(int(math.ceil(min(max(v - 0.5 + reach, 0.0), srows - 1.0))) - pr0, hr - 1)
        best = -np.inf
        for rr in range(b0, b1 + 1):
            for cc in range(a0, a1 + 1):
                if valid[rr, cc] and z[rr, cc] > best:
                    best = z[rr, cc]
        out[k] = best if best > -np.inf else np.nan


@njit(cache=True, nogil=True)
def _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell, x, y):  # pragma: no cover
    """:func:`_map_uv` of one point."""
    rows, cols = node_u.shape
    # Fractions from the global node position (exact), not from a window's first node (a
    # sum that rounds): a point maps alike in every window.
    gr = ((ly0 - y) / lcell - 0.5) / step
    gc = ((x - lx0) / lcell - 0.5) / step
    i = min(max(int(math.floor(gr)) - i0, 0), rows - 2)
    j = min(max(int(math.floor(gc)) - j0, 0), cols - 2)
    ty = gr - (i + i0)
    tx = gc - (j + j0)
    u = ((1 - ty) * ((1 - tx) * node_u[i, j] + tx * node_u[i, j + 1])
         + ty * ((1 - tx) * node_u[i + 1, j] + tx * node_u[i + 1, j + 1]))
    v = ((1 - ty) * ((1 - tx) * node_v[i, j] + tx * node_v[i, j + 1])
         + ty * ((1 - tx) * node_v[i + 1, j] + tx * node_v[i + 1, j + 1]))
    return u, v


@njit(cache=True, nogil=True)
def _s_at(z, valid, pr0, pc0, srows, scols, u, v):  # pragma: no cover (compiled)
    """The source surface at pixel coordinates (u, v) (see :func:`_bilinear_uv`)."""
    hr, hc = z.shape
    if not (0.0 <= u < scols and 0.0 <= v < srows):
        return np.nan
    fu = min(max(u - 0.5, 0.0), scols - 1.0) - pc0
    fv = min(max(v - 0.5, 0.0), srows - 1.0) - pr0
    a0 = int(math.floor(fu))
    b0 = int(math.floor(fv))
    if a0 < 0 or b0 < 0 or a0 >= hc or b0 >= hr:
        return np.nan
    a1 = min(a0 + 1, hc - 1)
    b1 = min(b0 + 1, hr - 1)
    wx = fu - a0
    wy = fv - b0
    h = 0.0
    for rr, cc, w in ((b0, a0, (1 - wx) * (1 - wy)), (b0, a1, wx * (1 - wy)),
                      (b1, a0, (1 - wx) * wy), (b1, a1, wx * wy)):
        if w > 0:
            if not valid[rr, cc]:
                return np.nan
            h += w * z[rr, cc]
    return h


@njit(cache=True, nogil=True)
def _edge_max(z, valid, pr0, pc0, srows, scols, ua, va, ub, vb, cuts):  # pragma: no cover
    """Highest surface point on the straight source-space segment (ua, va) -> (ub, vb)
    (NaN-ignoring): its ends, its crossings of pixel-centre lines and the turning point of
    the quadratic between each two.  ``cuts``: scratch space, large enough."""
    n = 0
    cuts[n] = 0.0
    n += 1
    cuts[n] = 1.0
    n += 1
    for a, b in ((ua - 0.5, ub - 0.5), (va - 0.5, vb - 0.5)):
        if a != b:
            lo = math.ceil(min(a, b))
            hi = math.floor(max(a, b))
            for k in range(lo, hi + 1):
                if n < cuts.size:
                    cuts[n] = (k - a) / (b - a)
                    n += 1
    c = np.sort(cuts[:n])
    best = -np.inf
    h0 = _s_at(z, valid, pr0, pc0, srows, scols, ua, va)
    for k in range(1, n):
        s0, s1 = c[k - 1], c[k]
        h1 = _s_at(z, valid, pr0, pc0, srows, scols, ua + s1 * (ub - ua), va + s1 * (vb - va))
        if h0 == h0:
            best = max(best, h0)
        if h1 == h1:
            best = max(best, h1)
        if s1 - s0 > 1e-12:
            sm = 0.5 * (s0 + s1)
            hm = _s_at(z, valid, pr0, pc0, srows, scols, ua + sm * (ub - ua), va + sm * (vb - va))
            if h0 == h0 and h1 == h1 and hm == hm:
                quad = 2.0 * h0 - 4.0 * hm + 2.0 * h1
                lin = -3.0 * h0 + 4.0 * hm - h1
                if quad < 0.0:
                    t = -lin / (2.0 * quad)
                    if 0.0 < t < 1.0:
                        best = max(best, h0 + lin * t + quad * t * t)
            elif hm == hm:
                best = max(best, hm)
        h0 = h1
    return best


@njit(cache=True, nogil=True)
def _cell_maxima(z, valid, pr0, pc0, srows, scols, node_u, node_v, i0, j0, step, lx0, ly0,
                 lcell, x0, y0, cell, rs, cs, out):  # pragma: no cover (compiled)
    """:func:`_surface_peaks` of the cells (rs[k], cs[k]) into ``out[k]``.

    The map to source space is bilinear between lattice nodes, so an axis-parallel cell
    edge maps to a straight segment between the node lines it crosses: each edge is split
    there, and the cell's image is the polygon of those points, exactly.
    """
    span = int(cell / (step * lcell)) + 2  # node lines an edge can cross
    cuts = np.empty(64 + 4 * int(cell / 1.0))  # crossings of a segment: fewer than cell / pixel
    pu = np.empty(4 * (span + 1))
    pv = np.empty(4 * (span + 1))
    for idx in range(rs.size):
        r, c = rs[idx], cs[idx]
        # The boundary, clockwise from the north-west corner, split at the node lines.
        n = 0
        for k in range(4):
            if k == 0:  # top edge, west to east
                xa, ya, xb, yb = x0 + c * cell, y0 - r * cell, x0 + (c + 1) * cell, y0 - r * cell
            elif k == 1:  # east edge, north to south
                xa, ya, xb, yb = x0 + (c + 1) * cell, y0 - r * cell, x0 + (c + 1) * cell, y0 - (r + 1) * cell
            elif k == 2:  # bottom edge, east to west
                xa, ya, xb, yb = x0 + (c + 1) * cell, y0 - (r + 1) * cell, x0 + c * cell, y0 - (r + 1) * cell
            else:  # west edge, south to north
                xa, ya, xb, yb = x0 + c * cell, y0 - (r + 1) * cell, x0 + c * cell, y0 - r * cell
            pu[n], pv[n] = _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell, xa, ya)
            n += 1
            # Node lines: x = lx0 + (J step + 0.5) lcell, y = ly0 - (I step + 0.5) lcell.
            if ya == yb:
                ga = ((xa - lx0) / lcell - 0.5) / step
                gb = ((xb - lx0) / lcell - 0.5) / step
            else:
                ga = ((ly0 - ya) / lcell - 0.5) / step
                gb = ((ly0 - yb) / lcell - 0.5) / step
            lo = math.floor(min(ga, gb)) + 1
            hi = math.ceil(max(ga, gb)) - 1
            for q in range(lo, hi + 1) if ga < gb else range(hi, lo - 1, -1):
                f = (q - ga) / (gb - ga)
                if 0.0 < f < 1.0 and n < pu.size:
                    pu[n], pv[n] = _uv_at(node_u, node_v, i0, j0, step, lx0, ly0, lcell,
                                          xa + f * (xb - xa), ya + f * (yb - ya))
                    n += 1
        best = -np.inf
        for k in range(n):
            m = (k + 1) % n
            best = max(best, _edge_max(z, valid, pr0, pc0, srows, scols,
                                       pu[k], pv[k], pu[m], pv[m], cuts))
        # Pixel centres inside the image (a convex polygon), boundary included.
        umin, umax = pu[:n].min(), pu[:n].max()
        vmin, vmax = pv[:n].min(), pv[:n].max()
        area = 0.0
        for k in range(n):
            m = (k + 1) % n
            area += pu[k] * pv[m] - pu[m] * pv[k]
        sign = 1.0 if area >= 0 else -1.0
        for pi in range(int(math.ceil(vmin - 0.5)), int(math.floor(vmax - 0.5)) + 1):
            for pj in range(int(math.ceil(umin - 0.5)), int(math.floor(umax - 0.5)) + 1):
                qu, qv = pj + 0.5, pi + 0.5
                inside = True
                for k in range(n):
                    m = (k + 1) % n
                    cross = (pu[m] - pu[k]) * (qv - pv[k]) - (pv[m] - pv[k]) * (qu - pu[k])
                    if sign * cross < -1e-9:
                        inside = False
                        break
                if inside:
                    h = _s_at(z, valid, pr0, pc0, srows, scols, qu, qv)
                    if h == h:
                        best = max(best, h)
        out[idx] = best if best > -np.inf else np.nan


def _already_on_grid(src_crs: CRS, src_transform: Affine, dst_crs: CRS, resolution_m: float | None) -> bool:
    """True when the source is already a north-up square grid in the target CRS."""
    t = src_transform
    square = t.b == 0 and t.d == 0 and t.a > 0 and -t.e == t.a
    same_res = resolution_m is None or math.isclose(t.a, resolution_m, rel_tol=1e-9)
    return square and same_res and src_crs == dst_crs


def _check_size(rows: int, cols: int, cell_m: float, name: str) -> None:
    if rows * cols > MAX_CELLS:
        coarser = cell_m * math.sqrt(rows * cols / MAX_CELLS)
        raise DemError(f"{name}: a planning grid of {rows} x {cols} cells of {cell_m:.1f} m is too large; "
                       f"set resolution_m to {math.ceil(coarser)} or more")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__

"""DEM loading and the metric terrain model ``h(x, y)``.

Any rasterio-readable DEM (geographic or projected CRS) is reprojected **once** onto a grid of
square cells in the UTM zone of the DEM centre, so that everything downstream works in metres
east/north (paper, Section III: the flight altitude is ``z(x, y) = h(x, y) + H_safety``).
Nodata is kept as a mask: it never leaks into interpolated values, and ``height`` returns NaN
wherever a bilinear corner is nodata, so that a caller cannot mistake a hole for the ground.

**Coarse planning grids.**  A cell's height is a point sample at its centre, so a planning grid
coarser than the DEM (``resolution_m``) misses the peaks between centres.  Such a terrain also
carries ``peak_m``, the highest ground anywhere in each cell: the exact maximum over the closed
cell of the native-resolution terrain (what ``load_terrain`` gives without ``resolution_m``, and
what the stitcher and ``gcs-planner check`` measure clearance against).  See :func:`_cell_peaks`.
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

__all__ = ["Dem", "Terrain", "load_terrain", "load_terrain_and_native", "open_dem", "utm_crs"]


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
        Highest ground AMSL anywhere in each cell, NaN where nodata; ``>= elevation_m``.  On a
        grid coarser than its DEM, the exact maximum of the native-resolution terrain over the
        cell; otherwise ``elevation_m`` itself (the same array).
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
        if peak_m is None:
            self.peak_m = elevation
        else:
            peak = np.asarray(peak_m, dtype=np.float64)
            if peak.shape != elevation.shape:
                raise ValueError("peak_m and elevation_m must have the same shape")
            # fmax: a peak never below the cell's own height; NaN peaks fall back to it.
            peak = np.where(valid, np.fmax(peak, elevation), np.nan)
            same = np.array_equal(peak, elevation, equal_nan=True)
            self.peak_m = elevation if same else peak  # same array: the native digest
        self.valid = valid
        self.transform = transform
        self.crs = CRS.from_user_input(crs)
        self.cell_m = float(transform.a)
        self.path = Path(path) if path is not None else None
        self.dem = dem
        self._x0 = float(transform.c)
        self._y0 = float(transform.f)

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
        """Ground height AMSL at metric points, bilinear between cell centres.

        Exact at cell centres.  In the outer half cell along the grid border the nearest
        centres' values are extended (no extrapolation).  NaN outside the grid and where any
        corner carrying weight is nodata.

        Parameters
        ----------
        x, y : array-like
            Metres in ``crs`` (broadcast together).

        Returns
        -------
        ndarray float64 of the broadcast shape.
        """
        x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        h = np.empty(x.shape)
        _bilinear(self._zero_filled_m, self.valid, self._x0, self._y0, self.cell_m,
                  x.ravel(), y.ravel(), h.reshape(-1))
        return h

    @functools.cached_property
    def _zero_filled_m(self) -> np.ndarray:
        """``elevation_m`` with 0 at nodata, built once per terrain (the grids are not
        modified after construction), so that ``height`` costs O(points), not O(grid)."""
        return np.where(self.valid, self.elevation_m, 0.0)

    # -- coordinates -----------------------------------------------------------------------

    def to_xy(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 (lat, lon) degrees -> metric (x, y) in ``crs``; vectorised."""
        return _transform(WGS84, self.crs, lon_deg, lat_deg)

    def to_latlon(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Metric (x, y) in ``crs`` -> WGS84 (lat, lon) degrees; vectorised."""
        lon, lat = _transform(self.crs, WGS84, x, y)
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
        if self.peak_m is not self.elevation_m:  # native grids keep their earlier digests
            h.update(b"peak")
            h.update(np.ascontiguousarray(self.peak_m).tobytes())
        h.update(np.packbits(self.valid).tobytes())
        h.update(repr(tuple(self.transform)[:6]).encode())
        h.update(repr(self.shape).encode())
        h.update(self.crs.to_wkt().encode())
        return h.hexdigest()

    def __repr__(self) -> str:
        rows, cols = self.shape
        src = f"{self.path}, " if self.path else ""
        return f"Terrain({src}{rows}x{cols} cells of {self.cell_m:.2f} m, {self.crs})"


def _transform(src: CRS, dst: CRS, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """rasterio.warp.transform on arrays of any shape (also 0-d)."""
    xs, ys = np.broadcast_arrays(np.asarray(xs, np.float64), np.asarray(ys, np.float64))
    if xs.size == 0:
        return xs.copy(), ys.copy()
    ox, oy = rasterio.warp.transform(src, dst, xs.ravel(), ys.ravel())
    return np.asarray(ox, np.float64).reshape(xs.shape), np.asarray(oy, np.float64).reshape(xs.shape)


@njit(cache=True, nogil=True)
def _bilinear(z: np.ndarray, valid: np.ndarray, x0: float, y0: float, cell: float,
              xs: np.ndarray, ys: np.ndarray, out: np.ndarray) -> None:
    """Bilinear heights between cell centres (:meth:`Terrain.height`) into ``out``.

    ``z`` holds 0 at nodata so that a corner of zero weight adds nothing; a nodata corner of
    positive weight, or a point outside the grid, gives NaN.  Points outside are clamped
    into the border half cells, where the nearest centres' values extend.
    """
    rows, cols = z.shape
    for k in range(xs.size):
        u = (xs[k] - x0) / cell  # column index, fractional; row index below
        v = (y0 - ys[k]) / cell
        if not (0.0 <= u < cols and 0.0 <= v < rows):  # also false for NaN
            out[k] = np.nan
            continue
        fc = min(max(u - 0.5, 0.0), cols - 1.0)
        fr = min(max(v - 0.5, 0.0), rows - 1.0)
        c0 = min(math.floor(fc), max(cols - 2, 0))  # numba: an int, as in Python
        r0 = min(math.floor(fr), max(rows - 2, 0))
        c1 = min(c0 + 1, cols - 1)
        r1 = min(r0 + 1, rows - 1)
        tx = fc - c0
        ty = fr - r0
        w00 = (1 - tx) * (1 - ty)
        w01 = tx * (1 - ty)
        w10 = (1 - tx) * ty
        w11 = tx * ty
        if ((w00 > 0 and not valid[r0, c0]) or (w01 > 0 and not valid[r0, c1])
                or (w10 > 0 and not valid[r1, c0]) or (w11 > 0 and not valid[r1, c1])):
            out[k] = np.nan
            continue
        h = 0.0
        h += w00 * z[r0, c0]
        h += w01 * z[r0, c1]
        h += w10 * z[r1, c0]
        h += w11 * z[r1, c1]
        out[k] = h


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
        lon, lat = _transform(self.crs, WGS84, np.asarray(sx), np.asarray(sy))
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
            Cell side of the planning grid (default native).  When coarser than native,
            ``peak_m`` is each cell's exact highest point of the native grid
            (:func:`_cell_peaks`), computed from a native read of the same area.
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
        coarser = resolution_m is not None and resolution_m > self.native_cell_m * (1 + 1e-9)
        if resolution_m is not None and (coarser or with_native):
            # One native cell more on each side: peaks on the window's edge then see the
            # native heights beyond it, as in a read of the whole DEM.
            r0, c0, rows, cols = self.window(planning.bounds)
            _, (lat_rows, lat_cols) = self.lattice()
            r1, c1 = min(r0 + rows + 1, lat_rows), min(c0 + cols + 1, lat_cols)
            r0, c0 = max(r0 - 1, 0), max(c0 - 1, 0)
            native = self._grid(None, (r0, c0, r1 - r0, c1 - c0))
        if coarser:
            assert native is not None
            planning = Terrain(planning.elevation_m, planning.valid, planning.transform,
                               self.metric_crs, planning.path,
                               _cell_peaks(native, planning.transform, planning.shape), dem=self)
        if bounds_m is None and not planning.valid.any():
            raise DemError(f"{self.name}: every cell of the DEM is nodata")
        return planning, native

    def _grid(self, resolution_m: float | None, win: tuple[int, int, int, int]) -> Terrain:
        """The lattice cells ``win`` at ``resolution_m``: source pixels as they are when the
        source is that grid, else each centre sampled exactly (:func:`_sample`)."""
        transform, _ = self.lattice(resolution_m)
        r0, c0, rows, cols = win
        sub = transform * Affine.translation(c0, r0)
        if _already_on_grid(self.crs, self.transform, self.metric_crs, resolution_m):
            elevation = self._read_source(r0, c0, rows, cols)
        else:
            elevation = self._sample(transform, win)
        return Terrain(elevation, np.isfinite(elevation), sub, self.metric_crs,
                       self.paths[0], dem=self)

    def _sample(self, transform: Affine, win: tuple[int, int, int, int]) -> np.ndarray:
        """Source heights at the centres of the lattice cells ``win`` (NaN: nodata).

        The source position of each centre is interpolated between exact transforms of the
        centres of every ``_TRANSFORM_STEP``-th lattice row and column; those nodes are fixed
        on the lattice, so a cell gets the same position, and the same height, in any
        window (a property GDAL's warper, whose results depend on its chunks, lacks).
        """
        r0, c0, rows, cols = win
        out = np.full((rows, cols), np.nan)
        if rows == 0 or cols == 0:
            return out
        step = _TRANSFORM_STEP
        i0, i1 = r0 // step, (r0 + rows - 1) // step + 1
        j0, j1 = c0 // step, (c0 + cols - 1) // step + 1
        node_r = np.arange(i0, i1 + 1) * step + 0.5
        node_c = np.arange(j0, j1 + 1) * step + 0.5
        gx, gy = np.meshgrid(transform.c + node_c * transform.a, transform.f + node_r * transform.e)
        sx, sy = _transform(self.metric_crs, self.crs, gx, gy)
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
            return out  # the window lies off the DEM
        source = self._read_source(pr0, pc0, pr1 - pr0, pc1 - pc0)
        _sample_bilinear(source, np.isfinite(source), pr0, pc0, srows, scols, u, v, step,
                         r0 - i0 * step, c0 - j0 * step, out)
        return out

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
def _sample_bilinear(src: np.ndarray, src_ok: np.ndarray, pr0: int, pc0: int, srows: int,
                     scols: int, node_u: np.ndarray, node_v: np.ndarray, step: int, dr0: int,
                     dc0: int, out: np.ndarray) -> None:  # pragma: no cover (compiled)
    """Bilinear source heights at cell centres into ``out`` (see :meth:`Dem._sample`).

    ``node_u``/``node_v``: mosaic pixel coordinates of the lattice nodes; cell (r, c) of
    ``out`` lies ``dr0 + r`` lattice rows below the first node row (``dc0 + c`` columns).
    ``src`` holds the mosaic pixels from (``pr0``, ``pc0``).  A cell is nodata when the source
    pixel under its centre is; otherwise its height is bilinear between the source pixel
    centres around it, over the valid ones (weights renormalised), the mosaic's outer half
    pixel taking its border values.  Positions are interpolated in mosaic pixel coordinates
    and only then shifted to the read window (an exact subtraction), so a cell's value does
    not depend on the window it is read in.
    """
    rows, cols = out.shape
    hr, hc = src.shape
    for r in range(rows):
        gr = (dr0 + r) / step  # exact: an integer over a power of two
        i = min(int(gr), node_u.shape[0] - 2)
        ty = gr - i
        for c in range(cols):
            gc = (dc0 + c) / step
            j = min(int(gc), node_u.shape[1] - 2)
            tx = gc - j
            u = ((1 - ty) * ((1 - tx) * node_u[i, j] + tx * node_u[i, j + 1])
                 + ty * ((1 - tx) * node_u[i + 1, j] + tx * node_u[i + 1, j + 1]))
            v = ((1 - ty) * ((1 - tx) * node_v[i, j] + tx * node_v[i, j + 1])
                 + ty * ((1 - tx) * node_v[i + 1, j] + tx * node_v[i + 1, j + 1]))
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
        themselves when the source is already that grid).  When ``resolution_m`` is coarser
        than the native cell, ``peak_m`` is each cell's exact highest point of the native
        grid (:func:`_cell_peaks`); otherwise it is ``elevation_m``, at no extra cost.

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

    The native grid is what legs are checked against (stitcher, ``check``).  On a coarser
    planning grid it is the one its ``peak_m`` is computed from, so it costs nothing more;
    without ``resolution_m`` both are the same object.  The native grid has no size limit.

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


def _cell_peaks(native: Terrain, transform: Affine, shape: tuple[int, int]) -> np.ndarray:
    """Exact maximum of ``native.height`` over each closed cell of a coarser grid.

    ``native.height`` is bilinear on the rectangles between native cell-centre lines (and
    constant beyond the outermost ones), so on each piece of a coarse cell cut by those lines
    its maximum lies at a corner of the piece.  Those corners are the products of the coarse
    cell edges and the native centre lines crossing the cell, in x and in y: evaluating the
    native height on that rectilinear point set and taking the maximum per cell (a separable
    segment maximum, rows then columns) gives the true highest point of the native terrain
    anywhere in the cell -- no footprint approximation that could underlap, and nothing
    added from outside the cell.  NaN (nodata) values are ignored; cells with none left are
    NaN.  Evaluated in strips of coarse rows to bound memory.

    Parameters
    ----------
    native : Terrain
        The DEM at its native resolution, in the same CRS as the coarse grid.
    transform : affine.Affine
        The coarse grid (north-up, square cells).
    shape : (rows, cols)
        Of the coarse grid.
    """
    rows, cols = shape
    cell = float(transform.a)
    n = native.cell_m
    nrows, ncols = native.shape
    # x grows east, s = -y grows south: both ascending, like coarse col and row indices.
    x_edges = transform.c + cell * np.arange(cols + 1)
    s_edges = -transform.f + cell * np.arange(rows + 1)
    x_lines = native.transform.c + n * (np.arange(ncols) + 0.5)
    s_lines = -native.transform.f + n * (np.arange(nrows) + 0.5)
    xs = np.union1d(x_edges, x_lines[(x_lines > x_edges[0]) & (x_lines < x_edges[-1])])
    ss = np.union1d(s_edges, s_lines[(s_lines > s_edges[0]) & (s_lines < s_edges[-1])])
    x_at = np.searchsorted(xs, x_edges)  # the edges themselves are in xs: exact indices
    s_at = np.searchsorted(ss, s_edges)
    peak = np.empty(shape)
    strip = max(1, int(rows * 2**21 // max(len(ss) * len(xs), 1)))
    for r0 in range(0, rows, strip):
        r1 = min(r0 + strip, rows)
        lo, hi = s_at[r0], s_at[r1]
        h = native.height(xs[None, :], -ss[lo:hi + 1, None])
        peak[r0:r1] = _segment_max(_segment_max(h, x_at, axis=1), s_at[r0:r1 + 1] - lo, axis=0)
    return peak


def _segment_max(values: np.ndarray, bounds: np.ndarray, axis: int) -> np.ndarray:
    """NaN-ignoring max of ``values[bounds[k]:bounds[k + 1] + 1]`` along ``axis`` for each k
    (closed segments: neighbours share their boundary)."""
    with np.errstate(invalid="ignore"):
        part = np.fmax.reduceat(values, bounds[:-1], axis=axis)
        return np.fmax(part, np.take(values, bounds[1:], axis=axis))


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

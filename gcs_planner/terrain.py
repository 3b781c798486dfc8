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
from pathlib import Path

import numpy as np
import rasterio
import rasterio.errors
import rasterio.transform
import rasterio.warp
from affine import Affine
from numba import njit
from rasterio.crs import CRS
from rasterio.enums import Resampling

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

__all__ = ["Terrain", "load_terrain", "load_terrain_and_native", "utm_crs"]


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
        The DEM file it was loaded from (None for synthetic terrains).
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
        """A short human description of the covered area, e.g. for 'outside the DEM' errors."""
        lat0, lon0, lat1, lon1 = self.latlon_bounds()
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


def load_terrain(path: str | os.PathLike[str], resolution_m: float | None = None) -> Terrain:
    """Read a DEM and reproject it once onto a square metric grid (UTM of its centre).

    Parameters
    ----------
    path : path-like
        Any single-band raster rasterio can read, with a CRS (geographic or projected;
        geographic longitudes in 0..360 are normalised to -180..180).  Band 1 is used; its
        declared nodata value and non-finite values are nodata.
    resolution_m : float, optional
        Cell side of the planning grid.  Default: about the source's native cell count
        (the square cell of the same area as the average reprojected source cell).

    Returns
    -------
    Terrain
        Heights are point samples at cell centres.  When ``resolution_m`` is coarser than
        the native cell, ``peak_m`` is each cell's exact highest point of the native grid
        (:func:`_cell_peaks`); otherwise it is ``elevation_m``, at no extra cost.

    Raises
    ------
    DemError
        The file is missing or unreadable, has no band or no CRS, or holds no data.
    """
    return _load(Path(path), resolution_m, with_native=False)[0]


def load_terrain_and_native(path: str | os.PathLike[str],
                            resolution_m: float | None = None) -> tuple[Terrain, Terrain]:
    """The planning grid of :func:`load_terrain` and the DEM at its native resolution, from
    one read of the file.

    The native grid is what legs are checked against (stitcher, ``check``).  On a coarser
    planning grid it is the one its ``peak_m`` is computed from, so it costs nothing more;
    without ``resolution_m`` both are the same object.  The native grid has no size limit:
    it is the size of the source, already in memory.

    Parameters and errors as :func:`load_terrain`.

    Returns
    -------
    (Terrain, Terrain)
        Planning grid, native grid.
    """
    planning, native = _load(Path(path), resolution_m, with_native=True)
    assert native is not None
    return planning, native


def _load(path: Path, resolution_m: float | None,
          with_native: bool) -> tuple[Terrain, Terrain | None]:
    """:func:`load_terrain`, plus the native grid when ``with_native`` (else None, unless
    it was built for the peaks anyway)."""
    if resolution_m is not None and not (math.isfinite(resolution_m) and resolution_m > 0):
        raise DemError(f"{path}: resolution_m must be a positive number of metres, got {resolution_m}")
    if not path.is_file():
        raise DemError(f"{path}: DEM file not found")
    try:
        with rasterio.open(path) as ds:
            if ds.count < 1:
                raise DemError(f"{path}: the DEM has no raster band")
            if ds.crs is None:
                raise DemError(
                    f"{path}: the DEM has no coordinate reference system; "
                    "assign one (e.g. gdal_edit.py -a_srs EPSG:4326 FILE)"
                )
            src_crs = ds.crs
            src_transform = ds.transform
            band = ds.read(1, masked=True)
            # Packed values and feet: the band's scale/offset and unit say how to get metres.
            scale, offset = ds.scales[0], ds.offsets[0]
            unit = (ds.units[0] or "").strip().lower()
    except rasterio.errors.RasterioError as exc:
        raise DemError(f"{path}: cannot read the DEM ({_first_line(exc)})") from None
    to_metres = _UNIT_M.get(unit)
    if to_metres is None:
        raise DemError(f"{path}: unknown elevation unit {unit!r}; convert the DEM to metres")

    data = np.ma.filled(band.astype(np.float64), np.nan) * (scale * to_metres) + offset * to_metres
    src_valid = ~np.ma.getmaskarray(band) & np.isfinite(data)
    data[~src_valid] = np.nan
    if not src_valid.any():
        raise DemError(f"{path}: every cell of the DEM is nodata")

    rows, cols = data.shape
    if src_crs.is_geographic:
        # 0..360 longitudes (common in global/ocean products): shift to -180..180.
        centre_lon = (src_transform @ (cols / 2, rows / 2))[0]
        if centre_lon > 180.0:
            src_transform = Affine.translation(-360.0, 0.0) @ src_transform
    left, bottom, right, top = rasterio.transform.array_bounds(rows, cols, src_transform)
    (clon,), (clat,) = rasterio.warp.transform(
        src_crs, WGS84, [(left + right) / 2], [(bottom + top) / 2]
    )
    dst_crs = utm_crs(clat, clon)

    source = (data, src_valid, src_transform, src_crs, dst_crs)
    try:
        elevation, valid, transform = _grid(*source, resolution_m)
        peak = native = None
        coarser = resolution_m is not None and resolution_m > (
            _native_cell_m(src_transform, src_crs, dst_crs, data.shape) * (1 + 1e-9))
        if resolution_m is not None and (coarser or with_native):
            # The native grid has no size limit: it is the size of the source in memory.
            native = Terrain(*_grid(*source, None, check_size=False), dst_crs, path)
        if coarser:
            peak = _cell_peaks(native, transform, elevation.shape)
    except DemError as exc:
        raise DemError(f"{path}: {exc}") from None
    if not valid.any():
        raise DemError(f"{path}: no cell of the DEM holds data after reprojection to {dst_crs}")
    terrain = Terrain(elevation, valid, transform, dst_crs, path, peak)
    return terrain, (terrain if resolution_m is None else native)


def _native_cell_m(src_transform: Affine, src_crs: CRS, dst_crs: CRS,
                   shape: tuple[int, int]) -> float:
    """Cell side of the default grid: the source's own, or the square cell of the same area
    as GDAL's suggested output (which keeps about the source cell count)."""
    if _already_on_grid(src_crs, src_transform, dst_crs, None):
        return float(src_transform.a)
    rows, cols = shape
    bounds = rasterio.transform.array_bounds(rows, cols, src_transform)
    t, _, _ = rasterio.warp.calculate_default_transform(src_crs, dst_crs, cols, rows, *bounds)
    return math.sqrt(abs(t.a * t.e))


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


def _grid(
    data: np.ndarray,
    src_valid: np.ndarray,
    src_transform: Affine,
    src_crs: CRS,
    dst_crs: CRS,
    resolution_m: float | None,
    check_size: bool = True,
) -> tuple[np.ndarray, np.ndarray, Affine]:
    """Heights, mask and transform of the source on the square metric grid of ``resolution_m``:
    the source itself if it is that grid, else its heights warped (bilinear over valid cells)
    and its data mask (nearest) to ``dst_crs``."""
    if _already_on_grid(src_crs, src_transform, dst_crs, resolution_m):
        if check_size:
            _check_size(*data.shape, src_transform.a)
        return data, src_valid, src_transform
    rows, cols = data.shape
    bounds = rasterio.transform.array_bounds(rows, cols, src_transform)
    if resolution_m is None:
        resolution_m = _native_cell_m(src_transform, src_crs, dst_crs, data.shape)
    transform, width, height = rasterio.warp.calculate_default_transform(
        src_crs, dst_crs, cols, rows, *bounds, resolution=(resolution_m, resolution_m)
    )
    if check_size:
        _check_size(height, width, resolution_m)
    # XSCALE/YSCALE=1: sample the source bilinearly at each cell centre (a point height, as
    # h(x, y) promises) instead of GDAL's widened, averaging kernel when cells grow.
    elevation = np.full((height, width), np.nan)
    rasterio.warp.reproject(
        data, elevation,
        src_transform=src_transform, src_crs=src_crs, src_nodata=np.nan,
        dst_transform=transform, dst_crs=dst_crs, dst_nodata=np.nan,
        resampling=Resampling.bilinear, XSCALE=1, YSCALE=1,
    )
    # A destination cell is valid iff the source cell under its centre is: GDAL's bilinear
    # kernel renormalises over valid neighbours, so heights next to a hole stay honest.
    mask = np.zeros((height, width), dtype=np.uint8)
    rasterio.warp.reproject(
        src_valid.astype(np.uint8), mask,
        src_transform=src_transform, src_crs=src_crs,
        dst_transform=transform, dst_crs=dst_crs, dst_nodata=0,
        resampling=Resampling.nearest,
    )
    valid = mask.astype(bool) & np.isfinite(elevation)
    return elevation, valid, transform


def _check_size(rows: int, cols: int, cell_m: float) -> None:
    if rows * cols > MAX_CELLS:
        coarser = cell_m * math.sqrt(rows * cols / MAX_CELLS)
        raise DemError(f"a planning grid of {rows} x {cols} cells of {cell_m:.1f} m is too large; "
                       f"set resolution_m to {math.ceil(coarser)} or more")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__

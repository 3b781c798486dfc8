"""Terrain: DEM loading, reprojection, nodata mask, h(x, y) and coordinate transforms."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

from gcs_planner import terrain as terrain_module
from gcs_planner.errors import DemError
from gcs_planner.terrain import Terrain, load_terrain, load_terrain_and_native, utm_crs


def write_tif(path: Path, data: np.ndarray, *, transform, crs="EPSG:4326", nodata=None) -> Path:
    """A one-band GeoTIFF (crs=None writes a CRS-less file)."""
    profile = dict(driver="GTiff", width=data.shape[1], height=data.shape[0], count=1,
                   dtype=data.dtype, transform=transform, nodata=nodata)
    if crs is not None:
        profile["crs"] = crs
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data, 1)
    return path


@pytest.fixture(scope="module")
def jacksboro(repo_root) -> Terrain:
    return load_terrain(repo_root / "dem" / "jacksboro.tif")


# -- h(x, y) on a synthetic grid ------------------------------------------------------------

def test_height_exact_at_centres_and_bilinear_between() -> None:
    z = np.array([[100.0, 110.0, 130.0], [200.0, 220.0, 250.0]])
    t = Terrain.from_array(z, x0_m=1000.0, y0_m=5000.0, cell_m=10.0)
    rows, cols = np.indices(z.shape)
    x, y = t.xy(rows, cols)
    np.testing.assert_array_equal(t.height(x, y), z)
    # Midway between the four upper-left centres, a quarter of the way, and along an edge.
    assert t.height(1010.0, 4990.0) == pytest.approx((100 + 110 + 200 + 220) / 4)
    assert t.height(1007.5, 4992.5) == pytest.approx(
        0.75 * 0.75 * 100 + 0.25 * 0.75 * 110 + 0.75 * 0.25 * 200 + 0.25 * 0.25 * 220)
    assert t.height(1020.0, 4995.0) == pytest.approx(120.0)
    # The outer half cell takes the border values; outside the grid is NaN.
    assert t.height(1001.0, 4999.0) == pytest.approx(100.0)
    assert np.isnan(t.height([999.0, 1031.0, 1015.0], [4990.0, 4990.0, 5001.0])).all()
    assert t.rowcol(1029.9, 4980.1) == (1, 2)
    assert t.bounds == (1000.0, 4980.0, 1030.0, 5000.0)


def test_height_is_nan_where_a_weighted_corner_is_nodata() -> None:
    z = np.full((3, 3), 50.0)
    z[1, 1] = np.nan
    t = Terrain.from_array(z, x0_m=0.0, y0_m=30.0, cell_m=10.0)
    assert not t.valid[1, 1] and t.valid.sum() == 8
    # A valid neighbour's own centre still has a height; anything pulling on the hole has not.
    assert t.height(5.0, 15.0) == 50.0
    assert np.isnan(t.height(5.1, 15.0))
    assert np.isnan(t.height(15.0, 15.0))
    assert t.height(2.0, 28.0) == 50.0  # corner half-cell, away from the hole


def _scalar_height(z: np.ndarray, x0: float, y0: float, cell: float, x: float, y: float) -> float:
    """Reference h(x, y), one point at a time: bilinear over the centres around the point
    (clamped at the border), NaN when a corner of positive weight is nodata."""
    rows, cols = z.shape
    u, v = (x - x0) / cell, (y0 - y) / cell
    if not (0 <= u < cols and 0 <= v < rows):
        return float("nan")
    fc, fr = min(max(u - 0.5, 0.0), cols - 1), min(max(v - 0.5, 0.0), rows - 1)
    c0, r0 = min(int(fc), max(cols - 2, 0)), min(int(fr), max(rows - 2, 0))
    tx, ty = fc - c0, fr - r0
    total = 0.0
    for r, c, w in ((r0, c0, (1 - tx) * (1 - ty)), (r0, c0 + 1, tx * (1 - ty)),
                    (r0 + 1, c0, (1 - tx) * ty), (r0 + 1, c0 + 1, tx * ty)):
        if w > 0:
            total += w * z[min(r, rows - 1), min(c, cols - 1)]
    return total


@pytest.mark.parametrize("shape", [(1, 1), (1, 6), (5, 1), (2, 2), (9, 7)])
def test_height_matches_a_pointwise_reference_with_holes_borders_and_bad_input(shape) -> None:
    rng = np.random.default_rng(sum(shape))
    z = rng.uniform(-20.0, 600.0, shape)
    z[rng.random(shape) < 0.25] = np.nan
    t = Terrain.from_array(z, x0_m=1000.0, y0_m=5000.0, cell_m=30.0)
    rows, cols = shape
    x = np.concatenate([rng.uniform(960.0, 1040.0 + 30 * cols, 3000),
                        [np.nan, np.inf, 1000.0, 1000.0 + 30 * cols, 1015.0]])
    y = np.concatenate([rng.uniform(4960.0 - 30 * rows, 5040.0, 3000),
                        [4990.0, 4990.0, np.nan, 4990.0, 5000.0]])
    expected = [_scalar_height(z, 1000.0, 5000.0, 30.0, a, b) for a, b in zip(x, y)]
    np.testing.assert_allclose(t.height(x, y), expected, rtol=0, atol=1e-9)
    # Repeated calls (the zero-filled grid is built once) and broadcasting keep the results.
    again = t.height(x[:50, None], y[None, :40])
    assert again.shape == (50, 40)
    np.testing.assert_array_equal(again[7], t.height(x[7], y[:40]))


def test_from_array_rejects_non_positive_cells() -> None:
    with pytest.raises(ValueError):
        Terrain.from_array(np.zeros((2, 2)), x0_m=0, y0_m=0, cell_m=0)


# -- loading real files ---------------------------------------------------------------------

def test_projected_square_dem_is_used_cell_for_cell(tmp_path) -> None:
    crs = utm_crs(36.6, -84.3)
    z = (np.arange(20, dtype=np.float32).reshape(4, 5) * 7.0 + 300.0)
    path = write_tif(tmp_path / "utm.tif", z, transform=from_origin(745000, 4060000, 30, 30), crs=crs)
    t = load_terrain(path)
    assert t.shape == (4, 5) and t.cell_m == 30 and t.crs == crs
    x, y = t.xy(2, 3)
    assert (x, y) == (745000 + 3.5 * 30, 4060000 - 2.5 * 30)
    assert t.height(x, y) == z[2, 3]
    assert t.height(x + 15, y) == pytest.approx((z[2, 3] + z[2, 4]) / 2)


def test_geographic_dem_reprojects_without_flip_or_shift(tmp_path) -> None:
    # A plane tilted north-east: any flip, transposition or half-cell shift shows up.
    rows, cols, d = 120, 140, 1 / 1200
    lat = 36.70 - (np.arange(rows) + 0.5) * d
    lon = -84.40 + (np.arange(cols) + 0.5) * d
    plane = lambda la, lo: 500.0 + 4000.0 * (la - 36.6) + 3000.0 * (lo + 84.35)  # noqa: E731
    z = plane(lat[:, None], lon[None, :]).astype(np.float32)
    t = load_terrain(write_tif(tmp_path / "plane.tif", z, transform=from_origin(-84.40, 36.70, d, d)))
    assert t.crs == rasterio.crs.CRS.from_epsg(32616)
    qlat = np.array([36.65, 36.62, 36.67, 36.61])
    qlon = np.array([-84.37, -84.33, -84.31, -84.36])
    h = t.height(*t.to_xy(qlat, qlon))
    np.testing.assert_allclose(h, plane(qlat, qlon), atol=0.1)  # a half-cell shift: 1.8 m


def test_jacksboro_grid_keeps_native_resolution(jacksboro) -> None:
    rows, cols = jacksboro.shape
    # Native: 344 x 403 cells of 3 arc-seconds (about 74 m x 93 m); square cells of the same
    # ground area, plus the nodata margin of the rotated UTM bounding box.
    assert 80 < jacksboro.cell_m < 86
    assert abs(jacksboro.valid.sum() - 344 * 403) < 0.03 * 344 * 403
    assert jacksboro.crs == rasterio.crs.CRS.from_epsg(32616)
    assert 236 <= np.nanmin(jacksboro.elevation_m) and np.nanmax(jacksboro.elevation_m) <= 1076


def test_jacksboro_heights_match_the_source_cells(repo_root, jacksboro) -> None:
    with rasterio.open(repo_root / "dem" / "jacksboro.tif") as ds:
        src = ds.read(1).astype(float)
        r, c = np.unravel_index(np.argmax(src), src.shape)
        rr, cc = np.mgrid[5:339:7, 5:398:7]
        lon, lat = rasterio.transform.xy(ds.transform, rr.ravel(), cc.ravel())
    h = jacksboro.height(*jacksboro.to_xy(np.array(lat), np.array(lon)))
    err = np.abs(h - src[rr.ravel(), cc.ravel()])
    # Resampled from 74 x 93 m to 83 m cells on rugged ground: close, never wild.
    assert np.median(err) < 3.0 and np.percentile(err, 99) < 40.0


def test_round_trip_latlon_metres_latlon_under_a_centimetre(jacksboro) -> None:
    rng = np.random.default_rng(1)
    lat = rng.uniform(36.45, 36.73, 500)
    lon = rng.uniform(-84.41, -84.08, 500)
    x, y = jacksboro.to_xy(lat, lon)
    lat2, lon2 = jacksboro.to_latlon(x, y)
    err_m = np.hypot((lat2 - lat) * 111_000, (lon2 - lon) * 111_000 * np.cos(np.radians(lat)))
    assert err_m.max() < 0.01
    x2, y2 = jacksboro.to_xy(lat2, lon2)
    assert np.hypot(x2 - x, y2 - y).max() < 0.01
    assert np.ndim(jacksboro.to_xy(36.6, -84.3)[0]) == 0


def test_shared_fort_worth_dem_loads(shared_dir) -> None:
    path = shared_dir / "dem" / "fort_worth_hydrosheds.tif"
    with rasterio.open(path) as ds:
        assert ds.crs.is_geographic
    t = load_terrain(path)
    assert t.crs == rasterio.crs.CRS.from_epsg(32614)
    assert 147 - 1 <= np.nanmin(t.elevation_m) and np.nanmax(t.elevation_m) <= 298 + 1
    assert "lat 32.5" in t.describe_extent()


def test_punched_nodata_holes_give_mask_and_nan_heights(shared_dir, tmp_path) -> None:
    src = shared_dir / "dem" / "fort_worth_hydrosheds.tif"
    holed = tmp_path / "holed.tif"
    shutil.copy(src, holed)
    with rasterio.open(holed, "r+") as ds:
        a = ds.read(1)
        a[100:110, 200:215] = ds.nodata
        a[300, 50] = ds.nodata
        ds.write(a, 1)
        hole_lonlat = [ds.xy(105, 207), ds.xy(300, 50)]
        near_lonlat = ds.xy(105, 230)
    t0, t = load_terrain(src), load_terrain(holed)
    lost = t0.valid & ~t.valid
    assert 100 < lost.sum() < 200 and not (t.valid & ~t0.valid).any()
    for lon, lat in hole_lonlat:
        x, y = t.to_xy(lat, lon)
        assert np.isnan(t.height(x, y)) and np.isfinite(t0.height(x, y))
    # The nodata value never leaks into valid cells, and heights away from the holes are kept.
    both = t.valid & t0.valid
    assert np.abs(t.elevation_m - t0.elevation_m)[both].max() < 10.0
    x, y = t.to_xy(near_lonlat[1], near_lonlat[0])
    assert t.height(x, y) == t0.height(x, y)


def test_longitudes_0_to_360_are_normalised(tmp_path) -> None:
    z = np.full((50, 60), 120.0, dtype=np.float32)
    t = load_terrain(write_tif(tmp_path / "pacific.tif", z, transform=from_origin(234.0, 50.0, 1 / 60, 1 / 60)))
    assert t.crs == rasterio.crs.CRS.from_epsg(32610)
    lat, lon = t.to_latlon(*t.xy(*np.array(t.shape) // 2))
    assert lon == pytest.approx(-125.5, abs=0.05) and lat == pytest.approx(49.58, abs=0.05)
    assert t.height(*t.to_xy(49.6, -125.5)) == pytest.approx(120.0)


def test_resolution_sets_square_cells(repo_root) -> None:
    t = load_terrain(repo_root / "dem" / "jacksboro.tif", resolution_m=200)
    assert t.cell_m == 200 and t.transform.e == -200
    assert 150 < t.shape[0] < 170


@pytest.mark.parametrize("case, message", [
    ("missing", "DEM file not found"),
    ("garbage", "cannot read the DEM"),
    ("nocrs", "no coordinate reference system"),
    ("allnodata", "every cell of the DEM is nodata"),
    ("badres", "resolution_m must be a positive"),
])
def test_bad_dem_gives_dem_error_naming_the_file(tmp_path, case, message) -> None:
    path = tmp_path / f"{case}.tif"
    z = np.full((8, 8), 100, dtype=np.int16)
    resolution = None
    if case == "garbage":
        path.write_bytes(b"II*\x00 this is not a GeoTIFF " * 20)
    elif case == "nocrs":
        write_tif(path, z, transform=from_origin(0, 8, 1, 1), crs=None)
    elif case == "allnodata":
        write_tif(path, z, transform=from_origin(-84, 36, 0.001, 0.001), nodata=100)
    elif case == "badres":
        write_tif(path, z, transform=from_origin(-84, 36, 0.001, 0.001))
        resolution = -5.0
    with pytest.raises(DemError, match=message) as info:
        load_terrain(path, resolution)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_fingerprint_changes_with_the_grid(repo_root, jacksboro) -> None:
    again = load_terrain(repo_root / "dem" / "jacksboro.tif")
    coarse = load_terrain(repo_root / "dem" / "jacksboro.tif", resolution_m=150)
    assert again.fingerprint() == jacksboro.fingerprint() != coarse.fingerprint()


def test_feet_scale_and_offset_become_metres(tmp_path) -> None:
    crs = utm_crs(36.6, -84.3)
    z = np.array([[1000, 2000], [3000, 4000]], dtype=np.int16)
    path = write_tif(tmp_path / "ft.tif", z, transform=from_origin(745000, 4060000, 10, 10), crs=crs)
    with rasterio.open(path, "r+") as ds:
        ds.units = ("ft",)
        ds.scales = (0.5,)
        ds.offsets = (100.0,)
    t = load_terrain(path)
    np.testing.assert_allclose(t.elevation_m, (z * 0.5 + 100.0) * 0.3048)
    with rasterio.open(path, "r+") as ds:
        ds.units = ("furlong",)
    with pytest.raises(DemError, match="unknown elevation unit 'furlong'"):
        load_terrain(path)


def test_oversized_grid_asks_for_a_coarser_resolution(repo_root) -> None:
    with pytest.raises(DemError, match=r"jacksboro.tif: a planning grid of .* cells of 5.0 m is too "
                                       r"large; set resolution_m to \d+ or more"):
        load_terrain(repo_root / "dem" / "jacksboro.tif", resolution_m=5.0)


# -- coarse planning grids: the highest ground of each cell ---------------------------------

def test_coarse_grid_keeps_the_peak_its_centre_heights_miss(spike_dem) -> None:
    path, x0, y0 = spike_dem
    native = load_terrain(path)
    assert native.cell_m == 10 and native.peak_m is native.elevation_m
    coarse = load_terrain(path, resolution_m=50)
    assert coarse.shape == (12, 12) and coarse.transform.c == x0 and coarse.transform.f == y0
    # Every centre samples the plain, and so does the grid's bilinear; h(x, y) is the DEM's.
    np.testing.assert_array_equal(coarse.elevation_m, 300.0)
    assert coarse.grid_height(x0 + 305.0, y0 - 275.0) == 300.0  # right over the spike
    assert coarse.height(x0 + 305.0, y0 - 275.0) == pytest.approx(500.0)
    # The peaks do not miss it: its own cell holds it, the western neighbour the 400 m its
    # flank reaches on their shared edge (a centre-in-footprint maximum would miss that).
    expected = np.full((12, 12), 300.0)
    expected[5, 6], expected[5, 5] = 500.0, 400.0
    np.testing.assert_allclose(coarse.peak_m, expected, atol=1e-9)
    assert coarse.fingerprint() != Terrain.from_array(
        coarse.elevation_m, x0_m=x0, y0_m=y0, cell_m=50).fingerprint()


@pytest.mark.parametrize("resolution", [None, 50.0, 5.0])
def test_terrain_and_native_are_those_of_two_loads_from_one_reprojection_each(
        spike_dem, monkeypatch, resolution) -> None:
    path, _, _ = spike_dem
    planning_ref = load_terrain(path, resolution_m=resolution)
    native_ref = load_terrain(path)
    grids = []
    real_grid = terrain_module.Dem._grid
    monkeypatch.setattr(terrain_module.Dem, "_grid",
                        lambda self, res, win: grids.append(res) or real_grid(self, res, win))
    planning, native = load_terrain_and_native(path, resolution)
    assert planning.fingerprint() == planning_ref.fingerprint()
    assert native.fingerprint() == native_ref.fingerprint() and native.path == path
    np.testing.assert_array_equal(planning.peak_m, planning_ref.peak_m)
    # One grid per distinct resolution: the native one built for the peaks is the one returned.
    assert grids == ([None] if resolution is None else [resolution, None])
    assert (planning is native) == (resolution is None)


def test_peaks_are_the_dems_highest_ground_in_each_cell_at_any_resolution(spike_dem) -> None:
    path, x0, y0 = spike_dem
    same = load_terrain(path, resolution_m=10.0)  # the DEM's own grid: its cells are the DEM
    assert same.source is None and same.peak_m is same.elevation_m
    fine = load_terrain(path, resolution_m=5.0)   # between its centres the DEM rises
    assert fine.source is not None
    r, c = fine.rowcol(x0 + 305.0, y0 - 275.0)    # a 5 m cell a quarter of the spike's cell off
    assert fine.peak_m[r, c] == pytest.approx(500.0)
    assert fine.elevation_m[r, c] < 500.0
    plain = np.ones(fine.shape, dtype=bool)
    plain[40:72, 48:76] = False
    np.testing.assert_allclose(fine.peak_m[plain], 300.0)
    flat = np.full((2, 2), 7.0)
    t = Terrain.from_array(flat, x0_m=0, y0_m=0, cell_m=1, peak_m=flat.copy())
    assert t.peak_m is t.elevation_m
    assert t.fingerprint() == Terrain.from_array(flat, x0_m=0, y0_m=0, cell_m=1).fingerprint()


def test_from_array_peaks_never_below_the_heights() -> None:
    z = np.array([[100.0, 200.0], [np.nan, 300.0]])
    t = Terrain.from_array(z, x0_m=0, y0_m=20, cell_m=10, peak_m=[[150.0, 150.0], [900.0, np.nan]])
    np.testing.assert_array_equal(t.peak_m, [[150.0, 200.0], [np.nan, 300.0]])
    with pytest.raises(ValueError, match="same shape"):
        Terrain.from_array(z, x0_m=0, y0_m=20, cell_m=10, peak_m=np.zeros(3))


def test_peaks_are_the_native_maximum_over_a_geographic_dems_cells(repo_root, jacksboro) -> None:
    # 3 arc-second cells (74 m x 93 m) under a 150 m UTM grid: no source footprint lines up.
    coarse = load_terrain(repo_root / "dem" / "jacksboro.tif", resolution_m=150)
    assert coarse.crs == jacksboro.crs
    rng = np.random.default_rng(3)
    rows, cols = np.nonzero(coarse.valid)
    pick = rng.choice(len(rows), 60, replace=False)
    s = np.linspace(0.0, 1.0, 151)  # 1 m sampling of the closed cell, edges included
    for r, c in zip(rows[pick], cols[pick]):
        x = coarse.transform.c + (c + s) * coarse.cell_m
        y = coarse.transform.f - (r + s) * coarse.cell_m
        h = jacksboro.height(x[None, :], y[:, None])
        if not np.isfinite(h).any():
            continue
        dense = np.nanmax(h)
        peak = coarse.peak_m[r, c]
        assert dense <= peak + 1e-9  # never under the native terrain anywhere in the cell
        # ... and no higher than that, unless the cell's own centre sample is higher.
        assert peak - dense < 1.0 or peak == coarse.elevation_m[r, c]
    assert (coarse.peak_m >= coarse.elevation_m)[coarse.valid].all()
    assert np.nanmedian(coarse.peak_m - coarse.elevation_m) > 10.0  # rugged: peaks matter


# -- tiles: one DEM in several files ----------------------------------------------------------

SEAM_BOUNDS_LATLON = (36.40, -84.20, 36.60, -83.85)  # lat0, lon0, lat1, lon1 across 84 W


def _seam_bounds(dem) -> tuple[float, float, float, float]:
    lat0, lon0, lat1, lon1 = SEAM_BOUNDS_LATLON
    x, y = terrain_module.transform_points(terrain_module.WGS84, dem.metric_crs,
                                     np.array([lon0, lon1, lon0, lon1]),
                                     np.array([lat0, lat0, lat1, lat1]))
    return x.min(), y.min(), x.max(), y.max()


def test_srtm_tiles_mosaic_into_the_dem_they_were_cut_from(srtm_tiles) -> None:
    folder, surface = srtm_tiles
    tiles = [folder / "N36W085.hgt", folder / "N36W084.hgt"]
    dem = terrain_module.open_dem(tiles)
    assert dem.paths == tuple(tiles) and dem.shape == (1201, 2401)
    whole = terrain_module.open_dem(folder / "whole.tif")
    bounds = _seam_bounds(dem)
    mosaic, single = load_terrain(tiles, bounds_m=bounds), load_terrain(whole.paths, bounds_m=bounds)
    assert mosaic.crs == single.crs == rasterio.crs.CRS.from_epsg(32617)
    assert mosaic.fingerprint() == single.fingerprint()  # cell for cell, bit for bit
    # ... and that surface is the one written, on both sides of the seam.
    lat = np.array([36.45, 36.5, 36.55, 36.5])
    lon = np.array([-84.1, -84.0005, -83.9, -83.95])
    np.testing.assert_allclose(mosaic.height(*mosaic.to_xy(lat, lon)), surface(lat, lon), atol=25)
    # Listed in the other order, the shared column is the same: the tiles agree there.
    swapped = load_terrain(tiles[::-1], bounds_m=bounds)
    assert swapped.fingerprint() == mosaic.fingerprint()


def test_a_tiles_nodata_is_kept_unless_its_neighbour_has_the_cell(srtm_tiles, tmp_path) -> None:
    folder, _ = srtm_tiles
    n = 1201
    west = np.frombuffer((folder / "N36W085.hgt").read_bytes(), dtype=">i2").reshape(n, n).copy()
    west[600:620, 1100:1120] = -32768   # a void inside the tile
    west[500:510, n - 1] = -32768       # a void on the edge column the east tile also has
    (tmp_path / "N36W085.hgt").write_bytes(west.tobytes())
    shutil.copy(folder / "N36W084.hgt", tmp_path / "N36W084.hgt")
    dem = terrain_module.open_dem([tmp_path / "N36W085.hgt", tmp_path / "N36W084.hgt"])
    t, _ = dem.read(_seam_bounds(dem))
    d = 1 / 1200
    void = t.to_xy(37 - 610 * d, -85 + 1110 * d)
    edge = t.to_xy(37 - 505 * d, -84.0)
    assert np.isnan(t.height(*void)) and not t.valid[t.rowcol(*void)]
    ref = load_terrain(folder / "whole.tif", bounds_m=_seam_bounds(dem))
    assert t.height(*edge) == ref.height(*edge)  # filled from the east tile


@pytest.mark.parametrize("case, message", [
    ("crs", r"are in different CRSs \(EPSG:4326 and EPSG:4269\); reproject them to one"),
    ("resolution", r"have different pixel sizes .*; resample them to one resolution"),
    ("grid", r"are not on one pixel grid \(offset by \+0\.300, \+0\.000 pixels\)"),
    ("overlap", r"overlap with different heights \(7\.0 m apart at lat 36\.5\d+, lon -84\.4\d+\): "
                r"they are not one DEM"),
])
def test_tiles_that_cannot_be_combined_are_named_in_one_line(tmp_path, case, message) -> None:
    d = 0.001
    z = np.full((100, 100), 300, dtype=np.int16)
    a = write_tif(tmp_path / "a.tif", z, transform=from_origin(-84.5, 36.6, d, d))
    kwargs = dict(transform=from_origin(-84.5 + 90 * d, 36.6, d, d))  # 10 columns overlap
    other = z
    if case == "crs":
        kwargs["crs"] = "EPSG:4269"
    elif case == "resolution":
        kwargs["transform"] = from_origin(-84.5 + 90 * d, 36.6, d / 2, d / 2)
    elif case == "grid":
        kwargs["transform"] = from_origin(-84.5 + 90.3 * d, 36.6, d, d)
    else:
        other = z + 7
    b = write_tif(tmp_path / "b.tif", other, **kwargs)
    with pytest.raises(DemError, match=message) as info:
        load_terrain([a, b])
    text = str(info.value)
    assert str(a) in text and str(b) in text and "\n" not in text


def test_a_window_reads_the_cells_of_the_whole_dem_bit_for_bit(repo_root) -> None:
    dem = terrain_module.open_dem(repo_root / "dem" / "jacksboro.tif")
    whole, _ = dem.read()
    transform, shape = dem.lattice()
    x0, y0 = transform.c, transform.f
    window, _ = dem.read((x0 + 100.3 * transform.a, y0 - 230.2 * transform.a,
                          x0 + 211.7 * transform.a, y0 - 140.1 * transform.a))
    assert window.shape == (91, 112) and window.dem is dem
    assert np.array_equal(window.elevation_m, whole.elevation_m[140:231, 100:212], equal_nan=True)
    # The same holds on a coarse planning grid, its peaks included.
    coarse_whole, _ = dem.read(resolution_m=250)
    coarse, native = dem.read(window.bounds, resolution_m=250, with_native=True)
    ct, _ = dem.lattice(250)
    r0, c0 = round((ct.f - coarse.transform.f) / 250), round((coarse.transform.c - ct.c) / 250)
    rows, cols = coarse.shape
    assert np.array_equal(coarse.elevation_m, coarse_whole.elevation_m[r0:r0 + rows, c0:c0 + cols],
                          equal_nan=True)
    np.testing.assert_allclose(coarse.peak_m, coarse_whole.peak_m[r0:r0 + rows, c0:c0 + cols],
                               rtol=0, atol=1e-9)
    assert native.cell_m == whole.cell_m


def test_heights_are_the_sources_bilinear_at_the_cell_centres(repo_root, jacksboro) -> None:
    # An independent bilinear interpolation of the source in lat/lon, at every cell centre.
    from scipy.interpolate import RegularGridInterpolator

    with rasterio.open(repo_root / "dem" / "jacksboro.tif") as ds:
        src = ds.read(1).astype(float)
        t = ds.transform
    lat = t.f + (np.arange(src.shape[0]) + 0.5) * t.e
    lon = t.c + (np.arange(src.shape[1]) + 0.5) * t.a
    interp = RegularGridInterpolator((lat[::-1], lon), src[::-1], bounds_error=False)
    rows, cols = np.nonzero(jacksboro.valid)
    la, lo = jacksboro.to_latlon(*jacksboro.xy(rows, cols))
    inner = (la > lat[-1]) & (la < lat[0]) & (lo > lon[0]) & (lo < lon[-1])
    err = np.abs(interp(np.column_stack([la, lo]))[inner] - jacksboro.elevation_m[rows, cols][inner])
    assert err.max() < 0.005  # GDAL's warper is up to metres off on this terrain

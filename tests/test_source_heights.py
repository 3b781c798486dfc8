"""Limits hold on the DEM's own surface, not on the resampled grid (issue 18, part 6).

The planner works on a UTM grid whose cell centres sample the source DEM; between them a
bilinear of those samples cuts the source's ridges and fills its valleys.  On the issue's
one-arc-second tile a plan that passed every check flew 120.2 m above the source's bilinear
ground (max_agl_m 120).  Here a V valley one source pixel wide puts a resampled-grid floor
metres above the DEM's: the checker and the stitcher must see the DEM's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin
from scipy.interpolate import RegularGridInterpolator

from gcs_planner.checks import VehicleMission, run_checks
from gcs_planner.mission import Mission, Vehicle
from gcs_planner.missionfiles import route_items
from gcs_planner.terrain import load_terrain

D = 1 / 3600  # one arc-second
WEST, NORTH = -84.5, 36.55
VALLEY_COL = 100  # source pixel column of the valley floor


@pytest.fixture(scope="module")
def valley(tmp_path_factory) -> Path:
    """A geographic DEM: a north-south V valley, 20 m of slope per pixel, its floor (400 m)
    on the centres of pixel column 100."""
    cols = np.arange(200)
    z = 400.0 + 20.0 * np.abs(cols - VALLEY_COL)
    z = np.repeat(z[None, :], 160, axis=0).astype(np.float32)
    path = tmp_path_factory.mktemp("valley") / "valley.tif"
    with rasterio.open(path, "w", driver="GTiff", width=200, height=160, count=1,
                       dtype="float32", crs="EPSG:4326", transform=from_origin(WEST, NORTH, D, D)) as ds:
        ds.write(z, 1)
    return path


def source_height(path: Path, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """An independent sampler: scipy's bilinear interpolation of the file's pixel centres."""
    with rasterio.open(path) as ds:
        z = ds.read(1).astype(float)
        t = ds.transform
    la = t.f + (np.arange(z.shape[0]) + 0.5) * t.e
    lo = t.c + (np.arange(z.shape[1]) + 0.5) * t.a
    return RegularGridInterpolator((la[::-1], lo), z[::-1])(np.column_stack([lat, lon]))


class _Wp:
    def __init__(self, lat: float, lon: float, alt: float, ground: float) -> None:
        self.lat_deg, self.lon_deg, self.alt_amsl_m, self.ground_m = lat, lon, alt, ground
        self.task = None


def test_heights_between_cell_centres_are_the_dems(valley) -> None:
    t = load_terrain(valley)
    lat = np.full(400, NORTH - 80.3 * D)
    lon = WEST + np.linspace(60, 140, 400) * D
    x, y = t.to_xy(lat, lon)
    np.testing.assert_allclose(t.height(x, y), source_height(valley, lat, lon), atol=2e-3)
    # The resampled grid's own bilinear misses the floor by metres.
    floor = float(np.min(t.grid_height(x, y)))
    assert floor - 400.0 > 3.0


def test_check_measures_max_agl_over_the_dem_not_the_resampled_grid(valley) -> None:
    t = load_terrain(valley)
    lat = NORTH - 80.3 * D
    lon_a, lon_b = WEST + 70.2 * D, WEST + 130.6 * D
    x, y = t.to_xy(np.full(2000, lat), np.linspace(lon_a, lon_b, 2000))
    grid_floor = float(np.min(t.grid_height(x, y)))
    # Level across the valley at 119.6 m above the resampled grid's floor: 120.5+ m above the DEM.
    z = grid_floor + 119.6
    assert z - 400.0 > 120.4
    home = _Wp(lat, lon_a, z - 100.0, z - 100.0)
    items = route_items([home, _Wp(lat, lon_a, z, z - 100.0), _Wp(lat, lon_b, z, z - 100.0)],
                        frame="amsl", end="none", takeoff_alt_m=100.0)
    vehicle = Vehicle("uav1", lat, lon_a)
    mission = Mission(path=Path("m.yaml"), name="valley", dem_path=valley, alpha=0.5,
                      safety_height_m=40.0, ceiling_amsl_m=None, resolution_m=None,
                      vehicles=(vehicle,), tasks=(), max_agl_m=120.0)
    report = run_checks([VehicleMission("uav1", items, vehicle=vehicle)], t, mission)
    failed = report.failed("max_agl")
    assert failed and failed[0].value == pytest.approx(z - 400.0, abs=0.05)


def test_planned_legs_hold_the_limits_over_the_dem(valley, tmp_path) -> None:
    from gcs_planner.mission import load_mission
    from gcs_planner.pipeline import plan_mission

    lat = NORTH - 80.3 * D
    mission_path = tmp_path / "valley.yaml"
    mission_path.write_text(
        f"name: valley\ndem: {valley}\nsafety_height_m: 60\nmax_agl_m: 120\n"
        f"vehicles:\n  - {{name: uav1, lat: {lat:.8f}, lon: {WEST + 60.2 * D:.8f}}}\n"
        f"tasks:\n  - {{name: east, lat: {lat:.8f}, lon: {WEST + 140.7 * D:.8f}}}\n"
        f"  - {{name: north, lat: {NORTH - 20.4 * D:.8f}, lon: {WEST + 99.7 * D:.8f}}}\n")
    result = plan_mission(load_mission(mission_path), end="land")
    assert result.report.passed, result.report.to_text()
    for route in result.routes:
        wp = route.waypoints
        for a, b in zip(wp[1:-1], wp[2:]):  # the legs after the take-off point
            s = np.linspace(0.0, 1.0, 2001)
            lat = a.lat_deg + s * (b.lat_deg - a.lat_deg)  # fine over a few hundred metres
            lon = a.lon_deg + s * (b.lon_deg - a.lon_deg)
            agl = a.alt_amsl_m + s * (b.alt_amsl_m - a.alt_amsl_m) - source_height(valley, lat, lon)
            assert agl.min() >= 60.0 - 1.0 and agl.max() <= 120.0, route.vehicle.name

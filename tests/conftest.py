"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The project checkout."""
    return ROOT


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` beside the checkout (read-only test data)."""
    if not SHARED.is_dir():
        pytest.skip("../shared is not beside the checkout")
    return SHARED


@pytest.fixture(scope="session")
def make_mission():
    """Factory of a planner-like mission: ``make_mission(n_waypoints, seed=0, vehicle=0)``.

    The items come from :func:`gcs_planner.export.route_items` (home, take-off,
    DO_CHANGE_SPEED, waypoints, RTL) around the Jacksboro demo area, with coordinates at
    full 1e-8 degree and 1 mm resolution so that precision losses show.
    """
    import numpy as np

    from gcs_planner.export import route_items

    class _Wp:
        def __init__(self, lat: float, lon: float, alt: float, ground: float) -> None:
            self.lat_deg, self.lon_deg, self.alt_amsl_m, self.ground_m = lat, lon, alt, ground
            self.task = None

    def make(n_waypoints: int, seed: int = 0, vehicle: int = 0):
        rng = np.random.default_rng(seed * 1000 + vehicle)
        lat0, lon0 = 33.2185 + 0.01 * vehicle, -98.1580
        ground = 320.0 + rng.uniform(0, 40, n_waypoints + 1)
        lats = lat0 + np.cumsum(rng.uniform(-4e-4, 4e-4, n_waypoints + 1))
        lons = lon0 + np.cumsum(rng.uniform(-4e-4, 4e-4, n_waypoints + 1))
        wps = [_Wp(float(a), float(b), float(g + 60.123), float(g))
               for a, b, g in zip(lats, lons, ground)]
        return route_items(wps, frame="relative", end="rtl", speed_mps=12.0)

    return make

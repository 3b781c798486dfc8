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

    The items come from :func:`gcs_planner.missionfiles.route_items` (home, take-off,
    DO_CHANGE_SPEED, waypoints, RTL) around the Jacksboro demo area, with coordinates at
    full 1e-8 degree and 1 mm resolution so that precision losses show.
    """
    import numpy as np

    from gcs_planner.missionfiles import route_items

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


@pytest.fixture(scope="session")
def mavsdk_plan_importer():
    """``import_plan(path, autopilot="ardupilot"|"px4") -> MissionImportData`` via MAVSDK.

    MAVSDK's ``import_qgroundcontrol_mission`` needs a System; one appears when MAVSDK sees
    a heartbeat, which pymavlink encodes and we pass in over a ``raw://`` connection (no
    socket, no vehicle).  For ArduPilot MAVSDK returns plannedHomePosition as item 0.
    """
    import time

    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw import MissionRaw
    from pymavlink.dialects.v20 import common as mav

    autopilots = {"ardupilot": mav.MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": mav.MAV_AUTOPILOT_PX4}
    made: dict[str, tuple] = {}

    def plugin(autopilot: str):
        if autopilot not in made:
            sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
                mavsdk.ComponentType.GROUND_STATION))
            sdk.add_any_connection("raw://")
            enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
            beat = enc.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, autopilots[autopilot],
                                        0, 0, 0).pack(enc)
            deadline = time.monotonic() + 5.0
            while not sdk.system_count() and time.monotonic() < deadline:
                sdk.pass_received_raw_bytes(beat)
                time.sleep(0.01)
            assert sdk.system_count() == 1, "MAVSDK did not discover the fed heartbeat"
            made[autopilot] = (sdk, MissionRaw(sdk.get_systems()[0]))
        return made[autopilot][1]

    def import_plan(path, autopilot: str = "ardupilot"):
        return plugin(autopilot).import_qgroundcontrol_mission(str(path))

    yield import_plan
    for sdk, _ in made.values():
        sdk.destroy()


@pytest.fixture(scope="session")
def spike_dem(tmp_path_factory):
    """A GeoTIFF plain at 300 m (UTM 16N, 60 x 60 cells of 10 m) with one 10 m spike of 500 m.

    On a 50 m planning grid the spike (native row 27, col 30) lies on the line between the
    centres of coarse cells (5, 5) and (5, 6), which both sample 300 m: it is in cell (5, 6)
    and its bilinear flank reaches 400 m on their shared edge.  Returns (path, x0, y0) with
    (x0, y0) the north-west corner in metres.
    """
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    x0, y0 = 740_000.0, 4_060_000.0
    z = np.full((60, 60), 300.0, dtype=np.float32)
    z[27, 30] = 500.0
    path = tmp_path_factory.mktemp("spike") / "spike.tif"
    with rasterio.open(path, "w", driver="GTiff", width=60, height=60, count=1, dtype="float32",
                       crs="EPSG:32616", transform=from_origin(x0, y0, 10.0, 10.0)) as ds:
        ds.write(z, 1)
    return path, x0, y0


@pytest.fixture(scope="session")
def srtm_tiles(tmp_path_factory):
    """Two SRTM 3 arc-second tiles, ``N36W085.hgt`` and ``N36W084.hgt`` (1201 x 1201 cells,
    big-endian int16, sharing their edge column at 84 W as SRTM tiles do), cut from one
    surface of ridges (200 to 900 m), and that surface as one GeoTIFF ``whole.tif`` over both.

    Returns ``(directory, surface)`` where ``surface(lat, lon)`` gives the heights written
    (rounded to whole metres).
    """
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    def surface(lat, lon):
        return np.rint(550 + 250 * np.sin(lat * 40.0) * np.cos(lon * 31.0)
                       + 100 * np.sin((lat + lon) * 97.0))

    n, d = 1201, 1 / 1200
    folder = tmp_path_factory.mktemp("srtm")
    lat = 37.0 - np.arange(n) * d  # .hgt samples are points on whole multiples of d
    for west in (-85, -84):
        lon = west + np.arange(n) * d
        z = surface(lat[:, None], lon[None, :]).astype(">i2")
        (folder / f"N36W0{-west:02d}.hgt").write_bytes(z.tobytes())
    lon = -85 + np.arange(2 * n - 1) * d
    z = surface(lat[:, None], lon[None, :]).astype(np.int16)
    with rasterio.open(folder / "whole.tif", "w", driver="GTiff", width=z.shape[1], height=n,
                       count=1, dtype="int16", crs="EPSG:4326", nodata=-32768,
                       transform=from_origin(-85 - d / 2, 37 + d / 2, d, d)) as ds:
        ds.write(z, 1)
    return folder, surface


@pytest.fixture(scope="session")
def demo_variant(repo_root):
    """``demo_variant(directory, vehicles=2, tasks=None, max_flight_time_s=None)``: the demo
    mission with its first ``vehicles``, the named ``tasks`` (default all), another endurance,
    written into ``directory`` (its DEM named by absolute path); returns the file."""
    import yaml

    def make(directory: Path, vehicles: int, tasks=None, max_flight_time_s=None) -> Path:
        doc = yaml.safe_load((repo_root / "missions/jacksboro_demo.yaml").read_text())
        doc["vehicles"] = doc["vehicles"][:vehicles]
        if tasks is not None:
            doc["tasks"] = [t for t in doc["tasks"] if t["name"] in tasks]
        if max_flight_time_s is not None:
            for v in doc["vehicles"]:
                v["max_flight_time_s"] = max_flight_time_s
        doc["dem"] = str((repo_root / "dem/jacksboro.tif").resolve())
        path = Path(directory) / f"demo{vehicles}.yaml"
        path.write_text(yaml.safe_dump(doc))
        return path

    return make

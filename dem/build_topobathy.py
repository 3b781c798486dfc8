"""Build ``dem/topobathy.tif`` from matplotlib's bundled ``topobathy.npz``.

The sample (used by matplotlib's ``TwoSlopeNorm`` gallery example) is a coastal
topography/bathymetry grid of the Pacific Northwest: the Olympic Mountains, Puget Sound, the
Strait of Juan de Fuca, southern Vancouver Island and the open Pacific.  Its keys:
``topo`` (91 x 120 float32 metres, -1437 .. 2205, row 0 = **south**), ``longitude``
(120 cell centres, degrees **east in 0..360**, 234.02 .. 237.98, uniform 1/30 deg) and
``latitude`` (91 cell centres, 48.02 .. 49.98, ascending).  The latitudes are *not* uniform in
degrees: they are uniform in spherical Mercator northing (this script checks it to 1 % of a
cell), so the grid is georeferenced exactly in Web Mercator (EPSG:3857), not in EPSG:4326.

The planner needs the surface a vehicle flies over, so sea cells (topo <= 0) are written as the
water surface, 0 m; land keeps its height.  Nothing in the sample is nodata.

Run from the project root (needs only the project's own dependencies)::

    python dem/build_topobathy.py            # writes dem/topobathy.tif
    python dem/build_topobathy.py --check    # verifies the committed file matches the source

Output: EPSG:3857 GeoTIFF, int16 metres, north-up, nodata -32768 declared (unused),
DEFLATE-compressed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import rasterio
from matplotlib import cbook
from rasterio.transform import from_origin
from sample_geotiff import run

OUT = Path(__file__).resolve().parent / "topobathy.tif"
EARTH_RADIUS_M = 6378137.0  # the sphere of EPSG:3857


def mercator_northing_m(lat_deg: np.ndarray) -> np.ndarray:
    """Spherical (Web) Mercator northing of latitudes."""
    return EARTH_RADIUS_M * np.log(np.tan(np.pi / 4.0 + np.radians(lat_deg) / 2.0))


def load_sample() -> tuple[np.ndarray, rasterio.Affine]:
    """Surface heights (row 0 = north, sea at 0 m) and their EPSG:3857 geotransform."""
    with cbook.get_sample_data("topobathy.npz") as npz:
        topo = np.asarray(npz["topo"], dtype=np.float64)
        lon = np.asarray(npz["longitude"], dtype=np.float64) - 360.0  # 0..360 -> -180..180
        lat = np.asarray(npz["latitude"], dtype=np.float64)
    if topo.shape != (lat.size, lon.size) or not np.all(np.diff(lat) > 0):
        raise SystemExit(f"unexpected sample layout: topo {topo.shape}, {lat.size} lat, {lon.size} lon")
    x = EARTH_RADIUS_M * np.radians(lon)
    y = mercator_northing_m(lat)
    dx = (x[-1] - x[0]) / (x.size - 1)
    dy = (y[-1] - y[0]) / (y.size - 1)
    # a regular Mercator grid to within float32 rounding of the stored coordinates
    for name, v, step in (("longitude", x, dx), ("latitude", y, dy)):
        err = np.abs(v - (v[0] + step * np.arange(v.size))).max() / step
        if err > 1e-2:
            raise SystemExit(f"sample {name} is not a regular Mercator grid (off by {err:.3f} cell)")
    if not np.all(topo == np.round(topo)):
        raise SystemExit("sample heights are not whole metres; int16 would round them")
    surface = np.maximum(topo[::-1], 0.0).astype(np.int16)  # north first; sea -> water surface
    return surface, from_origin(x[0] - dx / 2.0, y[-1] + dy / 2.0, dx, dy)


def main(argv: list[str] | None = None) -> int:
    return run(__file__, __doc__, OUT, load_sample, "EPSG:3857",
               "matplotlib sample_data/topobathy.npz (Pacific Northwest topography"
               " and bathymetry); sea cells set to the water surface, 0 m", argv)


if __name__ == "__main__":
    sys.exit(main())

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

import argparse
import sys
from pathlib import Path

import numpy as np
import rasterio
from matplotlib import cbook
from rasterio.transform import from_origin

OUT = Path(__file__).resolve().parent / "topobathy.tif"
NODATA = -32768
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


def build(out: Path) -> None:
    """Write the GeoTIFF through a temporary sibling (a failed run leaves no half file)."""
    surface, transform = load_sample()
    rows, cols = surface.shape
    tmp = out.with_name(f".{out.name}.tmp")
    profile = dict(driver="GTiff", width=cols, height=rows, count=1, dtype="int16",
                   crs="EPSG:3857", transform=transform, nodata=NODATA, compress="deflate",
                   predictor=2, zlevel=9)
    with rasterio.open(tmp, "w", **profile) as ds:
        ds.write(surface, 1)
        ds.update_tags(SOURCE="matplotlib sample_data/topobathy.npz (Pacific Northwest topography"
                              " and bathymetry); sea cells set to the water surface, 0 m",
                       BUILT_BY="dem/build_topobathy.py")
        ds.set_band_unit(1, "metre")
    tmp.replace(out)


def check(out: Path) -> bool:
    """True when ``out`` holds exactly the heights and geometry built from the sample."""
    surface, transform = load_sample()
    with rasterio.open(out) as ds:
        return (ds.crs == rasterio.crs.CRS.from_epsg(3857) and ds.nodata == NODATA
                and ds.transform.almost_equals(transform) and np.array_equal(ds.read(1), surface))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help=f"output file (default {OUT.name})")
    parser.add_argument("--check", action="store_true", help="verify the file instead of writing")
    args = parser.parse_args(argv)
    if args.check:
        ok = check(args.out)
        print(f"{args.out}: {'matches' if ok else 'DIFFERS FROM'} the matplotlib sample")
        return 0 if ok else 1
    build(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

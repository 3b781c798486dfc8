"""Build ``dem/jacksboro.tif`` from matplotlib's bundled ``jacksboro_fault_dem.npz``.

The sample is a USGS 3 arc-second DEM of the Jacksboro fault, Tennessee (public domain),
shipped with matplotlib.  Its keys: ``elevation`` (344 x 403 int16 metres, row 0 = north),
``dx``/``dy`` (cell size, degrees), ``xmin``/``xmax`` (west/east edges) and ``ymin``/``ymax``,
where -- despite the names -- ``ymin`` is the *north* edge and ``ymax`` the south edge.

Run from the project root (needs only the project's own dependencies)::

    python dem/build_jacksboro.py            # writes dem/jacksboro.tif
    python dem/build_jacksboro.py --check    # verifies the committed file matches the source

The output is an EPSG:4326 GeoTIFF, int16, nodata -32768 declared (no sample cell uses it),
DEFLATE-compressed with a horizontal predictor.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import rasterio
from matplotlib import cbook
from rasterio.transform import from_origin

OUT = Path(__file__).resolve().parent / "jacksboro.tif"
NODATA = -32768


def load_sample() -> tuple[np.ndarray, rasterio.Affine]:
    """The sample heights (row 0 = north) and their north-up geotransform."""
    with cbook.get_sample_data("jacksboro_fault_dem.npz") as npz:
        elevation = np.asarray(npz["elevation"], dtype=np.int16)
        dx, dy = float(npz["dx"]), float(npz["dy"])
        west, east = float(npz["xmin"]), float(npz["xmax"])
        north, south = float(npz["ymin"]), float(npz["ymax"])  # ymin is the north edge
    rows, cols = elevation.shape
    # The edges must agree with the cell count, or the keys are not what we think they are.
    if not (np.isclose(west + cols * dx, east) and np.isclose(north - rows * dy, south)):
        raise SystemExit(f"unexpected sample geometry: {rows}x{cols}, {west}..{east}, {north}..{south}")
    if (elevation == NODATA).any():
        raise SystemExit(f"the sample uses {NODATA}; pick another nodata value")
    return elevation, from_origin(west, north, dx, dy)


def build(out: Path) -> None:
    """Write the GeoTIFF (through a temporary sibling, so a failed run leaves no half file)."""
    elevation, transform = load_sample()
    rows, cols = elevation.shape
    tmp = out.with_name(f".{out.name}.tmp")
    profile = dict(
        driver="GTiff", width=cols, height=rows, count=1, dtype="int16", crs="EPSG:4326",
        transform=transform, nodata=NODATA, compress="deflate", predictor=2, zlevel=9,
        tiled=False,
    )
    with rasterio.open(tmp, "w", **profile) as ds:
        ds.write(elevation, 1)
        ds.update_tags(
            SOURCE="matplotlib sample_data/jacksboro_fault_dem.npz (USGS 3 arc-second DEM, public domain)",
            BUILT_BY="dem/build_jacksboro.py",
        )
        ds.set_band_unit(1, "metre")
    tmp.replace(out)


def check(out: Path) -> bool:
    """True when ``out`` holds exactly the sample's heights and geometry."""
    elevation, transform = load_sample()
    with rasterio.open(out) as ds:
        ok = (
            ds.crs == rasterio.crs.CRS.from_epsg(4326)
            and ds.nodata == NODATA
            and ds.transform.almost_equals(transform)
            and np.array_equal(ds.read(1), elevation)
        )
    return ok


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

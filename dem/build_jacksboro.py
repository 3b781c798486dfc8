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

import sys
from pathlib import Path

import numpy as np
import rasterio
from matplotlib import cbook
from rasterio.transform import from_origin
from sample_geotiff import run

OUT = Path(__file__).resolve().parent / "jacksboro.tif"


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
    return elevation, from_origin(west, north, dx, dy)


def main(argv: list[str] | None = None) -> int:
    return run(__file__, __doc__, OUT, load_sample, "EPSG:4326",
               "matplotlib sample_data/jacksboro_fault_dem.npz (USGS 3 arc-second DEM, public domain)",
               argv)


if __name__ == "__main__":
    sys.exit(main())

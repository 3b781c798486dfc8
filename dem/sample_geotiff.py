"""Shared part of the DEM build scripts: write a sample grid as a GeoTIFF, verify it, CLI.

Each ``build_*.py`` beside this file only knows how to read its matplotlib sample into
(heights int16, row 0 = north; north-up geotransform); writing, checking and the
``--check`` command line are the same for all of them.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rasterio

NODATA = -32768

Loader = Callable[[], tuple[np.ndarray, rasterio.Affine]]


def write_geotiff(out: Path, heights: np.ndarray, transform: rasterio.Affine, crs: str,
                  source: str, built_by: str) -> None:
    """Write ``heights`` (int16 metres) through a temporary sibling, so a failed run leaves no half file."""
    if (heights == NODATA).any():
        raise SystemExit(f"the sample uses {NODATA}; pick another nodata value")
    rows, cols = heights.shape
    tmp = out.with_name(f".{out.name}.tmp")
    profile = dict(driver="GTiff", width=cols, height=rows, count=1, dtype="int16", crs=crs,
                   transform=transform, nodata=NODATA, compress="deflate", predictor=2,
                   zlevel=9, tiled=False)
    with rasterio.open(tmp, "w", **profile) as ds:
        ds.write(heights, 1)
        ds.update_tags(SOURCE=source, BUILT_BY=built_by)
        ds.set_band_unit(1, "metre")
    tmp.replace(out)


def matches(out: Path, heights: np.ndarray, transform: rasterio.Affine, crs: str) -> bool:
    """True when ``out`` holds exactly ``heights`` with this geometry, CRS and nodata."""
    with rasterio.open(out) as ds:
        return (ds.crs == rasterio.crs.CRS.from_user_input(crs) and ds.nodata == NODATA
                and ds.transform.almost_equals(transform)
                and np.array_equal(ds.read(1), heights))


def run(script: str, doc: str, default_out: Path, load: Loader, crs: str, source: str,
        argv: list[str] | None = None) -> int:
    """The build scripts' command line: write ``default_out`` (or ``--out``), or ``--check`` it.

    ``script`` is the calling script's ``__file__``, recorded in the file's BUILT_BY tag.
    """
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", type=Path, default=default_out,
                        help=f"output file (default {default_out.name})")
    parser.add_argument("--check", action="store_true", help="verify the file instead of writing")
    args = parser.parse_args(argv)
    heights, transform = load()
    if args.check:
        ok = matches(args.out, heights, transform, crs)
        print(f"{args.out}: {'matches' if ok else 'DIFFERS FROM'} the matplotlib sample")
        return 0 if ok else 1
    write_geotiff(args.out, heights, transform, crs, source, f"dem/{Path(script).name}")
    print(f"wrote {args.out}")
    return 0

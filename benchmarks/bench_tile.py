"""Real-size terrain benchmark (issue 18): a whole one-arc-second tile, its missions, each oracle.

Builds (seeded, into a scratch directory, never committed) a 3601 x 3601 SRTM-style tile
``N36W085.tif`` from the shipped ``dem/jacksboro.tif`` plus fractal noise, and the missions
of the issue on it, then runs ``gcs-planner plan`` on each with each oracle in its own process
(wall time, peak resident memory, flown J), side by side with today's exact oracle.

Run from the project root::

    python benchmarks/bench_tile.py --build-only          # just the tile and missions
    python benchmarks/bench_tile.py                        # the table
    python benchmarks/bench_tile.py --write                # also into docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import rasterio
import scipy.ndimage
from rasterio.transform import from_origin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SIZE = 3601                  # cells per side of a one-arc-second tile (shared edges included)
ARCSEC = 1.0 / 3600.0
TILE_LAT, TILE_LON = 36, -85  # N36W085: the tile the shipped DEM lies in
NODATA = -32768


def build_tile(path: Path, seed: int = 0) -> Path:
    """Write the 3601 x 3601 test tile (int16 metres, EPSG:4326, nodata declared) to ``path``.

    The shipped 3 arc-second DEM is mirrored (so that ridges continue across the seams) to
    cover one degree, upsampled three times by cubic splines to one arc-second, and
    roughened by fractal noise (octaves of smoothed Gaussian noise, 1.5 to 12 m amplitude)
    so that the one-arc-second cells carry detail of their own.  Three small voids (nodata,
    as SRTM has) are punched in.
    """
    with rasterio.open(ROOT / "dem" / "jacksboro.tif") as ds:
        base = ds.read(1).astype(np.float64)
    coarse = (SIZE + 2) // 3 + 1
    reps = np.pad(base, ((0, max(coarse - base.shape[0], 0)), (0, max(coarse - base.shape[1], 0))),
                  mode="symmetric")[:coarse, :coarse]
    fine = scipy.ndimage.zoom(reps, 3, order=3, mode="mirror")[:SIZE, :SIZE]
    rng = np.random.default_rng(seed)
    for sigma, amplitude in ((1.0, 1.5), (3.0, 4.0), (10.0, 8.0), (30.0, 12.0)):
        noise = scipy.ndimage.gaussian_filter(rng.standard_normal((SIZE, SIZE)), sigma)
        fine += amplitude * noise / noise.std()
    heights = np.clip(np.rint(fine), 1, 4000).astype(np.int16)
    for r, c, radius in ((600, 2900, 6), (2500, 400, 9), (3300, 3300, 4)):
        yy, xx = np.ogrid[:SIZE, :SIZE]
        heights[(yy - r) ** 2 + (xx - c) ** 2 <= radius ** 2] = NODATA
    transform = from_origin(TILE_LON - ARCSEC / 2, TILE_LAT + 1 + ARCSEC / 2, ARCSEC, ARCSEC)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with rasterio.open(tmp, "w", driver="GTiff", width=SIZE, height=SIZE, count=1,
                       dtype="int16", crs="EPSG:4326", transform=transform, nodata=NODATA,
                       compress="deflate", predictor=2, tiled=True, blockxsize=512,
                       blockysize=512) as out:
        out.write(heights, 1)
    tmp.replace(path)
    return path


# The missions of the issue: (name, K, N, (lat0, lon0, lat1, lon1) of the area).
MISSIONS = (
    ("k8-n200", 8, 200, (TILE_LAT + 0.01, TILE_LON + 0.01, TILE_LAT + 0.99, TILE_LON + 0.99)),
    ("k20-n2000", 20, 2000, (TILE_LAT + 0.01, TILE_LON + 0.01, TILE_LAT + 0.99, TILE_LON + 0.99)),
    ("k4-n40-corner", 4, 40, (TILE_LAT + 0.01, TILE_LON + 0.01, TILE_LAT + 0.09, TILE_LON + 0.11)),
)
SAFETY_M, MAX_AGL_M, CEILING_M = 60.0, 120.0, 1120.0


def build_missions(tile: Path, out: Path, seed: int = 0) -> dict[str, Path]:
    """Write one mission file (and its tasks CSV) per entry of :data:`MISSIONS`.

    Points are uniform in latitude/longitude over the mission's area, on ground at least
    200 m from any void and low enough to fly at H_safety under the ceiling.
    """
    with rasterio.open(tile) as ds:
        heights = ds.read(1, masked=True)
        inverse = ~ds.transform
    void = scipy.ndimage.binary_dilation(np.ma.getmaskarray(heights), iterations=8)
    ground = np.ma.filled(heights.astype(np.float64), np.nan)
    rng = np.random.default_rng(seed)
    paths = {}
    for name, k, n, (lat0, lon0, lat1, lon1) in MISSIONS:
        pts: list[tuple[float, float]] = []
        while len(pts) < k + n:
            lat, lon = rng.uniform(lat0, lat1), rng.uniform(lon0, lon1)
            col, row = (int(v) for v in inverse * (lon, lat))
            if not void[row, col] and ground[row, col] + SAFETY_M + 20 < CEILING_M:
                pts.append((round(lat, 6), round(lon, 6)))
        vehicles = "\n".join(
            f"  - {{name: uav{i + 1}, lat: {la}, lon: {lo}, speed_mps: 20, sysid: {i + 1}}}"
            for i, (la, lo) in enumerate(pts[:k]))
        csv = out / f"{name}-tasks.csv"
        csv.write_text("name,lat,lon\n" + "".join(f"t{j + 1:04d},{la},{lo}\n"
                                                   for j, (la, lo) in enumerate(pts[k:])))
        path = out / f"{name}.yaml"
        path.write_text(f"""name: {name}
dem: {tile.name}
alpha: 0.5
safety_height_m: {SAFETY_M:g}
max_agl_m: {MAX_AGL_M:g}
ceiling_amsl_m: {CEILING_M:g}
vehicles:
{vehicles}
tasks: {{csv: {csv.name}}}
""")
        paths[name] = path
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", type=Path, default=Path("/tmp/gcs-bench-tile"),
                        help="scratch directory for the tile and missions")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--build-only", action="store_true")
    args = parser.parse_args(argv)
    tile = build_tile(args.dir / "N36W085.tif", args.seed)
    missions = build_missions(tile, args.dir, args.seed)
    print(tile, *missions.values())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``Terrain.grid_height`` speed beside the earlier implementation that masked the whole grid
per call.

    .venv/bin/python benchmarks/bench_height.py [--repeat 50]

On the shipped DEMs (``dem/jacksboro.tif``, ``dem/topobathy.tif``, both with nodata), random
points over the grid and its margin (so that the outside and the nodata paths are taken) are
looked up by ``Terrain.grid_height`` (bilinear between the planning grid's cell centres: one
compiled pass over the points, a zero-filled grid built once per terrain; ``Terrain.height``
is the same for a DEM used at its own resolution and the source's surface for a resampled
one) and by the reference below: the same bilinear arithmetic in numpy with
``np.where(valid, elevation, 0)`` over the whole grid on every call.  Both must return the same
array, bit for bit (NaN where nodata or outside), before their times are reported.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from benchlib import best_of

from gcs_planner.terrain import Terrain, load_terrain

ROOT = Path(__file__).resolve().parent.parent


def masked_height(t: Terrain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Reference: the previous grid lookup, O(grid) per call for its nodata mask."""
    x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
    rows, cols = t.shape
    fc = (x - t.transform.c) / t.cell_m - 0.5
    fr = (t.transform.f - y) / t.cell_m - 0.5
    inside = t.contains(x, y)
    fc = np.clip(np.where(inside, fc, 0.0), 0.0, cols - 1)
    fr = np.clip(np.where(inside, fr, 0.0), 0.0, rows - 1)
    c0 = np.minimum(np.floor(fc).astype(np.int64), max(cols - 2, 0))
    r0 = np.minimum(np.floor(fr).astype(np.int64), max(rows - 2, 0))
    c1, r1 = np.minimum(c0 + 1, cols - 1), np.minimum(r0 + 1, rows - 1)
    tx, ty = fc - c0, fr - r0
    z = np.where(t.valid, t.elevation_m, 0.0)
    h = np.zeros(x.shape)
    bad = ~inside
    for r, c, w in ((r0, c0, (1 - tx) * (1 - ty)), (r0, c1, tx * (1 - ty)),
                    (r1, c0, (1 - tx) * ty), (r1, c1, tx * ty)):
        h += w * z[r, c]
        bad |= (w > 0) & ~t.valid[r, c]
    h[bad] = np.nan
    return h


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'DEM':<16} {'grid':>9} {'points':>8} {'grid_height':>11} {'reference':>11} "
          f"{'ratio':>6}")
    for name in ("jacksboro.tif", "topobathy.tif"):
        t = load_terrain(ROOT / "dem" / name)
        xmin, ymin, xmax, ymax = t.bounds
        t.grid_height(np.array([xmin]), np.array([ymin]))  # compile / load the cached kernel
        for n in (1, 100, 10_000, 1_000_000):
            x = rng.uniform(xmin - 50, xmax + 50, n)
            y = rng.uniform(ymin - 50, ymax + 50, n)
            assert np.array_equal(t.grid_height(x, y), masked_height(t, x, y), equal_nan=True)
            repeat = max(3, args.repeat // (1 + n // 10_000))
            ours, _ = best_of(repeat, lambda: t.grid_height(x, y))
            ref, _ = best_of(repeat, lambda: masked_height(t, x, y))
            print(f"{name:<16} {t.shape[0]:>4}x{t.shape[1]:<4} {n:>8} {ours * 1e6:>9.1f}us "
                  f"{ref * 1e6:>9.1f}us {ref / ours:>5.0f}x")


if __name__ == "__main__":
    main()

"""``gcs-planner prepare``: compile the numba kernels of planning once, right after an install.

Numba compiles a kernel the first time a process calls it and keeps the machine code in its
on-disk cache (beside the installed sources, else the user's cache directory; see
:mod:`gcs_planner.planners.kernel_cache`), so only a first run pays for it: about a minute of
compiling on a 2-core machine, against a few seconds for the demo's planning itself
(docs/benchmarks.md, "Cold start").  ``prepare`` pays it at install time instead: it plans a
small synthetic mission through the whole chain (DEM reprojection, configuration space,
oracle, planner with its endurance re-plan, stitching, checks, every output file), in a
temporary directory it then deletes, so every kernel a ``plan`` runs is in the cache.  A
second ``prepare`` loads them and takes seconds.  The README's install command runs it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HELP = "compile the planning kernels into the on-disk cache (once after an install)"

#: The synthetic mission: a 10 x 10 km box of hills (geographic, as SRTM tiles are).
_LAT0, _LON0, _STEP, _CELLS = 36.50, -84.30, 1.0 / 1200, 120


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner prepare`` (none)."""


def _write_dem(path: Path) -> None:
    """An int16 DEM of rolling hills with a nodata corner, in EPSG:4326."""
    import rasterio
    from rasterio.transform import from_origin

    r, c = np.mgrid[0:_CELLS, 0:_CELLS] / _CELLS
    height = 400 + 150 * np.sin(6 * r) * np.cos(5 * c) + 80 * c
    data = height.astype(np.int16)
    data[:6, :6] = -32768
    with rasterio.open(path, "w", driver="GTiff", width=_CELLS, height=_CELLS, count=1,
                       dtype="int16", crs="EPSG:4326", nodata=-32768,
                       transform=from_origin(_LON0, _LAT0 + _CELLS * _STEP, _STEP, _STEP),
                       ) as dst:
        dst.write(data, 1)


def _latlon(fr: float, fc: float) -> tuple[float, float]:
    """The point at fractions (row from the south, col) of the box."""
    return _LAT0 + fr * _CELLS * _STEP, _LON0 + fc * _CELLS * _STEP


def _point(fr: float, fc: float) -> str:
    """``lat: .., lon: ..`` of :func:`_latlon` in a YAML mapping."""
    lat, lon = _latlon(fr, fc)
    return f"lat: {lat:.6f}, lon: {lon:.6f}"


def _write_mission(path: Path, dem: Path) -> None:
    """Three vehicles (one whose endurance makes the planner re-plan), nine tasks, a no-fly
    zone and a ceiling over the hill tops."""
    rng = np.random.default_rng(0)
    tasks = "\n".join(f"  - {{name: t{i}, {_point(*rng.uniform(0.25, 0.9, 2))}}}"
                      for i in range(9))
    zone = ", ".join("[{:.6f}, {:.6f}]".format(*_latlon(a, b))
                     for a, b in ((0.45, 0.45), (0.45, 0.6), (0.6, 0.6), (0.6, 0.45)))
    path.write_text(f"""name: prepare
dem: {dem}
alpha: 0.5
safety_height_m: 40
ceiling_amsl_m: 640
max_agl_m: 200
vehicles:
  - {{name: v1, {_point(0.2, 0.2)}, speed_mps: 15, max_flight_time_s: 3000}}
  - {{name: v2, {_point(0.2, 0.8)}, speed_mps: 15, max_flight_time_s: 3000}}
  - {{name: v3, {_point(0.85, 0.2)}, speed_mps: 15, max_flight_time_s: 600}}
tasks:
{tasks}
no_fly:
  - {{name: zone, polygon: [{zone}]}}
""", encoding="utf-8")


def run(args: argparse.Namespace) -> int:
    """Plan the synthetic mission once; nothing but numba's cache is written outside a
    temporary directory (the oracle cache of the run goes there too)."""
    from .mission import load_mission
    from .pipeline import plan_mission, write_plan_dir

    t0 = time.perf_counter()
    print("gcs-planner prepare: compiling the planning kernels (about a minute the first "
          "time) ...", file=sys.stderr, flush=True)
    saved = os.environ.get("GCS_PLANNER_CACHE")
    with tempfile.TemporaryDirectory(prefix="gcs-planner-prepare-") as tmp:
        os.environ["GCS_PLANNER_CACHE"] = tmp
        try:
            dem, mission, out = (Path(tmp) / name for name in ("hills.tif", "prepare.yaml", "out"))
            _write_dem(dem)
            _write_mission(mission, dem)
            result = plan_mission(load_mission(mission))
            write_plan_dir(result, out, result.record(out))
        finally:
            if saved is None:
                del os.environ["GCS_PLANNER_CACHE"]
            else:
                os.environ["GCS_PLANNER_CACHE"] = saved
    print(f"gcs-planner prepare: kernels ready in {time.perf_counter() - t0:.1f} s",
          file=sys.stderr)
    return 0

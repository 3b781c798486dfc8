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
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rasterio
import scipy.ndimage
from rasterio.transform import from_origin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchlib import CHILD_PEAK_KB, write_section  # noqa: E402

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


SECTION = "## Real-size terrain (issue 18)"
# (mission, --oracle, planner, label) of the plans run, in order; the exact rows are the
# reference of J.  Planner "default": plan's default search (issue 17: Algorithm 1, then an
# iteration-budget ILS); "alg1": --time-limit 0, the paper's Algorithm 1 alone (plan's
# default when issue 18 was measured).  A label with "cached" reuses the oracle cache of the
# row before it (the same D; its times are not the oracle's).
RUNS = (
    ("k8-n200", "exact", "alg1", "exact (every pair)"),
    ("k8-n200", "exact", "default", "exact (every pair, D cached)"),
    ("k8-n200", "auto", "alg1", "auto (coarse)"),
    ("k8-n200", "auto", "default", "auto (coarse)"),
    ("k20-n2000", "auto", "alg1", "auto (coarse)"),
    ("k20-n2000", "auto", "default", "auto (coarse)"),
    ("k4-n40-corner", "auto", "alg1", "auto (exact, window)"),
)
PLANNER_ARGS = {"default": (), "alg1": ("--time-limit", "0"), "before": ()}


@dataclass
class Run:
    """One ``gcs-planner plan`` in its own process."""

    mission: str
    label: str
    planner: str
    code: str
    wall_s: float
    peak_gb: float
    J: float | None
    timings: dict[str, float]
    max_agl_m: float
    min_clearance_m: float
    grid: str


def plan(mission: Path, out: Path, oracle: str | None, pythonpath: Path, cache: Path,
         extra: Sequence[str] = (), keep_cache: bool = False,
         ) -> tuple[float, float, dict[str, Any] | None, str]:
    """Run ``gcs-planner plan`` in a child process: (wall s, peak RSS GB, plan.json, log);
    the oracle cache ``cache`` is emptied first unless ``keep_cache``."""
    env = dict(os.environ, PYTHONPATH=str(pythonpath), GCS_PLANNER_CACHE=str(cache),
               GCS_PLANNER_PROGRESS="0")
    if not keep_cache:
        shutil.rmtree(cache, ignore_errors=True)
    argv = ["gcs-planner", "plan", str(mission), "--out", str(out), "--force",
            *(["--oracle", oracle] if oracle else []), *extra]
    # The child reports its own peak RSS as it exits (whatever the exit code).
    runner = ("import runpy, sys\n"
              f"sys.argv = {argv!r}\n"
              "try:\n    runpy.run_module('gcs_planner', run_name='__main__')\n"
              f"finally:\n    print('PEAK_RSS_KB', {CHILD_PEAK_KB}, file=sys.stderr)\n")
    t0 = time.perf_counter()
    # -P: the code tree comes from PYTHONPATH, not from the working directory.
    child = subprocess.run([sys.executable, "-P", "-c", runner], env=env, capture_output=True,
                           text=True, check=False)
    wall = time.perf_counter() - t0
    log = child.stdout + child.stderr
    peak = max((int(line.split()[1]) for line in log.splitlines()
                if line.startswith("PEAK_RSS_KB")), default=0) / 1e6
    doc = json.loads((out / "plan.json").read_text()) if (out / "plan.json").is_file() else None
    return wall, peak, doc, log


def source_extremes(out: Path, doc: dict[str, Any], tile: Path) -> tuple[float, float]:
    """Max AGL and min clearance of every written leg over the source tile's own bilinear
    ground (scipy, sampled every metre): the issue's independent sampler."""
    from scipy.interpolate import RegularGridInterpolator

    from gcs_planner.missionfiles import read_waypoints
    from gcs_planner.terrain import WGS84, transform_points, utm_crs

    with rasterio.open(tile) as ds:
        z = ds.read(1, masked=True).astype(float).filled(np.nan)
        t = ds.transform
    lat = t.f + (np.arange(z.shape[0]) + 0.5) * t.e
    lon = t.c + (np.arange(z.shape[1]) + 0.5) * t.a
    ground = RegularGridInterpolator((lat[::-1], lon), z[::-1], bounds_error=False)
    utm = utm_crs(TILE_LAT + 0.5, TILE_LON + 0.5)
    hi, lo = -np.inf, np.inf
    for v in doc["vehicles"]:
        items = read_waypoints(out / v["waypoints"]).items
        home = items[0].alt_m
        wps = [(it.lat_deg, it.lon_deg, it.alt_m + home) for it in items[1:]
               if it.command == 16]
        for (la0, lo0, z0), (la1, lo1, z1) in zip(wps[:-1], wps[1:]):
            (x0, x1), (y0, y1) = transform_points(WGS84, utm, np.array([lo0, lo1]),
                                                  np.array([la0, la1]))
            s = np.linspace(0.0, 1.0, max(int(np.hypot(x1 - x0, y1 - y0)), 2) + 1)
            lon_s, lat_s = transform_points(utm, WGS84, x0 + s * (x1 - x0),
                                            y0 + s * (y1 - y0))
            agl = z0 + s * (z1 - z0) - ground(np.column_stack([lat_s, lon_s]))
            hi, lo = max(hi, float(np.nanmax(agl))), min(lo, float(np.nanmin(agl)))
    return hi, lo


def _warm(*args: Any, **kwargs: Any) -> None:
    """Compile a worker's kernels (an oracle's worker-local state does not pickle back)."""
    from gcs_planner.oracle import compute_oracle

    compute_oracle(*args, **kwargs)


def dask_scaling(mission_path: Path, workers: Sequence[int]) -> list[tuple[str, float]]:
    """Seconds of the coarse oracle's searches of a mission: local threads, then a
    LocalCluster (127.0.0.1, one thread per worker process) of each size; D compared."""
    import distributed

    from gcs_planner.area import AreaOfInterest
    from gcs_planner.mission import load_mission, locate_points, no_fly_xy
    from gcs_planner.oracle import compute_oracle
    from gcs_planner.space import build_space
    from gcs_planner.terrain import open_dem

    mission = load_mission(mission_path)
    terrain, _ = AreaOfInterest(open_dem(mission.dem_files), mission).read(None)
    space = build_space(terrain, safety_height_m=mission.safety_height_m,
                        no_fly=no_fly_xy(mission, terrain), ceiling_amsl_m=mission.ceiling_amsl_m)
    pts, names = locate_points(mission, terrain, space)
    compute_oracle(space, pts[:3], names[:3], cache=False, method="coarse", progress=False)
    t0 = time.perf_counter()
    local = compute_oracle(space, pts, names, cache=False, method="coarse", progress=False)
    out = [(f"local threads ({os.cpu_count()})", time.perf_counter() - t0)]
    for n in workers:
        with distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                      host="127.0.0.1", dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            client.run(_warm, space, pts[:3], names[:3], cache=False, method="coarse",
                       progress=False)  # workers load the kernels first
            t0 = time.perf_counter()
            remote = compute_oracle(space, pts, names, cache=False, method="coarse",
                                    progress=False, scheduler=client)
            out.append((f"Dask, {n} worker{'s' if n > 1 else ''}", time.perf_counter() - t0))
        assert np.array_equal(remote.dist, local.dist), "D differs on the cluster"
    return out


def table(runs: Sequence[Run], scaling: Sequence[tuple[str, float]], header: str) -> str:
    lines = [header, "",
             "| mission | oracle | planner | code | window (cells) | plan wall [s] "
             "| peak RSS [GB] | load / oracle / solve / stitch / checks [s] | J [m] "
             "| J vs exact | max AGL / min clearance over the source [m] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    ref = {(r.mission, r.planner): r.J for r in runs
           if r.label.startswith("exact") and r.code == "this"}
    ref.update({(r.mission, "before"): ref.get((r.mission, "alg1")) for r in runs})
    for r in runs:
        t = r.timings
        stages = " / ".join(f"{t.get(k, float('nan')):.1f}"
                            for k in ("load", "oracle", "solve", "stitch", "checks"))
        base = ref.get((r.mission, r.planner))
        vs = f"{r.J / base - 1:+.3%}" if r.J and base else "-"
        lines.append(f"| {r.mission} | {r.label} | {r.planner} | {r.code} | {r.grid} | "
                     f"{r.wall_s:.1f} | "
                     f"{r.peak_gb:.2f} | {stages} | {r.J:.0f} | {vs} | "
                     f"{r.max_agl_m:.2f} / {r.min_clearance_m:.2f} |")
    if scaling:
        lines += ["", "Coarse-oracle searches of k20-n2000 (2,019 searches; D identical, "
                  "bit for bit, on the cluster):", "",
                  "| where | seconds |", "|---|---|"]
        lines += [f"| {name} | {sec:.1f} |" for name, sec in scaling]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", type=Path, default=Path("/tmp/gcs-bench-tile"),
                        help="scratch directory for the tile and missions")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--build-only", action="store_true")
    parser.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                        help="a checkout of the code before issue 18 (git archive REV): its "
                             "exact oracle and whole-tile read run too, as the issue measured")
    parser.add_argument("--only", nargs="*", default=None, help="missions to run (default all)")
    parser.add_argument("--code", choices=("this", "before"), default=None,
                        help="run only this code tree's plans (default both)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask scaling runs")
    parser.add_argument("--write", action="store_true", help="update docs/benchmarks.md")
    args = parser.parse_args(argv)
    tile = build_tile(args.dir / "N36W085.tif", args.seed)
    missions = build_missions(tile, args.dir, args.seed)
    print(tile, *missions.values(), file=sys.stderr)
    if args.build_only:
        return 0
    load0 = os.getloadavg()[0]
    runs: list[Run] = []
    todo = [(m, o, p, lab, "this", ROOT) for m, o, p, lab in RUNS]
    if args.baseline is not None:
        todo += [("k8-n200", None, "before", "exact (every pair)", "before", args.baseline),
                 ("k4-n40-corner", None, "before", "exact (whole tile)", "before", args.baseline)]
    todo = [t for t in todo if args.code in (None, t[4]) and (not args.only or t[0] in args.only)]
    # Warm the numba caches of both code trees (compiling is once per install, not per plan),
    # this code's coarse-oracle and A* kernels too.
    for code_dir in {c for *_, c in todo}:
        plan(missions["k4-n40-corner"], args.dir / "warm", None, code_dir, args.dir / "cache")
        if code_dir == ROOT:
            plan(missions["k4-n40-corner"], args.dir / "warm", "coarse", ROOT, args.dir / "cache")
    for name, oracle, planner, label, code, code_dir in todo:
        out = args.dir / f"out-{name}-{oracle}-{planner}-{code}"
        wall, peak, doc, log = plan(missions[name], out, oracle, code_dir, args.dir / "cache",
                                    PLANNER_ARGS[planner], keep_cache="cached" in label)
        if doc is None:
            raise SystemExit(f"plan {name} --oracle {oracle} ({code}) failed:\n{log[-2000:]}")
        hi, lo = source_extremes(out, doc, tile)
        grid = next((line.split(" on Terrain(")[1].split(" cells")[0].split(", ")[-1]
                     for line in log.splitlines() if " on Terrain(" in line), "?")
        runs.append(Run(name, label, planner, code, wall, peak, doc.get("J"),
                        doc.get("timings_s", {}), hi, lo, grid))
        print(runs[-1], file=sys.stderr)
    scaling = [] if args.no_dask else dask_scaling(missions["k20-n2000"], (1, 2))
    cmd = "python benchmarks/bench_tile.py " + " ".join(argv if argv is not None else sys.argv[1:])
    header = "\n".join([
        f"`{cmd.strip()}` on {platform.machine()} with {os.cpu_count()} cores "
        f"({time.strftime('%Y-%m-%d')}; load average {load0:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end: other sessions were working).",
        "",
        f"The test tile `N36W085.tif` ({SIZE} x {SIZE} cells of one arc-second, int16, three "
        "nodata voids) is the shipped `dem/jacksboro.tif` mirrored over one degree, upsampled "
        "by cubic splines and roughened by fractal noise (seed "
        f"{args.seed}); it is built in the scratch directory, not committed.  Missions: "
        "points uniform in latitude/longitude, H_safety 60 m, max AGL 120 m, ceiling "
        "1120 m AMSL, vehicles at 20 m/s; planner 'default' is plan's default search, 'alg1' "
        "`--time-limit 0` (the paper's Algorithm 1 alone, plan's default when the issue was "
        "measured; 'before' rows ran that too); the 10 km corner mission "
        "(k4-n40-corner) in the tile's south-west corner.  Each plan is one `gcs-planner "
        "plan` process (wall time and peak RSS of that process, numba caches warm, oracle "
        "cache empty but in the 'D cached' row).  J of a coarse-oracle plan is that of the exact fine-grid paths it "
        "flies; 'J vs exact' compares it with the plan of the exact oracle in this run.  The "
        "last column re-measures every written leg over the source tile's own bilinear "
        "ground with scipy, every metre (limits 120 m / 59 m).  'before' rows: the code "
        "before issue 18, in the same run.",
    ])
    text = table(runs, scaling, header)
    print(text)
    if args.write:
        write_section(SECTION, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark of the GIS mission inputs against the same mission written inline in YAML.

Loads one mission (``load_mission``: read, transform, validate) whose tasks are N points and
whose no-fly zones are Z polygons with a hole each, from each GIS format, beside the same
tasks and zones as inline YAML lists (the reference, measured in the same run), plus the
one-off cost of importing the reader (pyogrio, shapely).

Run from the project root::

    python benchmarks/bench_gis.py                  # N = 10 000 tasks, Z = 200 zones
    python benchmarks/bench_gis.py --tasks 1000 --zones 50 --repeat 3
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchlib import best_of  # noqa: E402

from gcs_planner.mission import load_mission  # noqa: E402

DEM = ROOT / "dem" / "jacksboro.tif"
LAT0, LON0, SPAN = 36.46, -84.40, 0.25   # inside the shipped DEM


def _write_inputs(d: Path, n_tasks: int, n_zones: int) -> dict[str, dict]:
    """The task and zone files of every format; returns mission sections per label."""
    import pyogrio.raw
    import shapely
    from rasterio.warp import transform

    rng = np.random.default_rng(0)
    lat = LAT0 + rng.random(n_tasks) * SPAN
    lon = LON0 + rng.random(n_tasks) * SPAN
    names = np.array([f"t{i:05d}" for i in range(n_tasks)], dtype=object)
    pts = shapely.points(lon, lat)
    zones = []
    for k in range(n_zones):
        c = (LON0 + rng.random() * SPAN, LAT0 + rng.random() * SPAN)
        outer = shapely.Point(c).buffer(0.004, quad_segs=16)
        hole = shapely.Point(c).buffer(0.0015, quad_segs=4)
        zones.append(shapely.Polygon(outer.exterior.coords, [hole.exterior.coords]))
    znames = np.array([f"z{k}" for k in range(n_zones)], dtype=object)

    def ogr(path, geoms, fields, driver, crs="EPSG:4326", gtype="Point"):
        pyogrio.raw.write(path, shapely.to_wkb(geoms), [fields], ["name"], driver=driver,
                          crs=crs, geometry_type=gtype)

    out: dict[str, dict] = {}
    for ext, driver in (("geojson", "GeoJSON"), ("gpkg", "GPKG"), ("kml", "LIBKML")):
        ogr(d / f"tasks.{ext}", pts, names, driver)
        out[f"tasks {ext}"] = {"tasks": {"file": f"tasks.{ext}"}}
    with zipfile.ZipFile(d / "tasks.kmz", "w", zipfile.ZIP_DEFLATED) as z:
        z.write(d / "tasks.kml", "doc.kml")
    out["tasks kmz"] = {"tasks": {"file": "tasks.kmz"}}
    x, y = transform("EPSG:4326", "EPSG:32616", lon, lat)
    ogr(d / "tasks.shp", shapely.points(x, y), names, "ESRI Shapefile", crs="EPSG:32616")
    out["tasks shp (UTM 16N)"] = {"tasks": {"file": "tasks.shp"}}
    (d / "tasks.csv").write_text("name,lat,lon\n" + "".join(
        f"{n},{a:.10f},{o:.10f}\n" for n, a, o in zip(names, lat, lon)))
    out["tasks csv (GDAL)"] = {"tasks": {"file": "tasks.csv"}}
    out["tasks csv (csv:)"] = {"tasks": {"csv": "tasks.csv"}}
    out["tasks inline YAML"] = {"tasks": [{"name": n, "lat": float(a), "lon": float(o)}
                                          for n, a, o in zip(names, lat, lon)]}
    for ext, driver in (("geojson", "GeoJSON"), ("gpkg", "GPKG")):
        ogr(d / f"zones.{ext}", np.array(zones, dtype=object), znames, driver, gtype="Polygon")
        out[f"zones {ext}"] = {"no_fly": {"file": f"zones.{ext}"}}
    out["zones inline YAML"] = {"no_fly": [
        {"name": str(zn), "polygon": [[y_, x_] for x_, y_ in z.exterior.coords[:-1]],
         "holes": [[[y_, x_] for x_, y_ in z.interiors[0].coords[:-1]]]}
        for zn, z in zip(znames, zones)]}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=10_000)
    parser.add_argument("--zones", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    imports = subprocess.run(
        [sys.executable, "-c", "import time; t = time.perf_counter(); import pyogrio, shapely; "
         "print(time.perf_counter() - t)"], capture_output=True, text=True, check=True)
    print(f"import pyogrio + shapely (fresh process): {float(imports.stdout) * 1000:.0f} ms")
    base = {"name": "bench", "dem": str(DEM), "safety_height_m": 40,
            "vehicles": [{"name": "uav1", "lat": LAT0 + 0.1, "lon": LON0 + 0.1}],
            "tasks": [{"name": "t", "lat": LAT0 + 0.1, "lon": LON0 + 0.12}]}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        sections = _write_inputs(d, args.tasks, args.zones)
        print(f"\n| load_mission (best of {args.repeat}) | N = {args.tasks} tasks | "
              f"Z = {args.zones} holed zones |")
        print("| --- | ---: | ---: |")
        for label, section in sections.items():
            path = d / "mission.yaml"
            path.write_text(yaml.safe_dump({**base, **section}, sort_keys=False))
            m = load_mission(path)
            assert len(m.tasks) == args.tasks or len(m.no_fly) == args.zones, label
            seconds, _ = best_of(args.repeat, lambda p=path: load_mission(p))
            cols = (f"{seconds * 1000:.0f} ms", "") if label.startswith("tasks") else \
                ("", f"{seconds * 1000:.0f} ms")
            print(f"| {label} | {cols[0]} | {cols[1]} |")


if __name__ == "__main__":
    main()

"""Generate the ten benchmark datasets of ``gcs-planner bench`` (``missions/bench/*.yaml``).

Each dataset is a mission on real terrain -- the shipped ``dem/jacksboro.tif`` (Cumberland
Mountains, at a per-dataset planning resolution and window) or ``dem/topobathy.tif``
(Pacific Northwest coast: mountains, straits, open water) -- with its own K (3..8), N
(20..60), launch sites, task layout (uniform or clustered), no-fly polygons and ceiling.

Everything is drawn from ``numpy.random.default_rng(spec.seed)``, so rerunning the script
rewrites the same files byte for byte.  Every point is checked to be flyable (inside the DEM,
on data, outside every no-fly zone, below the ceiling) and reachable: it must lie in the same
connected component of the configuration space's move graph as every other point, and the
script finally loads each written file with the mission loader and computes its distance
oracle (which also fills the oracle cache for the benchmark).

Run from the project root::

    python benchmarks/make_bench_datasets.py            # writes missions/bench/ds01..ds10.yaml
    python benchmarks/make_bench_datasets.py --check    # verifies the files are up to date
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import connected_components

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs_planner.atomic import write_text_atomic  # noqa: E402
from gcs_planner.bench import load_dataset  # noqa: E402
from gcs_planner.space import build_space  # noqa: E402
from gcs_planner.terrain import Terrain, load_terrain  # noqa: E402

OUT = ROOT / "missions" / "bench"


@dataclass(frozen=True)
class Spec:
    """How one dataset is drawn."""

    name: str
    about: str
    dem: str                    # file under dem/
    resolution_m: float | None  # planning grid; None = the DEM's own
    window: tuple[float, float, float, float]  # lat_min, lat_max, lon_min, lon_max
    vehicles: int
    tasks: int
    clusters: int               # 0: uniform tasks, else Gaussian clusters
    sites: int                  # launch sites the vehicles share
    no_fly: int
    no_fly_radius_m: tuple[float, float]
    safety_height_m: float
    ceiling_amsl_m: float | None
    speed_mps: float
    seed: int


J, T = "jacksboro.tif", "topobathy.tif"
JW = (36.47, 36.71, -84.39, -84.10)  # jacksboro, away from the rotated margin
SPECS = (
    Spec("ds01", "Cumberland ridges, one launch site, scattered survey points", J, 150, JW,
         3, 20, 0, 1, 2, (1200, 2500), 40, None, 15, 101),
    Spec("ds02", "four task clusters in the valleys, two launch sites, ridge tops closed by "
         "the ceiling", J, 120, JW, 4, 30, 4, 2, 3, (1000, 2000), 40, 1000, 15, 102),
    Spec("ds03", "northern half at 100 m, uniform points, 950 m ceiling", J, 100,
         (36.58, 36.72, -84.39, -84.09), 5, 40, 0, 1, 3, (800, 1800), 40, 950, 15, 103),
    Spec("ds04", "coarse 200 m grid, five clusters, three launch sites", J, 200, JW,
         6, 50, 5, 3, 4, (1400, 2800), 50, None, 15, 104),
    Spec("ds05", "native resolution, eight vehicles from two sites, 60 points", J, None, JW,
         8, 60, 0, 2, 5, (800, 1800), 40, 1000, 15, 105),
    Spec("ds06", "one depot for seven vehicles, three clusters, low 900 m ceiling", J, 150, JW,
         7, 45, 3, 1, 2, (1200, 2200), 40, 900, 15, 106),
    Spec("ds07", "Strait of Juan de Fuca between the Olympic Peninsula's north shore and "
         "southern Vancouver Island, 1500 m ceiling", T, None, (48.03, 48.45, -124.70, -122.70), 5, 40, 0, 2, 2,
         (7000, 14000), 120, 1500, 25, 107),
    Spec("ds08", "Puget Sound islands and shores, one launch site", T, None,
         (48.05, 48.75, -123.10, -122.10), 3, 25, 0, 1, 3, (5000, 10000), 120, None, 25, 108),
    Spec("ds09", "Strait of Georgia and eastern Vancouver Island, four clusters", T, None,
         (48.90, 49.70, -124.90, -123.10), 6, 55, 4, 2, 3, (7000, 14000), 120, 1400, 25, 109),
    Spec("ds10", "Vancouver Island ranges, eight vehicles from three sites, 1600 m ceiling",
         T, None, (49.15, 49.90, -125.90, -124.40), 8, 35, 0, 3, 2, (7000, 12000), 120, 1600,
         25, 110),
)


def _window_xy(terrain: Terrain, window: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The window's corners in metres: lower-left and upper-right of their bounding box."""
    lat0, lat1, lon0, lon1 = window
    x, y = terrain.to_xy(np.array([lat0, lat0, lat1, lat1]), np.array([lon0, lon1, lon0, lon1]))
    return np.array([x.min(), y.min()]), np.array([x.max(), y.max()])


def _polygon(rng: np.random.Generator, centre: np.ndarray, radius_m: float) -> np.ndarray:
    """A simple polygon: 5-7 vertices at jittered, evenly spread angles around ``centre``.

    Gaps between consecutive angles stay below pi, so the centre is inside and the ring is
    star-shaped about it: never self-intersecting.
    """
    n = int(rng.integers(5, 8))
    angle = 2 * np.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n
    radius = radius_m * rng.uniform(0.6, 1.0, n)
    return centre + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


def _component(space: object, label: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Move-graph component (``label`` per node) of the cell under each point; -1 if blocked."""
    row, col = space.terrain.rowcol(xy[:, 0], xy[:, 1])
    inside = space.inside(row, col)
    out = np.full(len(xy), -1)
    r, c = row[inside], col[inside]
    out[inside] = np.where(space.blocked[r, c], -1, label[space.node(r, c)])
    return out


def generate(spec: Spec) -> str:
    """Draw one dataset and return its mission YAML text."""
    rng = np.random.default_rng(spec.seed)
    terrain = load_terrain(ROOT / "dem" / spec.dem, spec.resolution_m)
    lo, hi = _window_xy(terrain, spec.window)
    span = hi - lo
    zones = [_polygon(rng, lo + span * rng.uniform(0.15, 0.85, 2), rng.uniform(*spec.no_fly_radius_m))
             for _ in range(spec.no_fly)]
    space = build_space(terrain, safety_height_m=spec.safety_height_m,
                        no_fly=[(f"z{i}", z) for i, z in enumerate(zones)],
                        ceiling_amsl_m=spec.ceiling_amsl_m)
    spacing = 1.5 * terrain.cell_m  # no two points in the same or adjacent cells

    # the main flyable component inside the window: every point must be in it
    _, label = connected_components(space.graph, directed=False)
    probe = lo + span * rng.random((4000, 2))
    probe_label = _component(space, label, probe)
    main = np.bincount(probe_label[probe_label >= 0]).argmax()

    chosen: list[np.ndarray] = []

    def accept(p: np.ndarray) -> bool:
        if not (np.all(p >= lo) and np.all(p <= hi)):
            return False
        if _component(space, label, p[None])[0] != main or not np.isfinite(terrain.height(*p[:, None]))[0]:
            return False
        if space.why_blocked(float(p[0]), float(p[1])) is not None:
            return False
        if chosen and np.min(np.linalg.norm(np.array(chosen) - p, axis=1)) < spacing:
            return False
        chosen.append(p)
        return True

    def draw(sample: object, count: int, what: str) -> None:
        got, tries = 0, 0
        while got < count:
            tries += 1
            if tries > 20000:
                raise SystemExit(f"{spec.name}: cannot place {count} {what}; widen the window")
            got += accept(sample())

    sites = []
    while len(sites) < spec.sites:
        before = len(chosen)
        draw(lambda: lo + span * rng.uniform(0.05, 0.95, 2), 1, "launch sites")
        sites.append(chosen.pop(before))
    for k in range(spec.vehicles):  # vehicles side by side around their site
        site = sites[k % spec.sites]
        draw(lambda: site + rng.normal(0.0, 2.0 * terrain.cell_m, 2), 1, "vehicle starts")
    if spec.clusters:
        centres = lo + span * rng.uniform(0.1, 0.9, (spec.clusters, 2))
        draw(lambda: centres[rng.integers(spec.clusters)] + rng.normal(0.0, span.min() / 10, 2),
             spec.tasks, "tasks")
    else:
        draw(lambda: lo + span * rng.random(2), spec.tasks, "tasks")

    pts = np.array(chosen)
    lat, lon = terrain.to_latlon(pts[:, 0], pts[:, 1])
    ground = terrain.height(pts[:, 0], pts[:, 1])
    K = spec.vehicles
    res = "" if spec.resolution_m is None else f"resolution_m: {spec.resolution_m:g}\n"
    ceiling = "" if spec.ceiling_amsl_m is None else f"ceiling_amsl_m: {spec.ceiling_amsl_m:g}\n"
    lines = [
        f"# Benchmark dataset {spec.name}: {spec.about}.",
        f"# K = {K} vehicles, N = {spec.tasks} tasks, {spec.no_fly} no-fly zones; generated by",
        "# benchmarks/make_bench_datasets.py (do not edit by hand: rerun the script).",
        f"name: bench-{spec.name}",
        f"dem: ../../dem/{spec.dem}",
        "alpha: 0.5",
        f"safety_height_m: {spec.safety_height_m:g}",
        f"{ceiling}{res}return_home: false",
        "vehicles:",
    ]
    lines = [ln for chunk in lines for ln in chunk.splitlines()]
    for k in range(K):
        lines.append(f"  - {{name: uav{k + 1}, lat: {lat[k]:.6f}, lon: {lon[k]:.6f}, "
                     f"speed_mps: {spec.speed_mps:g}}}   # {ground[k]:.0f} m")
    lines.append("tasks:")
    for i in range(spec.tasks):
        lines.append(f"  - {{name: t{i + 1:02d}, lat: {lat[K + i]:.6f}, lon: {lon[K + i]:.6f}}}"
                     f"   # {ground[K + i]:.0f} m")
    lines.append("no_fly:")
    for i, zone in enumerate(zones):
        zlat, zlon = terrain.to_latlon(zone[:, 0], zone[:, 1])
        ring = ", ".join(f"[{a:.6f}, {b:.6f}]" for a, b in zip(zlat, zlon))
        lines.append(f"  - {{name: zone{i + 1}, polygon: [{ring}]}}")
    return "\n".join(lines) + "\n"


def verify(path: Path) -> str:
    """Load the written mission as the benchmark does (oracle included); a one-line summary."""
    ds = load_dataset(path)
    mission, oracle = ds.context
    space = oracle.space
    off = ds.dist[np.triu_indices(len(ds.dist), 1)]
    return (f"{path.name}: K={ds.n_vehicles} N={len(mission.tasks)} grid {space.shape} of "
            f"{space.terrain.cell_m:.0f} m, no-fly {space.nofly.mean():.1%} / ceiling "
            f"{space.above_ceiling.mean():.1%} of the cells, legs {off.min():.0f}..{off.max():.0f} m")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="verify the files instead of writing")
    parser.add_argument("--only", nargs="+", default=None, help="dataset names to (re)generate")
    args = parser.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    stale = 0
    for spec in SPECS:
        if args.only and spec.name not in args.only:
            continue
        path = OUT / f"{spec.name}.yaml"
        text = generate(spec)
        if args.check:
            same = path.is_file() and path.read_text() == text
            stale += not same
            print(f"{path.name}: {'up to date' if same else 'STALE'}")
            continue
        write_text_atomic(path, text)
        print(verify(path), flush=True)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())

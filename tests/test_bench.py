"""``gcs-planner bench``: outputs, reproducibility, local processes vs Dask, bad input."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

from gcs_planner.bench import (CSV_COLUMNS, Dataset, execute, make_jobs, results_csv,
                               table_markdown)
from gcs_planner.cli import main
from gcs_planner.terrain import load_terrain

METHODS = ["nearest_insertion", "round_robin"]


@pytest.fixture()
def tiny_dataset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A 40 x 40 cell hill DEM (UTM 16N, 50 m cells) with a 2-vehicle, 6-task mission."""
    monkeypatch.setenv("GCS_PLANNER_CACHE", str(tmp_path / "cache"))
    rows = cols = 40
    r, c = np.mgrid[0:rows, 0:cols]
    elev = (300 + 120 * np.exp(-((r - 20) ** 2 + (c - 22) ** 2) / 60.0)).astype("float32")
    dem = tmp_path / "hill.tif"
    with rasterio.open(dem, "w", driver="GTiff", width=cols, height=rows, count=1, dtype="float32",
                       crs="EPSG:32616", transform=from_origin(500000, 4000000, 50, 50)) as ds:
        ds.write(elev, 1)
    terrain = load_terrain(dem)
    x0, y0, x1, y1 = terrain.bounds

    def latlon(fx: float, fy: float) -> str:
        lat, lon = terrain.to_latlon(np.array([x0 + fx * (x1 - x0)]), np.array([y0 + fy * (y1 - y0)]))
        return f"lat: {lat[0]:.7f}, lon: {lon[0]:.7f}"

    tasks = [(0.2, 0.8), (0.8, 0.8), (0.5, 0.9), (0.85, 0.2), (0.2, 0.25), (0.6, 0.15)]
    zone = [latlon(0.4, 0.4), latlon(0.6, 0.4), latlon(0.6, 0.6), latlon(0.4, 0.6)]
    text = "\n".join([
        "name: tiny", "dem: hill.tif", "alpha: 0.5", "safety_height_m: 30", "vehicles:",
        f"  - {{name: a, {latlon(0.1, 0.5)}}}", f"  - {{name: b, {latlon(0.9, 0.5)}}}", "tasks:",
        *(f"  - {{name: t{i}, {latlon(*p)}}}" for i, p in enumerate(tasks)),
        "no_fly:",
        "  - {name: box, polygon: [" + ", ".join("[" + z.replace("lat: ", "").replace("lon: ", "") + "]"
                                               for z in zone) + "]}",
    ]) + "\n"
    path = tmp_path / "tiny.yaml"
    path.write_text(text)
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def without_seconds(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def test_bench_writes_every_output(tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc = main(["bench", "--datasets", str(tiny_dataset), "--methods", *METHODS, "--trials", "2",
               "--workers", "1", "--out", str(out)])
    assert rc == 0
    rows = read_csv(out / "results.csv")
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [(r["dataset"], r["method"], r["trial"]) for r in rows] == [
        ("tiny", m, str(t)) for m in METHODS for t in range(2)]
    for r in rows:
        J, total, makespan = float(r["J"]), float(r["total"]), float(r["makespan"])
        assert J == pytest.approx(0.5 * total + 0.5 * makespan) and makespan <= total
    table = (out / "table.md").read_text()
    assert "| Nearest-Insertion A* |" in table and "| Randomized Round-Robin A* |" in table
    assert table.count("**") >= 2 and "<u>" in table
    for name in ["box_objective.png", *(f"routes_tiny_{m}.png" for m in METHODS)]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert "Nearest-Insertion A*" in capsys.readouterr().out


def test_bench_reproducible_and_dask_matches_local(tiny_dataset: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    common = ["bench", "--datasets", str(tiny_dataset), "--methods", *METHODS, "--trials", "2"]
    assert main([*common, "--workers", "1", "--out", str(tmp_path / "a")]) == 0
    assert main([*common, "--workers", "1", "--out", str(tmp_path / "b")]) == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None, protocol="tcp://", host="127.0.0.1",
                                  scheduler_port=0) as cluster:
        assert main([*common, "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "c")]) == 0
    a, b, c = (without_seconds(read_csv(tmp_path / d / "results.csv")) for d in "abc")
    assert a == b == c


def test_process_pool_matches_in_process() -> None:
    rng = np.random.default_rng(0)
    xy = rng.random((25, 2)) * 1000
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    ds = [Dataset("m", Path("m.yaml"), dist, 3, 0.5, False)]
    jobs = make_jobs(ds, ["grasp_2opt", "round_robin"], 3, 1.0)
    local = execute(ds, jobs, workers=1, progress=False)
    pooled = execute(ds, jobs, workers=2, progress=False)
    strip = [{k: v for k, v in r.items() if k != "seconds"} for r in local]
    assert strip == [{k: v for k, v in r.items() if k != "seconds"} for r in pooled]
    assert results_csv(local).count("\n") == 1 + len(jobs)


def test_table_marks_best_and_second_and_skips_reference() -> None:
    def row(m: str, t: int, J: float) -> dict:
        return {"dataset": "d", "method": m, "trial": t, "seed": t, "J": J, "total": J, "makespan": J,
                "seconds": 0.1}

    results = [row(m, t, J + t) for m, J in (("a", 10.0), ("b", 20.0), ("c", 30.0), ("ortools", 1.0))
               for t in range(2)]
    table = table_markdown(results, ["a", "b", "c", "ortools"], ["d"])
    main_rows: dict[str, str] = {}
    per_dataset: dict[str, str] = {}
    for ln in table.splitlines():
        if ln.startswith("| ") and not ln.startswith("| Algorithm"):
            name = ln.split("|")[1].strip()
            (per_dataset if name in main_rows else main_rows)[name] = ln
    assert "**10.5 ± 0.7**" in main_rows["a"] and "<u>20.5 ± 0.7</u>" in main_rows["b"]
    assert "**" not in main_rows["OR-Tools GLS (reference, time-limited)"]
    assert "| **10** | **1.000** |" in per_dataset["a"]  # a is the best ranked method in every trial


@pytest.mark.parametrize("argv, message", [
    (["--datasets", "no/such/*.yaml"], "matches no mission file"),
    (["--methods", "simulated_annealing"], "unknown method 'simulated_annealing'"),
    (["--trials", "0"], "--trials must be at least 1"),
])
def test_bad_input_is_one_line_exit_2(tiny_dataset: Path, tmp_path: Path, argv: list[str], message: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    base = {"--datasets": [str(tiny_dataset)], "--methods": METHODS, "--trials": ["1"]}
    base[argv[0]] = argv[1:]
    args = ["bench", *(x for k, v in base.items() for x in (k, *v)), "--out", str(tmp_path / "o")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_shipped_datasets_are_valid_reachable_and_varied(repo_root: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from gcs_planner.bench import load_dataset, resolve_datasets

    monkeypatch.setenv("GCS_PLANNER_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(repo_root)
    paths = resolve_datasets(["missions/bench/*.yaml"])
    assert len(paths) == 10
    shapes, dems = set(), set()
    for path in paths:
        ds = load_dataset(path)  # raises if a point is blocked or unreachable
        mission, oracle = ds.context
        K, N = ds.n_vehicles, len(mission.tasks)
        assert 3 <= K <= 8 and 20 <= N <= 60 and mission.no_fly, path
        assert np.all(np.isfinite(ds.dist)) and ds.dist.shape == (K + N, K + N)
        shapes.add((K, N))
        dems.add(mission.dem_path.name)
        if mission.ceiling_amsl_m is not None:
            assert oracle.space.above_ceiling.any(), f"{path}: the ceiling blocks nothing"
    assert len({k for k, _ in shapes}) >= 5 and len({n for _, n in shapes}) >= 8
    assert dems == {"jacksboro.tif", "topobathy.tif"}


def test_default_methods_are_table_one_and_ortools_only_when_installed(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    from gcs_planner.bench import PAPER_METHODS, PRODUCT_METHODS, resolve_methods

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ortools" else real(name, *a))
    assert resolve_methods(None) == [*PAPER_METHODS, *PRODUCT_METHODS]
    assert resolve_methods(["exchange", "round_robin", "exchange"]) == ["exchange", "round_robin"]


def test_paper_row_is_the_plain_algorithm_and_the_product_row_the_default_search() -> None:
    from gcs_planner.planners import solve

    rng = np.random.default_rng(3)
    xy = rng.random((4 + 30, 2)) * 1000
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    ds = [Dataset("m", Path("m.yaml"), dist, 4, 0.5, False)]
    rows = ["exchange", "exchange_search", "ortools"]
    jobs = make_jobs(ds, rows, 1, 0.2, threads=1)
    assert [j.time_limit for j in jobs] == [0.0, None, 0.2]
    assert [j.planner for j in jobs] == ["exchange", "exchange", "ortools"]
    one = execute(ds, jobs[:2], workers=1, progress=False)
    two = execute(ds, make_jobs(ds, rows[:2], 1, 0.2, threads=2), workers=1, progress=False)
    assert [r["J"] for r in one] == [r["J"] for r in two]      # whatever the threads
    assert one[0]["J"] == solve(dist, 4, 0.5, "exchange", time_limit=0).objective
    assert one[1]["J"] == solve(dist, 4, 0.5, "exchange").objective < one[0]["J"]

"""``gcs-planner bench``: the paper's Table I comparison as a repeatable command.

Every method runs on every dataset (a mission file) for every trial.  A trial changes only the
seed (``seed = trial``), so each dataset's distance oracle is computed once (and cached on disk
by :mod:`gcs_planner.oracle`) and every method of a trial sees the same matrix, the same K,
the same alpha and the same objective J (:func:`gcs_planner.planners.solve` recomputes J from
scratch for all of them).  Methods run without a time limit -- ``exchange`` is the paper's
plain Algorithm 1 (``time_limit=0``), and the ``exchange_search`` row is what ``plan`` runs
by default, the search beyond it with its budget counted in iterations -- so every row of
``results.csv`` except ``seconds`` is reproducible bit for bit from the seeds, whatever
``--threads`` and ``--workers``.  The one exception is the ``ortools`` reference row, which
is given ``--ortools-time-s`` seconds: a time-limited search stops wherever the clock finds
it, so its results vary from run to run and with the machine's load.

Jobs run in local processes (``--workers``, :mod:`concurrent.futures`) or on a Dask
distributed cluster (``--scheduler ADDRESS``, the optional ``dask`` extra; the workers need
gcs-planner installed).  Outputs, written into ``--out`` as one atomic directory:

- ``results.csv``: dataset, method, trial, seed, J, total, makespan, seconds (one row per
  solve; floats at full precision);
- ``table.md``: Table I (mean +/- sample std of J, total distance and makespan over all
  datasets and trials, best bold, second underlined, plus the mean time per solve), and the
  mean J per dataset with the scale-free ratio to the best J of the same dataset and trial;
- ``box_objective.png``: the distribution of J per method (Fig. 1);
- ``routes_<dataset>_<method>.png``: 3D terrain view and bird's-eye view of one dataset's
  plans, obstacles projected (Fig. 2).
"""

from __future__ import annotations

import argparse
import csv
import glob
import importlib.util
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import GcsPlannerError

HELP = "benchmark the planners on datasets x trials (Table I, box plot, route figures)"

# Table I's rows in the paper's order (``exchange``: its plain Algorithm 1), then the rows
# beyond the paper: the search that ``plan`` runs by default, and the OR-Tools reference.
PAPER_METHODS = ("hungarian_insertion", "prioritized_mapf", "christofides_clustering",
                 "grasp_2opt", "genetic_mtsp", "mst_cut_nn", "nearest_insertion",
                 "round_robin", "lpt_balanced", "exchange")
PRODUCT_METHODS = ("exchange_search",)
REFERENCE_METHODS = ("ortools",)
#: Rows that run a registered planner under another name, with the time limit they get
#: (None: the planner's default).  The paper's ``exchange`` row is its plain algorithm.
ROW_PLANNERS = {"exchange_search": "exchange"}
LABELS = {
    "hungarian_insertion": "Hungarian-Insertion A*",
    "prioritized_mapf": "Prioritized MAPF",
    "christofides_clustering": "Christofides-Clustering",
    "grasp_2opt": "GRASP with Randomized 2-Opt",
    "genetic_mtsp": "Genetic mTSP",
    "mst_cut_nn": "MST-Cut with Nearest-Neighbor A*",
    "nearest_insertion": "Nearest-Insertion A*",
    "round_robin": "Randomized Round-Robin A*",
    "lpt_balanced": "LPT-Balanced A*",
    "exchange": "Iterative-Exchange A* (herein)",
    "exchange_search": "Iterative-Exchange + search (plan's default, beyond the paper)",
    "ortools": "OR-Tools GLS (reference, time-limited)",
}
CSV_COLUMNS = ("dataset", "method", "trial", "seed", "J", "total", "makespan", "seconds")
DEFAULT_DATASETS = "missions/bench/*.yaml"


@dataclass(frozen=True)
class Dataset:
    """One benchmark scenario reduced to what the planners see, plus what the figures need."""

    name: str
    path: Path
    dist: np.ndarray
    n_vehicles: int
    alpha: float
    closed: bool
    context: Any = None  # (mission, oracle) for the route figures; not sent to workers


@dataclass(frozen=True)
class Job:
    """One solve: a method (a row of the table) on a dataset with a seed."""

    dataset: str
    method: str
    trial: int
    seed: int
    time_limit: float | None
    threads: int = 1

    @property
    def planner(self) -> str:
        """The registered planner the row runs."""
        return ROW_PLANNERS.get(self.method, self.method)


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``bench`` arguments."""
    parser.add_argument("--datasets", nargs="+", default=[DEFAULT_DATASETS], metavar="YAML",
                        help=f"mission files or glob patterns (default {DEFAULT_DATASETS})")
    parser.add_argument("--methods", nargs="+", default=None, metavar="NAME",
                        help="planners to compare (default: the ten of Table I, exchange_search "
                             "(plan's default search), and ortools when it is installed)")
    parser.add_argument("--trials", type=int, default=10, help="trials per dataset; trial t uses seed t")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="local worker processes (default: one per core; 1 runs in-process)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run the jobs on this Dask distributed scheduler instead "
                             "(e.g. tcp://10.0.0.5:8786; needs the dask extra)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="threads per solve (default: the usable cores shared among the "
                             "workers; results do not depend on it)")
    parser.add_argument("--ortools-time-s", type=float, default=1.0,
                        help="time limit of the ortools reference per solve (default 1 s)")
    parser.add_argument("--routes-dataset", default=None, metavar="NAME",
                        help="dataset whose plans are drawn (default: the first one)")
    parser.add_argument("--out", type=Path, required=True, help="output directory (replaced atomically)")


def resolve_datasets(patterns: Sequence[str]) -> list[Path]:
    """Mission files named by paths or glob patterns, in order, without duplicates.

    Raises
    ------
    GcsPlannerError
        A pattern that matches nothing, or two datasets with the same file stem.
    """
    paths: list[Path] = []
    for pattern in patterns:
        hits = sorted(glob.glob(pattern)) if glob.has_magic(pattern) else [pattern]
        if not hits or not Path(hits[0]).is_file():
            raise GcsPlannerError(f"--datasets: {pattern} matches no mission file")
        paths += [Path(h) for h in hits if Path(h) not in paths]
    stems = [p.stem for p in paths]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise GcsPlannerError(f"--datasets: two datasets are named {dup[0]!r}; rename one file")
    return paths


def resolve_methods(requested: Sequence[str] | None) -> list[str]:
    """The requested rows (default: Table I's, the default search, and ortools when
    installed)."""
    from .planners import methods

    available = [*methods(), *ROW_PLANNERS]
    if requested is None:
        # the reference needs the optional OR-Tools package (the bench extra)
        have_ortools = importlib.util.find_spec("ortools") is not None
        return [m for m in (*PAPER_METHODS, *PRODUCT_METHODS,
                            *(REFERENCE_METHODS if have_ortools else ()))
                if m in available]
    unknown = [m for m in requested if m not in available]
    if unknown:
        raise GcsPlannerError(f"--methods: unknown method {unknown[0]!r}; choose from {', '.join(available)}")
    return list(dict.fromkeys(requested))


def load_dataset(path: Path, scheduler: str | None = None) -> Dataset:
    """Load a mission and compute (or load from cache) its distance oracle (its searches on
    the Dask cluster of ``scheduler`` when given).

    Raises
    ------
    GcsPlannerError
        Whatever the mission, DEM or oracle finds wrong (the message names the file).
    """
    from .mission import load_mission, locate_points, no_fly_xy
    from .oracle import compute_oracle
    from .space import build_space
    from .terrain import load_terrain

    mission = load_mission(path)
    terrain = load_terrain(mission.dem_files, mission.resolution_m)
    space = build_space(terrain, safety_height_m=mission.safety_height_m,
                        no_fly=no_fly_xy(mission, terrain), ceiling_amsl_m=mission.ceiling_amsl_m)
    points_xy, names = locate_points(mission, terrain, space)
    oracle = compute_oracle(space, points_xy, names, cache=True, scheduler=scheduler)
    return Dataset(path.stem, path, oracle.dist, len(mission.vehicles), mission.alpha,
                   mission.return_home, (mission, oracle))


def run_job(dist: np.ndarray, n_vehicles: int, alpha: float, closed: bool,
            job: Job) -> dict[str, Any]:
    """Solve one job; module level so that worker processes and Dask can pickle it."""
    from .planners import solve

    sol = solve(dist, n_vehicles, alpha=alpha, method=job.planner, seed=job.seed,
                time_limit=job.time_limit, closed=closed, threads=job.threads)
    return {"dataset": job.dataset, "method": job.method, "trial": job.trial, "seed": job.seed,
            "J": sol.objective, "total": sol.total, "makespan": sol.makespan,
            "seconds": sol.stats["time_s"], "routes": sol.routes}


def warm_up(methods: Sequence[str]) -> None:
    """Run each planner once on a tiny matrix, so that numba's compile-or-load of the kernels
    happens before the clock of the first real solve starts (it would inflate its seconds;
    :func:`~gcs_planner.planners.solve` prepares a planner's own kernels, not those of the
    helpers a baseline calls)."""
    from .planners import solve

    xy = np.arange(16, dtype=float).reshape(8, 2) ** 1.5
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    for m in dict.fromkeys(ROW_PLANNERS.get(m, m) for m in methods):
        solve(dist, 2, method=m, time_limit=0.1)


def row_time_limit(method: str, ortools_time_s: float) -> float | None:
    """The time limit a row's solves get: the reference's budget, 0 (the plain algorithm)
    for the paper's ``exchange``, else None (the planner's default)."""
    if method in REFERENCE_METHODS:
        return ortools_time_s
    return 0.0 if method == "exchange" else None


def make_jobs(datasets: Sequence[Dataset], methods: Sequence[str], trials: int,
              ortools_time_s: float, threads: int = 1) -> list[Job]:
    """Every (dataset, method, trial), in the order the results are reported."""
    return [Job(ds.name, m, t, t, row_time_limit(m, ortools_time_s), threads)
            for ds in datasets for m in methods for t in range(trials)]


def execute(datasets: Sequence[Dataset], jobs: Sequence[Job], *, workers: int = 1,
            scheduler: str | None = None, progress: bool | None = None) -> list[dict[str, Any]]:
    """Run ``jobs`` in-process, on local processes or on a Dask cluster; results in job order."""
    from .progress import Progress

    by_name = {ds.name: ds for ds in datasets}
    methods = sorted({job.planner for job in jobs})

    def args(job: Job) -> tuple[Any, ...]:
        ds = by_name[job.dataset]
        return ds.dist, ds.n_vehicles, ds.alpha, ds.closed, job

    with Progress(len(jobs), "bench", enabled=progress) as bar:
        if scheduler is not None:
            return _execute_dask(scheduler, by_name, jobs, methods, bar)
        if workers <= 1:
            warm_up(methods)
            results = []
            for job in jobs:
                results.append(run_job(*args(job)))
                bar.update()
            return results
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn: workers start clean (no inherited threads of the oracle's thread pool)
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=warm_up, initargs=(methods,)) as pool:
            futures = {pool.submit(run_job, *args(job)): i for i, job in enumerate(jobs)}
            results: list[dict[str, Any] | None] = [None] * len(jobs)
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update()
        return results  # type: ignore[return-value]


def _execute_dask(address: str, by_name: dict[str, Dataset], jobs: Sequence[Job],
                  methods: Sequence[str], bar: Any) -> list[dict[str, Any]]:
    from .cluster import connect

    client = connect(address)
    from distributed import as_completed

    with client:
        client.run(warm_up, methods)
        # each matrix travels to the cluster once, not once per job
        dists = {name: client.scatter(ds.dist) for name, ds in by_name.items()}
        futures = [client.submit(run_job, dists[j.dataset], by_name[j.dataset].n_vehicles,
                                 by_name[j.dataset].alpha, by_name[j.dataset].closed, j, pure=False)
                   for j in jobs]
        for _ in as_completed(futures):
            bar.update()
        return client.gather(futures)


def results_csv(results: Sequence[dict[str, Any]]) -> str:
    """``results.csv`` text; floats as ``repr`` so that equal runs give equal bytes."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in results:
        writer.writerow([r["dataset"], r["method"], r["trial"], r["seed"], repr(float(r["J"])),
                         repr(float(r["total"])), repr(float(r["makespan"])), f"{r['seconds']:.6f}"])
    return buf.getvalue()


def _ranked(values: dict[str, float], ranked: Sequence[str]) -> dict[str, str]:
    """Markdown emphasis: best of ``ranked`` bold, second underlined (lower is better)."""
    order = sorted(ranked, key=lambda m: values[m])
    marks = {}
    if order:
        marks[order[0]] = "**{}**"
    if len(order) > 1:
        marks[order[1]] = "<u>{}</u>"
    return marks


def relative_objective(results: Sequence[dict[str, Any]], ranked: Sequence[str]) -> list[float]:
    """J / (best J of the same dataset and trial among ``ranked``), one per row of ``results``."""
    best: dict[tuple[str, int], float] = {}
    for r in results:
        if r["method"] in ranked:
            key = (r["dataset"], r["trial"])
            best[key] = min(best.get(key, np.inf), r["J"])
    return [r["J"] / best[(r["dataset"], r["trial"])] if best[(r["dataset"], r["trial"])] > 0 else 1.0
            for r in results]


def ranked_methods(methods: Sequence[str]) -> list[str]:
    """The methods that compete for bold and underline: the paper's (not the rows beyond
    it, the default search and the time-limited reference)."""
    return [m for m in methods if m not in (*PRODUCT_METHODS, *REFERENCE_METHODS)]


def table_markdown(results: Sequence[dict[str, Any]], methods: Sequence[str],
                   datasets: Sequence[str]) -> str:
    """Table I (mean +/- std over all datasets and trials) and the per-dataset means."""
    rows = {m: [r for r in results if r["method"] == m] for m in methods}
    ranked = ranked_methods(methods)
    metric = {}
    for key in ("J", "total", "makespan"):
        vals = {m: np.array([r[key] for r in rows[m]], float) for m in methods}
        metric[key] = ({m: float(v.mean()) for m, v in vals.items()},
                       {m: float(v.std(ddof=1)) if v.size > 1 else 0.0 for m, v in vals.items()})
    n_trials = len({r["trial"] for r in results})
    lines = [
        f"Overall results on {len(datasets)} datasets x {n_trials} trials, objective J with the "
        "datasets' alpha (mean +/- sample std over all solves; lower is better). Best in "
        "**bold**, second <u>underlined</u>"
        + (" (the rows beyond the paper, the default search and the time-limited OR-Tools "
           "reference, are not ranked)." if set(methods) & {*PRODUCT_METHODS, *REFERENCE_METHODS}
           else "."),
        "",
        "| Algorithm | Objective J | Total distance (m) | Makespan (m) | Time per solve (s) |",
        "|---|---|---|---|---|",
    ]
    marks = {key: _ranked(metric[key][0], ranked) for key in metric}
    for m in methods:
        cells = []
        for key in ("J", "total", "makespan"):
            mean, std = metric[key][0][m], metric[key][1][m]
            cells.append(marks[key].get(m, "{}").format(f"{mean:.1f} ± {std:.1f}"))
        secs = np.mean([r["seconds"] for r in rows[m]])
        lines.append(f"| {LABELS.get(m, m)} | {' | '.join(cells)} | {secs:.4f} |")

    relative = relative_objective(results, ranked)
    lines += ["", "Mean J per dataset, and the mean over all solves of J / (best J of the same "
              "dataset and trial among the ranked methods): a scale-free view, since the "
              "datasets' distances differ by an order of magnitude.", "",
              "| Algorithm | " + " | ".join(datasets) + " | J / best |",
              "|---|" + "---|" * (len(datasets) + 1)]
    per = {(m, d): np.mean([r["J"] for r in rows[m] if r["dataset"] == d]) for m in methods for d in datasets}
    ratio = {m: float(np.mean([q for r, q in zip(results, relative) if r["method"] == m])) for m in methods}
    dmarks = {d: _ranked({m: per[(m, d)] for m in methods}, ranked) for d in datasets}
    rmarks = _ranked(ratio, ranked)
    for m in methods:
        cells = [dmarks[d].get(m, "{}").format(f"{per[(m, d)]:.0f}") for d in datasets]
        cells.append(rmarks.get(m, "{}").format(f"{ratio[m]:.3f}"))
        lines.append(f"| {LABELS.get(m, m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and write its outputs; returns the exit code."""
    from .atomic import atomic_directory
    from .bench_plots import box_objective, route_figure
    from .planners.exchange import usable_cores

    if args.trials < 1:
        raise GcsPlannerError(f"--trials must be at least 1, got {args.trials}")
    if args.workers < 1:
        raise GcsPlannerError(f"--workers must be at least 1, got {args.workers}")
    if args.threads is not None and args.threads < 1:
        raise GcsPlannerError(f"--threads must be at least 1, got {args.threads}")
    threads = args.threads or max(1, usable_cores() // args.workers)
    paths = resolve_datasets(args.datasets)
    methods = resolve_methods(args.methods)
    datasets = [load_dataset(p, args.scheduler) for p in paths]
    names = [ds.name for ds in datasets]
    routes_dataset = args.routes_dataset or names[0]
    if routes_dataset not in names:
        raise GcsPlannerError(f"--routes-dataset: {routes_dataset!r} is not one of {', '.join(names)}")
    jobs = make_jobs(datasets, methods, args.trials, args.ortools_time_s, threads)
    results = execute(datasets, jobs, workers=args.workers, scheduler=args.scheduler)
    with atomic_directory(args.out) as out:
        (out / "results.csv").write_text(results_csv(results))
        (out / "table.md").write_text(table_markdown(results, methods, names))
        box_objective(results, methods, relative_objective(results, ranked_methods(methods)),
                      out / "box_objective.png", labels=LABELS)
        ds = next(d for d in datasets if d.name == routes_dataset)
        mission, oracle = ds.context
        for m in methods:
            r = next(r for r in results if r["dataset"] == ds.name and r["method"] == m and r["trial"] == 0)
            route_figure(mission, oracle, r["routes"], out / f"routes_{ds.name}_{m}.png",
                         title=f"{LABELS.get(m, m)} on {ds.name}: J = {r['J']:.0f} m "
                               f"(total {r['total']:.0f} m, makespan {r['makespan']:.0f} m)",
                         closed=ds.closed)
    print(table_markdown(results, methods, names), end="")
    print(f"wrote {args.out}/ (results.csv, table.md, box_objective.png, {len(methods)} route figures)")
    return 0

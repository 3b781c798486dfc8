"""Planner benchmark: Iterative Exchange against OR-Tools, published mTSP values and a MILP.

Sections (all measured side by side in one run, markdown tables on stdout):

* ``random``: 20 random instances (uniform / clustered, N = 50..200, K = 4..8, alpha = 0.5,
  open routes): the default search, exchange with 2 s and 10 s against OR-Tools GLS with
  30 s, and against the
  best known J of each instance (``planner_best_known.json`` beside this script: J, source
  and the plan itself, which every load checks against its instance).
* ``seeds``: exchange with 10 s and seeds 0 .. S-1 (``--seeds S``, default 4) on every
  random instance against its best known: how often one run misses the per-instance
  target (+0.5 %), which one seed per instance cannot tell.
* ``mtsplib``: TSPLIB mTSP instances (../shared/benchmarks/mtsplib), K depot copies,
  closed routes, alpha = 0 (min-max), exchange 10 s and OR-Tools GLS 5 s against LKH-3's
  best known values.
* ``exact``: 20 instances with N <= 10 against the exact optimum of a MILP (HiGHS).
* ``speed``: exchange with ``time_limit=0`` (the paper's algorithm) for growing N, with
  Stage A + B alone as the reference measured in the same run (medians of 5 alternated runs).
* ``defaults``: on every shipped mission (``missions/``, ``missions/bench/``), the default
  search (its budget counted in iterations) against a 60 s run and the paper's algorithm:
  J, time, vehicles left idle.
* ``large`` (issue 20; ``--large I,II,5000,ortools``, ``--instances`` names, e.g.
  ``rat783,pcb1173``, or single cases, e.g. ``rat783-m5``): He & Hao's Set I / Set II min-max mTSP
  (../shared/benchmarks/mtsplib_large, real-valued distances, every tour non-empty) at
  HGA's (n + 1) / 5 s (scaled by ``--budget-scale``) against LKH-3's best known, peak memory
  per instance (Set II: 4 GB target), plans that beat a best known written to
  ``mtsp_large_plans.json``; N = 5000, K = 50 (uniform, open, alpha 0.5) at 10 / 30 / 120 s:
  J, the call's wall time, ILS iterations per second beside the code of ``--baseline-rev``
  (a clone, in the same run), peak memory, and a PNG of J against time
  (``--large-png``); N = 1000, K = 20 uniform and clustered: 30 s of ours against OR-Tools
  GLS given 120 s.
* ``coldstart``: the README demo (``gcs-planner plan``) and one 10 s solve (eil76, m = 3,
  min-max), each in a fresh process on a fresh clone of the repository's HEAD with fresh
  numba and oracle cache directories (cold), then again with those caches (warm), cold and
  warm alternated; then ``gcs-planner prepare`` (the README's install step) and the demo on
  one more fresh clone and caches.

``--long SECONDS`` instead runs exchange (seed 1, the timed runs use seed 0) and OR-Tools
GLS (``--solvers`` picks one or both) for SECONDS each on every random instance and records
the best J found so far in the best-known file (every random-section run also records its
own results there).  The file is merged on every save, so long runs may share it, one per
core (e.g. ``--instances 0-9`` and ``--instances 10-19``).

Usage::

    python benchmarks/bench_planner.py --quick            # smoke run, ~1 minute
    python benchmarks/bench_planner.py                    # everything (~20 minutes)
    python benchmarks/bench_planner.py --sections random --instances 0-4
    python benchmarks/bench_planner.py --sections random --no-ortools   # exchange only
    python benchmarks/bench_planner.py --sections seeds --seeds 4     # ~15 minutes
    python benchmarks/bench_planner.py --long 120         # best-known generation
    python benchmarks/bench_planner.py --long 120 --solvers ortools --instances 0-9
    python benchmarks/bench_planner.py --sections defaults,coldstart     # ~15 minutes
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
# the package, and benchlib beside this file (also when a test imports this file by path)
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from gcs_planner.atomic import write_text_atomic  # noqa: E402
from gcs_planner.planners import solve  # noqa: E402
from gcs_planner.planners.exchange import iterative_exchange, prepare_kernels  # noqa: E402
from gcs_planner.planners.objective import evaluate  # noqa: E402
from gcs_planner.progress import Progress  # noqa: E402
from benchlib import CHILD_PEAK_KB  # noqa: E402

BEST_KNOWN = Path(__file__).resolve().parent / "planner_best_known.json"
RANDOM_SUITE = 20  # instances r00..r19 of random_instance
MTSPLIB = ROOT.parent / "shared" / "benchmarks" / "mtsplib"
MTSPLIB_LARGE = ROOT.parent / "shared" / "benchmarks" / "mtsplib_large"
LARGE_PLANS = Path(__file__).resolve().parent / "mtsp_large_plans.json"
MTSP_BEST = {  # (instance, m): best known MINMAX (LKH-3), from mtsplib/README.md
    ("eil51", 3): 159, ("eil51", 5): 118, ("eil51", 10): 112, ("berlin52", 3): 3070,
    ("berlin52", 5): 2440, ("eil76", 3): 193, ("eil76", 5): 142, ("eil76", 10): 126,
}


# --------------------------------------------------------------------------------------
# Instances
# --------------------------------------------------------------------------------------

def random_instance(i: int) -> tuple[str, np.ndarray, int]:
    """Instance i of the random suite: (name, D, K); even i uniform, odd i clustered."""
    rng = np.random.default_rng(1000 + i)
    N = 50 + round(150 * i / 19)
    K = 4 + i % 5
    side_m = 10_000.0
    if i % 2 == 0:
        kind = "uniform"
        tasks = rng.random((N, 2)) * side_m
    else:
        kind = "clustered"
        centres = rng.random((int(rng.integers(3, 7)), 2)) * side_m
        tasks = centres[rng.integers(0, len(centres), N)] + rng.normal(0, 0.05 * side_m, (N, 2))
    starts = rng.random((K, 2)) * side_m
    P = np.vstack([starts, tasks])
    return f"r{i:02d}-{kind}-N{N}-K{K}", np.linalg.norm(P[:, None] - P[None], axis=2), K


def tsplib_matrix(path: Path) -> np.ndarray:
    """EUC_2D distances of a TSPLIB file (rounded to the nearest integer, as TSPLIB)."""
    coords = []
    in_coords = False
    for line in path.read_text().splitlines():
        if line.strip().startswith("NODE_COORD_SECTION"):
            in_coords = True
            continue
        if in_coords:
            if line.strip() in ("EOF", ""):
                break
            _, x, y = line.split()[:3]
            coords.append((float(x), float(y)))
    P = np.asarray(coords)
    return np.floor(np.linalg.norm(P[:, None] - P[None], axis=2) + 0.5)


def mtsp_instance(name: str, m: int) -> np.ndarray:
    """K = m copies of the depot (node 1) as starts, the other nodes as tasks."""
    D = tsplib_matrix(MTSPLIB / f"{name}.tsp")
    idx = np.concatenate([np.zeros(m, int), np.arange(1, D.shape[0])])
    return D[np.ix_(idx, idx)]


def small_instance(i: int) -> tuple[np.ndarray, int, float, bool]:
    """Instance i of the exact suite: N = 6..10, K = 2..3, mixed alpha, open/closed."""
    rng = np.random.default_rng(5000 + i)
    N = 6 + i % 5
    K = 2 + i % 2
    alpha = (0.5, 0.0, 1.0, 0.25)[i % 4]
    P = rng.random((K + N, 2)) * 1000.0
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    if i % 3 == 2:
        D = D * rng.uniform(0.7, 1.4, D.shape)
    return D, K, alpha, i % 5 == 3


# --------------------------------------------------------------------------------------
# Exact MILP (HiGHS)
# --------------------------------------------------------------------------------------

def milp_optimum(D: np.ndarray, K: int, alpha: float, closed: bool,
                 time_limit: float = 300.0) -> float:
    """Exact min J by a MILP solved with HiGHS (scipy.optimize.milp).

    Arc variables x[k, i, j] per vehicle from its start or a task to a task or its end
    (a virtual end for open routes, the start for closed ones), degree and flow
    constraints, MTZ subtour elimination, z >= L_k, minimise alpha sum L_k + (1 - alpha) z.
    """
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import coo_matrix

    M = D.shape[0]
    N = M - K
    tasks = list(range(K, M))
    arcs = []          # (k, i, j, cost); j == -1 is the end
    for k in range(K):
        for i in [k, *tasks]:
            for j in [*tasks, -1]:
                if i == j:
                    continue
                cost = 0.0 if j == -1 and (i == k or not closed) else D[i, k if j == -1 else j]
                arcs.append((k, i, j, cost))
    nx = len(arcs)
    nu = N
    nvar = nx + nu + 1       # arcs, MTZ orders, z
    ri: list[int] = []
    ci: list[int] = []
    vals: list[float] = []
    lo: list[float] = []
    hi: list[float] = []

    def row(coeffs: dict[int, float], low: float, high: float) -> None:
        for c, v in coeffs.items():
            ri.append(len(lo))
            ci.append(c)
            vals.append(v)
        lo.append(low)
        hi.append(high)

    into: dict[tuple[int, int], list[int]] = {}
    out: dict[tuple[int, int], list[int]] = {}
    for a, (k, i, j, _) in enumerate(arcs):
        into.setdefault((k, j), []).append(a)
        out.setdefault((k, i), []).append(a)
    for t in tasks:   # visited once
        row({a: 1.0 for k in range(K) for a in into.get((k, t), [])}, 1, 1)
    for k in range(K):
        row({a: 1.0 for a in out[(k, k)]}, 1, 1)
        row({a: 1.0 for a in into[(k, -1)]}, 1, 1)
        for t in tasks:
            c = {a: 1.0 for a in into.get((k, t), [])}
            for a in out.get((k, t), []):
                c[a] = c.get(a, 0.0) - 1.0
            row(c, 0, 0)
        c = {a: arcs[a][3] for a in range(nx) if arcs[a][0] == k}   # z >= L_k
        c[nx + nu] = -1.0
        row(c, -np.inf, 0)
    for a, (k, i, j, _) in enumerate(arcs):   # MTZ: u_i - u_j + N x <= N - 1
        if i >= K and j >= K:
            ui, uj = nx + i - K, nx + j - K
            row({ui: 1.0, uj: -1.0, a: float(N)}, -np.inf, N - 1)
    A = coo_matrix((vals, (ri, ci)), shape=(len(lo), nvar)).tocsr()
    cost = np.zeros(nvar)
    cost[:nx] = [alpha * c for (_, _, _, c) in arcs]
    cost[nx + nu] = 1.0 - alpha
    integrality = np.zeros(nvar)
    integrality[:nx] = 1
    lb = np.zeros(nvar)
    ub = np.ones(nvar)
    lb[nx:nx + nu] = 1
    ub[nx:nx + nu] = N
    ub[nx + nu] = np.inf
    res = milp(cost, constraints=LinearConstraint(A, lo, hi), integrality=integrality,
               bounds=Bounds(lb, ub), options={"time_limit": time_limit, "mip_rel_gap": 1e-9})
    if res.status != 0:
        raise RuntimeError(f"MILP not solved to optimality: {res.message}")
    return float(res.fun)


# --------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------

def load_best() -> dict:
    """The best-known file, each plan checked against its instance (:func:`check_best`)."""
    best = json.loads(BEST_KNOWN.read_text()) if BEST_KNOWN.exists() else {}
    check_best(best)
    return best


def check_best(best: dict) -> None:
    """Raise ValueError unless each best known's plan visits every task of its random
    instance exactly once and has the recorded J (so that anyone can verify a bar)."""
    instances = {name: (D, K) for name, D, K in map(random_instance, range(RANDOM_SUITE))}
    for name, rec in best.items():
        D, K = instances[name]
        routes = rec["routes"]
        tasks = sorted(t for r in routes for t in r)
        if len(routes) != K or tasks != list(range(K, D.shape[0])):
            raise ValueError(f"{BEST_KNOWN.name}: {name}: the plan is not one route per "
                             f"vehicle covering every task once")
        J = evaluate(D, routes, 0.5)[0]
        if abs(J - rec["J"]) > 1e-9 * J:
            raise ValueError(f"{BEST_KNOWN.name}: {name}: the plan's J is {J:.6f}, the "
                             f"file says {rec['J']:.6f}")


def record_best(best: dict, name: str, J: float, routes: list[list[int]], source: str
                ) -> bool:
    """Keep (J, routes) as the best known of ``name`` if J improves it; returns whether
    it did."""
    old = best.get(name)
    if old is None or J < old["J"] - 1e-9 * abs(old["J"]):
        best[name] = {"J": J, "source": source, "routes": [[int(t) for t in r] for r in routes]}
        return True
    return False


def save_best(best: dict) -> dict:
    """Write ``best`` merged with the file as it is now (another run may have improved it);
    returns what was written."""
    merged = load_best()
    for name, rec in best.items():
        record_best(merged, name, rec["J"], rec["routes"], rec["source"])
    write_text_atomic(BEST_KNOWN, best_text(merged))
    return merged


def best_text(best: dict) -> str:
    """The best-known file's text: sorted JSON, one line per route (readable, small diffs)."""
    text = json.dumps(dict(sorted(best.items())), indent=1)
    return re.sub(r"\[\s+([\d,\s]*?)\s+\]",
                  lambda m: "[" + re.sub(r"\s+", " ", m.group(1)) + "]", text) + "\n"


def section_random(ids: list[int], t_short: float, t_long: float, t_ref: float | None
                   ) -> list[str]:
    """The default search (its budget counted in iterations) and exchange at t_short and
    t_long s against OR-Tools at t_ref s (None: skip it) and the best knowns."""
    best = load_best()
    out = [f"| instance | default search (s) | exchange {t_short:g} s | exchange {t_long:g} s "
           f"| OR-Tools GLS {t_ref or 0:g} s | best known | default / best | {t_short:g} s / "
           f"OR-Tools | {t_long:g} s / best |", "|---|---|---|---|---|---|---|---|---|"]
    r_def, r_ref, r_best = [], [], []
    with Progress(len(ids), "random") as bar:
        for i in ids:
            name, D, K = random_instance(i)
            sols = [solve(D, K, 0.5, "exchange", seed=0),
                    solve(D, K, 0.5, "exchange", seed=0, time_limit=t_short),
                    solve(D, K, 0.5, "exchange", seed=0, time_limit=t_long)]
            srcs = ["exchange default", f"exchange {t_short:g}s", f"exchange {t_long:g}s"]
            if t_ref is not None:
                sols.append(solve(D, K, 0.5, "ortools", time_limit=t_ref))
                srcs.append(f"ortools {t_ref:g}s")
            for sol, src in zip(sols, srcs):
                record_best(best, name, sol.objective, sol.routes, src)
            d, a, b = (sol.objective for sol in sols[:3])
            c = sols[3].objective if t_ref is not None else math.nan
            bk = best[name]["J"]
            r_def.append(d / bk)
            r_ref.append(a / c)
            r_best.append(b / bk)
            out.append(f"| {name} | {d:.1f} ({sols[0].stats['time_s']:.1f}) | {a:.1f} | "
                       f"{b:.1f} | {c:.1f} | {bk:.1f} | {d / bk:.4f} | {a / c:.4f} "
                       f"| {b / bk:.4f} |")
            bar.update()
    save_best(best)
    above = sum(r > 1.005 for r in r_def)
    out.append(f"| **mean** | | | | | | **{np.mean(r_def):.4f}** (max {max(r_def):.4f}, "
               f"{above} above +0.5 %) | **{np.mean(r_ref):.4f}** (max {max(r_ref):.4f}) "
               f"| **{np.mean(r_best):.4f}** (max {max(r_best):.4f}) |")
    return out


def section_seeds(ids: list[int], seconds: float, seeds: int, target: float = 0.005
                  ) -> list[str]:
    """Exchange for ``seconds`` with seeds 0 .. seeds-1 on each instance, with its default
    parallel chains and, run right after each for the same time, one chain alone: ratios to
    the best known (recorded first, as in :func:`section_random`) and the runs above
    ``target``."""
    best = load_best()
    chains = (None, 1)
    out = [f"| instance | best known | best / median / worst of {seeds} ({seconds:g} s) "
           f"| above +{100 * target:g} % | one chain: best / median / worst | above |",
           "|---|---|---|---|---|---|"]
    ratios, missed = {c: [] for c in chains}, {c: [] for c in chains}
    with Progress(len(ids) * seeds * len(chains), "seeds") as bar:
        for i in ids:
            name, D, K = random_instance(i)
            js: dict[int | None, list[float]] = {c: [] for c in chains}
            for seed in range(seeds):
                for c in chains:
                    res = iterative_exchange(D, K, 0.5, seed=seed, time_limit=seconds,
                                             chains=c)
                    J = evaluate(D, res.routes, 0.5)[0]
                    js[c].append(J)
                    record_best(best, name, J, res.routes,
                                f"exchange seed {seed} {seconds:g}s"
                                + ("" if c is None else f" {c} chain"))
                    bar.update()
            bk = best[name]["J"]
            row = f"| {name} | {bk:.1f} |"
            for c in chains:
                r = np.array(js[c]) / bk
                ratios[c].append(r)
                missed[c].append(int((r > 1 + target).sum()))
                row += (f" {r.min():.4f} / {np.median(r):.4f} / {r.max():.4f} | "
                        f"{missed[c][-1]} of {seeds} |")
            out.append(row)
    save_best(best)
    row = "| **all** | |"
    for c in chains:
        row += f" mean {np.mean(ratios[c]):.4f} | **{sum(missed[c])} of {len(ids) * seeds}** |"
    out.append(row)
    for c in chains:
        above = np.array(missed[c]) / seeds
        out.append(f"\n{'One chain' if c == 1 else 'Default chains'}: one run per instance "
                   f"leaves on average {above.sum():.1f} of {len(ids)} instances above "
                   f"+{100 * target:g} %; all {len(ids)} within it with probability "
                   f"{np.prod(1 - above):.2f} (these runs' frequencies, independent seeds).")
    return out


def section_long(ids: list[int], seconds: float, solvers: list[str]) -> list[str]:
    """Best-known generation: each of ``solvers`` for ``seconds`` on every instance of ids.

    Exchange runs with seed 1 (the timed runs use seed 0).  The file is merged after every
    instance, so runs of different solvers may go on side by side (one per core).
    """
    label = {"exchange": "exchange (seed 1)", "ortools": "OR-Tools GLS"}
    source = {"exchange": "exchange seed 1", "ortools": "ortools"}  # as in the best-known file
    out = ["| instance | " + " | ".join(label[s] for s in solvers) + " | best known |",
           "|---|" + "---|" * len(solvers) + "---|"]
    with Progress(len(ids), "long") as bar:
        for i in ids:
            name, D, K = random_instance(i)
            sols = [solve(D, K, 0.5, s, seed=1, time_limit=seconds) for s in solvers]
            js = [sol.objective for sol in sols]
            best = {}
            for sol, s in zip(sols, solvers):
                record_best(best, name, sol.objective, sol.routes, f"{source[s]} {seconds:g}s")
            bk = save_best(best)[name]
            out.append(f"| {name} | " + " | ".join(f"{J:.1f}" for J in js)
                       + f" | {bk['J']:.1f} ({bk['source']}) |")
            bar.update()
    return out


def section_mtsplib(cases: list[tuple[str, int]], t_ex: float, t_ref: float) -> list[str]:
    out = [f"| instance | m | best known | exchange {t_ex:g} s | gap | OR-Tools GLS {t_ref:g} s "
           f"| gap |", "|---|---|---|---|---|---|---|"]
    gaps = []
    with Progress(len(cases), "mtsplib") as bar:
        for name, m in cases:
            D = mtsp_instance(name, m)
            bk = MTSP_BEST[(name, m)]
            a = solve(D, m, 0.0, "exchange", seed=0, time_limit=t_ex, closed=True).makespan
            c = solve(D, m, 0.0, "ortools", time_limit=t_ref, closed=True).makespan
            gaps.append(a / bk - 1)
            out.append(f"| {name} | {m} | {bk} | {a:.0f} | {100 * (a / bk - 1):+.2f} % | "
                       f"{c:.0f} | {100 * (c / bk - 1):+.2f} % |")
            bar.update()
    out.append(f"| **mean** | | | | **{100 * np.mean(gaps):+.2f} %** (max "
               f"{100 * max(gaps):+.2f} %) | | |")
    return out


def section_exact(ids: list[int], t_ex: float) -> list[str]:
    out = ["| # | N | K | alpha | closed | MILP optimum | exchange (paper) | "
           f"exchange {t_ex:g} s | MILP time s |", "|---|---|---|---|---|---|---|---|---|"]
    hits_plain = hits_timed = 0
    with Progress(len(ids), "exact") as bar:
        for i in ids:
            D, K, alpha, closed = small_instance(i)
            t0 = time.perf_counter()
            opt = milp_optimum(D, K, alpha, closed)
            t_milp = time.perf_counter() - t0
            a = solve(D, K, alpha, "exchange", closed=closed, time_limit=0).objective
            b = solve(D, K, alpha, "exchange", seed=0, time_limit=t_ex, closed=closed).objective
            ok_a = math.isclose(a, opt, rel_tol=1e-6, abs_tol=1e-6)
            ok_b = math.isclose(b, opt, rel_tol=1e-6, abs_tol=1e-6)
            hits_plain += ok_a
            hits_timed += ok_b
            out.append(f"| {i} | {D.shape[0] - K} | {K} | {alpha} | {closed} | {opt:.2f} | "
                       f"{a:.2f}{'' if ok_a else ' ✗'} | {b:.2f}{'' if ok_b else ' ✗'} | "
                       f"{t_milp:.1f} |")
            bar.update()
    out.append(f"| **optimal** | | | | | | **{hits_plain}/{len(ids)}** | "
               f"**{hits_timed}/{len(ids)}** | |")
    return out


def section_speed(sizes: list[tuple[int, int]], repeats: int = 5) -> list[str]:
    """Exchange without time limit and Stage A + B alone, alternated ``repeats`` times per
    size (deterministic: the same plan each time); the median time of each."""
    out = ["| N | K | Stage A+B s | exchange s | sweeps | J A+B | J exchange |",
           "|---|---|---|---|---|---|---|"]
    times = []
    with Progress(len(sizes) * repeats, "speed") as bar:
        for N, K in sizes:
            rng = np.random.default_rng(N)
            P = rng.random((K + N, 2)) * 10_000.0
            D = np.linalg.norm(P[:, None] - P[None], axis=2)
            t_ab, t_ex = [], []
            for _ in range(repeats):
                ab = solve(D, K, 0.5, "lpt_balanced")
                ex = solve(D, K, 0.5, "exchange", time_limit=0)
                t_ab.append(ab.stats["time_s"])
                t_ex.append(ex.stats["time_s"])
                bar.update()
            times.append(float(np.median(t_ex)))
            out.append(f"| {N} | {K} | {np.median(t_ab):.4f} | {times[-1]:.4f} | "
                       f"{ex.stats['sweeps']} | {ab.objective:.0f} | {ex.objective:.0f} |")
    if len(sizes) >= 2:
        n = np.log([s[0] for s in sizes])
        slope = np.polyfit(n, np.log(times), 1)[0]
        out.append(f"\nexchange time grows as N^{slope:.2f} over this range.")
    return out


def shipped_missions() -> list[Path]:
    """Every mission file that ships with the repository."""
    return sorted((ROOT / "missions").glob("*.yaml")) + sorted(
        (ROOT / "missions" / "bench").glob("*.yaml"))


def section_defaults(paths: list[Path], reference_s: float) -> list[str]:
    """The default search (budget counted in iterations, seed 0) against a ``reference_s``
    run (seed 0) and the paper's algorithm on every mission of ``paths``, one after the
    other per mission; the oracles come from bench's cache."""
    from gcs_planner.bench import load_dataset

    out = [f"| mission | K | N | paper: J (idle) | default: J (idle) | iterations | s | "
           f"{reference_s:g} s: J (idle) | default / {reference_s:g} s |",
           "|---|---|---|---|---|---|---|---|---|"]
    ratios = []
    with Progress(len(paths), "defaults") as bar:
        for path in paths:
            ds = load_dataset(path)
            args = (ds.dist, ds.n_vehicles, ds.alpha)
            sols = [solve(*args, "exchange", seed=0, time_limit=t, closed=ds.closed)
                    for t in (0, None, reference_s)]
            plain, default, ref = sols
            idle = [sum(1 for r in sol.routes if not r) for sol in sols]
            ratios.append(default.objective / ref.objective)
            out.append(f"| {ds.name} | {ds.n_vehicles} | {ds.dist.shape[0] - ds.n_vehicles} "
                       f"| {plain.objective:.1f} ({idle[0]}) | {default.objective:.1f} "
                       f"({idle[1]}) | {default.stats['ils_iterations']} | "
                       f"{default.stats['time_s']:.2f} | {ref.objective:.1f} ({idle[2]}) | "
                       f"{ratios[-1]:.4f} |")
            bar.update()
    out.append(f"| **max** | | | | | | | | **{max(ratios):.4f}** |")
    return out


#: One solve in a fresh process: eil76 with m = 3 (the matrix in argv[1]), closed, min-max,
#: 10 s (the issue's case).
_COLD_SOLVE = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from gcs_planner.planners import solve
sol = solve(np.load(sys.argv[1]), 3, 0.0, "exchange", seed=0, time_limit=10, closed=True)
print(json.dumps({"wall_s": time.perf_counter() - t0, "solve_s": sol.stats["time_s"],
                  "iterations": sol.stats["ils_iterations"], "makespan": sol.makespan}))
"""


def _run(args: list[str], **kwargs) -> str:  # noqa: ANN003 (subprocess.run's)
    """Run a command; its stdout, or an error carrying its stderr."""
    proc = subprocess.run(args, capture_output=True, text=True, **kwargs)
    if proc.returncode:
        raise RuntimeError(f"{' '.join(args[:4])}... failed:\n{proc.stderr[-2000:]}")
    return proc.stdout


def _plan_outputs(out: Path) -> dict[str, object]:
    """What ``plan`` wrote under ``out``, but its pictures and the timings in its JSON
    (name -> bytes, or the parsed JSON without ``timings_s``)."""
    def content(p: Path) -> object:
        if p.suffix != ".json":
            return p.read_bytes()
        data = json.loads(p.read_text())
        if isinstance(data, dict):
            data.pop("timings_s", None)
        return data

    return {str(p.relative_to(out)): content(p) for p in sorted(out.rglob("*"))
            if p.is_file() and p.suffix != ".png"}


def section_coldstart(rounds: int) -> list[str]:
    """Cold and warm wall times of the demo and of one 10 s solve, alternated per round,
    then two cold demos started at once on one more fresh clone.

    Each round clones the repository's HEAD afresh; its cold runs get empty numba and oracle
    cache directories (``NUMBA_CACHE_DIR``, ``GCS_PLANNER_CACHE``), its warm runs the same
    directories again.  Two concurrent first runs share a fresh clone and fresh caches (as
    two ``plan``s at once after an install), then a third loads what they cached: the three
    outputs must be the same.
    """
    rows: dict[str, list[tuple[float, str]]] = {k: [] for k in
                                                ("demo cold", "demo warm", "solve cold",
                                                 "solve warm", "prepare (install step)",
                                                 "demo first after prepare")}
    demo = ["-m", "gcs_planner", "plan", "missions/jacksboro_demo.yaml", "--out"]
    with tempfile.TemporaryDirectory() as tmp, Progress(6 * rounds + 1, "coldstart") as bar:
        matrix = Path(tmp) / "eil76-m3.npy"
        np.save(matrix, mtsp_instance("eil76", 3))

        def fresh(r: int | str) -> tuple[Path, dict[str, str]]:
            clone = Path(tmp) / f"clone{r}"
            subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
            return clone, {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / f"numba{r}"),
                           "GCS_PLANNER_CACHE": str(Path(tmp) / f"oracle{r}"),
                           "GCS_PLANNER_PROGRESS": "0", "PYTHONPATH": str(clone)}

        for r in range(rounds):
            clone, env = fresh(r)
            for kind in ("cold", "warm"):
                t0 = time.perf_counter()
                _run([sys.executable, *demo, str(Path(tmp) / f"out-{kind}")], cwd=clone,
                     env=env)
                rows[f"demo {kind}"].append((time.perf_counter() - t0, ""))
                bar.update()
                res = json.loads(_run([sys.executable, "-c", _COLD_SOLVE, str(matrix)],
                                      cwd=clone, env=env))
                rows[f"solve {kind}"].append(
                    (res["wall_s"], f"{res['iterations']} ILS iterations in "
                                    f"{res['solve_s']:.2f} s, makespan {res['makespan']:.0f}"))
                bar.update()
            # the README's install command: `prepare` on a fresh clone, then the demo
            clone, env = fresh(f"{r}-prepare")
            for name, args in (("prepare (install step)", ["-m", "gcs_planner", "prepare"]),
                               ("demo first after prepare", [*demo, str(Path(tmp) / "out-p")])):
                t0 = time.perf_counter()
                _run([sys.executable, *args], cwd=clone, env=env)
                rows[name].append((time.perf_counter() - t0, ""))
                bar.update()
        clone, env = fresh("concurrent")
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, *demo, str(Path(tmp) / f"out-both{i}")],
                                  cwd=clone, env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True) for i in range(2)]
        walls = []
        for proc in procs:
            err = proc.communicate()[1]
            walls.append(time.perf_counter() - t0)
            if proc.returncode:
                raise RuntimeError(f"concurrent first plan failed:\n{err[-2000:]}")
        t0 = time.perf_counter()
        _run([sys.executable, *demo, str(Path(tmp) / "out-after")], cwd=clone, env=env)
        walls.append(time.perf_counter() - t0)
        bar.update()
        warm = _plan_outputs(Path(tmp) / "out-after")
        same = all(_plan_outputs(Path(tmp) / f"out-both{i}") == warm for i in range(2))
    out = ["| run | wall s, each round | what the solve did (last round) |", "|---|---|---|"]
    for name, vals in rows.items():
        out.append(f"| {name} | {', '.join(f'{v:.1f}' for v, _ in vals)} | {vals[-1][1]} |")
    out.append(f"| 2 demos cold at once, then 1 warm | {', '.join(f'{w:.1f}' for w in walls)}"
               f" | outputs (but PNGs, timings) {'identical' if same else 'DIFFER'} |")
    for what, cold in (("demo", "demo cold"), ("solve", "solve cold"),
                       ("demo", "demo first after prepare")):
        ratios = [c / w for (c, _), (w, _) in zip(rows[cold], rows[f"{what} warm"])]
        out.append(f"\n{cold} / {what} warm = {', '.join(f'{x:.2f}' for x in ratios)}")
    return out


# --------------------------------------------------------------------------------------
# Large instances (issue 20)
# --------------------------------------------------------------------------------------

def large_table() -> list[dict]:
    """Sets I and II of mtsplib_large/README.md (table B): set, instance, n, m, BKS, LB."""
    rows = []
    for line in (MTSPLIB_LARGE / "README.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 9 or cells[0] not in ("I", "II"):
            continue
        bks = float(re.search(r"\*\*([\d.]+)\*\*", cells[4]).group(1))
        rows.append({"set": cells[0], "name": cells[1], "n": int(cells[2]), "m": int(cells[3]),
                     "bks": bks, "lb": float(cells[7]), "bks_is_lb": cells[8] == "yes"})
    return rows


def large_matrix(name: str, m: int) -> np.ndarray:
    """Real-valued distances of a mtsplib_large instance with K = m copies of the depot
    (city 1) as starts: Euclidean, or for ATT files sqrt((dx^2 + dy^2) / 10)."""
    # the file names keep their sources' case ("mtsp150" is mTSP150.tsp)
    path = next(p for p in MTSPLIB_LARGE.glob("*.tsp") if p.stem.lower() == name.lower())
    text = path.read_text()
    att = re.search(r"EDGE_WEIGHT_TYPE\s*:\s*ATT", text) is not None
    coords = []
    on = False
    for line in text.splitlines():
        if line.strip().startswith("NODE_COORD_SECTION"):
            on = True
            continue
        if on:
            if line.strip() in ("EOF", ""):
                break
            _, x, y = line.split()[:3]
            coords.append((float(x), float(y)))
    P = np.asarray(coords)
    P = np.vstack([np.repeat(P[:1], m, axis=0), P[1:]])
    sq = ((P[:, None, :] - P[None, :, :]) ** 2).sum(axis=2)
    return np.sqrt(sq / 10.0) if att else np.sqrt(sq)


def fill_empty_routes(D: np.ndarray, K: int, routes: list[list[int]]) -> list[list[int]]:
    """He & Hao's formulation: every tour visits a city.  Each empty route gets the one task
    whose move to it gives the least (makespan, total); closed routes."""
    routes = [list(r) for r in routes]
    for k in range(K):
        if routes[k]:
            continue
        best = None
        for j, r in enumerate(routes):
            if len(r) < 2:
                continue
            for i, t in enumerate(r):
                trial = [list(x) for x in routes]
                trial[k] = [t]
                del trial[j][i]
                _, total, makespan, _ = evaluate(D, trial, 0.0, True)
                if best is None or (makespan, total) < best[0]:
                    best = ((makespan, total), trial)
        routes = best[1]
    return routes


_LARGE_SOLVE = """
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from gcs_planner.planners import exchange
from gcs_planner.planners.exchange import iterative_exchange
D = np.load(sys.argv[2])
K, alpha, closed, limit = int(sys.argv[3]), float(sys.argv[4]), sys.argv[5] == "1", float(sys.argv[6])
if hasattr(exchange, "prepare_kernels"):
    exchange.prepare_kernels()
else:   # the code before issue 17: compile its kernels on a small instance, off the clock
    iterative_exchange(D[:K + 40, :K + 40], K, alpha, closed, seed=0, time_limit=3)
t0 = time.perf_counter()
res = iterative_exchange(D, K, alpha, closed, seed=0, time_limit=limit)
wall = time.perf_counter() - t0
trace = sorted((t, J) for c in res.stats.get("trace", []) for _, t, J in c)
local_s = res.stats.get("local_optimum_s")
if local_s is None:     # the code before issue 20 does not report it: time its plain descent
    t1 = time.perf_counter()
    iterative_exchange(D, K, alpha, closed, time_limit=0)
    local_s = time.perf_counter() - t1
print(json.dumps({"routes": res.routes, "wall_s": wall,
                  "iterations": res.stats.get("ils_iterations", 0),
                  "local_optimum_J": res.stats.get("local_optimum_J"),
                  "local_optimum_s": local_s,
                  "trace": trace, "rss_mb": PEAK_KB / 1024}))
""".replace("PEAK_KB", CHILD_PEAK_KB)


def large_solve(D: np.ndarray, K: int, alpha: float, closed: bool, limit: float,
                code: Path = ROOT) -> dict:
    """One time-limited solve in a fresh process running the code under ``code`` (its
    kernels prepared before the clock): routes, the call's wall time, ILS iterations, the
    (seconds, best J) trace, peak memory."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "D.npy"
        np.save(path, D)
        return json.loads(_run([sys.executable, "-c", _LARGE_SOLVE, str(code), str(path),
                                str(K), str(alpha), "1" if closed else "0", str(limit)]))


def section_large_set(rows: list[dict], scale: float) -> list[str]:
    """Set I / II instances at (n + 1) / 5 s x ``scale`` against their best known."""
    plans = json.loads(LARGE_PLANS.read_text()) if LARGE_PLANS.exists() else {}
    out = ["| set | instance | n | m | LKH-3 best known | LB | ours | gap | s | ILS iterations | "
           "peak MB |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    gaps = []
    with Progress(len(rows), "large") as bar:
        for row in rows:
            m = row["m"]
            D = large_matrix(row["name"], m)
            limit = (row["n"] + 1) / 5 * scale
            res = large_solve(D, m, 0.0, True, limit)
            routes = fill_empty_routes(D, m, res["routes"])
            makespan = evaluate(D, routes, 0.0, True)[2]
            gap = makespan / row["bks"] - 1
            gaps.append(gap)
            key = f"{row['name']}-m{m}"
            if makespan < row["bks"] - 5e-3 and makespan < plans.get(key, {}).get(
                    "makespan", np.inf):
                plans[key] = {"makespan": makespan, "bks": row["bks"],
                              "routes": [[0] + [int(t) - m + 1 for t in r] + [0]
                                         for r in routes],
                              "note": "cities numbered from 0 = the depot (city 1 of the file)"}
                write_text_atomic(LARGE_PLANS, json.dumps(plans, indent=1, sort_keys=True) + "\n")
            mark = " (= LB)" if abs(makespan - row["lb"]) < 5e-3 else ""
            out.append(f"| {row['set']} | {row['name']} | {row['n']} | {m} | {row['bks']:.2f} | "
                       f"{row['lb']:.2f} | {makespan:.2f}{mark} | {100 * gap:+.2f} % | "
                       f"{res['wall_s']:.0f} | {res['iterations']} | {res['rss_mb']:.0f} |")
            bar.update()
    out.append(f"| **mean** | | | | | | | **{100 * np.mean(gaps):+.2f} %** (max "
               f"{100 * max(gaps):+.2f} %) | | | |")
    return out


def uniform_instance(N: int, K: int, seed: int, clustered: bool = False) -> np.ndarray:
    """N tasks and K starts on a 10 km square (as the random suite), uniform or clustered."""
    rng = np.random.default_rng(seed)
    side_m = 10_000.0
    if clustered:
        centres = rng.random((int(rng.integers(3, 7)), 2)) * side_m
        tasks = centres[rng.integers(0, len(centres), N)] + rng.normal(0, 0.05 * side_m, (N, 2))
    else:
        tasks = rng.random((N, 2)) * side_m
    P = np.vstack([rng.random((K, 2)) * side_m, tasks])
    return np.linalg.norm(P[:, None] - P[None], axis=2)


def section_large_5000(limits: list[float], baseline: Path | None, png: Path | None
                       ) -> list[str]:
    """N = 5000, K = 50 at each time limit (and the baseline code at the middle one)."""
    D = uniform_instance(5000, 50, 0)
    runs = [("ours", lim, ROOT) for lim in limits]
    if baseline is not None:
        runs.insert(1, ("baseline", limits[len(limits) // 2], baseline))
    out = ["| code | time limit s | wall s | wall / limit | local optimum J | J | ILS iterations "
           "| iterations / s | idle vehicles | peak MB |", "|---|---|---|---|---|---|---|---|---|---|"]
    traces = {}
    with Progress(len(runs), "large 5000") as bar:
        for who, lim, code in runs:
            res = large_solve(D, 50, 0.5, False, lim, code)
            J = evaluate(D, res["routes"], 0.5)[0]
            ils_s = max(res["wall_s"] - res["local_optimum_s"], 1e-9)
            idle = sum(1 for r in res["routes"] if not r)
            out.append(f"| {who} | {lim:g} | {res['wall_s']:.1f} | {res['wall_s'] / lim:.3f} | "
                       f"{res['local_optimum_J']:.0f} | {J:.0f} | {res['iterations']} | "
                       f"{res['iterations'] / ils_s:.0f} | {idle} | {res['rss_mb']:.0f} |")
            if who == "ours":
                traces[lim] = res["trace"]
            bar.update()
    if png is not None:
        from gcs_planner.plots import use_file_backend
        use_file_backend()
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4.5))
        for lim, tr in traces.items():
            t = [x for x, _ in tr]
            J = np.minimum.accumulate([y for _, y in tr])
            ax.step(t + [lim], list(J) + [J[-1]], where="post", label=f"time limit {lim:g} s")
        ax.set_xscale("log")
        ax.set_xlabel("seconds since the ILS started (log)")
        ax.set_ylabel("best J (m)")
        ax.set_title("N = 5000 tasks, K = 50 vehicles (uniform, open, alpha 0.5)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(png, dpi=110)
        plt.close(fig)
        out.append(f"\nJ against time: {png}")
    return out


def section_large_ortools(t_ours: float, t_ref: float) -> list[str]:
    """N = 1000, K = 20, open, alpha 0.5, uniform and clustered: ours against OR-Tools."""
    out = [f"| instance | ours {t_ours:g} s | OR-Tools GLS {t_ref:g} s | ours / OR-Tools |",
           "|---|---|---|---|"]
    with Progress(2, "large ortools") as bar:
        for clustered in (False, True):
            D = uniform_instance(1000, 20, 1, clustered)
            a = solve(D, 20, 0.5, "exchange", seed=0, time_limit=t_ours)
            b = solve(D, 20, 0.5, "ortools", time_limit=t_ref)
            out.append(f"| {'clustered' if clustered else 'uniform'} N1000 K20 | "
                       f"{a.objective:.0f} | {b.objective:.0f} | "
                       f"{a.objective / b.objective:.4f} |")
            bar.update()
    return out


def parse_ids(text: str, n: int) -> list[int]:
    if text == "all":
        return list(range(n))
    ids: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        ids.extend(range(int(lo), int(hi or lo) + 1))
    return ids


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: few instances, short limits")
    ap.add_argument("--sections", default="random,mtsplib,exact,speed")
    ap.add_argument("--instances", default="all", help="random suite ids, e.g. 0-4,7")
    ap.add_argument("--long", type=float, metavar="SECONDS",
                    help="best-known generation: SECONDS per solver and random instance")
    ap.add_argument("--solvers", default="exchange,ortools",
                    help="--long: which solvers (exchange, ortools; default both)")
    ap.add_argument("--seeds", type=int, default=4, help="seeds section: seeds per instance")
    ap.add_argument("--large", default="I,5000,ortools",
                    help="large section: any of I, II, 5000, ortools")
    ap.add_argument("--budget-scale", type=float, default=1.0,
                    help="large section: Sets I/II at (n + 1) / 5 s times this")
    ap.add_argument("--baseline-rev", default=None,
                    help="large section: the code (a git revision) N = 5000 is compared with")
    ap.add_argument("--large-png", type=Path, default=ROOT / "docs" / "img" / "large_5000.png")
    ap.add_argument("--no-ortools", action="store_true",
                    help="random section: exchange only (no OR-Tools reference runs)")
    args = ap.parse_args(argv)

    prepare_kernels()   # solve() does it too, before its clock; here once for all sections

    if args.long:
        print("\n".join(section_long(parse_ids(args.instances, RANDOM_SUITE), args.long,
                                     args.solvers.split(","))))
        return 0
    q = args.quick
    for sec in args.sections.split(","):
        print(f"\n### {sec}\n", flush=True)
        if sec == "random":
            ids = [0, 5, 19] if q else parse_ids(args.instances, RANDOM_SUITE)
            t_short, t_long, t_ref = (0.5, 1.0, 2.0) if q else (2.0, 10.0, 30.0)
            lines = section_random(ids, t_short, t_long, None if args.no_ortools else t_ref)
        elif sec == "seeds":
            ids = [0, 12] if q else parse_ids(args.instances, RANDOM_SUITE)
            lines = section_seeds(ids, 1.0 if q else 10.0, 2 if q else args.seeds)
        elif sec == "mtsplib":
            cases = [("eil51", 3)] if q else list(MTSP_BEST)
            lines = section_mtsplib(cases, *((1.0, 1.0) if q else (10.0, 5.0)))
        elif sec == "exact":
            lines = section_exact(list(range(3 if q else 20)), 0.2 if q else 1.0)
        elif sec == "speed":
            sizes = [(100, 4), (200, 8)] if q else [(100, 4), (200, 8), (400, 8), (700, 14),
                                                   (1000, 20)]
            lines = section_speed(sizes)
        elif sec == "defaults":
            paths = shipped_missions()
            lines = section_defaults(paths[:3] if q else paths, 2.0 if q else 60.0)
        elif sec == "coldstart":
            lines = section_coldstart(1 if q else 2)
        elif sec == "large":
            lines = []
            parts = args.large.split(",")
            names = None if args.instances == "all" else set(args.instances.split(","))
            for part in ("I", "II"):
                if part in parts:
                    rows = [r for r in large_table() if r["set"] == part
                            and (names is None or r["name"] in names
                                 or f"{r['name']}-m{r['m']}" in names)]
                    lines += section_large_set(rows[:2] if q else rows,
                                               0.05 if q else args.budget_scale) + [""]
            if "5000" in parts:
                with tempfile.TemporaryDirectory() as tmp:
                    base = None
                    if args.baseline_rev:
                        base = Path(tmp) / "baseline"
                        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(base)],
                                       check=True)
                        subprocess.run(["git", "-C", str(base), "checkout", "--quiet",
                                        args.baseline_rev], check=True)
                    lines += section_large_5000([2.0, 4.0] if q else [10.0, 30.0, 120.0],
                                                base, args.large_png) + [""]
            if "ortools" in parts:
                lines += section_large_ortools(*((2.0, 4.0) if q else (30.0, 120.0)))
        else:
            raise SystemExit(f"unknown section {sec!r}")
        print("\n".join(lines), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The planner benchmark's best-known file: every bar the 10 s target is measured against is
a plan anyone can check, not a bare number."""

from __future__ import annotations

import copy
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_planner",
                                                  ROOT / "benchmarks" / "bench_planner.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_best_known_is_a_plan_with_its_recorded_J(bench) -> None:
    best = bench.load_best()  # checks every plan
    names = (bench.random_instance(i)[0] for i in range(bench.RANDOM_SUITE))
    assert sorted(best) == sorted(names)


def _flown(rec: dict) -> list[int]:
    return next(r for r in rec["routes"] if r)


@pytest.mark.parametrize("tamper, message", [
    (lambda rec: rec.update(J=rec["J"] * 0.999), "the plan's J is"),
    (lambda rec: _flown(rec).pop(), "covering every task once"),
    (lambda rec: _flown(rec).append(_flown(rec)[0]), "covering every task once"),
    (lambda rec: rec["routes"].pop(), "one route per vehicle"),
])
def test_a_best_known_that_its_plan_does_not_back_is_refused(bench, tamper, message) -> None:
    best = copy.deepcopy(bench.load_best())
    name = sorted(best)[3]
    tamper(best[name])
    with pytest.raises(ValueError, match=f"{name}: .*{message}"):
        bench.check_best(best)


def test_record_best_keeps_the_plan_only_when_J_improves(bench) -> None:
    best: dict = {}
    assert bench.record_best(best, "x", 10.0, [[4, 5], []], "a")
    assert not bench.record_best(best, "x", 10.0, [[5, 4], []], "b")
    assert bench.record_best(best, "x", 9.0, [[5], [4]], "c")
    assert best["x"] == {"J": 9.0, "source": "c", "routes": [[5], [4]]}


def _tsp_coords(path: Path) -> tuple[list[tuple[float, float]], bool]:
    """The cities of a TSPLIB file (in file order) and whether it is an ATT instance; read
    here, not with the benchmark's reader, so that the check is independent of it."""
    lines = path.read_text().splitlines()
    att = any(line.replace(" ", "") == "EDGE_WEIGHT_TYPE:ATT" for line in lines)
    start = next(i for i, line in enumerate(lines) if line.strip() == "NODE_COORD_SECTION")
    coords = []
    for line in lines[start + 1:]:
        parts = line.split()
        if len(parts) < 3:
            break
        coords.append((float(parts[1]), float(parts[2])))
    return coords, att


def test_every_plan_below_a_set_I_or_II_best_known_is_checked_from_the_tsp_file(
        shared_dir: Path) -> None:
    """benchmarks/mtsp_large_plans.json: closed tours from the depot (city 1), each city of
    the file exactly once, every tour non-empty, the makespan of real-valued distances (ATT:
    sqrt((dx^2 + dy^2) / 10)) as recorded and below the best known value."""
    import json
    import math

    plans = json.loads((ROOT / "benchmarks" / "mtsp_large_plans.json").read_text())
    files = {p.stem.lower(): p for p in (shared_dir / "benchmarks/mtsplib_large").glob("*.tsp")}
    assert plans
    for key, plan in plans.items():
        name, m = key.rsplit("-m", 1)
        coords, att = _tsp_coords(files[name.lower()])
        tours = plan["routes"]
        assert len(tours) == int(m), key
        assert all(len(t) > 2 and t[0] == t[-1] == 0 for t in tours), key
        assert sorted(c for t in tours for c in t[1:-1]) == list(range(1, len(coords))), key

        def d(a: int, b: int) -> float:
            (xa, ya), (xb, yb) = coords[a], coords[b]
            sq = (xa - xb) ** 2 + (ya - yb) ** 2
            return math.sqrt(sq / 10.0) if att else math.sqrt(sq)

        makespan = max(sum(d(a, b) for a, b in zip(t, t[1:])) for t in tours)
        assert makespan == pytest.approx(plan["makespan"], rel=1e-9), key
        assert makespan < plan["bks"], key

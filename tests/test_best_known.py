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

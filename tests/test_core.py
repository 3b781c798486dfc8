"""Objective, solution validation and atomic outputs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs_planner.atomic import atomic_directory, write_text_atomic
from gcs_planner.errors import PlanningError
from gcs_planner.planners import check_routes
from gcs_planner.planners.objective import better, evaluate, route_length

ROOT = Path(__file__).resolve().parent.parent


def test_route_length_open_and_closed() -> None:
    d = np.array([[0, 1, 5], [1, 0, 2], [5, 2, 0]], dtype=float)
    assert route_length(d, 0, [1, 2]) == 3.0
    assert route_length(d, 0, [1, 2], closed=True) == 8.0
    assert route_length(d, 0, []) == 0.0


def test_evaluate_objective() -> None:
    d = np.array([[0, 0, 3, 4], [0, 0, 6, 1], [3, 6, 0, 2], [4, 1, 2, 0]], dtype=float)
    J, total, makespan, lengths = evaluate(d, [[2], [3]], alpha=0.5)
    assert lengths == [3.0, 1.0]
    assert (total, makespan, J) == (4.0, 3.0, 3.5)


def test_better_breaks_ties_by_makespan_then_total() -> None:
    assert better((1.0, 5.0, 9.0), (2.0, 1.0, 1.0))
    assert better((1.0, 4.0, 9.0), (1.0, 5.0, 1.0))
    assert better((1.0, 5.0, 8.0), (1.0, 5.0, 9.0))
    assert not better((1.0, 5.0, 9.0), (1.0, 5.0, 9.0))


@pytest.mark.parametrize("routes, message", [
    ([[2, 3], [3]], "task node(s) 3 visited more than once"),
    ([[2], []], "task node(s) 3 never visited"),
    ([[2, 3]], "1 routes for 2 vehicles"),
    ([[2, 3], [1]], "node(s) 1 visited, which are no tasks (tasks are nodes 2..3)"),
    ([[2, 3, 9], []], "node(s) 9 visited, which are no tasks"),
])
def test_check_routes_names_what_a_faulty_planner_got_wrong(routes, message) -> None:
    check_routes([[2], [3]], 2, 4)
    with pytest.raises(PlanningError) as info:
        check_routes(routes, 2, 4, "greedy")
    text = str(info.value)
    assert text.startswith("planner 'greedy' returned an invalid plan: ") and message in text
    assert "\n" not in text and "another --method" in text


def test_check_routes_holds_under_python_optimised() -> None:
    """Raised by code, not by ``assert``: ``python -O`` strips asserts."""
    code = ("from gcs_planner.errors import PlanningError\n"
            "from gcs_planner.planners import check_routes\n"
            "assert False, 'asserts are on'\n"
            "try:\n"
            "    check_routes([[2, 3], [3]], 2, 4)\n"
            "except PlanningError as e:\n"
            "    print('refused:', e)\n")
    done = subprocess.run([sys.executable, "-O", "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("refused: the planner returned an invalid plan")


def test_solve_refuses_a_registered_planner_that_drops_a_task(monkeypatch) -> None:
    from gcs_planner import planners

    def dropping(dist, n_vehicles, **_):
        return planners.PlannerResult(routes=[[n_vehicles]] + [[] for _ in range(n_vehicles - 1)])

    planners._load_all()
    monkeypatch.setitem(planners._REGISTRY, "dropping", dropping)
    d = np.ones((5, 5)) - np.eye(5)
    with pytest.raises(PlanningError, match=r"planner 'dropping' .* task node\(s\) 3, 4 never"):
        planners.solve(d, 2, method="dropping")


def test_atomic_directory_keeps_old_output_on_failure(tmp_path) -> None:
    out = tmp_path / "out"
    with atomic_directory(out) as d:
        write_text_atomic(d / "a.txt", "good")
    with pytest.raises(RuntimeError):
        with atomic_directory(out) as d:
            write_text_atomic(d / "a.txt", "broken")
            raise RuntimeError("planner failed")
    assert (out / "a.txt").read_text() == "good"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_atomic_outputs_get_normal_permissions(tmp_path) -> None:
    import os
    import stat

    mask = os.umask(0o022)
    try:
        with atomic_directory(tmp_path / "out") as d:
            write_text_atomic(d / "a.txt", "x")
    finally:
        os.umask(mask)
    assert stat.S_IMODE((tmp_path / "out" / "a.txt").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o755

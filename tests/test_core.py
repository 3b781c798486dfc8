"""Objective, solution validation and atomic outputs."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_planner.atomic import atomic_directory, write_text_atomic
from gcs_planner.planners import check_routes
from gcs_planner.planners.objective import better, evaluate, route_length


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


def test_check_routes_rejects_duplicates() -> None:
    check_routes([[2], [3]], 2, 4)
    with pytest.raises(AssertionError):
        check_routes([[2, 3], [3]], 2, 4)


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

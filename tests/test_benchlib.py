"""The benchmarks' shared helpers (benchmarks/benchlib.py)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _benchlib():
    spec = importlib.util.spec_from_file_location("benchlib", ROOT / "benchmarks" / "benchlib.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_child_reports_its_own_peak_memory_not_its_parents():
    # a benchmark starts each measured run in a child of a parent that may be large (after
    # compiling the kernels); the child's figure must not include it
    ballast = np.ones(300_000_000 // 8)     # 300 MB resident here
    code = f"x = bytearray(50_000_000); print({_benchlib().CHILD_PEAK_KB})"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    peak_kb = int(out)
    assert 50_000 < peak_kb < 150_000       # its 50 MB and the interpreter, not our 300 MB
    assert ballast.sum() == ballast.size

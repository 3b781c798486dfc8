"""What the benchmark scripts share: best-of-N timing and their sections of docs/benchmarks.md.

The scripts run as ``python benchmarks/bench_NAME.py`` (this folder is then on ``sys.path``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS_MD = ROOT / "docs" / "benchmarks.md"

#: Python expression for the peak resident memory of the process evaluating it, kB, that a
#: benchmark's child process reports: the high-water mark of its own address space (VmHWM,
#: Linux).  Not getrusage's ``ru_maxrss``: Linux carries that over fork and exec, so a child
#: reports at least its parent's size when it was started (the planner benchmark's children,
#: ~180 MB, read 417-458 MB after the parent had compiled the kernels).
CHILD_PEAK_KB = ("next(int(line.split()[1]) for line in open('/proc/self/status') "
                 "if line.startswith('VmHWM:'))")


def best_of(n: int, fn: Callable[[], Any]) -> tuple[float, Any]:
    """The shortest wall time of ``n`` calls of ``fn`` (seconds), and what the last returned."""
    best, out = math.inf, None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def write_section(heading: str, text: str, doc: Path = BENCHMARKS_MD) -> None:
    """Replace the body of the section ``heading`` (a ``## `` line) of ``doc`` with ``text``,
    atomically; a missing section is appended."""
    from gcs_planner.atomic import write_text_atomic

    content = doc.read_text()
    if heading not in content:
        content = content.rstrip() + "\n\n" + heading + "\n"
    start = content.index(heading) + len(heading)
    end = content.find("\n## ", start)
    end = len(content) if end < 0 else end
    write_text_atomic(doc, content[:start] + "\n\n" + text.strip() + "\n" + content[end:])

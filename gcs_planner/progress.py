"""A dependency-free progress bar on stderr (silent when stderr is not a terminal unless forced)."""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO


class Progress:
    """Minimal progress bar: ``with Progress(total, "oracle") as bar: bar.update(1)``.

    Drawn on stderr, at most ~10 redraws per second.  It is drawn when stderr is a TTY or
    when the environment sets ``GCS_PLANNER_PROGRESS=1``; ``GCS_PLANNER_PROGRESS=0`` or
    ``enabled=False`` silences it.
    """

    def __init__(self, total: int, label: str, *, enabled: bool | None = None,
                 stream: TextIO | None = None) -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            env = os.environ.get("GCS_PLANNER_PROGRESS")
            enabled = env == "1" if env in ("0", "1") else self.stream.isatty()
        self.enabled = enabled
        self._start = time.monotonic()
        self._last_draw = 0.0

    def __enter__(self) -> Progress:
        self._draw(force=True)
        return self

    def __exit__(self, *exc: object) -> None:
        self._draw(force=True)
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` steps."""
        self.done = min(self.done + n, self.total) if self.total else self.done + n
        self._draw()

    def _draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last_draw < 0.1:
            return
        self._last_draw = now
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * width)
        elapsed = now - self._start
        self.stream.write(f"\r{self.label:<12} [{bar:<{width}}] {self.done}/{self.total} {elapsed:5.1f}s")
        self.stream.flush()

"""Dependency-free progress on stderr (silent when stderr is not a terminal unless forced).

:class:`Progress` is one bar for one loop; :class:`ProgressGroup` shows several tasks that
advance concurrently (one thread each, e.g. vehicles uploading at once) without their
output overwriting each other.
"""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from dataclasses import dataclass
from typing import TextIO


def _enabled(enabled: bool | None, stream: TextIO) -> bool:
    """``enabled`` if given, else ``GCS_PLANNER_PROGRESS`` (0/1), else whether ``stream`` is a TTY."""
    if enabled is not None:
        return enabled
    env = os.environ.get("GCS_PLANNER_PROGRESS")
    return env == "1" if env in ("0", "1") else stream.isatty()


class _Throttle:
    """Lets a redraw through at most every ``interval`` seconds (forced ones always)."""

    def __init__(self, interval: float = 0.1) -> None:
        self.interval = interval
        self._last = 0.0

    def due(self, force: bool = False) -> bool:
        now = time.monotonic()
        if not force and now - self._last < self.interval:
            return False
        self._last = now
        return True


_LOG_AFTER_S = 1.0  # Progress(log_every=...) writes no line before this much time


def _duration(seconds: float) -> str:
    """``42 s``, ``3 min 07 s``, ``1 h 05 min``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class Progress:
    """Minimal progress bar: ``with Progress(total, "oracle") as bar: bar.update(1)``.

    Drawn on stderr, at most ~10 redraws per second, with the time so far and, once a step
    is done, an estimate of the time left.  It is drawn when stderr is a TTY or when the
    environment sets ``GCS_PLANNER_PROGRESS=1``; ``GCS_PLANNER_PROGRESS=0`` or
    ``enabled=False`` silences it.  With ``log_every`` (a fraction), a stream the bar is not
    drawn on (a log file) gets a line each time that fraction of the total is passed (once
    the work has taken a second: quick work logs nothing), unless silenced the same way.
    """

    def __init__(self, total: int, label: str, *, enabled: bool | None = None,
                 stream: TextIO | None = None, log_every: float | None = None,
                 unit: str = "", scale: float = 1.0) -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.done = 0
        self.unit = unit        # shown after the counts ("s", "iterations")
        self.scale = scale      # counts are shown multiplied by it (0.1: tenths of a unit)
        self.status = ""        # free text after the times ("best J 65,821")
        self._width = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = _enabled(enabled, self.stream)
        silenced = enabled is False or os.environ.get("GCS_PLANNER_PROGRESS") == "0"
        self._log_every = log_every if log_every and not self.enabled and not silenced else None
        self._start = time.monotonic()
        self._throttle = _Throttle()

    def __enter__(self) -> Progress:
        self._draw(force=True)
        return self

    def __exit__(self, *exc: object) -> None:
        self._draw(force=True)
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

    def update(self, n: int = 1, status: str | None = None) -> None:
        """Advance by ``n`` steps (and replace the status text, if given)."""
        self.set(self.done + n, status)

    def set(self, done: int, status: str | None = None) -> None:
        """Set the count to ``done`` steps (and replace the status text, if given)."""
        before = self.done
        self.done = min(done, self.total) if self.total else done
        if status is not None:
            self.status = status
        if self._log_every and self.total:
            step = self._log_every * self.total
            # Quick work (under a second so far) logs nothing: the line would be noise.
            if (int(self.done / step + 1e-9) > int(before / step + 1e-9)
                    and time.monotonic() - self._start >= _LOG_AFTER_S):
                self.stream.write(f"{self.label}: {self._counts()} "
                                  f"({100 * self.done // self.total} %){self._times()}"
                                  f"{self._status()}\n")
                self.stream.flush()
        self._draw()

    def _counts(self) -> str:
        """``12/40``, ``3.2/10.0 s`` (scaled counts, with the unit)."""
        if self.scale == 1.0:
            counts = f"{self.done}/{self.total}"
        else:
            counts = f"{self.done * self.scale:.1f}/{self.total * self.scale:.1f}"
        return counts + (f" {self.unit}" if self.unit else "")

    def _status(self) -> str:
        return f"  {self.status}" if self.status else ""

    def _times(self) -> str:
        """``, 12 s, ETA 1 min 05 s`` (no ETA before the first step or after the last)."""
        elapsed = time.monotonic() - self._start
        text = f", {_duration(elapsed)}"
        if 0 < self.done < self.total:
            text += f", ETA {_duration(elapsed * (self.total - self.done) / self.done)}"
        return text

    def _draw(self, force: bool = False) -> None:
        if not self.enabled or not self._throttle.due(force):
            return
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * width)
        line = f"{self.label:<12} [{bar:<{width}}] {self._counts()}{self._times()}{self._status()}"
        self.stream.write("\r" + line.ljust(self._width))
        self.stream.flush()
        self._width = len(line)
        self._width = len(line)


@dataclass
class _Task:
    done: int = 0
    total: int | None = None  # None until known
    failed: bool = False


class ProgressGroup:
    """Progress of several concurrent tasks, drawn by whichever thread updates (under a lock).

    ``with ProgressGroup("upload") as group: group.add("uav1"); group.set_total("uav1", 120);
    group.update("uav1")`` from any thread.  On a TTY everything is one line, redrawn with
    ``\\r`` at most ~10 times per second and cut to the terminal width::

        upload [#########           ] 152/340   3.2s  uav1 120/120  uav2 32/220

    On a stream that is not a terminal (forced with ``GCS_PLANNER_PROGRESS=1``: a log file,
    CI) a ``\\r`` line would pile up, so each task gets a line of its own when it passes a
    quarter of its total.  Either way the group ends with the line of every task's final
    count.  Enabled as :class:`Progress`; :meth:`note` prints a message without breaking
    the bar (and also when disabled).
    """

    _WIDTH = 20

    def __init__(self, label: str, *, enabled: bool | None = None,
                 stream: TextIO | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = _enabled(enabled, self.stream)
        self._tty = self.enabled and self.stream.isatty()
        self._tasks: dict[str, _Task] = {}
        self._lock = threading.Lock()
        self._start = time.monotonic()
        self._throttle = _Throttle()
        self._drawn = 0  # length of the TTY line on screen, 0 when none

    def __enter__(self) -> ProgressGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            if self.enabled and self._tasks:
                self._emit(self._line())

    def add(self, name: str) -> None:
        """Show ``name`` (in the order added) before its total is known."""
        with self._lock:
            self._tasks.setdefault(name, _Task())

    def set_total(self, name: str, total: int) -> None:
        """(Re)start ``name`` at 0 of ``total`` steps."""
        with self._lock:
            self._tasks[name] = _Task(total=max(int(total), 0))
            self._draw()

    def update(self, name: str, n: int = 1) -> None:
        """Advance ``name`` by ``n`` steps."""
        with self._lock:
            task = self._tasks[name]
            before, total = task.done, task.total or 0
            task.done = min(before + n, total)
            if self._tty:
                self._draw()
            elif self.enabled and total and 4 * task.done // total > 4 * before // total:
                self._emit(f"{self.label} {self._task_text(name)}"
                           f" ({100 * task.done // total}%)")

    def fail(self, name: str) -> None:
        """Mark ``name`` as failed (it will not complete)."""
        with self._lock:
            self._tasks.setdefault(name, _Task()).failed = True
            self._draw(force=True)

    def note(self, text: str) -> None:
        """Print ``text`` on its own line, the bar redrawn below it."""
        with self._lock:
            self._emit(text)
            self._draw(force=True)

    # -- drawing (the caller holds the lock) ------------------------------------------------

    def _task_text(self, name: str) -> str:
        task = self._tasks[name]
        count = "" if task.total is None else f" {task.done}/{task.total}"
        if task.failed:
            return f"{name}{count} FAILED"
        return f"{name}{count or ' waiting'}"

    def _line(self) -> str:
        done = sum(t.done for t in self._tasks.values())
        total = sum(t.total or 0 for t in self._tasks.values())
        bar = "#" * int(self._WIDTH * done / total) if total else ""
        tasks = "  ".join(self._task_text(name) for name in self._tasks)
        return (f"{self.label} [{bar:<{self._WIDTH}}] {done}/{total} "
                f"{time.monotonic() - self._start:5.1f}s  {tasks}")

    def _draw(self, force: bool = False) -> None:
        if not self._tty or not self._throttle.due(force):
            return
        line = self._line()[:shutil.get_terminal_size().columns - 1]
        self.stream.write("\r" + line.ljust(self._drawn))
        self.stream.flush()
        self._drawn = len(line)

    def _emit(self, text: str) -> None:
        """Write ``text`` as a whole line (over the TTY bar, when one is drawn)."""
        if self._tty and self._drawn:
            text = "\r" + text.ljust(self._drawn)
            self._drawn = 0
        self.stream.write(text + "\n")
        self.stream.flush()

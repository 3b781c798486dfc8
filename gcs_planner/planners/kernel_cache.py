"""Numba's on-disk cache of the planner kernels: keyed on every source of the package, and
filled by one process at a time.

Numba keys a cached kernel on the source file that defines it, never on the files of the
kernels it calls and inlines.  The ILS of ``exchange.py`` inlines the moves of ``moves.py``;
after a change of ``moves.py`` alone (a pull or a checkout touching only that file) its
cache would go on running the old moves (a benchmark here once measured the previous moves
that way).  :func:`install` makes numba stamp every cached kernel of a package with a hash
of *all* the package's sources instead, so a kernel compiled from other sources is never
loaded; nothing is deleted, so a concurrent run never loses a file it is reading.  The cache
stays where numba puts it (``NUMBA_CACHE_DIR`` if set, else ``__pycache__`` beside the
source, else the user's cache directory).

Numba writes each cache file atomically, but two processes compiling at once may still
overwrite each other's index entries.  :func:`cache_lock` is an inter-process lock that the
planners hold while they compile or load their kernels (``exchange.prepare_kernels``): of two
first runs started together one compiles and writes the cache, the other waits for it and
then loads what it wrote.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from numba.core import caching

try:
    import fcntl
except ImportError:     # not POSIX: no inter-process lock (numba's atomic writes remain)
    fcntl = None  # type: ignore[assignment]

#: Name of the lock file, in the package's ``__pycache__`` (or the temporary directory).
LOCK = "kernels.lock"

_STAMPS: dict[Path, str] = {}


def sources_stamp(package_dir: Path) -> str:
    """Hash of the path and content of every ``.py`` file under ``package_dir``."""
    h = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        h.update(str(path.relative_to(package_dir)).encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def _package_of(py_file: str) -> Path | None:
    path = Path(py_file).resolve()
    for package in _STAMPS:
        if path.is_relative_to(package):
            return package
    return None


def _stamped(base: type) -> type:
    """``base`` (a numba cache locator) for the files of installed packages, stamped with
    the hash of their package instead of their own file's."""

    class Stamped(base):  # type: ignore[misc, valid-type]
        @classmethod
        def from_function(cls, py_func, py_file):  # noqa: ANN001, ANN206 (numba's API)
            if _package_of(py_file) is None:
                return None
            return super().from_function(py_func, py_file)

        def get_source_stamp(self) -> str:
            return _STAMPS[_package_of(self._py_file)]

    Stamped.__name__ = Stamped.__qualname__ = f"PackageStamped{base.__name__}"
    return Stamped


_LOCATORS = [_stamped(c) for c in (caching.UserProvidedCacheLocator,
                                   caching.InTreeCacheLocator,
                                   caching.UserWideCacheLocator)]


def install(package_dir: Path) -> str:
    """Stamp the cached kernels of every source under ``package_dir`` with
    :func:`sources_stamp` (run when the package is imported, before any kernel compiles);
    returns the stamp."""
    package_dir = package_dir.resolve()
    _STAMPS[package_dir] = sources_stamp(package_dir)
    classes = caching.CacheImpl._locator_classes
    if _LOCATORS[0] not in classes:
        classes[:0] = _LOCATORS
    return _STAMPS[package_dir]


def _lock_path(package_dir: Path) -> Path:
    """The lock file: beside the package's cache if it may be written there, else in the
    temporary directory (named after the package's path)."""
    pycache = package_dir / "__pycache__"
    with contextlib.suppress(OSError):
        pycache.mkdir(exist_ok=True)
    if os.access(pycache, os.W_OK):
        return pycache / LOCK
    tag = hashlib.sha1(str(package_dir.resolve()).encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"gcs-planner-{tag}-{LOCK}"


@contextlib.contextmanager
def cache_lock(package_dir: Path) -> Iterator[None]:
    """Hold the package's inter-process kernel lock (blocking) for the ``with`` body.

    Best effort: where the lock file cannot be opened or the OS has no ``flock``, the body
    runs unlocked.
    """
    if fcntl is None:
        yield
        return
    try:
        fd = os.open(_lock_path(package_dir), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)        # closing the descriptor releases the lock

"""Keep numba's on-disk kernel cache of the planners in step with their sources.

Numba keys a cached kernel on the file that defines it, never on the files of the kernels
it calls and inlines.  The ILS of ``exchange.py`` inlines the move kernels of ``moves.py``;
after a change of ``moves.py`` alone (a pull or checkout touching only that file), its cache
would go on running the old moves (a benchmark here once measured the previous moves that
way).  :func:`drop_stale_kernels`, run when the package is imported, deletes every cached
kernel of the package once any of its sources has changed since the cache was written.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..atomic import write_text_atomic

#: Stamp file, in the package's own ``__pycache__``: a hash of every source of the package.
STAMP = "kernels.stamp"


def sources_stamp(package_dir: Path) -> str:
    """Hash of the path and content of every ``.py`` file under ``package_dir``."""
    h = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        h.update(str(path.relative_to(package_dir)).encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def drop_stale_kernels(package_dir: Path) -> bool:
    """Delete the cached kernels (``*.nbi``, ``*.nbc``) of every ``__pycache__`` under
    ``package_dir`` unless its sources still hash to the stamp written with them.

    Returns whether the cache was dropped.  Best effort: where the package is read-only
    (numba then caches elsewhere) or a file vanishes under a concurrent run, it does
    nothing and lets numba decide.
    """
    stamp_file = package_dir / "__pycache__" / STAMP
    try:
        stamp = sources_stamp(package_dir)
        if stamp_file.exists() and stamp_file.read_text() == stamp:
            return False
        for cached in [*package_dir.rglob("__pycache__/*.nbi"),
                       *package_dir.rglob("__pycache__/*.nbc")]:
            cached.unlink(missing_ok=True)
        stamp_file.parent.mkdir(exist_ok=True)
        write_text_atomic(stamp_file, stamp)
    except OSError:
        return False
    return True

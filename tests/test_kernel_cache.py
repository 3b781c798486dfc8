"""The planners' numba cache (kernel_cache.py): keyed on every source of the package, and
filled by one process at a time, tested on a small package of two modules whose kernel in one
inlines the kernel of the other (as exchange.py inlines moves.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gcs_planner.planners.kernel_cache import sources_stamp

ROOT = Path(__file__).resolve().parent.parent

#: Run in a fresh interpreter: the package's kernel on an int and a float (in the given
#: order), under the package's kernel lock, with numba's cache counters.
RUN = textwrap.dedent("""
    import json, sys, time
    from pathlib import Path
    sys.path.insert(0, sys.argv[1])
    import toypkg
    from toypkg.a import f
    from gcs_planner.planners.kernel_cache import cache_lock
    time.sleep(float(sys.argv[3]))
    with cache_lock(Path(toypkg.__file__).parent):
        values = [f(3) if arg == "int" else f(3.0) for arg in sys.argv[2].split(",")]
    print(json.dumps({"values": values, "hits": sum(f.stats.cache_hits.values()),
                      "misses": sum(f.stats.cache_misses.values())}))
""")


@pytest.fixture()
def toy(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    """``toypkg`` (a.f inlines b.g) under tmp_path, and an environment with a fresh cache."""
    pkg = tmp_path / "src" / "toypkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(
        "from pathlib import Path\n"
        "from gcs_planner.planners.kernel_cache import install\n"
        "install(Path(__file__).resolve().parent)\n")
    (pkg / "a.py").write_text(
        "from numba import njit\nfrom .b import g\n\n"
        "@njit(cache=True)\ndef f(x):\n    return g(x) + 1\n")
    (pkg / "b.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef g(x):\n"
                              "    return x * 2\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return tmp_path / "src", env


def start(toy: tuple[Path, dict[str, str]], args: str = "int", delay: float = 0.0
          ) -> subprocess.Popen:
    src, env = toy
    return subprocess.Popen([sys.executable, "-c", RUN, str(src), args, str(delay)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return json.loads(out)


def test_a_change_of_an_inlined_module_is_never_served_from_the_cache(toy):
    first = result(start(toy))
    assert first == {"values": [7], "hits": 0, "misses": 1}
    assert result(start(toy)) == {"values": [7], "hits": 1, "misses": 0}
    # only b.py changes: numba alone would load a.f's cached code, which inlined the old g
    (toy[0] / "toypkg" / "b.py").write_text(
        "from numba import njit\n\n@njit(cache=True)\ndef g(x):\n    return x * 3\n")
    assert result(start(toy)) == {"values": [10], "hits": 0, "misses": 1}
    assert result(start(toy)) == {"values": [10], "hits": 1, "misses": 0}


def test_two_first_runs_at_once_share_one_compilation(toy):
    # two fresh processes, two signatures each in opposite orders: without the lock both
    # compile and each may overwrite the index entry the other just wrote
    a, b = start(toy, "int,float"), start(toy, "float,int")
    ra, rb = result(a), result(b)
    assert ra["values"] == [7, 7.0] and rb["values"] == [7.0, 7]
    assert ra["misses"] + rb["misses"] == 2 and ra["hits"] + rb["hits"] == 2
    assert result(start(toy, "int,float")) == {"values": [7, 7.0], "hits": 2, "misses": 0}


def test_the_stamp_covers_every_source_of_the_package(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    before = sources_stamp(tmp_path)
    (tmp_path / "sub" / "b.py").write_text("")
    assert sources_stamp(tmp_path) != before          # a new file counts
    (tmp_path / "sub" / "b.py").unlink()
    assert sources_stamp(tmp_path) == before
    (tmp_path / "a.py").write_text("x = 2\n")
    assert sources_stamp(tmp_path) != before

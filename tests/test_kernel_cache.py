"""The planners' numba cache is dropped when any planner source changes (kernel_cache.py)."""

from __future__ import annotations

import os
from pathlib import Path

from gcs_planner.planners.kernel_cache import drop_stale_kernels


def fake_package(root: Path) -> list[Path]:
    (root / "sub" / "__pycache__").mkdir(parents=True)
    (root / "__pycache__").mkdir(exist_ok=True)
    (root / "moves.py").write_text("def a(): pass\n")
    (root / "exchange.py").write_text("def b(): pass\n")
    (root / "sub" / "c.py").write_text("def c(): pass\n")
    return cache_files(root)


def cache_files(root: Path) -> list[Path]:
    files = [root / "__pycache__" / "exchange.b-1.py311.nbi",
             root / "__pycache__" / "exchange.b-1.py311.1.nbc",
             root / "sub" / "__pycache__" / "c.c-1.py311.nbi"]
    for f in files:
        f.write_bytes(b"cached")
    return files


def test_a_change_of_one_source_drops_the_kernels_of_every_file(tmp_path):
    files = fake_package(tmp_path)
    pyc = tmp_path / "__pycache__" / "moves.cpython-311.pyc"
    pyc.write_bytes(b"bytecode")
    assert drop_stale_kernels(tmp_path)          # no stamp yet: the cache is of unknown code
    assert not any(f.exists() for f in files) and pyc.exists()
    files = cache_files(tmp_path)
    assert not drop_stale_kernels(tmp_path)      # sources unchanged: the cache stays
    assert all(f.exists() for f in files)
    (tmp_path / "moves.py").write_text("def a(): return 1\n")
    assert drop_stale_kernels(tmp_path)          # only moves.py changed: exchange's go too
    assert not any(f.exists() for f in files)
    files = cache_files(tmp_path)
    assert not drop_stale_kernels(tmp_path)
    (tmp_path / "sub" / "new.py").write_text("")
    assert drop_stale_kernels(tmp_path)          # a new source counts as a change
    assert not any(f.exists() for f in files)


def test_a_read_only_cache_is_left_to_numba(tmp_path, monkeypatch):
    files = fake_package(tmp_path)

    def refuse(self, *args, **kwargs):
        raise PermissionError(str(self))

    monkeypatch.setattr(Path, "unlink", refuse)
    assert not drop_stale_kernels(tmp_path)
    assert all(f.exists() for f in files)


def test_the_package_keeps_a_stamp_of_its_sources():
    import gcs_planner.planners as planners
    from gcs_planner.planners.kernel_cache import STAMP, sources_stamp

    root = Path(planners.__file__).resolve().parent
    stamp = root / "__pycache__" / STAMP
    if os.access(root, os.W_OK):     # a read-only install leaves the cache to numba
        assert stamp.read_text() == sources_stamp(root)

"""``gcs-planner prepare``: after it, a plan compiles nothing, and it leaves nothing behind."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: prepare, then the README demo in the same process: the kernel signatures the demo adds.
RUN = r"""
import json, os, sys
from numba.core.registry import CPUDispatcher
from gcs_planner.cli import main

def signatures():
    return {(m, n, str(sig)) for m, mod in list(sys.modules.items())
            if m.startswith("gcs_planner") for n, d in vars(mod).items()
            if isinstance(d, CPUDispatcher) for sig in d.overloads}

rc = main(["prepare"])
left = {d: sorted(os.listdir(d)) for d in (os.environ["TMPDIR"],
                                          os.environ["GCS_PLANNER_CACHE"]) if os.path.isdir(d)}
before = signatures()
plan_rc = main(["plan", sys.argv[1], "--out", sys.argv[2]])
print(json.dumps({"rc": rc, "left": left, "prepared": len(before), "plan_rc": plan_rc,
                  "new": sorted(f"{m}.{n}{s}" for m, n, s in signatures() - before)}))
"""


@pytest.mark.slow
def test_after_prepare_the_demo_compiles_no_kernel_and_prepare_leaves_no_file(tmp_path):
    (tmp_path / "tmp").mkdir()
    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp"),
           "GCS_PLANNER_CACHE": str(tmp_path / "oracle-cache"), "GCS_PLANNER_PROGRESS": "0"}
    proc = subprocess.run([sys.executable, "-c", RUN, str(ROOT / "missions/jacksboro_demo.yaml"),
                           str(tmp_path / "out")],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.splitlines()[-1])
    assert res["rc"] == 0 and res["plan_rc"] == 0
    assert "kernels ready" in proc.stderr
    # its temporary mission, DEM, plan and oracle cache are gone; the user's caches untouched
    assert res["left"] == {str(tmp_path / "tmp"): []}
    assert res["prepared"] > 20
    assert res["new"] == [], f"kernels the demo compiled after prepare: {res['new']}"
    assert (tmp_path / "out" / "plan.json").is_file()

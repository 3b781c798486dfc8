"""Seeded plans of the exchange planner, to show that a change keeps them.

Runs 80 seeded solves (16 instances: open and closed, metric and not, clustered and
uniform, alpha 0 / 0.25 / 0.5 / 1; each with the paper's algorithm, the default search, one
and three chains for a fixed number of iterations, and route length limits) and writes what
depends on the seeds alone (routes, each chain's J, iterations, accepted candidates, moves,
idle vehicles fed) as JSON; prints the count and a hash of it.  Run it before and after a
change and compare the files (``cmp``)::

    python benchmarks/planner_fingerprint.py before.json
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gcs_planner.planners import solve  # noqa: E402
from gcs_planner.planners.exchange import iterative_exchange  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_exchange import matrix  # noqa: E402  (the tests' random instances)


def record(res) -> dict:  # noqa: ANN001 (a PlannerResult)
    """What of a run depends on the seed alone (not the trace: its iterations are batches')."""
    st = res.stats
    return {"routes": res.routes, "chain_J": st.get("chain_J"), "it": st.get("ils_iterations"),
            "acc": st.get("ils_accepted"), "moves": st.get("moves"), "fed": st.get("idle_fed")}


def main(path: str) -> None:
    """Run the seeded solves and write their records to ``path``."""
    out = {}
    for s in range(16):
        K, N = 2 + s % 6, 12 + 9 * s
        alpha, closed = (0.5, 0.0, 1.0, 0.25)[s % 4], s % 4 == 1
        D = matrix(300 + s, K + N, asymmetric=s % 3 == 0, clustered=s % 2 == 1)
        free = solve(D, K, alpha, "exchange", time_limit=0, closed=closed)
        runs = {
            "plain": {"time_limit": 0},
            "default": {"seed": s},
            "ils1": {"seed": s, "ils_iterations": 2500, "chains": 1},
            "ils3": {"seed": s, "ils_iterations": 1500, "chains": 3, "threads": 2},
            "caps": {"seed": s, "max_lengths": [0.85 * max(free.lengths)] * K},
        }
        for name, kwargs in runs.items():
            out[f"{s}-{name}"] = record(iterative_exchange(D, K, alpha, closed, **kwargs))
    text = json.dumps(out, sort_keys=True)
    Path(path).write_text(text)
    print(len(out), "runs", hashlib.sha256(text.encode()).hexdigest()[:16])


if __name__ == "__main__":
    main(sys.argv[1])

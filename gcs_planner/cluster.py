"""A Dask distributed cluster for the work that scales out (``--scheduler ADDRESS``).

Dask is an optional dependency (``pip install 'gcs-planner[dask]'``); the workers need
gcs-planner importable too.  :func:`connect` gives a client or a one-line error.
"""

from __future__ import annotations

from typing import Any

from .errors import GcsPlannerError

__all__ = ["connect"]


def connect(address: Any) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` (a Client is returned as is).

    Raises
    ------
    GcsPlannerError
        Dask is not installed, or the scheduler does not answer within 10 s.
    """
    try:
        from distributed import Client
    except ImportError:
        raise GcsPlannerError("--scheduler needs Dask: pip install 'gcs-planner[dask]'") from None
    if isinstance(address, Client):
        return address
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise GcsPlannerError(f"--scheduler {address}: cannot connect ({exc}); "
                              "is the scheduler running?") from None

"""One exception family for everything a user can get wrong.

The CLI prints ``str(error)`` as a single line on stderr and exits with ``error.exit_code``.
A message names the file, field, task or vehicle at fault and says what to do about it.
Programming errors are *not* in this family and stay tracebacks.
"""

from __future__ import annotations


class GcsPlannerError(Exception):
    """Base class of user-facing errors (bad input, unreachable task, dead link...)."""

    exit_code: int = 2


class MissionError(GcsPlannerError):
    """The mission file is malformed or describes something that cannot be flown."""


class DemError(GcsPlannerError):
    """The DEM cannot be read, has no CRS, or does not cover what it must."""


class PlanningError(GcsPlannerError):
    """No plan exists (e.g. a task is unreachable in the configuration space)."""


class MissionFileError(GcsPlannerError):
    """A .waypoints / .plan file cannot be parsed or holds invalid items."""


class LinkError(GcsPlannerError):
    """A MAVLink link failed: no heartbeat, timeout, refused mission, ..."""

    exit_code = 1


class CheckFailed(GcsPlannerError):
    """A pre-flight check failed; the report says which."""

    exit_code = 1

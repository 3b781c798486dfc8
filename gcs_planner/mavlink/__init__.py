"""MAVLink 2 mission transfer: the uploader (GCS side) and a fake autopilot (vehicle side).

Importing :mod:`gcs_planner.mavlink.link` (which every public name here does) selects MAVLink
2 and the ``ardupilotmega`` dialect for pymavlink (``MAVLINK20=1``), as ArduPilot, PX4 and
MAVProxy speak it.  The names below load on first use, so that the command modules
(``upload_cmd``, ``fake_cmd``) import without pymavlink and ``gcs-planner --help`` stays fast.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "FakeAutopilot": "fake_autopilot", "Faults": "fake_autopilot", "Timing": "fake_autopilot",
    "Battery": "fake_flight", "FlightFaults": "fake_flight", "FlightOptions": "fake_flight",
    "Link": "link", "Tolerance": "link", "compare_items": "link", "load_signing_key": "link",
    "UploadJob": "upload", "UploadOptions": "upload", "UploadResult": "upload",
    "download_mission": "upload", "prepare_items": "upload", "upload_all": "upload",
    "upload_mission": "upload",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{module}", __name__), name)

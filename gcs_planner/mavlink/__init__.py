"""MAVLink 2 mission transfer: the uploader (GCS side) and a fake autopilot (vehicle side).

Importing this package selects MAVLink 2 and the ``ardupilotmega`` dialect for pymavlink
(``MAVLINK20=1``), as ArduPilot, PX4 and MAVProxy speak it.
"""

from __future__ import annotations

from .fake_autopilot import FakeAutopilot, Faults, Timing
from .link import Link, Tolerance, compare_items, load_signing_key
from .upload import (
    UploadJob,
    UploadOptions,
    UploadResult,
    download_mission,
    prepare_items,
    upload_all,
    upload_mission,
)

__all__ = [
    "FakeAutopilot", "Faults", "Link", "Timing", "Tolerance", "UploadJob", "UploadOptions",
    "UploadResult", "compare_items", "download_mission", "load_signing_key", "prepare_items",
    "upload_all", "upload_mission",
]

"""The mission vocabulary: names and values agree with MAVLink's own definitions."""

from __future__ import annotations

import math

import pytest

from gcs_planner.items import (
    FAMILIES,
    Command,
    Family,
    Firmware,
    Frame,
    MissionItem,
    describe_command,
    family,
    wire_problem,
)
from gcs_planner.mavlink.link import mavlink


def test_every_command_and_frame_is_mavlinks_own():
    for cmd in Command:
        assert mavlink.enums["MAV_CMD"][cmd.value].name == f"MAV_CMD_{cmd.name}"
    for frame in Frame:
        assert mavlink.enums["MAV_FRAME"][frame.value].name == f"MAV_FRAME_{frame.name}"


def test_families_partition_the_vocabulary():
    seen = [c for members in FAMILIES.values() for c in members]
    assert sorted(seen) == sorted(Command)
    assert family(Command.NAV_LOITER_TO_ALT) is Family.MOVES
    assert family(Command.NAV_DELAY) is Family.HOLDS
    assert family(Command.DO_JUMP_TAG) is Family.JUMPS
    assert family(Command.DO_DIGICAM_CONTROL) is Family.PASSES
    assert family(31000) is None
    assert describe_command(31000) == "31000 (unknown command)"


def test_firmware_codes_and_yaw():
    assert Firmware.ARDUPILOT.qgc_code == 3 and Firmware.PX4.qgc_code == 12
    assert Firmware.from_qgc(12) is Firmware.PX4 and Firmware.from_qgc(0) is None
    assert Firmware.ARDUPILOT.yaw_unchanged == 0 and math.isnan(Firmware.PX4.yaw_unchanged)
    assert f"{Firmware.PX4}" == str(Firmware.PX4) == "px4" == Firmware.PX4


@pytest.mark.parametrize("item, fragment", [
    (MissionItem(seq=70000, frame=3, command=16), "seq 70000"),
    (MissionItem(seq=1, frame=3, command=203, lat_deg=3e9), "int32 x"),
    (MissionItem(seq=1, frame=3, command=16, alt_m=1e39), "float32"),
    (MissionItem(seq=1, frame=3, command=16, param2=-1e39), "float32"),
])
def test_what_mission_item_int_cannot_carry(item, fragment):
    assert fragment in wire_problem(item)


def test_what_mission_item_int_carries():
    assert wire_problem(MissionItem(seq=1, frame=2, command=203, lat_deg=1.0,
                                    param1=math.nan, alt_m=math.nan)) is None
    assert wire_problem(MissionItem(seq=1, frame=3, command=31000, lat_deg=math.nan)) is None


def test_readme_lists_every_command_of_each_named_family():
    from pathlib import Path

    from gcs_planner.items import FAMILIES, Family

    readme = (Path(__file__).parent.parent / "README.md").read_text()
    for fam in (Family.MOVES, Family.HOLDS, Family.JUMPS, Family.FENCE, Family.RALLY):
        for cmd in FAMILIES[fam]:
            assert f"{cmd.name} {int(cmd)}" in readme, cmd

"""The model's MAVLink numbers (protean_mav.mission.mavlink_enums, written out so that the
planner and replay need not import pymavlink's dialect) are the installed pymavlink's."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as dialect

from protean_mav.mission import mavlink_enums


def test_every_number_is_the_dialects():
    names = [n for n in vars(mavlink_enums) if n.startswith("MAV_")]
    assert len(names) >= 25
    wrong = {n: (getattr(mavlink_enums, n), getattr(dialect, n)) for n in names
             if getattr(mavlink_enums, n) != getattr(dialect, n)}
    assert wrong == {}


def test_commands_with_a_location_are_the_xmls():
    want = frozenset(k for k, e in dialect.enums["MAV_CMD"].items() if e.has_location)
    assert mavlink_enums.COMMANDS_WITH_LOCATION == want
    assert mavlink_enums.MAV_CMD_NAV_WAYPOINT in want
    assert mavlink_enums.MAV_CMD_DO_CHANGE_SPEED not in want

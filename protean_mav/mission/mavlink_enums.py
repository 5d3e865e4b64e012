"""The MAVLink numbers of the mission model: the commands, frames and mission types this
project's items use, and the one rule for what x/y of an item mean.

The values are pymavlink's generated dialect's (MAVLink's XML), written out here because
importing that dialect costs 60-115 ms (its 400 message classes), a fifth of the first
``replay --at`` of a lap and of every ``plan``, which need only these 30-odd numbers;
``tests/test_mavlink_enums.py`` pins every one of them, and COMMANDS_WITH_LOCATION, to the
installed pymavlink, so a dialect that moves a number fails the suite. They live with the
model (``mission.items``, the item builder, the file formats, the follower) so that the
model depends on nothing in ``protean_mav.mavlink``; the protocol's own numbers
(MAV_MISSION_RESULT) are ``mavlink.mission_protocol.constants``.

The frame rule. MISSION_ITEM_INT's x/y are "local: x position in metres * 1e4, global:
latitude in degrees * 10^7" (common.xml), and they are a position at all only for commands
whose definition has a location (the XML's ``hasLocation``; RTL and DO_CHANGE_SPEED have
none, NAV_WAYPOINT, DO_SET_ROI_LOCATION and fence vertices have one). So x/y are degE7
latitude/longitude exactly when the frame is global *and* the command has a location
(``xy_is_latlon``); otherwise they are plain integer params 5/6. MAVProxy converts legacy
float items by the command (``has_location``), ArduPilot by the frame; an item both call a
location is one this rule calls a location.
"""

from __future__ import annotations

# -- MAV_CMD used by this project -------------------------------------------------------
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_JUMP = 177
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_LAST = 95  # ids up to this are navigation commands
MAV_CMD_NAV_SET_YAW_SPEED = 213  # and this one (AP_Mission)
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
MAV_CMD_NAV_RALLY_POINT = 5100

def is_nav(command: int) -> bool:
    """A navigation command, as ArduPilot's ``AP_Mission::is_nav_cmd`` says: ids up to
    NAV_LAST, and NAV_SET_YAW_SPEED; every other command is a DO (or condition) command."""
    return command <= MAV_CMD_NAV_LAST or command == MAV_CMD_NAV_SET_YAW_SPEED


FENCE_COMMANDS = frozenset({
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
})
#: Navigation commands the vehicle flies to (a copter mission must start with a take-off).
NAV_COMMANDS_WITH_POSITION = frozenset(
    {MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LAND}
)
#: Every command whose params 5/6 are a location (the XML's hasLocation).
COMMANDS_WITH_LOCATION = frozenset({
    16, 17, 18, 19, 21, 22, 23, 24, 25, 31, 34, 35, 36, 80, 81, 82, 84, 85, 94, 179, 188,
    189, 192, 195, 201, 252, 4001, 4501, 5000, 5001, 5002, 5003, 5004, 5100, 30001, 31000,
    31001, 31002, 31003, 31004, 31005, 31006, 31007, 31008, 31009, 43003,
})

# -- MAV_FRAME ------------------------------------------------------------------------------
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11

#: Frames whose x/y are latitude/longitude and whose z is an altitude.
GLOBAL_FRAMES = frozenset({
    MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
#: Global frames whose z is above mean sea level (the others: above home, or terrain).
AMSL_FRAMES = frozenset({MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT})


def xy_is_latlon(frame: int, command: int) -> bool:
    """Whether an item's x/y are latitude/longitude (degE7 in MISSION_ITEM_INT)."""
    return frame in GLOBAL_FRAMES and command in COMMANDS_WITH_LOCATION


# -- MAV_AUTOPILOT and MAV_TYPE a .plan names (firmwareType, vehicleType) ------------------
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GROUND_ROVER = 10

# -- MAV_MISSION_TYPE -------------------------------------------------------------------------
MAV_MISSION_TYPE_MISSION = 0
MAV_MISSION_TYPE_FENCE = 1
MAV_MISSION_TYPE_RALLY = 2
MAV_MISSION_TYPE_ALL = 255
MISSION_TYPES = (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY)
TYPE_NAMES = {
    MAV_MISSION_TYPE_MISSION: "mission",
    MAV_MISSION_TYPE_FENCE: "fence",
    MAV_MISSION_TYPE_RALLY: "rally points",
}

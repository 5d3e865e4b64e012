"""The MAVLink numbers of the mission model: the commands, frames and mission types this
project's items use, and the one rule for what x/y of an item mean.

Values come from pymavlink's generated dialect (MAVLink's XML), not typed in by hand. They
live with the model (``mission.items``, the item builder, the file formats, the follower)
so that the model depends on nothing in ``protean_mav.mavlink``; the protocol's own numbers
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

from pymavlink.dialects.v20 import ardupilotmega as _mavlink

# -- MAV_CMD used by this project -------------------------------------------------------
MAV_CMD_NAV_WAYPOINT = _mavlink.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_RETURN_TO_LAUNCH = _mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
MAV_CMD_NAV_LAND = _mavlink.MAV_CMD_NAV_LAND
MAV_CMD_NAV_TAKEOFF = _mavlink.MAV_CMD_NAV_TAKEOFF
MAV_CMD_DO_CHANGE_SPEED = _mavlink.MAV_CMD_DO_CHANGE_SPEED
MAV_CMD_DO_JUMP = _mavlink.MAV_CMD_DO_JUMP
MAV_CMD_NAV_LOITER_UNLIM = _mavlink.MAV_CMD_NAV_LOITER_UNLIM
MAV_CMD_NAV_LAST = _mavlink.MAV_CMD_NAV_LAST  # ids up to this are navigation commands
MAV_CMD_NAV_SET_YAW_SPEED = _mavlink.MAV_CMD_NAV_SET_YAW_SPEED  # and this one (AP_Mission)
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = _mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = _mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = _mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = _mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
MAV_CMD_NAV_RALLY_POINT = _mavlink.MAV_CMD_NAV_RALLY_POINT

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
COMMANDS_WITH_LOCATION = frozenset(
    k for k, e in _mavlink.enums["MAV_CMD"].items() if e.has_location
)

# -- MAV_FRAME ------------------------------------------------------------------------------
MAV_FRAME_GLOBAL = _mavlink.MAV_FRAME_GLOBAL
MAV_FRAME_MISSION = _mavlink.MAV_FRAME_MISSION
MAV_FRAME_GLOBAL_RELATIVE_ALT = _mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
MAV_FRAME_GLOBAL_INT = _mavlink.MAV_FRAME_GLOBAL_INT
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = _mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MAV_FRAME_GLOBAL_TERRAIN_ALT = _mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = _mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT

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
MAV_AUTOPILOT_ARDUPILOTMEGA = _mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_TYPE_QUADROTOR = _mavlink.MAV_TYPE_QUADROTOR
MAV_TYPE_GROUND_ROVER = _mavlink.MAV_TYPE_GROUND_ROVER

# -- MAV_MISSION_TYPE -------------------------------------------------------------------------
MAV_MISSION_TYPE_MISSION = _mavlink.MAV_MISSION_TYPE_MISSION
MAV_MISSION_TYPE_FENCE = _mavlink.MAV_MISSION_TYPE_FENCE
MAV_MISSION_TYPE_RALLY = _mavlink.MAV_MISSION_TYPE_RALLY
MAV_MISSION_TYPE_ALL = _mavlink.MAV_MISSION_TYPE_ALL
MISSION_TYPES = (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY)
TYPE_NAMES = {
    MAV_MISSION_TYPE_MISSION: "mission",
    MAV_MISSION_TYPE_FENCE: "fence",
    MAV_MISSION_TYPE_RALLY: "rally points",
}

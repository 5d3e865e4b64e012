"""The mission protocol's numbers and the one rule for what x/y of an item mean.

Values come from pymavlink's generated dialect (MAVLink's XML), not typed in by hand.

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
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = _mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = _mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = _mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = _mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
MAV_CMD_NAV_RALLY_POINT = _mavlink.MAV_CMD_NAV_RALLY_POINT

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

# -- MAV_MISSION_RESULT -----------------------------------------------------------------------
MAV_MISSION_ACCEPTED = _mavlink.MAV_MISSION_ACCEPTED
MAV_MISSION_ERROR = _mavlink.MAV_MISSION_ERROR
MAV_MISSION_UNSUPPORTED_FRAME = _mavlink.MAV_MISSION_UNSUPPORTED_FRAME
MAV_MISSION_UNSUPPORTED = _mavlink.MAV_MISSION_UNSUPPORTED
MAV_MISSION_NO_SPACE = _mavlink.MAV_MISSION_NO_SPACE
MAV_MISSION_INVALID = _mavlink.MAV_MISSION_INVALID
MAV_MISSION_INVALID_PARAM1 = _mavlink.MAV_MISSION_INVALID_PARAM1
MAV_MISSION_INVALID_PARAM2 = _mavlink.MAV_MISSION_INVALID_PARAM2
MAV_MISSION_INVALID_PARAM3 = _mavlink.MAV_MISSION_INVALID_PARAM3
MAV_MISSION_INVALID_PARAM4 = _mavlink.MAV_MISSION_INVALID_PARAM4
MAV_MISSION_INVALID_PARAM5_X = _mavlink.MAV_MISSION_INVALID_PARAM5_X
MAV_MISSION_INVALID_PARAM6_Y = _mavlink.MAV_MISSION_INVALID_PARAM6_Y
MAV_MISSION_INVALID_PARAM7 = _mavlink.MAV_MISSION_INVALID_PARAM7
MAV_MISSION_INVALID_SEQUENCE = _mavlink.MAV_MISSION_INVALID_SEQUENCE
MAV_MISSION_DENIED = _mavlink.MAV_MISSION_DENIED
MAV_MISSION_OPERATION_CANCELLED = _mavlink.MAV_MISSION_OPERATION_CANCELLED

_PARAM_NAMES = {
    MAV_MISSION_INVALID_PARAM1: "param1", MAV_MISSION_INVALID_PARAM2: "param2",
    MAV_MISSION_INVALID_PARAM3: "param3", MAV_MISSION_INVALID_PARAM4: "param4",
    MAV_MISSION_INVALID_PARAM5_X: "latitude (x)", MAV_MISSION_INVALID_PARAM6_Y: "longitude (y)",
    MAV_MISSION_INVALID_PARAM7: "altitude (z)",
}


def ack_sentence(result: int, what: str, seq: int | None = None) -> str:
    """A plain sentence for a MISSION_ACK error code (MAV_MISSION_RESULT)."""
    at = f" (at item {seq})" if seq is not None else ""
    if result == MAV_MISSION_ERROR:
        return f"the vehicle rejected the {what} with a generic error{at}; it may be busy"
    if result == MAV_MISSION_UNSUPPORTED_FRAME:
        return f"the vehicle does not support the coordinate frame of an item{at}"
    if result == MAV_MISSION_UNSUPPORTED:
        return f"the vehicle does not support a command in the {what}{at}"
    if result == MAV_MISSION_NO_SPACE:
        return f"the vehicle has no room for the {what}"
    if result == MAV_MISSION_INVALID:
        return f"the vehicle found an invalid parameter in the {what}{at}"
    if result in _PARAM_NAMES:
        return f"the vehicle rejected the {_PARAM_NAMES[result]} of an item{at} as invalid"
    if result == MAV_MISSION_INVALID_SEQUENCE:
        return f"the vehicle received the {what} items out of sequence{at}"
    if result == MAV_MISSION_DENIED:
        return (f"the vehicle refused the {what} from this ground station "
                f"(MAV_MISSION_DENIED){at}")
    if result == MAV_MISSION_OPERATION_CANCELLED:
        return f"the vehicle cancelled the {what} transfer{at}"
    return f"the vehicle answered the {what} with unknown error code {result}{at}"

"""The mission protocol's own numbers: MAV_MISSION_RESULT and the sentence for each.

Values come from pymavlink's generated dialect (MAVLink's XML), not typed in by hand. The
commands, frames and mission types the items carry are the model's:
``protean_mav.mission.mavlink_enums``.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as _mavlink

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

"""Mission messages built and read without a link: MISSION_ITEM(_INT) <-> ``MissionItem``.

Messages are pymavlink message objects made by an encoder that has no file (nothing is
sent here); the driver's own ``MAVLink`` object packs, numbers and signs them when it sends
them (``mav.send(msg)``). ``target`` is always a (system id, component id) pair.

x/y follow ``constants.xy_is_latlon``: MISSION_ITEM_INT carries lat/lon as degE7 integers,
the legacy MISSION_ITEM as float degrees; x/y that are not a location are the same
integer params 5/6 in both.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as _mavlink

from ...mission.items import MissionItem, deg_to_e7
from ...mission.mavlink_enums import MAV_MISSION_TYPE_MISSION, xy_is_latlon

_ENCODER = _mavlink.MAVLink(None)  # encode only: ``*_encode`` builds, never sends

ITEM_TYPES = frozenset({"MISSION_ITEM_INT", "MISSION_ITEM"})
REQUEST_TYPES = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST"})

Target = tuple[int, int]


def _legacy_param(v: float) -> int:
    return int(v) if math.isfinite(v) and abs(v) < 2**31 else 0


def item_from_message(msg) -> MissionItem:
    """A MissionItem from MISSION_ITEM_INT, or from legacy MISSION_ITEM (float degrees)."""
    if msg.get_type() == "MISSION_ITEM":
        if xy_is_latlon(msg.frame, msg.command):
            x = deg_to_e7(msg.x) if math.isfinite(msg.x) else 0
            y = deg_to_e7(msg.y) if math.isfinite(msg.y) else 0
        else:
            x, y = _legacy_param(msg.x), _legacy_param(msg.y)
    else:
        x, y = int(msg.x), int(msg.y)
    return MissionItem(
        seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
        autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
        param3=msg.param3, param4=msg.param4, x=x, y=y, z=msg.z,
        mission_type=getattr(msg, "mission_type", MAV_MISSION_TYPE_MISSION),
    )


def item_message(item: MissionItem, target: Target, *, legacy: bool = False):
    """MISSION_ITEM_INT for ``item`` (or the legacy float MISSION_ITEM)."""
    args = (target[0], target[1], item.seq, item.frame, item.command, item.current,
            item.autocontinue, item.param1, item.param2, item.param3, item.param4)
    if legacy:
        geo = xy_is_latlon(item.frame, item.command)
        return _ENCODER.mission_item_encode(
            *args, item.x / 1e7 if geo else float(item.x), item.y / 1e7 if geo else float(item.y),
            float(item.z), item.mission_type)
    return _ENCODER.mission_item_int_encode(*args, int(item.x), int(item.y), float(item.z),
                                            item.mission_type)


def count_message(target: Target, count: int, mission_type: int):
    return _ENCODER.mission_count_encode(target[0], target[1], count, mission_type)


def request_message(target: Target, seq: int, mission_type: int, *, legacy: bool = False):
    """MISSION_REQUEST_INT (or the deprecated MISSION_REQUEST) for item ``seq``."""
    enc = _ENCODER.mission_request_encode if legacy else _ENCODER.mission_request_int_encode
    return enc(target[0], target[1], seq, mission_type)


def ack_message(target: Target, result: int, mission_type: int):
    return _ENCODER.mission_ack_encode(target[0], target[1], result, mission_type)


def write_partial_list_message(target: Target, start: int, end: int, mission_type: int):
    """MISSION_WRITE_PARTIAL_LIST: the vehicle is to ask for items ``start..end`` (inclusive)."""
    return _ENCODER.mission_write_partial_list_encode(target[0], target[1], start, end,
                                                      mission_type)


def request_list_message(target: Target, mission_type: int):
    return _ENCODER.mission_request_list_encode(target[0], target[1], mission_type)


def clear_all_message(target: Target, mission_type: int):
    return _ENCODER.mission_clear_all_encode(target[0], target[1], mission_type)


def statustext_message(severity: int, text: str):
    """STATUSTEXT (a vehicle's notice), ASCII, cut to the field's 50 characters."""
    return _ENCODER.statustext_encode(severity, text.encode("ascii", "replace")[:50])


def sender(msg) -> Target:
    return (msg.get_srcSystem(), msg.get_srcComponent())


def addressed_to(msg, system_id: int, component_id: int) -> bool:
    """Whether ``msg`` targets (system_id, component_id), 0 counting as broadcast."""
    return (getattr(msg, "target_system", 0) in (0, system_id)
            and getattr(msg, "target_component", 0) in (0, component_id))

"""ArduPilot's mission files over MAVLink FTP: ``@MISSION/mission.dat``, ``@FENCE/fence.dat``,
``@RALLY/rally.dat``.

The layout is ArduPilot's (``libraries/AP_Filesystem/AP_Filesystem_Mission.{h,cpp}``) and
MAVProxy's (``MAVProxy/modules/lib/mission_item_protocol.py``, ``wp ftp`` / ``wp ftpload``):
a 10-byte header ``struct "<HHHHH"`` = magic 0x763d, MAV_MISSION_TYPE, options (bit 0:
NO_CLEAR), start (index of the first item), count; then ``count`` MISSION_ITEM_INT payloads
of 38 bytes each, packed in MAVLink's wire order (fields sorted by size, as pymavlink's
``MAVLink_mission_item_int_message.unpacker`` does). MissionItem <-> MISSION_ITEM_INT is
the mission protocol's codec (``mission_protocol.codec``). Pure: bytes in, items out.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as _mav  # noqa: E402

from ...mission.items import MissionItem  # noqa: E402
from ...mission.mavlink_enums import (  # noqa: E402
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_RALLY,
)
from ..mission_protocol.codec import item_from_message, item_message  # noqa: E402

MAGIC = 0x763D
HEADER = struct.Struct("<HHHHH")
OPTION_NO_CLEAR = 1  # AP_Filesystem_Mission::Options::NO_CLEAR
_MSG = _mav.MAVLink_mission_item_int_message
ITEM_LEN = _MSG.unpacker.size  # 38: MAVLINK_MSG_ID_MISSION_ITEM_INT_LEN with mission_type

#: The virtual file of each plan, as ArduPilot names them.
PATHS = {
    MAV_MISSION_TYPE_MISSION: "@MISSION/mission.dat",
    MAV_MISSION_TYPE_FENCE: "@FENCE/fence.dat",
    MAV_MISSION_TYPE_RALLY: "@RALLY/rally.dat",
}


class MissionFileError(ValueError):
    """Bytes that are not a mission file (one-line sentence)."""


@dataclass(frozen=True)
class MissionFile:
    mission_type: int
    items: tuple[MissionItem, ...]
    options: int = 0
    start: int = 0


def encode_item(item: MissionItem) -> bytes:
    """One item as the 38-byte packed MISSION_ITEM_INT payload (wire field order)."""
    m = item_message(item, (0, 0))  # targets 0: the file has no addressee
    return _MSG.unpacker.pack(*(getattr(m, f) for f in _MSG.ordered_fieldnames))


def decode_item(raw: bytes) -> MissionItem:
    values = _MSG.unpacker.unpack(raw)
    fields = dict(zip(_MSG.ordered_fieldnames, values))
    return item_from_message(_MSG(*(fields[f] for f in _MSG.fieldnames)))


def encode(items: Sequence[MissionItem], mission_type: int = MAV_MISSION_TYPE_MISSION,
           *, options: int = 0, start: int = 0) -> bytes:
    """The file's bytes for ``items`` (their seq/mission_type are written as they are)."""
    if len(items) > 0xFFFF:
        raise MissionFileError(f"{len(items)} items do not fit a mission file (at most 65535)")
    return HEADER.pack(MAGIC, mission_type, options, start, len(items)) + b"".join(
        encode_item(it) for it in items)


def decode(data: bytes, expect_type: int | None = None) -> MissionFile:
    """Parse a mission file; MissionFileError for a short, foreign or truncated file."""
    data = bytes(data)
    if len(data) < HEADER.size:
        raise MissionFileError(f"mission file of {len(data)} bytes is shorter than its "
                               f"{HEADER.size}-byte header")
    magic, mtype, options, start, count = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise MissionFileError(f"mission file has magic 0x{magic:04x}, expected 0x{MAGIC:04x}")
    if expect_type is not None and mtype != expect_type:
        raise MissionFileError(f"file holds mission type {mtype}, expected {expect_type}")
    body = len(data) - HEADER.size
    if body != count * ITEM_LEN:
        raise MissionFileError(f"mission file header says {count} items, the file holds "
                               f"{body / ITEM_LEN:g} ({body} bytes)")
    items = tuple(decode_item(data[HEADER.size + i * ITEM_LEN:HEADER.size + (i + 1) * ITEM_LEN])
                  for i in range(count))
    return MissionFile(mtype, items, options, start)


def type_of_path(path: str) -> int | None:
    """The MAV_MISSION_TYPE of a virtual file path (a leading '/' is allowed), else None."""
    p = path[1:] if path.startswith("/") else path
    for t, name in PATHS.items():
        if p == name:
            return t
    return None


__all__ = ["ITEM_LEN", "MAGIC", "MissionFile", "MissionFileError", "PATHS", "decode",
           "decode_item", "encode", "encode_item", "type_of_path", "MAV_MISSION_TYPE_FENCE",
           "MAV_MISSION_TYPE_RALLY"]

"""ArduPilot's @MISSION/@FENCE/@RALLY file codec: round trips, the byte layout, pymavlink."""

from __future__ import annotations

import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mavlink.ftp import mission_dat as mf
from protean_mav.mission.items import MissionItem


def _items(n, seed=0, mission_type=0):
    rng = random.Random(seed)
    return [MissionItem(seq=i, frame=rng.choice([0, 3, 6]), command=rng.choice([16, 22, 178]),
                        current=0, autocontinue=1,
                        param1=rng.uniform(-10, 10), param2=rng.choice([0.0, math.nan, 2.5]),
                        param3=-1.0, param4=rng.uniform(0, 360),
                        x=rng.randrange(-900_000_000, 900_000_001),
                        y=rng.randrange(-1_800_000_000, 1_800_000_001),
                        z=rng.uniform(-100, 5000), mission_type=mission_type)
            for i in range(n)]


def test_round_trip_is_exact_in_float32_bits():
    items = _items(300)
    raw = mf.encode(items)
    assert len(raw) == 10 + 300 * 38
    back = mf.decode(raw, expect_type=0)
    assert [a.key() for a in back.items] == [a.key() for a in items]
    assert (back.mission_type, back.options, back.start) == (0, 0, 0)


def test_header_is_magic_type_options_start_count():
    raw = mf.encode(_items(2, mission_type=1), 1, options=1, start=5)
    assert struct.unpack_from("<HHHHH", raw) == (0x763D, 1, 1, 5, 2)


def test_item_bytes_sit_where_mavlink_wire_order_puts_them():
    """MISSION_ITEM_INT fields sorted by size (common.xml): 4 floats, x, y, z, seq,
    command, target_system, target_component, frame, current, autocontinue, mission_type."""
    it = MissionItem(seq=0x1234, frame=6, command=0x5678, current=1, autocontinue=1,
                     param1=1.5, param2=2.5, param3=3.5, param4=4.5, x=-123456789, y=987654321,
                     z=12.25, mission_type=2)
    b = mf.encode_item(it)
    assert struct.unpack_from("<4f", b, 0) == (1.5, 2.5, 3.5, 4.5)
    assert struct.unpack_from("<iif", b, 16) == (-123456789, 987654321, 12.25)
    assert struct.unpack_from("<HH", b, 28) == (0x1234, 0x5678)
    assert tuple(b[32:38]) == (0, 0, 6, 1, 1, 2)


def test_item_bytes_equal_pymavlinks_packed_message():
    """pymavlink's own packer (a MAVLink 2 frame): its payload is our item, trailing zero
    bytes trimmed as MAVLink 2 does."""
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    for it in _items(50, seed=4):
        msg = M.MAVLink_mission_item_int_message(
            0, 0, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
            it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)
        frame = msg.pack(mav)
        plen = frame[1]
        assert frame[10:10 + plen] == mf.encode_item(it).rstrip(b"\0")[:plen]
        assert len(mf.encode_item(it).rstrip(b"\0")) == plen


def test_decode_reads_what_mavproxy_writes():
    """MAVProxy's wp ftpload builds the file from a MISSION_ITEM_INT message's fields in
    ``ordered_fieldnames`` order through ``unpacker.pack`` (mission_item_protocol.py)."""
    items = _items(5, seed=9)
    buf = struct.pack("<HHHHH", 0x763D, 0, 0, 0, len(items))
    for it in items:
        w = M.MAVLink_mission_item_int_message(
            1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
            it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
        buf += w.unpacker.pack(*(getattr(w, f) for f in w.ordered_fieldnames))
    back = mf.decode(buf)
    assert [a.key() for a in back.items] == [a.key() for a in items]


@pytest.mark.parametrize("raw, words", [
    (b"", "shorter than its 10-byte header"),
    (struct.pack("<HHHHH", 0x671B, 0, 0, 0, 0), "magic 0x671b"),
    (struct.pack("<HHHHH", 0x763D, 0, 0, 0, 2) + bytes(38), "says 2 items, the file holds 1"),
    (struct.pack("<HHHHH", 0x763D, 0, 0, 0, 1) + bytes(37), "holds 0.973684"),
])
def test_decode_rejects_short_foreign_and_truncated_files(raw, words):
    with pytest.raises(mf.MissionFileError, match=words):
        mf.decode(raw)


def test_decode_checks_the_type_and_paths_name_the_type():
    with pytest.raises(mf.MissionFileError, match="type 1, expected 0"):
        mf.decode(mf.encode([], 1), expect_type=0)
    assert mf.type_of_path("@MISSION/mission.dat") == 0
    assert mf.type_of_path("/@FENCE/fence.dat") == 1
    assert mf.type_of_path("@RALLY/rally.dat") == 2
    assert mf.type_of_path("@MISSION/../etc/passwd") is None

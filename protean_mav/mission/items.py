"""The mission model, pure: one MissionItem, the home item, renumbering and comparison.

``MissionItem`` is the common currency between the planner's output, the mission files
(.plan / .waypoints), the mission protocol (uploader and SITL) and the offline simulator.
Latitude and longitude are kept as int32 degrees * 1e7 (MISSION_ITEM_INT's representation),
so that "the vehicle stored what we planned" is an exact, integer comparison.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, replace

from ..errors import MissionInputError, clip
from .mavlink_enums import (
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
)

#: MAVLink mission counts and sequence numbers are uint16: at most this many items per plan.
MAX_PLAN_ITEMS = 65535
#: The largest finite float32 (params and altitude travel as float32).
FLOAT32_MAX = 3.4028234663852886e38


def deg_to_e7(deg: float) -> int:
    """Degrees to the int32 1e-7 degree units of MISSION_ITEM_INT (round half away from 0)."""
    v = deg * 1e7
    return int(v + 0.5) if v >= 0 else -int(-v + 0.5)


def lon_to_e7(lon: float) -> int:
    """Longitude in degE7, normalised to [-180, 180) so it fits int32."""
    return deg_to_e7(((float(lon) + 180.0) % 360.0) - 180.0)


def _f32(v: float) -> int:
    return struct.unpack("<I", struct.pack("<f", float(v)))[0]


@dataclass(frozen=True)
class MissionItem:
    """One mission item. ``x``/``y`` are lat/lon in degE7 when the frame rule says so
    (``mission_protocol.constants.xy_is_latlon``), plain params 5/6 otherwise."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)

    def key(self) -> tuple:
        """Everything that must survive a round trip through an autopilot, for comparison.

        Params and altitude travel as float32 on the wire, so they are compared as their
        float32 bit patterns (which also makes NaN, "use the autopilot's default", compare
        equal to itself).
        """
        return (
            self.seq,
            self.frame,
            self.command,
            self.autocontinue,
            _f32(self.param1),
            _f32(self.param2),
            _f32(self.param3),
            _f32(self.param4),
            int(self.x),
            int(self.y),
            _f32(self.z),
            self.mission_type,
        )


def wire_problem(item: MissionItem) -> str | None:
    """Why ``item`` cannot travel in MISSION_ITEM_INT - a field outside its wire type (uint8
    frame, uint16 command, int32 x/y, float32 params: NaN means "default", infinity and
    values beyond float32 have no meaning) - or None. Readers of mission files call this so
    that a bad file ends in one line, not in an error from packing the message."""
    for name, v, hi in (("frame", item.frame, 255), ("command", item.command, 65535),
                        ("current", item.current, 255), ("autoContinue", item.autocontinue, 255)):
        if not 0 <= v <= hi:
            return f"{name} {clip(v)} is outside 0..{hi}"
    for name, v in (("x (param5)", item.x), ("y (param6)", item.y)):
        if not -(2**31) <= v < 2**31:
            return f"{name} {clip(v)} does not fit a 32-bit integer"
    for name, f in (("param1", item.param1), ("param2", item.param2), ("param3", item.param3),
                    ("param4", item.param4), ("altitude (param7)", item.z)):
        if math.isinf(f) or abs(f) > FLOAT32_MAX:
            return f"{name} {clip(f)} is not a number MAVLink's float32 carries"
    return None


def home_item(home_lonlat: Sequence[float], alt_m: float | None) -> MissionItem:
    """ArduPilot's mission item 0: the home position (NAV_WAYPOINT, MAV_FRAME_GLOBAL, so
    ``alt_m`` is above mean sea level; None counts as 0). The one builder of a home item:
    the files' home line, the uploaded item 0 and the simulator's item 0 all come from here.
    """
    lon, lat = (float(v) for v in home_lonlat[:2])
    if not (math.isfinite(lon) and math.isfinite(lat)):
        raise MissionInputError("home contain a non-finite coordinate")
    if abs(lat) > 90.0:
        raise MissionInputError("home contain a latitude outside [-90, 90]")
    alt = 0.0 if alt_m is None else float(alt_m)
    if not math.isfinite(alt):
        raise MissionInputError(f"home altitude must be finite, got {alt!r}")
    return MissionItem(seq=0, frame=MAV_FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT, current=1,
                       autocontinue=1, x=deg_to_e7(lat), y=lon_to_e7(lon), z=alt)


def renumber(items: Sequence[MissionItem], mission_type: int = MAV_MISSION_TYPE_MISSION,
             first_seq: int = 0) -> list[MissionItem]:
    """``items`` as one plan of ``mission_type``, numbered from ``first_seq``. (Built field
    by field: ``dataclasses.replace`` costs several times more, and a lap of a 12 km
    perimeter has 6,000 items.)"""
    return [MissionItem(first_seq + i, it.frame, it.command, it.current, it.autocontinue,
                        it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                        mission_type)
            for i, it in enumerate(items)]


def with_home_item(items: Sequence[MissionItem], home: MissionItem) -> list[MissionItem]:
    """The mission as ArduPilot stores it: ``home`` as item 0, ``items`` renumbered from 1."""
    return [replace(home, seq=0)] + renumber(items, MAV_MISSION_TYPE_MISSION, first_seq=1)


_FIELDS = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3",
           "param4", "x (latitude degE7)", "y (longitude degE7)", "z (altitude)",
           "mission_type")


def compare_items(
    planned: Sequence[MissionItem], stored: Sequence[MissionItem], *, home: int | None = None
) -> str | None:
    """None when identical (MissionItem.key(), float32-exact); else the first difference.
    Item ``home`` (a layout's home index) is not compared: the vehicle sets its own."""
    if len(planned) != len(stored):
        return f"the vehicle holds {len(stored)} items, the plan has {len(planned)}"
    for i, (a, b) in enumerate(zip(planned, stored)):
        if i == home:
            continue
        ka, kb = a.key(), b.key()
        if ka != kb:
            for name, va, vb, fa, fb in zip(_FIELDS, ka, kb, _display(a), _display(b)):
                if va != vb:
                    return f"item {a.seq} differs in {name}: planned {fa}, vehicle has {fb}"
    return None


def _display(it: MissionItem) -> tuple:
    return (it.seq, it.frame, it.command, it.autocontinue, it.param1, it.param2, it.param3,
            it.param4, it.x, it.y, it.z, it.mission_type)


def fence_items_e7(polygons: Sequence[tuple[bool, Sequence[tuple[int, int]]]]) -> list[MissionItem]:
    """Fence items from ``(inclusion, [(lat_e7, lon_e7), ...])`` polygons, seq from 0.

    Frame MAV_FRAME_GLOBAL and autocontinue 0, as MAVSDK's .plan importer makes them (fence
    vertices have no altitude and are never "continued"), so a fence read back from a .plan by
    either tool compares equal item by item.
    """
    items: list[MissionItem] = []
    for inclusion, verts in polygons:
        cmd = (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if inclusion
               else MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        n = len(verts)
        for lat_e7, lon_e7 in verts:
            items.append(MissionItem(seq=len(items), frame=MAV_FRAME_GLOBAL, command=cmd,
                                     autocontinue=0, param1=float(n), x=int(lat_e7),
                                     y=int(lon_e7), z=0.0, mission_type=MAV_MISSION_TYPE_FENCE))
    return items

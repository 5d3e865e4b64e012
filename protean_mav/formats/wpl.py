"""The plain-text WPL 110 mission format (``.waypoints``): Mission Planner, MAVProxy, mavwp.

Layout (mavlink.io "File Formats"): a ``QGC WPL 110`` header, then one tab-separated line per
item: index, current, frame, command, param1-4, latitude, longitude, altitude, autocontinue.
Line 0 is the home position (current 1); the mission items follow, re-indexed from 1.

Frames are written exactly as the items carry them (MAV_FRAME_GLOBAL_RELATIVE_ALT, 3, for
waypoints): MAVProxy sends a loaded file as MISSION_ITEM_INT with the file's frame, so the
autopilot then stores precisely the planned items, and Mission Planner's reader
(``WaypointFile.ReadWaypointFile``) knows 3 as "relative" (any frame but 3 and 10 is taken as
absolute there). NaN parameters ("autopilot default"), which our own items no longer carry,
are written ``NaN``; Python and .NET parse that spelling. Latitude/longitude text: see
``protean_mav.formats`` (exact degE7 for rounding and truncating readers).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from ..errors import MissionInputError, clip
from ..mission.items import MAX_PLAN_ITEMS, MissionItem, deg_to_e7, home_item, wire_problem
from ..mission.mavlink_enums import (
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_MISSION_TYPE_MISSION,
    xy_is_latlon,
)
from . import e7_text

HEADER = "QGC WPL 110"


def _num(v: float) -> str:
    v = float(v)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        raise ValueError("infinite mission parameter cannot be written")
    if v == 0.0:
        return "-0.0" if math.copysign(1.0, v) < 0 else "0"  # keep the float32 bit pattern
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def _line(index: int, current: int, item: MissionItem) -> str:
    if xy_is_latlon(item.frame, item.command):
        lat, lon = e7_text(item.x), e7_text(item.y)
    else:
        lat, lon = str(int(item.x)), str(int(item.y))
    fields = [str(index), str(current), str(item.frame), str(item.command),
              _num(item.param1), _num(item.param2), _num(item.param3), _num(item.param4),
              lat, lon, _num(item.z), str(int(bool(item.autocontinue)))]
    return "\t".join(fields)


def waypoints_text(items: Sequence[MissionItem],
                   home_lonlat_alt: Sequence[float] | MissionItem) -> str:
    """WPL 110 text: home on line 0, then ``items`` (mission type MISSION) indexed from 1.

    ``home_lonlat_alt`` is (lon, lat, alt_m) or the home ``MissionItem`` itself.
    """
    if isinstance(home_lonlat_alt, MissionItem):
        home = home_lonlat_alt
    else:
        lon, lat, alt = home_lonlat_alt
        home = home_item((lon, lat), alt)
    lines = [HEADER, _line(0, 1, home)]
    for i, item in enumerate(items, start=1):
        if item.mission_type != MAV_MISSION_TYPE_MISSION:
            raise ValueError("WPL files hold mission items only (no fence or rally items)")
        lines.append(_line(i, 0, item))
    return "\n".join(lines) + "\n"


def _int(text: str) -> int:
    """A decimal integer field; ValueError for anything else, a 400-digit one included
    (Python's own limit on digits raises ValueError too)."""
    if len(text) > 20:
        raise ValueError(f"{clip(text, 40)} is not an integer field")
    return int(text)


def read_waypoints(text: str, *, source: str = "waypoints file"
                   ) -> tuple[MissionItem, list[MissionItem]]:
    """Parse WPL 110 text into (home item, mission items with seq from 0)."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        first = lines[0].strip()[:40] if lines else ""
        raise MissionInputError(f"{source}: not a {HEADER} file (first line {clip(first)})")
    if len(lines) > MAX_PLAN_ITEMS + 2:  # counted before any row is parsed
        n_rows = sum(1 for ln in lines[1:] if (t := ln.strip()) and not t.startswith("#"))
        if n_rows > MAX_PLAN_ITEMS + 1:  # home + 65,535 items
            raise MissionInputError(f"{source}: more than {MAX_PLAN_ITEMS:,} items; MAVLink "
                                    "counts are 16-bit")
    rows: list[MissionItem] = []
    for lineno, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        a = line.split()
        if len(a) != 12:
            raise MissionInputError(
                f"{source}: line {lineno} has {len(a)} fields, a WPL 110 item has 12"
            )
        try:
            index, current, frame, command = (_int(a[0]), _int(a[1]), _int(a[2]), _int(a[3]))
            params = [float(v) for v in a[4:8]]
            xf, yf, z = float(a[8]), float(a[9]), float(a[10])
            autocontinue = _int(a[11])
        except ValueError as exc:
            raise MissionInputError(f"{source}: line {lineno}: {str(exc)[:120]}") from None
        if not (math.isfinite(xf) and math.isfinite(yf)):
            raise MissionInputError(f"{source}: line {lineno}: latitude/longitude not finite")
        if index != len(rows):
            raise MissionInputError(
                f"{source}: line {lineno} has index {clip(index)}, expected {len(rows)}"
            )
        if command == 0 and not rows and index == 0:
            command = MAV_CMD_NAV_WAYPOINT  # Mission Planner writes its home as command 0
        if (0 <= frame <= 255 and xy_is_latlon(frame, command)) or (index == 0 and not rows):
            if not (-90.0 <= xf <= 90.0 and -180.0 <= yf <= 180.0):
                raise MissionInputError(
                    f"{source}: line {lineno}: latitude {clip(xf)} / longitude {clip(yf)} "
                    "outside [-90, 90] / [-180, 180]")
            x, y = deg_to_e7(xf), deg_to_e7(yf)
        else:
            x, y = int(round(xf)), int(round(yf))
        item = MissionItem(seq=index - 1, frame=frame, command=command, current=current,
                           autocontinue=autocontinue, param1=params[0], param2=params[1],
                           param3=params[2], param4=params[3], x=x, y=y, z=z)
        problem = wire_problem(item)
        if problem:
            raise MissionInputError(f"{source}: line {lineno}: {problem}")
        rows.append(item)
    if not rows:
        raise MissionInputError(f"{source}: no items (not even the home line)")
    home = replace(rows[0], seq=0)
    if home.frame not in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT,
                          MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        raise MissionInputError(f"{source}: home line has frame {home.frame}, not a global frame")
    return home, rows[1:]  # mission items were numbered from 0 as they were read

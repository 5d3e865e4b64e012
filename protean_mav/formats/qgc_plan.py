"""QGroundControl's ``.plan`` format (JSON): mission, geofence and rally points in one file.

Structure per QGC's developer guide, "Plan File Format", and QGC's own loader
(``MissionController::_loadJsonMissionFileV2``, ``MissionItem::load``,
``SimpleMissionItem::load``; docs/formats.md cites each rule): ``fileType`` "Plan",
``version`` 1; ``mission`` version 2 with ``firmwareType`` (MAV_AUTOPILOT), ``vehicleType``
(MAV_TYPE), ``globalPlanAltitudeMode``, ``items`` of ``SimpleItem`` (``params`` p1..p7 with
p5/p6/p7 = lat/lon/alt, NaN written as null) and ``plannedHomePosition`` [lat, lon, alt];
``geoFence`` version 2 with ``polygons`` ({inclusion, polygon [[lat, lon], ...], version 1})
and ``circles``; ``rallyPoints`` version 2.

What the loaders need, and we therefore write:

* every item with a position carries ``AltitudeMode`` / ``Altitude`` / ``AMSLAltAboveTerrain``
  as QGC's own files do (``test/plans/ArduPilotSITL-ArduRover.plan``): without them QGC
  takes the altitude mode from the frame alone;
* no ``cruiseSpeed`` / ``hoverSpeed``: Mission Planner (``MissionFile.cs``) declares them as
  C# ``int`` and its JSON reader refuses ``1.13``; they are optional for QGC, and the speed
  is in the mission's DO_CHANGE_SPEED item anyway.

Output is deterministic: sorted keys, 4-space indent with one mission item per line, Python's
shortest round-trip float repr. Frames are written as the items carry them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from ..errors import MissionInputError, clip
from ..mission.items import MAX_PLAN_ITEMS, MissionItem, deg_to_e7, fence_items_e7, wire_problem
from ..mission.mavlink_enums import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_TYPE_GROUND_ROVER,
    MAV_TYPE_QUADROTOR,
    xy_is_latlon,
)
from ..mission.strict_json import loads_json
from . import e7_float

VEHICLE_TYPES = {"rover": MAV_TYPE_GROUND_ROVER, "copter": MAV_TYPE_QUADROTOR}
#: QGC's altitude modes (QGroundControlQmlGlobal::AltMode) as its files number them.
ALTITUDE_MODE_RELATIVE = 1
ALTITUDE_MODE_ABSOLUTE = 2
ALTITUDE_MODE_TERRAIN_FRAME = 4
#: The frame of an item -> the AltitudeMode QGC writes for it. Other frames (the _INT twins)
#: get no altitude keys: QGC then shows the item for raw editing only.
ALTITUDE_MODE_OF_FRAME = {MAV_FRAME_GLOBAL: ALTITUDE_MODE_ABSOLUTE,
                          MAV_FRAME_GLOBAL_RELATIVE_ALT: ALTITUDE_MODE_RELATIVE,
                          MAV_FRAME_GLOBAL_TERRAIN_ALT: ALTITUDE_MODE_TERRAIN_FRAME}
_ITEMS_SLOT = "\u0000protean-mav mission items\u0000"


def _p(v: float) -> float | None:
    v = float(v)
    if math.isnan(v):
        return None
    if math.isinf(v):
        raise ValueError("infinite mission parameter cannot be written")
    return v


def _latlon(item: MissionItem) -> tuple[float | int, float | int]:
    if xy_is_latlon(item.frame, item.command):
        return e7_float(item.x), e7_float(item.y)
    return int(item.x), int(item.y)


def _simple_item(item: MissionItem, jump_id: int) -> dict:
    located = xy_is_latlon(item.frame, item.command)
    lat, lon = (e7_float(item.x), e7_float(item.y)) if located else (int(item.x), int(item.y))
    out = {
        "autoContinue": bool(item.autocontinue),
        "command": int(item.command),
        "doJumpId": jump_id,
        "frame": int(item.frame),
        "params": [_p(item.param1), _p(item.param2), _p(item.param3), _p(item.param4),
                   lat, lon, _p(item.z)],
        "type": "SimpleItem",
    }
    mode = ALTITUDE_MODE_OF_FRAME.get(item.frame)
    if located and mode is not None and math.isfinite(item.z):
        # As SimpleMissionItem::save writes them; AMSLAltAboveTerrain is only known for
        # terrain-following items, null (NaN) otherwise, as in QGC's own test plans.
        out.update({"AltitudeMode": mode, "Altitude": _p(item.z), "AMSLAltAboveTerrain": None})
    return out


def _fence_polygons(fence_items: Sequence[MissionItem]) -> list[dict]:
    polygons: list[dict] = []
    i = 0
    items = list(fence_items)
    while i < len(items):
        it = items[i]
        if it.mission_type != MAV_MISSION_TYPE_FENCE or it.command not in (
            MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        ):
            raise ValueError(f"fence item {it.seq} is not a polygon-vertex fence item")
        n = int(it.param1)
        group = items[i:i + n]
        if n < 3 or len(group) != n or any(
            g.command != it.command or int(g.param1) != n for g in group
        ):
            raise ValueError(f"fence items from seq {it.seq} do not form a {n}-vertex polygon")
        polygons.append({
            "inclusion": it.command == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            "polygon": [[e7_float(g.x), e7_float(g.y)] for g in group],
            "version": 1,
        })
        i += n
    return polygons


def plan_json(items: Sequence[MissionItem], fence_items: Sequence[MissionItem],
              home_lonlat_alt: Sequence[float], vehicle: str,
              rally_items: Sequence[MissionItem] = ()) -> str:
    """The ``.plan`` text for mission ``items`` (no home item), ``fence_items`` and
    ``rally_items`` (rallyPoints version 2: ``[lat, lon, alt]`` each)."""
    if vehicle not in VEHICLE_TYPES:
        raise ValueError(f"vehicle must be one of {', '.join(VEHICLE_TYPES)}, got {vehicle!r}")
    if not items:
        raise ValueError("a plan needs at least one mission item")
    for it in items:
        if it.mission_type != MAV_MISSION_TYPE_MISSION:
            raise ValueError(f"item {it.seq} is not a mission item (mission_type "
                             f"{it.mission_type})")
    lon, lat, alt = (float(v) for v in home_lonlat_alt)
    lon = ((lon + 180.0) % 360.0) - 180.0
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": _fence_polygons(fence_items), "version": 2},
        "groundStation": "protean-mav",
        "mission": {
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "items": _ITEMS_SLOT,
            "plannedHomePosition": [e7_float(deg_to_e7(lat)), e7_float(deg_to_e7(lon)),
                                    _p(alt)],
            "vehicleType": VEHICLE_TYPES[vehicle],
            "version": 2,
        },
        "rallyPoints": {"points": [[e7_float(r.x), e7_float(r.y), _p(r.z)]
                                   for r in rally_items], "version": 2},
        "version": 1,
    }
    # The document is indented like QGC's own files, but each mission item is one compact
    # line: json's C encoder only runs without indent, and a 60,000-item plan stays ~10 MB.
    # The items are encoded in one call of the C encoder (per item, json's Python-level
    # setup was half of this function's time on a 6,000-item lap) and then put one per
    # line: an item is a flat object (its only nested value is the params list), so "}, {"
    # occurs exactly between two items. Same bytes as one json.dumps per item.
    text = json.dumps(doc, indent=4, sort_keys=True, allow_nan=False)
    pad = " " * 12
    flat = json.dumps([_simple_item(it, k) for k, it in enumerate(items, start=1)],
                      sort_keys=True, allow_nan=False)
    body = pad + flat[1:-1].replace("}, {", "},\n" + pad + "{")
    slot = json.dumps(_ITEMS_SLOT)
    if text.count(slot) != 1:  # cannot happen: the slot is not a value a plan can contain
        raise RuntimeError("plan_json: item slot not unique")
    return text.replace(slot, "[\n" + body + "\n" + " " * 8 + "]") + "\n"


# --------------------------------------------------------------------------------------------


def _err(source: str, msg: str) -> MissionInputError:
    return MissionInputError(f"{source}: {msg}")


def _number(v, source: str, what: str, *, nullable: bool = False) -> float:
    """A JSON number as a finite float (null -> NaN where ``nullable``: QGC writes NaN,
    "the autopilot's default", as null); anything else is one line naming ``what``."""
    if type(v) is float or type(v) is int:  # the common case, checked first (speed)
        try:
            f = float(v)
        except OverflowError:  # an integer of hundreds of digits
            raise _err(source, f"{what} {clip(v)} is too large a number") from None
        if math.isfinite(f):
            return f
        raise _err(source, f"{what} must be a finite number, got {clip(v)}")
    if v is None and nullable:
        return math.nan
    raise _err(source, f"{what} must be a number, got {clip(v)}")


def _latlon_e7(lat: float, lon: float, source: str, what: str) -> tuple[int, int]:
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise _err(source, f"{what}: latitude {clip(lat)} / longitude {clip(lon)} outside "
                           "[-90, 90] / [-180, 180]")
    return deg_to_e7(lat), deg_to_e7(lon)


def read_plan(text: str, *, source: str = "plan file", ignore_rally: bool = False
              ) -> tuple[list[MissionItem], list[MissionItem], tuple[float, float, float]]:
    """Parse ``.plan`` text into (mission items seq from 0, fence items, (lon, lat, alt)).

    Rally points are refused (the uploader would silently drop them) unless ``ignore_rally``.
    """

    doc = loads_json(text, source)  # one-line errors; NaN/Infinity literals refused
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise _err(source, "not a QGroundControl plan (fileType is not \"Plan\")")
    if doc.get("version") != 1:
        raise _err(source, f"unsupported plan version {clip(doc.get('version'))} (expected 1)")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise _err(source, "plan has no mission object")
    if mission.get("version") != 2:
        raise _err(source, f"unsupported mission version {clip(mission.get('version'))} "
                           "(expected 2)")
    raw_items = mission.get("items")
    if not isinstance(raw_items, list) or not raw_items:
        raise _err(source, "mission has no items")
    if len(raw_items) > MAX_PLAN_ITEMS:
        raise _err(source, f"the mission has {len(raw_items):,} items; MAVLink counts are "
                           f"16-bit, at most {MAX_PLAN_ITEMS:,} per plan")
    items: list[MissionItem] = []
    for k, it in enumerate(raw_items, start=1):
        where = f"mission item {k}"
        if not isinstance(it, dict):
            raise _err(source, f"{where} is not an object")
        if it.get("type") != "SimpleItem":
            raise _err(source, f"{where} is a {clip(it.get('type'))}; only SimpleItem is supported "
                               "(survey/complex items must be converted in QGroundControl)")
        params = it.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise _err(source, f"{where}: params must be a list of 7 values")
        command, frame = it.get("command"), it.get("frame")
        if isinstance(command, bool) or not isinstance(command, int):
            raise _err(source, f"{where}: command must be an integer")
        if isinstance(frame, bool) or not isinstance(frame, int):
            raise _err(source, f"{where}: frame must be an integer")
        p = [_number(v, source, f"{where} param{j}", nullable=(j not in (5, 6)))
             for j, v in enumerate(params, start=1)]
        if 0 <= frame <= 255 and xy_is_latlon(frame, command):
            x, y = _latlon_e7(p[4], p[5], source, where)
        else:
            x, y = int(round(p[4])), int(round(p[5]))
        item = MissionItem(seq=len(items), frame=frame, command=command,
                           autocontinue=int(bool(it.get("autoContinue", True))),
                           param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=p[6])
        problem = wire_problem(item)
        if problem:
            raise _err(source, f"{where}: {problem}")
        items.append(item)

    home = mission.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise _err(source, "mission.plannedHomePosition must be [lat, lon, alt]")
    hlat, hlon = (_number(v, source, "plannedHomePosition") for v in home[:2])
    halt = _number(home[2], source, "plannedHomePosition altitude", nullable=True)
    hlat_e7, hlon_e7 = _latlon_e7(hlat, hlon, source, "mission.plannedHomePosition")
    home_lonlat_alt = (hlon_e7 / 1e7, hlat_e7 / 1e7, halt)

    fence = doc.get("geoFence") or {}
    if not isinstance(fence, dict):
        raise _err(source, "geoFence must be an object")
    if fence.get("circles"):
        raise _err(source, "geoFence circles are not supported by protean-mav; use polygons")
    polygons = fence.get("polygons") or []
    if not isinstance(polygons, list):
        raise _err(source, f"geoFence.polygons must be a list, got {clip(polygons)}")
    polys = []
    n_fence = 0
    for k, poly in enumerate(polygons, start=1):
        if not isinstance(poly, dict) or not isinstance(poly.get("polygon"), list):
            raise _err(source, f"geoFence polygon {k} has no vertex list")
        n_fence += len(poly["polygon"])
        if n_fence > MAX_PLAN_ITEMS:
            raise _err(source, f"the geoFence has more than {MAX_PLAN_ITEMS:,} vertices; "
                               "MAVLink counts are 16-bit")
        verts = []
        for v in poly["polygon"]:
            if not isinstance(v, list) or len(v) != 2:
                raise _err(source, f"geoFence polygon {k}: a vertex must be [lat, lon]")
            lat, lon = (_number(c, source, f"geoFence polygon {k} vertex") for c in v)
            verts.append(_latlon_e7(lat, lon, source, f"geoFence polygon {k} vertex"))
        if len(verts) < 3:
            raise _err(source, f"geoFence polygon {k} does not close: it has {len(verts)} "
                               "vertices, a polygon needs at least 3")
        polys.append((bool(poly.get("inclusion", True)), verts))
    rally = doc.get("rallyPoints") or {}
    if not isinstance(rally, dict):
        raise _err(source, f"rallyPoints must be an object, got {clip(rally)}")
    points = rally.get("points")
    if points is not None and not isinstance(points, list):
        raise _err(source, f"rallyPoints.points must be a list, got {clip(points)}")
    if rally.get("points") and not ignore_rally:
        raise _err(source, "rally points are not supported by protean-mav; remove them")
    return items, fence_items_e7(polys), home_lonlat_alt

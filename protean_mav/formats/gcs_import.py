"""A mission drawn in a ground station (.plan, .waypoints) as our mission GeoJSON.

The ground station's plain waypoints (NAV_WAYPOINT) become the patrol route in flying order,
its inclusion fence polygon the boundary and its exclusion polygons known obstacles; the
vehicle type of a .plan gives ``vehicle``, and a copter's common waypoint altitude (relative
to home) gives ``altitude_m``. Everything else a plan needs (t_max or speed, alpha or the
vehicle's top speed, laps ...) comes from the caller, i.e. the command line, or is left for
the user to add to the file's patrol properties.

Positions of a .plan are taken as the file writes them (QGroundControl writes full doubles),
so the route and fence are exactly what was drawn; a .waypoints file goes through the WPL
reader (degE7, within 0.6 cm). The result is validated with the same reader ``plan`` uses,
so a file this writes always loads.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..errors import MissionInputError
from ..mission.geojson import check_file_size, parse_mission
from ..mission.items import MissionItem
from ..mission.limits import DEFAULT_LIMITS, Limits
from ..mission.mavlink_enums import MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT
from ..mission.strict_json import loads_json
from .qgc_plan import read_plan
from .wpl import read_waypoints

__all__ = ["import_mission", "mission_geojson_text"]

#: MAV_TYPE values of a .plan's vehicleType and the protean-mav vehicle they fly as.
_ROVER_TYPES = {10: "rover", 11: "rover"}  # ground rover, surface boat
_COPTER_TYPES = {2: "copter", 3: "copter", 4: "copter", 13: "copter", 14: "copter",
                 15: "copter"}  # quad, coaxial, helicopter, hexa, octo, tri
#: Frames whose altitude is relative to home (the _INT twin and terrain frames excluded).
_RELATIVE_FRAMES = (3, 6)
#: Vertices of a fence polygon closer than this (degrees, ~0.1 mm) are one vertex.
_SAME_DEG = 1e-9


def _err(source: str, msg: str) -> MissionInputError:
    return MissionInputError(f"{source}: {msg}")


def import_mission(path: str | Path, params: dict[str, Any] | None = None,
                   name: str | None = None, limits: Limits = DEFAULT_LIMITS
                   ) -> tuple[dict, list[str]]:
    """(mission GeoJSON document, notes) for a QGroundControl .plan or a WPL .waypoints file.

    ``params`` are mission parameters (``alpha_m``, ``tmax_s``, ``vehicle`` ...) that replace
    what the file implies. Notes are sentences for the user (what was taken from where).
    The file, the route and the fence are held to ``limits`` (as `plan` will hold them).
    """
    source = str(path)
    p = Path(path)
    try:
        check_file_size(p, limits)
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise _err(source, "no such file") from None
    except IsADirectoryError:
        raise _err(source, "is a directory, expected a .plan or .waypoints file") from None
    except UnicodeDecodeError as exc:
        raise _err(source, f"not UTF-8 text (byte {exc.start}); not a mission file") from None
    except OSError as exc:
        raise _err(source, f"cannot read: {exc.strerror or exc}") from None
    suffix = p.suffix.lower()
    if suffix == ".plan" or (suffix not in (".waypoints", ".txt") and text.lstrip()[:1] == "{"):
        drawn = _from_plan(text, source)
    elif suffix in (".waypoints", ".txt") or text.startswith("QGC WPL"):
        drawn = _from_waypoints(text, source)
    else:
        raise _err(source, "not a QGroundControl .plan nor a QGC WPL 110 .waypoints file")
    return _document(drawn, params or {}, name or p.stem, source, limits)


def _from_plan(text: str, source: str) -> dict:

    items, _fence, _home = read_plan(text, source=source, ignore_rally=True)
    doc = loads_json(text, source)  # read_plan checked its structure
    hlat, hlon, halt = doc["mission"]["plannedHomePosition"]
    home = (float(hlon), float(hlat), halt)
    raw_items = doc["mission"]["items"]
    route: list[tuple[float, float]] = []
    wp_items: list[MissionItem] = []
    for item, raw in zip(items, raw_items):
        if item.command == MAV_CMD_NAV_WAYPOINT:
            lat, lon = raw["params"][4], raw["params"][5]
            route.append((float(lon), float(lat)))
            wp_items.append(item)
    polygons = []
    for k, poly in enumerate((doc.get("geoFence") or {}).get("polygons") or [], start=1):
        kind = "inclusion" if poly.get("inclusion", True) else "exclusion"
        verts = [(float(lon), float(lat)) for lat, lon in poly["polygon"]]
        polygons.append((kind, _closed_ring(verts, f"geoFence polygon {k} ({kind})", source)))
    vehicle_type = doc["mission"].get("vehicleType")
    vehicle = None
    if isinstance(vehicle_type, int) and not isinstance(vehicle_type, bool):
        vehicle = {**_ROVER_TYPES, **_COPTER_TYPES}.get(vehicle_type)
    if vehicle is None and any(it.command == MAV_CMD_NAV_TAKEOFF for it in items):
        vehicle = "copter"
    rally = (doc.get("rallyPoints") or {}).get("points") or []  # read_plan: a dict
    return {"route": route, "waypoints": wp_items, "polygons": polygons, "home": home,
            "vehicle": vehicle, "ignored_rally": len(rally)}


def _from_waypoints(text: str, source: str) -> dict:

    home, items = read_waypoints(text, source=source)
    wp_items = [it for it in items if it.command == MAV_CMD_NAV_WAYPOINT]
    route = [(it.y / 1e7, it.x / 1e7) for it in wp_items]
    vehicle = "copter" if any(it.command == MAV_CMD_NAV_TAKEOFF for it in items) else None
    return {"route": route, "waypoints": wp_items, "polygons": [],
            "home": (home.y / 1e7, home.x / 1e7, home.z), "vehicle": vehicle}


def _closed_ring(verts: list[tuple[float, float]], what: str, source: str) -> list:
    """A fence polygon's vertices as a closed GeoJSON ring; fewer than 3 distinct: an error."""
    pts: list[tuple[float, float]] = []
    for v in verts:
        if not (math.isfinite(v[0]) and math.isfinite(v[1])):
            raise _err(source, f"{what}: a vertex is not finite")
        if pts and _same(pts[-1], v):
            continue
        pts.append(v)
    if len(pts) > 1 and _same(pts[0], pts[-1]):
        pts = pts[:-1]  # QGC does not repeat the first vertex; some tools do
    if len(pts) < 3:
        raise _err(source, f"{what} does not close: it has {len(pts)} distinct vertices, "
                           "a polygon needs at least 3")
    return [list(p) for p in pts] + [list(pts[0])]


def _same(a, b) -> bool:
    return abs(a[0] - b[0]) <= _SAME_DEG and abs(a[1] - b[1]) <= _SAME_DEG


def _document(drawn: dict, params: dict[str, Any], name: str, source: str,
              limits: Limits) -> tuple[dict, list[str]]:

    route = drawn["route"]
    if not route:
        raise _err(source, "no waypoints (NAV_WAYPOINT items) to take as the patrol route")
    if len(route) < 2:
        raise _err(source, "only 1 waypoint; a patrol route needs at least 2")
    notes: list[str] = [f"patrol route: {len(route)} waypoints"]
    props: dict[str, Any] = {"role": "patrol", "name": name}
    vehicle = params.get("vehicle") or drawn["vehicle"]
    if vehicle is not None:
        props["vehicle"] = vehicle
        if params.get("vehicle") is None:
            notes.append(f"vehicle: {vehicle} (from the file)")
    if vehicle == "copter" and params.get("altitude_m") is None:
        alts = sorted({float(it.z) for it in drawn["waypoints"] if it.frame in _RELATIVE_FRAMES
                       and math.isfinite(it.z) and it.z > 0})
        if alts:
            props["altitude_m"] = alts[0]
            notes.append(f"altitude: {alts[0]:g} m above home (from the waypoints"
                         + (f"; they range to {alts[-1]:g} m, the lowest is used)"
                            if len(alts) > 1 else ")"))
    hlon, hlat = drawn["home"][0], drawn["home"][1]
    if math.isfinite(hlon) and math.isfinite(hlat) and not (hlon == 0.0 and hlat == 0.0):
        props["home"] = [hlon, hlat]
    props.update({k: v for k, v in params.items() if v is not None})
    features = [_feature({"type": "LineString", "coordinates": [list(p) for p in route]},
                         props)]
    inclusions = [ring for kind, ring in drawn["polygons"] if kind == "inclusion"]
    exclusions = [ring for kind, ring in drawn["polygons"] if kind == "exclusion"]
    if len(inclusions) > 1:
        raise _err(source, f"{len(inclusions)} inclusion fence polygons; protean-mav takes one "
                           "as the boundary (merge them in the ground station)")
    for k, ring in enumerate(exclusions, start=1):
        features.append(_feature({"type": "Polygon", "coordinates": [ring]},
                                 {"role": "obstacle", "name": f"fence exclusion #{k}",
                                  "known": True}))
    if inclusions:
        features.append(_feature({"type": "Polygon", "coordinates": [inclusions[0]]},
                                 {"role": "boundary", "name": "fence inclusion"}))
    if drawn["polygons"]:
        notes.append(f"fence: {len(inclusions)} boundary, {len(exclusions)} obstacle(s)")
    if drawn.get("ignored_rally"):
        notes.append(f"rally points: {drawn['ignored_rally']} ignored (a patrol has no use "
                     "for them)")
    doc = {"type": "FeatureCollection", "name": name, "features": features}
    parse_mission(json.loads(json.dumps(doc)), source, default_name=name,
                  limits=limits)  # loads as written
    return doc, notes


def _feature(geometry: dict, properties: dict) -> dict:
    return {"type": "Feature", "properties": properties, "geometry": geometry}


def mission_geojson_text(doc: dict) -> str:
    """The document as the bundled missions are written: one feature per line."""
    head = json.dumps({k: v for k, v in doc.items() if k != "features"}, allow_nan=False)
    body = ",\n".join(json.dumps(f, allow_nan=False) for f in doc["features"])
    return f'{head[:-1]}, "features": [\n{body}\n]}}\n'

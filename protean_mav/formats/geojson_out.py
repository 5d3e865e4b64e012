"""The planned path as GeoJSON (RFC 7946) for any GIS: QGIS, geojson.io, a command post map.

One FeatureCollection with, in this order: the reference route (``role`` "reference"), the
altered path (``role`` "altered"), every waypoint as a Point (``seq``, ``t_s``, ``awg``,
``lap``), then the danger zones, obstacles and boundary of the mission. It takes plain
arrays so that it does not depend on the planner's internals.

Coordinates are rounded to 1e-8 degrees (about 1 mm) so the bytes are stable across runs and
machines; feature and property order is fixed; one feature per line keeps diffs readable.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from pyproj import Geod

COORD_DECIMALS = 8


def _c(v: float) -> float:
    r = round(float(v), COORD_DECIMALS)
    return r + 0.0  # no "-0.0"


def _pos(lon: float, lat: float) -> list[float]:
    return [_c(((float(lon) + 180.0) % 360.0) - 180.0 if abs(lon) > 180.0 else lon), _c(lat)]


def _line_coords(lonlat) -> list[list[float]]:
    arr = np.asarray(lonlat, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(arr)):
        raise ValueError("non-finite coordinate in a path")
    return [_pos(lon, lat) for lon, lat in arr]


def _ring_coords(ring) -> list[list[float]]:
    pts = _line_coords(ring)
    if pts and pts[0] != pts[-1]:
        pts.append(pts[0])
    return pts


def _polygon_coords(poly) -> list[list[list[float]]]:
    """A shapely Polygon (lon/lat), a NamedPolygon, or a plain [[lon, lat], ...] ring."""
    geom = getattr(poly, "geometry", poly)
    if hasattr(geom, "exterior"):
        return [_ring_coords(geom.exterior.coords)] + [_ring_coords(h.coords)
                                                         for h in geom.interiors]
    return [_ring_coords(geom)]


def _scalar(v: Any) -> Any:
    """Property values as plain JSON (numpy scalars unwrapped, NaN/inf -> null)."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (list, tuple)):
        return [_scalar(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _scalar(x) for k, x in v.items()}
    return v


def _feature(geometry: dict, properties: dict) -> dict:
    return {"type": "Feature", "properties": _scalar(properties), "geometry": geometry}


def _point_line(i: int, xy: list[float], t_s: float, awg: bool, lap: int) -> str:
    """One waypoint Feature at ``xy`` (a ``_pos``), spelled out: json.dumps per point
    dominated the run time on long plans. Same bytes as json.dumps would give (floats use
    repr, as the json module does)."""
    x, y = xy
    t = round(float(t_s), 6) + 0.0
    return (f'{{"type": "Feature", "properties": {{"role": "waypoint", "seq": {i}, '
            f'"t_s": {t!r}, "awg": {"true" if awg else "false"}, "lap": {int(lap)}}}, '
            f'"geometry": {{"type": "Point", "coordinates": [{x!r}, {y!r}]}}}}')


def path_length_m(lonlat) -> float:
    """Geodesic length (WGS84) of a lon/lat polyline, metres (pyproj.Geod)."""

    arr = np.asarray(lonlat, dtype=float).reshape(-1, 2)
    if len(arr) < 2:
        return 0.0
    return float(Geod(ellps="WGS84").line_length(arr[:, 0], arr[:, 1]))


def path_geojson(planned=None, /, **kwargs) -> str:
    """GeoJSON text of a planned mission: ``path_geojson(**arrays)`` (see ``path_geojson_arrays``)
    or ``path_geojson(planned)`` for a ``planning.planned.PlannedMission``."""
    if planned is None:
        return path_geojson_arrays(**kwargs)
    if kwargs:
        raise TypeError("path_geojson(planned) takes no other arguments")
    return path_geojson_arrays(**planned_arrays(planned))


def planned_arrays(planned) -> dict:
    """The plain arguments of ``path_geojson_arrays`` taken from a PlannedMission.

    The only place this module reads planning's objects (duck-typed: ``geo``, ``plan``,
    ``lonlat``); laps are converted from the planner's 0-based to 1-based for GIS users.
    """
    geo, plan = planned.geo, planned.plan
    return {
        "name": geo.name,
        "reference_lonlat": [list(c) for c in geo.patrol_lonlat],
        "waypoints_lonlat": planned.lonlat,
        "t_s": planned.waypoint_t_s,
        "is_awg": plan.is_awg,
        "lap": np.asarray(plan.lap) + 1,
        "speed_mps": plan.speed_mps,
        "alpha_m": plan.alpha_m,
        "length_m": plan.length_m,
        "danger": geo.danger,
        "obstacles": geo.obstacles,
        "boundary": geo.boundary,
        "altered_properties": {
            "vehicle": geo.params.vehicle,
            "laps": int(plan.laps),
            "tmax_s": float(plan.tmax_s),
            "tau_s": float(plan.tau_s),
            "v_mps": float(plan.v_mps),
        },
    }


def path_geojson_arrays(
    *,
    reference_lonlat,
    waypoints_lonlat,
    t_s: Sequence[float],
    is_awg: Sequence[bool],
    lap: Sequence[int],
    name: str = "mission",
    speed_mps: float | None = None,
    alpha_m: float | None = None,
    length_m: float | None = None,
    danger: Iterable = (),
    obstacles: Iterable = (),
    boundary=None,
    altered_properties: dict | None = None,
) -> str:
    """GeoJSON text of a planned mission.

    ``reference_lonlat`` (N, 2) and ``waypoints_lonlat`` (K, 2) are [lon, lat] rows; ``t_s``,
    ``is_awg`` and ``lap`` give, per waypoint, the planned time (s from start), whether the
    AWG generated it (False: a vertex of the reference route) and its lap (1-based).
    ``length_m`` defaults to the geodesic length of the altered path. ``danger`` /
    ``obstacles`` hold NamedPolygons, shapely Polygons or rings in lon/lat; ``boundary`` one
    of those or None. ``altered_properties`` are added to the altered path's properties.
    """
    wps = np.asarray(waypoints_lonlat, dtype=float).reshape(-1, 2)
    t = np.asarray(t_s, dtype=float).reshape(-1)
    awg = np.asarray(is_awg, dtype=bool).reshape(-1)
    laps = np.asarray(lap).reshape(-1)
    if not (len(t) == len(awg) == len(laps) == len(wps)):
        raise ValueError(
            f"per-waypoint arrays differ in length: waypoints {len(wps)}, t_s {len(t)}, "
            f"is_awg {len(awg)}, lap {len(laps)}"
        )
    features: list[dict] = []
    ref = _line_coords(reference_lonlat)
    features.append(_feature({"type": "LineString", "coordinates": ref},
                             {"role": "reference", "name": name,
                              "length_m": round(path_length_m(reference_lonlat), 3)}))
    if length_m is None:
        length_m = path_length_m(wps)
    props = {"role": "altered", "name": name, "length_m": round(float(length_m), 3),
             "waypoints": len(wps)}
    if speed_mps is not None:
        props["speed_mps"] = float(speed_mps)
    if alpha_m is not None:
        props["alpha_m"] = float(alpha_m)
    if len(t):
        props["duration_s"] = float(t[-1])
    if altered_properties:
        for k, v in altered_properties.items():
            if k not in props:
                props[k] = v
    wp_coords = _line_coords(wps)  # rounded once: the altered line's and the Points'
    features.append(_feature({"type": "LineString", "coordinates": wp_coords}, props))
    if not (np.all(np.isfinite(wps)) and np.all(np.isfinite(t))):
        raise ValueError("non-finite waypoint coordinate or time")
    point_lines = [_point_line(i, xy, ti, a, lp) for i, (xy, ti, a, lp) in
                   enumerate(zip(wp_coords, t.tolist(), awg.tolist(), laps.tolist()))]
    for role, polys in (("danger", danger), ("obstacle", obstacles)):
        for k, poly in enumerate(polys, start=1):
            pname = getattr(poly, "name", None) or f"{role} #{k}"
            pr: dict[str, Any] = {"role": role, "name": pname}
            if role == "obstacle":
                pr["known"] = bool(getattr(poly, "known", True))
            features.append(_feature({"type": "Polygon", "coordinates": _polygon_coords(poly)},
                                     pr))
    if boundary is not None:
        features.append(_feature({"type": "Polygon", "coordinates": _polygon_coords(boundary)},
                                 {"role": "boundary",
                                  "name": getattr(boundary, "name", None) or "boundary"}))
    head = json.dumps({"type": "FeatureCollection", "name": name}, allow_nan=False)[:-1]
    lines = [json.dumps(f, allow_nan=False, separators=(", ", ": ")) for f in features[:2]]
    lines += point_lines
    lines += [json.dumps(f, allow_nan=False, separators=(", ", ": ")) for f in features[2:]]
    body = ",\n".join(lines)
    return f'{head}, "features": [\n{body}\n]}}\n'

"""A planned mission as map layers: columns of Web Mercator metres that Bokeh draws.

Web Mercator (EPSG:3857) because that is what Bokeh's mercator axes and every tile
provider use; pyproj does the projection. Areas keep their holes: a danger zone or an
obstacle with a hole is drawn with it open, as the planner reads it (shapely's polygon with
its interior rings), so the map never shows danger where the planner sees none.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from pyproj import Transformer

__all__ = ["MapLayers", "layers_from_planned", "predicted_samples", "to_mercator"]


@lru_cache(maxsize=1)
def _transformer():

    return Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)


def to_mercator(lon_deg, lat_deg) -> tuple[np.ndarray, np.ndarray]:
    x, y = _transformer().transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
    return np.asarray(x, float), np.asarray(y, float)


@dataclass
class Areas:
    """Polygons as Bokeh ``multi_polygons`` columns: per polygon one list holding one list
    of rings (the exterior, then each hole), each ring a list of x (or y)."""

    xs: list
    ys: list
    name: list

    def columns(self) -> dict:
        return {"xs": self.xs, "ys": self.ys, "name": self.name}

    def __len__(self) -> int:
        return len(self.name)


def _areas(polys) -> Areas:
    xs, ys, names = [], [], []
    for p in polys:
        rx, ry = [], []
        for ring in (p.geometry.exterior, *p.geometry.interiors):
            lon, lat = np.asarray(ring.coords).T
            x, y = to_mercator(lon, lat)
            rx.append(x.tolist())
            ry.append(y.tolist())
        xs.append([rx])
        ys.append([ry])
        names.append(p.name)
    return Areas(xs, ys, names)


@dataclass
class MapLayers:
    """Everything the pages draw of one mission (Web Mercator metres)."""

    name: str
    reference: dict  # x, y: the patrol route as given, flying order
    path: dict  # x, y, t_s, seq, kind: the altered path's waypoints and when each is due
    danger: Areas
    obstacles_known: Areas
    obstacles_unknown: Areas
    boundary: Areas
    home: dict  # x, y

    def areas_signature(self) -> tuple:
        """Equal for missions with the same zones, obstacles and boundary."""
        def rings(polys):
            return tuple(tuple(map(tuple, poly[0])) for poly in polys)
        return tuple((rings(a.xs), rings(a.ys)) for a in (
            self.danger, self.obstacles_known, self.obstacles_unknown, self.boundary))

    def bounds(self) -> tuple[float, float, float, float]:
        xs = [*self.path["x"], *self.reference["x"], *self.home["x"]]
        ys = [*self.path["y"], *self.reference["y"], *self.home["y"]]
        for a in (self.danger, self.obstacles_known, self.obstacles_unknown, self.boundary):
            for x, y in zip(a.xs, a.ys):
                xs.extend(x[0][0])  # the exterior ring bounds its holes
                ys.extend(y[0][0])
        return min(xs), max(xs), min(ys), max(ys)


def layers_from_planned(planned, replay=None) -> MapLayers:
    """The map layers of a PlannedMission. Waypoint times are those of the key's schedule:
    the plan's constant-speed times, or, for a mission planned with the vehicle's limits
    (kinematic replay), the time at which the replay passes closest to each waypoint
    (``Replay.schedule_lag_s`` around the constant-speed time)."""
    geo, plan = planned.geo, planned.plan
    route = np.asarray(geo.patrol_lonlat, float)
    rx, ry = to_mercator(route[:, 0], route[:, 1])
    lon, lat = planned.lonlat[:, 0], planned.lonlat[:, 1]
    px, py = to_mercator(lon, lat)
    t_s = np.asarray(plan.t_s, float)
    if planned.track is not None and replay is not None:
        t_s = np.array([t - replay.schedule_lag_s(la, lo, t)
                        for la, lo, t in zip(lat, lon, t_s)])
    hx, hy = to_mercator([planned.home_lonlat[0]], [planned.home_lonlat[1]])
    kind = np.where(plan.is_awg, "AWG", "reference")
    return MapLayers(
        name=geo.name,
        reference={"x": rx.tolist(), "y": ry.tolist()},
        path={"x": px.tolist(), "y": py.tolist(), "t_s": np.round(t_s, 2).tolist(),
              "seq": list(range(1, len(px) + 1)), "kind": kind.tolist(),
              "lat": np.round(lat, 7).tolist(), "lon": np.round(lon, 7).tolist()},
        danger=_areas(geo.danger),
        obstacles_known=_areas([o for o in geo.obstacles if o.known]),
        obstacles_unknown=_areas([o for o in geo.obstacles if not o.known]),
        boundary=_areas([geo.boundary] if geo.boundary is not None else []),
        home={"x": hx.tolist(), "y": hy.tolist()},
    )


def predicted_samples(replay, max_samples: int = 5000) -> dict:
    """The key's predicted position from 0 to the end of the mission, for the time slider:
    t_s, x, y at a step of at least 1 s (at most ``max_samples`` samples)."""
    end_s = replay.duration_s
    if not np.isfinite(end_s):  # an endless patrol: its first hour (EndlessReplay.preview_s)
        end_s = replay.preview_s
    n = int(min(max_samples, max(2, np.ceil(end_s) + 1)))
    t = np.linspace(0.0, end_s, n)
    pos = replay.positions(t)
    x, y = to_mercator(pos[:, 1], pos[:, 0])
    return {"t_s": np.round(t, 3).tolist(), "x": np.round(x, 3).tolist(),
            "y": np.round(y, 3).tolist()}

"""The whole fleet on the command post (``serve --fleet``): where each vehicle is along the
route, its gaps to the vehicles ahead and behind, and the point of the route that has gone
unvisited longest right now.

Positions along the route are arc lengths from the route's first vertex (the projection of
the vehicle's position onto the ring: its actual position while its fix is fresh, else its
predicted one). The gap ahead of a vehicle is the arc to the next vehicle in the direction
of travel, in metres and in seconds of the fleet timetable (``Timetable.arc_time_s``, the
fleet's time profile along the route: a metre in a danger zone, flown as a zig-zag, takes
longer than one outside); the gaps of all vehicles add up to one lap.

Idleness is measured as ``coverage`` measures it (protean_mav.fleet.coverage): a point of
the route (one every 2 m) is visited while a vehicle is within the sensor range of it, and
its idleness is the mission time since. Before the command post heard anything, the visits
are those of the fleet timetable (``seed``); from then on only telemetry counts, so a
vehicle that stops or loses its link leaves its stretch of route growing idle. Mission
time is each vehicle's own clock (``protean_mav.planning.vehicle_clock``); "now" is the
latest of them.

Pure: positions and times in, numbers out; the caller locks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString

from ..fleet.coverage import route_samples
from ..mission.frame import LocalFrame

__all__ = ["RouteWatch", "SENSOR_RANGE_M"]

#: A point counts as visited while a vehicle is this close (coverage's default).
SENSOR_RANGE_M = 5.0


@dataclass
class RouteWatch:
    route_xy: np.ndarray  # closed ring, the fleet frame
    frame: LocalFrame
    lap_s: float
    arc_time_s: Callable  # arc m -> fleet time s over one lap (Timetable.arc_time_s)
    sensor_range_m: float = SENSOR_RANGE_M

    def __post_init__(self) -> None:
        self.ring = LineString(np.asarray(self.route_xy, dtype=float))
        self.length_m = float(self.ring.length)
        self.s_m, self.points = route_samples(self.route_xy)
        self.last_visit_s = np.full(len(self.points), np.nan)  # mission s; nan: not seeded
        self.seeded = False

    def _xy(self, lat, lon) -> np.ndarray:
        e, n = self.frame.to_enu(np.atleast_1d(lon), np.atleast_1d(lat))
        return np.column_stack([e, n])

    def seed(self, xy_at, t_now_s: float, step_s: float = 0.5) -> None:
        """Visits of the timetable ``xy_at(t) -> (N, T, 2)`` over the lap and a half
        before ``t_now_s`` (every point is visited within a lap); a point unvisited in
        that window is taken as visited at its start (or the fleet's start, t = 0)."""
        t0 = max(0.0, t_now_s - 1.5 * self.lap_s)
        t = np.arange(t0, max(t0, t_now_s) + step_s / 2, step_s)
        xy = xy_at(t)
        r2 = self.sensor_range_m ** 2
        last = np.full(len(self.points), t0)
        for k, q in enumerate(self.points):
            seen = (((xy - q) ** 2).sum(axis=-1) <= r2).any(axis=0)
            idx = np.flatnonzero(seen)
            if len(idx):
                last[k] = t[idx[-1]]
        self.last_visit_s = np.where(np.isnan(self.last_visit_s), last,
                                     np.fmax(self.last_visit_s, last))
        self.seeded = True

    def visit(self, t_s: float, lat: float, lon: float) -> None:
        """A vehicle at ``lat, lon`` at mission time ``t_s``."""
        q = self._xy(lat, lon)[0]
        near = ((self.points - q) ** 2).sum(axis=1) <= self.sensor_range_m ** 2
        self.last_visit_s[near] = np.fmax(self.last_visit_s[near], t_s)

    def idlest(self, t_now_s: float) -> dict | None:
        """The point unvisited longest at ``t_now_s``: {"lat", "lon", "arc_m", "idle_s"}."""
        if not self.seeded or not np.isfinite(self.last_visit_s).any():
            return None
        idle = t_now_s - self.last_visit_s
        k = int(np.nanargmax(idle))
        lon, lat = self.frame.to_lonlat(self.points[k:k + 1, 0], self.points[k:k + 1, 1])
        return {"lat": round(float(lat[0]), 7), "lon": round(float(lon[0]), 7),
                "arc_m": round(float(self.s_m[k]), 1),
                "idle_s": round(max(0.0, float(idle[k])), 1)}

    def arcs(self, positions: dict[int, tuple[float, float]]) -> dict[int, float]:
        """{sysid: arc length along the route} of positions {sysid: (lat, lon)}."""
        if not positions:
            return {}
        ids = list(positions)
        xy = self._xy([positions[s][0] for s in ids], [positions[s][1] for s in ids])
        s = shapely.line_locate_point(self.ring, shapely.points(xy))
        return {sid: float(a) for sid, a in zip(ids, s)}

    def gaps(self, positions: dict[int, tuple[float, float]]) -> dict[int, dict]:
        """Per sysid: its arc and the gaps to the vehicles ahead and behind, m and s."""
        arcs = self.arcs(positions)
        if len(arcs) < 2:
            return {s: {"arc_m": round(a, 1), "gap_ahead_m": None, "gap_behind_m": None,
                        "gap_ahead_s": None, "gap_behind_s": None} for s, a in arcs.items()}
        order = sorted(arcs, key=lambda s: arcs[s])
        out = {}
        for i, s in enumerate(order):
            ahead, behind = order[(i + 1) % len(order)], order[i - 1]
            out[s] = {"arc_m": round(arcs[s], 1),
                      "gap_ahead_m": round(self._ahead_m(arcs[s], arcs[ahead]), 1),
                      "gap_behind_m": round(self._ahead_m(arcs[behind], arcs[s]), 1),
                      "gap_ahead_s": round(self._ahead_s(arcs[s], arcs[ahead]), 1),
                      "gap_behind_s": round(self._ahead_s(arcs[behind], arcs[s]), 1)}
        return out

    def _ahead_m(self, a: float, b: float) -> float:
        return (b - a) % self.length_m

    def _ahead_s(self, a: float, b: float) -> float:
        return (float(self.arc_time_s(b)) - float(self.arc_time_s(a))) % self.lap_s

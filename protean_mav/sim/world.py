"""The obstacle world of the offline robot: shapely polygons in local ENU metres.

A ``World`` holds the obstacles a simulated vehicle can run into -- the *known* ones (on the
mission map, the planner sees them) and the *unknown* ones (``known: false`` in the mission
file: only the range sensor discovers them). The sensor (``sensor.py``) casts its rays
against all of them; the offline run (``offline.py``) uses the known ones to drop additional
waypoints before flying. ``check_track`` is the independent judge of a flown track: shapely,
not the navigator's own arithmetic, says whether the vehicle ever entered an obstacle.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from ..errors import MissionInputError


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: a valid shapely Polygon (metres), a name, and whether the map shows it."""

    name: str
    polygon: object
    known: bool = True


@dataclass(frozen=True)
class TrackViolation:
    """A flown track entering an obstacle: at track point ``index`` (``kind`` "point") or on
    the segment from ``index`` to ``index + 1`` (``kind`` "segment")."""

    index: int
    kind: str
    obstacle: str

    def __str__(self) -> str:
        where = f"point {self.index}" if self.kind == "point" else (
            f"segment {self.index}-{self.index + 1}")
        return f"track {where} enters obstacle '{self.obstacle}'"


class World:
    """Static polygon obstacles (metres). Immutable after construction."""

    def __init__(self, obstacles: Iterable[Obstacle | object] = ()):

        obs: list[Obstacle] = []
        for k, ob in enumerate(obstacles):
            if not isinstance(ob, Obstacle):
                ob = Obstacle(f"obstacle #{k + 1}", ob, True)
            geom = ob.polygon
            if isinstance(geom, MultiPolygon):
                parts = list(geom.geoms)
            elif isinstance(geom, Polygon):
                parts = [geom]
            else:
                raise MissionInputError(
                    f"obstacle '{ob.name}' is a {getattr(geom, 'geom_type', type(geom).__name__)},"
                    " not a polygon")
            for j, part in enumerate(parts):
                if part.is_empty or not part.is_valid or part.area <= 0.0:
                    raise MissionInputError(
                        f"obstacle '{ob.name}' is not a valid polygon with an area "
                        "(self-intersecting, empty or degenerate)")
                name = ob.name if len(parts) == 1 else f"{ob.name} (part {j + 1})"
                obs.append(Obstacle(name, shapely.normalize(part), bool(ob.known)))
        self.obstacles: tuple[Obstacle, ...] = tuple(obs)

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def from_local_mission(cls, mission) -> World:
        """All obstacles of a ``LocalMission`` (known and ``known: false`` ones alike)."""
        return cls(Obstacle(o.name, o.geometry, bool(o.known)) for o in mission.obstacles)

    @classmethod
    def from_polygons(cls, polygons: Sequence[object], *, known: bool = True,
                      prefix: str = "obstacle") -> World:
        return cls(Obstacle(f"{prefix} #{k + 1}", p, known) for k, p in enumerate(polygons))

    # ---- views -------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.obstacles)

    @property
    def polygons(self) -> list:
        return [o.polygon for o in self.obstacles]

    @property
    def known(self) -> list[Obstacle]:
        return [o for o in self.obstacles if o.known]

    @property
    def unknown(self) -> list[Obstacle]:
        return [o for o in self.obstacles if not o.known]

    @cached_property
    def _tree(self):

        return shapely.STRtree(self.polygons)

    @cached_property
    def edges(self) -> np.ndarray:
        """Every polygon edge (exterior and holes) as rows (ax, ay, bx, by); (E, 4) float64."""
        return polygon_edges(self.polygons)

    @cached_property
    def edge_owner(self) -> np.ndarray:
        """Index into ``obstacles`` of each row of ``edges``."""
        return np.concatenate([
            np.full(len(polygon_edges([o.polygon])), k, dtype=np.int64)
            for k, o in enumerate(self.obstacles)
        ]) if self.obstacles else np.empty(0, dtype=np.int64)

    # ---- queries -----------------------------------------------------------------------
    def inside(self, xy, *, known_only: bool = False) -> np.ndarray:
        """Bool per point of ``xy`` (shape (2,) or (N, 2)): strictly inside some obstacle."""

        pts = np.atleast_2d(np.asarray(xy, dtype=float))
        out = np.zeros(len(pts), dtype=bool)
        for o in self.obstacles:
            if known_only and not o.known:
                continue
            out |= shapely.contains_xy(o.polygon, pts[:, 0], pts[:, 1])
        return out

    def clearance(self, xy) -> np.ndarray:
        """Distance (m) of each point to the nearest obstacle; 0 inside one, inf if none."""

        pts = np.atleast_2d(np.asarray(xy, dtype=float))
        if not self.obstacles:
            return np.full(len(pts), np.inf)
        geoms = shapely.points(pts)
        d = np.full(len(pts), np.inf)
        for o in self.obstacles:
            d = np.minimum(d, shapely.distance(geoms, o.polygon))
        return d

    def check_track(self, xy, *, extra: Sequence[tuple[str, object, np.ndarray]] = ()
                    ) -> list[TrackViolation]:
        """Every way the track ``xy`` (N, 2) enters an obstacle, judged by shapely.

        A point strictly inside, or a straight segment between consecutive points that meets
        an obstacle (touching its boundary counts: the vehicle must keep clear). ``extra``
        adds time-limited obstacles as ``(name, polygon, active)`` with ``active`` a bool per
        track point; a segment is judged against it when either end is active.
        """

        pts = np.asarray(xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"track must have shape (N, 2), got {pts.shape}")
        out: list[TrackViolation] = []
        n = len(pts)
        if n == 0:
            return out
        items: list[tuple[str, Any, Any]] = ([(o.name, o.polygon, None) for o in self.obstacles]
                                             + list(extra))
        if not items:
            return out
        segs = shapely.linestrings(np.stack([pts[:-1], pts[1:]], axis=1)) if n > 1 else None
        for name, poly, active in items:
            inside = shapely.contains_xy(poly, pts[:, 0], pts[:, 1])
            if active is not None:
                inside &= np.asarray(active, dtype=bool)
            out.extend(TrackViolation(int(k), "point", name) for k in np.flatnonzero(inside))
            if segs is not None:
                # only segments whose bounding boxes come near the polygon need the exact test
                minx, miny, maxx, maxy = poly.bounds
                near = ((np.minimum(pts[:-1, 0], pts[1:, 0]) <= maxx)
                        & (np.maximum(pts[:-1, 0], pts[1:, 0]) >= minx)
                        & (np.minimum(pts[:-1, 1], pts[1:, 1]) <= maxy)
                        & (np.maximum(pts[:-1, 1], pts[1:, 1]) >= miny))
                if active is not None:
                    act = np.asarray(active, dtype=bool)
                    near &= act[:-1] | act[1:]
                idx = np.flatnonzero(near)
                if idx.size:
                    hit = shapely.intersects(segs[idx], poly)
                    out.extend(TrackViolation(int(k), "segment", name)
                               for k in idx[hit] if not inside[k])
        out.sort(key=lambda v: (v.index, v.kind))
        return out


def polygon_edges(polygons: Iterable[Any]) -> np.ndarray:
    """All ring edges of shapely polygons as rows (ax, ay, bx, by)."""
    rows = []
    for p in polygons:
        for ring in (p.exterior, *p.interiors):
            c = np.asarray(ring.coords, dtype=float)[:, :2]
            if len(c) >= 2:
                rows.append(np.hstack([c[:-1], c[1:]]))
    if not rows:
        return np.empty((0, 4), dtype=float)
    e = np.vstack(rows)
    keep = (e[:, 0] != e[:, 2]) | (e[:, 1] != e[:, 3])
    return np.ascontiguousarray(e[keep])

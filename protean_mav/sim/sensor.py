"""A 360-degree range sensor (the paper's 0.5 m obstacle detector), ray-cast against polygons.

``RangeSensor(world, radius_m=0.5, n_rays=180).scan(pos_xy)`` casts ``n_rays`` rays evenly
spaced in the ENU frame (ray k points at ``2*pi*k/n_rays`` from east, counter-clockwise) and
returns a ``Scan``: the range along every ray (``radius_m`` where nothing is hit), the hit
points, and the continuous pieces of sensed boundary TangentBug works with.

Why the ray/edge intersection is hand-written numpy and not ``shapely.intersection``:
a scan is asked every physics step (tens of thousands of times per patrol lap), and one
vectorised ray x edge solve over the few edges near the robot costs a few tens of
microseconds, where building and intersecting one shapely LineString per ray costs
milliseconds. Shapely stays the judge: the tests compare these ranges with shapely's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from .world import World, polygon_edges

#: Parallel ray/edge pairs are skipped below this |cross product| (metres, edge length scale).
_EPS_PARALLEL = 1e-12


@lru_cache(maxsize=8)
def _next_ray(n: int) -> np.ndarray:
    """Index of the ray after each ray (k + 1, wrapping): built once per ray count."""
    nxt = np.roll(np.arange(n), -1)
    nxt.flags.writeable = False
    return nxt


@dataclass(frozen=True)
class BoundarySegment:
    """A continuous piece of sensed obstacle boundary: consecutive rays that all hit, with
    no jump between neighbouring hit points larger than the sensor's ``jump_m``.

    ``rays`` are ray indices in increasing angle order (wrapping past ``n_rays - 1``);
    ``points`` the matching hit points (M, 2); ``closed`` when the piece runs all around the
    robot (every ray hits and no jump breaks the ring).
    """

    rays: np.ndarray
    points: np.ndarray
    closed: bool

    @property
    def first(self) -> np.ndarray:
        return self.points[0]

    @property
    def last(self) -> np.ndarray:
        return self.points[-1]


@dataclass(frozen=True)
class Scan:
    """One sensor reading at ``pos``."""

    pos: np.ndarray  # (2,)
    angles: np.ndarray  # (N,) ray angles, radians from east, counter-clockwise
    ranges_m: np.ndarray  # (N,) distance along each ray; radius_m where nothing is hit
    hit: np.ndarray  # (N,) bool
    radius_m: float
    jump_m: float
    dirs: np.ndarray  # (N, 2) unit vector of each ray
    any_hit: bool

    @cached_property
    def points(self) -> np.ndarray:
        """(N, 2) hit points, NaN for rays that hit nothing."""
        p = self.pos + self.ranges_m[:, None] * self.dirs
        p[~self.hit] = np.nan
        return p

    @cached_property
    def hit_points(self) -> np.ndarray:
        """(M, 2) the hit points only, in ray order."""
        if not self.any_hit:
            return np.empty((0, 2))
        k = np.flatnonzero(self.hit)
        return self.pos + self.ranges_m[k, None] * self.dirs[k]

    @property
    def segments(self) -> list[BoundarySegment]:
        """The continuous sensed boundary pieces (TangentBug's intervals of continuity)."""
        return self._pieces[0]

    @property
    def ray_segment(self) -> np.ndarray:
        """(N,) index into ``segments`` of the piece each ray's hit belongs to; -1 for rays
        that hit nothing (TangentBug asks "which piece is this ray's" every step)."""
        return self._pieces[1]

    @cached_property
    def _pieces(self) -> tuple[list[BoundarySegment], np.ndarray]:
        n = len(self.angles)
        h = self.hit
        label = np.full(n, -1, dtype=np.int64)
        if not self.any_hit:
            return [], label
        p = self.points
        nxt = _next_ray(n)
        gap = np.hypot(*(p[nxt] - p).T)  # NaN where either end missed
        link = h & h[nxt] & (gap <= self.jump_m)  # ray k continues into ray k+1
        breaks = np.flatnonzero(~link)  # the last ray of every run
        if breaks.size == 0:
            rays = np.arange(n)
            label[:] = 0
            return [BoundarySegment(rays, p[rays], True)], label
        # A run of linked rays ends at a break and starts after the break before it; every
        # ray of a run that ends on a hit is a hit. The pieces are listed from the first ray
        # after the first break on, so the run ending at the first break (it wraps past
        # ray N-1) comes last.
        ends = np.flatnonzero(h[breaks])
        out: list[BoundarySegment] = []
        for i in (*ends[ends > 0], *ends[ends == 0]):
            first = int(breaks[i - 1]) + 1 - (n if i == 0 else 0)
            rays = np.arange(first, int(breaks[i]) + 1) % n
            label[rays] = len(out)
            out.append(BoundarySegment(rays, p[rays], False))
        return out, label

    def nearest(self) -> tuple[int, float]:
        """(ray index, range) of the closest hit; (-1, inf) when nothing is hit."""
        if not self.any_hit:
            return -1, math.inf
        r = np.where(self.hit, self.ranges_m, np.inf)
        k = int(np.argmin(r))
        return k, float(r[k])


class EdgeSet:
    """Obstacle edges as flat arrays, with the per-edge bounding boxes used for culling."""

    __slots__ = ("ax", "ay", "ex", "ey", "minx", "maxx", "miny", "maxy", "n")

    def __init__(self, edges: np.ndarray):
        e = np.asarray(edges, dtype=float).reshape(-1, 4)
        self.ax, self.ay = e[:, 0].copy(), e[:, 1].copy()
        self.ex, self.ey = e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]
        self.minx, self.maxx = np.minimum(e[:, 0], e[:, 2]), np.maximum(e[:, 0], e[:, 2])
        self.miny, self.maxy = np.minimum(e[:, 1], e[:, 3]), np.maximum(e[:, 1], e[:, 3])
        self.n = len(e)

    @classmethod
    def from_polygons(cls, polygons) -> EdgeSet:
        return cls(polygon_edges(polygons))

    def distances(self, x: float, y: float) -> np.ndarray:
        """Distance from (x, y) to every edge."""
        wx, wy = x - self.ax, y - self.ay
        ex, ey = self.ex, self.ey
        u = np.minimum(np.maximum((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        dx, dy = wx - u * ex, wy - u * ey
        return np.sqrt(dx * dx + dy * dy)

    def near(self, x: float, y: float, r: float) -> np.ndarray:
        """Indices of edges that come within ``r`` of (x, y)."""
        if self.n == 0:
            return np.empty(0, dtype=np.int64)
        m = ((self.minx <= x + r) & (self.maxx >= x - r)
             & (self.miny <= y + r) & (self.maxy >= y - r))
        idx = np.flatnonzero(m)
        if idx.size == 0:
            return idx
        # exact point-segment distance for the bounding-box candidates
        wx, wy = x - self.ax[idx], y - self.ay[idx]
        ex, ey = self.ex[idx], self.ey[idx]
        u = np.clip((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        dx, dy = wx - u * ex, wy - u * ey
        return idx[dx * dx + dy * dy <= r * r]


class RangeSensor:
    """A planar 360-degree range finder of radius ``radius_m`` with ``n_rays`` rays.

    ``jump_m``: neighbouring hits farther apart than this belong to different boundary
    pieces (default: four times the arc between rays at full range, at least 5 cm).
    """

    def __init__(self, world: World | None = None, radius_m: float = 0.5, n_rays: int = 180,
                 jump_m: float | None = None):
        if not (isinstance(radius_m, (int, float)) and math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"sensor radius must be a positive number of metres, got {radius_m!r}")
        if not (isinstance(n_rays, int) and 8 <= n_rays <= 4096):
            raise ValueError(f"n_rays must be a whole number in [8, 4096], got {n_rays!r}")
        self.world = world if world is not None else World()
        self.radius_m = float(radius_m)
        self.n_rays = n_rays
        arc = 2.0 * math.pi * self.radius_m / n_rays
        self.jump_m = float(jump_m) if jump_m is not None else max(0.05, 4.0 * arc)
        self.angles = 2.0 * math.pi * np.arange(n_rays) / n_rays
        self._dx = np.cos(self.angles)
        self._dy = np.sin(self.angles)
        self.dirs = np.stack([self._dx, self._dy], axis=1)
        self._dx_col = self._dx[:, None]
        self._dy_col = self._dy[:, None]
        self.edges = EdgeSet(self.world.edges)
        # Free-space shortcut (exact): where the static edges were last found to be at
        # least _free_m away, no ray can hit one while the robot stays within
        # _free_m - radius_m of that spot.
        self._free_at: tuple[float, float] | None = None
        self._free_m = 0.0

    def scan(self, pos_xy, extra: EdgeSet | None = None) -> Scan:
        """Read the sensor at ``pos_xy``; ``extra`` adds temporary obstacles' edges."""
        x, y = float(pos_xy[0]), float(pos_xy[1])
        R = self.radius_m
        ranges = np.full(self.n_rays, R)
        hit = np.zeros(self.n_rays, dtype=bool)
        for es in (self.edges, extra):
            if es is None or es.n == 0:
                continue
            if es is self.edges:
                fa = self._free_at
                if fa is not None and math.hypot(x - fa[0], y - fa[1]) < self._free_m - R:
                    continue
                d = es.distances(x, y)
                idx = np.flatnonzero(d <= R)
                if idx.size == 0:
                    self._free_at, self._free_m = (x, y), float(d.min())
                    continue
            else:
                idx = es.near(x, y, R)
                if idx.size == 0:
                    continue
            r = self._cast(x, y, es, idx, R)
            better = r < ranges
            ranges = np.where(better, r, ranges)
            hit |= better
        return Scan(np.array((x, y)), self.angles, ranges, hit, R, self.jump_m, self.dirs,
                    bool(hit.any()))

    def _cast(self, x, y, es: EdgeSet, idx, R) -> np.ndarray:
        """Distance along every ray to the first of the edges ``idx`` (inf beyond ``R``)."""
        ax = es.ax[idx] - x  # w = a - pos, per edge
        ay = es.ay[idx] - y
        ex = es.ex[idx]
        ey = es.ey[idx]
        dx = self._dx_col
        dy = self._dy_col
        # pos + t d = a + u e  ->  t = (w x e) / (d x e),  u = (w x d) / (d x e)
        den = dx * ey - dy * ex  # (N, K)
        wxe = ax * ey - ay * ex  # (K,)
        wxd = ax * dy - ay * dx  # (N, K)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = wxe / den
            u = wxd / den
        ok = (np.abs(den) > _EPS_PARALLEL) & (u >= 0.0) & (u <= 1.0) & (t >= 0.0) & (t <= R)
        t = np.where(ok, t, np.inf)
        return t.min(axis=1)


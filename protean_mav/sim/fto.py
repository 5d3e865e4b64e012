"""The fictive-temporary-obstacle (FTO) baseline of the seed paper's reference [35]
(Curiac & Volosencu, Bioinspir. Biomim. 2015), as the seed describes it in Sec. 5.2:
fictive obstacles appear in front of the robot at chaotic intervals of 2-20 s, stay
0.3-2.5 s, and the robot's own obstacle avoidance (TangentBug) steers round them.

[35] itself was not at hand: the shape, size and placement below are OUR RECONSTRUCTION,
written down exactly in docs/fto.md. In short:

- chaotic source: Arnold's cat map (``protean_mav.chaos.cat_map``, eq. (1)) from
  ``(x0, y0)``; the seed gives x0 = 0.18 and loses the second value, we default y0 = 1/sqrt(2),
  or both come from the mission key (``FtoParams.from_key``);
- FTO ``k`` consumes three cat-map states ``(x1, y1), (x2, y2), (x3, y3)``:
  onset interval (from the previous onset) ``2 + 18 x1`` s, active time ``0.3 + 2.2 y1`` s,
  width ``0.6 + 1.0 x2`` m, lateral offset ``0.8 (y2 - 0.5)`` widths, distance ahead
  ``0.25 + 0.2 x3`` m, tilt ``60 (y3 - 0.5)`` degrees;
- shape: a ``width x 0.2 m`` rectangle (a wall) across the robot's course, its near face
  ``ahead`` metres in front of the robot, shifted sideways by the offset and tilted;
- an FTO that would cover the current goal (within the clearance) is not placed (recorded
  as suppressed); obstacles may overlap real ones.

``FtoNavigator(inner=TangentBug(...))`` is a ``Navigator``: before every ``steer`` it updates
the set of active FTOs and hands their edges to the inner TangentBug's sensor.
"""

from __future__ import annotations

import hashlib
import hmac
import math
from dataclasses import dataclass

import numpy as np
from shapely import affinity
from shapely.geometry import Point, box

from ..chaos import cat_map, check_initial_state
from .sensor import EdgeSet
from .tangentbug import TangentBug

#: The second cat-map initial value the seed paper's text lost ("x0 = 0.18 and ;"): ours.
#: Not a simple fraction: with x0 = 9/50, a y0 such as 0.7 would put the first ~40 cat-map
#: states on the short periodic orbit of the 50 x 50 rational grid (visibly repeating FTOs).
DEFAULT_Y0 = 0.5**0.5


@dataclass(frozen=True)
class FtoParams:
    """Parameters of the FTO generator (units in the names; ranges are [low, high])."""

    x0: float = 0.18
    y0: float = DEFAULT_Y0
    interval_s: tuple[float, float] = (2.0, 20.0)  # onset to next onset
    duration_s: tuple[float, float] = (0.3, 2.5)  # how long an FTO stays
    width_m: tuple[float, float] = (0.6, 1.6)
    depth_m: float = 0.2
    ahead_m: tuple[float, float] = (0.25, 0.45)  # near face in front of the robot
    lateral_frac: float = 0.8  # centre offset range, in widths, centred on the course
    tilt_deg: float = 60.0  # full range of the wall's tilt from square-on
    start_s: float = 0.0  # first interval counts from here

    def __post_init__(self):
        check_initial_state(self.x0, self.y0)
        for name in ("interval_s", "duration_s", "width_m", "ahead_m"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(f"FTO {name} must be a range 0 < low <= high, got {(lo, hi)}")
        if not (self.depth_m > 0 and 0 <= self.lateral_frac <= 1 and 0 <= self.tilt_deg < 180):
            raise ValueError("FTO depth must be > 0, lateral_frac in [0, 1], tilt in [0, 180)")

    @classmethod
    def from_key(cls, key, **overrides) -> FtoParams:
        """Seed the FTO cat map from a ``protean_mav.planning.key.MissionKey`` (or any object with
        float ``x0``/``y0``), domain-separated so the FTO stream differs from the AWG one
        while every ally holding the key can recompute it."""
        if getattr(key, "source", "catmap") == "keyed":  # HMAC of the 256-bit secret

            h = hmac.digest(key.keyed_secret, b"protean-mav fto v1\0", "sha256")
        else:
            h = hashlib.sha256(b"protean-mav fto v1\0" + float(key.x0).hex().encode() + b"\0"
                               + float(key.y0).hex().encode()).digest()
        # 53-bit odd numerators: strictly inside (0, 1) with 53 binary digits
        x0 = ((int.from_bytes(h[:7], "big") >> 3) | 1) / float(1 << 53)
        y0 = ((int.from_bytes(h[7:14], "big") >> 3) | 1) / float(1 << 53)
        return cls(x0=x0, y0=y0, **overrides)


@dataclass(frozen=True)
class FtoDraw:
    """The chaotic part of one FTO, before it is placed relative to the robot."""

    index: int
    onset_s: float
    interval_s: float  # from the previous onset (or from start_s for the first)
    duration_s: float
    width_m: float
    lateral_m: float  # +: to the left of the course
    ahead_m: float
    tilt_rad: float

    @property
    def end_s(self) -> float:
        return self.onset_s + self.duration_s


def fto_schedule(params: FtoParams, until_s: float | None = None, count: int | None = None
                 ) -> list[FtoDraw]:
    """The FTO draws in onset order, up to ``until_s`` (onset) or ``count`` of them."""
    if until_s is None and count is None:
        raise ValueError("give until_s or count")
    out: list[FtoDraw] = []
    gen = FtoGenerator(params)
    while True:
        d = gen.next()
        if (until_s is not None and d.onset_s > until_s) or (count is not None
                                                              and len(out) >= count):
            return out
        out.append(d)


class FtoGenerator:
    """Draws FTOs one after another from the cat map (deterministic for given params)."""

    def __init__(self, params: FtoParams):
        self.params = params
        self._x, self._y = params.x0, params.y0
        self._t = params.start_s
        self._k = 0

    def _state(self) -> tuple[float, float]:
        self._x, self._y = cat_map(self._x, self._y)  # eq. (1)
        return self._x, self._y

    def next(self) -> FtoDraw:
        p = self.params
        x1, y1 = self._state()
        x2, y2 = self._state()
        x3, y3 = self._state()
        interval = _lerp(p.interval_s, x1)
        width = _lerp(p.width_m, x2)
        self._t += interval
        d = FtoDraw(
            index=self._k,
            onset_s=self._t,
            interval_s=interval,
            duration_s=_lerp(p.duration_s, y1),
            width_m=width,
            lateral_m=p.lateral_frac * (y2 - 0.5) * width,
            ahead_m=_lerp(p.ahead_m, x3),
            tilt_rad=math.radians(p.tilt_deg * (y3 - 0.5)),
        )
        self._k += 1
        return d


@dataclass(frozen=True)
class FtoEvent:
    """An FTO as it happened: its draw, where it stood, and whether it was placed."""

    draw: FtoDraw
    polygon: object  # shapely Polygon (metres); None when suppressed
    robot_xy: tuple[float, float]
    heading_rad: float
    suppressed: str = ""  # why it was not placed ("" when it was)

    @property
    def onset_s(self) -> float:
        return self.draw.onset_s

    @property
    def end_s(self) -> float:
        return self.draw.end_s


def place_fto(draw: FtoDraw, pos_xy, heading_rad: float, depth_m: float):
    """The FTO rectangle for ``draw`` in front of a robot at ``pos_xy`` heading
    ``heading_rad`` (ENU, from east): a wall ``width x depth`` across the course, its near
    face at least ``ahead_m`` from the robot."""

    pos = np.asarray(pos_xy, dtype=float)
    h = np.array((math.cos(heading_rad), math.sin(heading_rad)))
    left = np.array((-h[1], h[0]))
    c = pos + (draw.ahead_m + 0.5 * depth_m) * h + draw.lateral_m * left
    # rectangle in the course frame: x along the course (depth), y across (width)
    rect = box(-0.5 * depth_m, -0.5 * draw.width_m, 0.5 * depth_m, 0.5 * draw.width_m)
    rect = affinity.rotate(rect, heading_rad + draw.tilt_rad, origin=(0, 0), use_radians=True)
    poly = affinity.translate(rect, c[0], c[1])
    robot = Point(pos)
    for _ in range(3):  # the tilt may bring a corner closer: push it out along the course
        gap = poly.distance(robot)
        if gap >= draw.ahead_m - 1e-9:
            break
        poly = affinity.translate(poly, *(h * (draw.ahead_m - gap + 1e-3)))
    return poly


class FtoNavigator:
    """TangentBug that also avoids fictive temporary obstacles (the FTO baseline).

    ``events`` lists every FTO drawn so far (placed or suppressed), in onset order.
    """

    def __init__(self, inner: TangentBug, params: FtoParams | None = None):
        self.inner = inner
        self.params = params if params is not None else FtoParams()
        self._gen = FtoGenerator(self.params)
        self._next = self._gen.next()
        self.events: list[FtoEvent] = []
        self.placed_at_s: list[float] = []  # mission time each event of ``events`` was drawn
        self.active: list[tuple[FtoEvent, float]] = []  # (event, mission time it ends)
        self._prev: np.ndarray | None = None
        self._heading: float | None = None
        self._last_end_s = -math.inf
        self.resets = 0  # inner restarts after an FTO-caused "unreachable"

    # Navigator protocol
    def reset(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> None:
        self.inner.reset(start_xy, goal_xy)

    @property
    def unreachable(self) -> bool:
        return self.inner.unreachable

    @property
    def reason(self) -> str:
        return self.inner.reason

    @property
    def stats(self) -> dict:
        return {**self.inner.stats, "fto_placed": sum(1 for e in self.events if e.polygon),
                "fto_suppressed": sum(1 for e in self.events if not e.polygon)}

    def steer(self, pos_xy: np.ndarray, goal_xy: np.ndarray, t_s: float) -> np.ndarray:
        pos = np.asarray(pos_xy, dtype=float).reshape(2)
        goal = np.asarray(goal_xy, dtype=float).reshape(2)
        if self._prev is not None:
            d = pos - self._prev
            if math.hypot(d[0], d[1]) > 1e-6:
                self._heading = math.atan2(d[1], d[0])
        self._prev = pos.copy()
        changed = False
        clock = self._onset_clock(t_s)
        while self._next.onset_s <= clock:
            self._spawn(self._next, pos, goal, t_s)
            self._next = self._gen.next()
            changed = True
        still = [(e, end) for e, end in self.active if t_s < end]
        if len(still) != len(self.active):
            self._last_end_s = max([self._last_end_s] + [end for _, end in self.active
                                                          if t_s >= end])
            changed = True
        self.active = still
        if changed:
            self.inner.extra = (EdgeSet.from_polygons([e.polygon for e, _ in self.active])
                                if self.active else None)
        target = self.inner.steer(pos, goal, t_s)
        if self.inner.unreachable and (self.active or t_s - self._last_end_s < 5.0):
            # the verdict may be the fictive obstacles' doing: they go away, so try again
            self.resets += 1
            self.inner.reset(pos, goal)
            target = self.inner.steer(pos, goal, t_s)
        return target

    # The two clocks: subclasses (the hybrid) count onsets on another clock.
    def _onset_clock(self, t_s: float) -> float:
        """The clock FTO onsets are drawn on: mission time."""
        return t_s

    def _end_s(self, draw: FtoDraw, t_s: float) -> float:
        """Mission time an FTO drawn at ``t_s`` disappears: onset + active time."""
        return draw.onset_s + draw.duration_s

    def _spawn(self, draw: FtoDraw, pos, goal, t_s: float) -> None:

        heading = self._heading
        if heading is None:
            g = goal - pos
            heading = math.atan2(g[1], g[0]) if np.hypot(*g) > 1e-9 else 0.0
        poly = place_fto(draw, pos, heading, self.params.depth_m)
        why = ""
        if poly.buffer(self.inner.clearance_m).contains(Point(goal)):
            why = "would cover the current goal"
        ev = FtoEvent(draw, None if why else poly, (float(pos[0]), float(pos[1])), heading, why)
        self.events.append(ev)
        self.placed_at_s.append(float(t_s))
        if not why:
            self.active.append((ev, self._end_s(draw, t_s)))


def _lerp(rng: tuple[float, float], u: float) -> float:
    lo, hi = rng
    return lo + (hi - lo) * u

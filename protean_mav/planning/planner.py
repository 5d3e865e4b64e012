"""The patrol planner: paper Sec. 4 (phases 1-2) and Sec. 5.1 remark (c), in local metres.

Pure computation (numpy, shapely): no files, no network, no clock.

This module is longer than 400 lines because the plan and Sec. 4's alpha_max estimate
share one description of the legs flown (``_Legs``): the estimate draws the points of the
same legs once and bisects on their geometry (``RequiredSpeed``), so both must stay beside
the planner they agree with. (Moving the alpha estimate to a module of its own is a clean
next step.)

- v by eq. (9): reference length / t_max;
- M_i by eq. (10): floor(|P_i P_{i+1}| / (v tau) - 1) additional waypoints per leg;
- AWG (awg.py) on every leg inside a danger zone, the cat-map state carried leg to leg and
  lap to lap, so no lap repeats another;
- danger zones split the route where it enters or leaves a zone (the crossings become
  reference waypoints); with no zone the whole route is in danger;
- known obstacles and the boundary are applied by ``safety.py`` (drop additional waypoints,
  never a reference one);
- the vehicle flies the altered path at constant speed; ``speed_mps`` is the speed that fits
  ``laps`` laps in ``laps * tmax_s``, and ``t_s`` the time at which each point is reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from ..chaos import CatMapSource
from ..errors import InfeasibleMissionError, MissionInputError
from .awg import awg_legs_from_points
from .safety import SafetyFilter

# Point kinds in a plan.
REFERENCE = 0  # a vertex of the user's route
CROSSING = 1  # where the route enters/leaves a danger zone (a reference waypoint too)
ADDITIONAL = 2  # an AWG waypoint


@dataclass(frozen=True)
class Plan:
    """A timed path in local ENU metres, in flying order."""

    path: np.ndarray  # (K, 2) east/north metres
    t_s: np.ndarray  # (K,) time at which each point is reached, from mission start
    kind: np.ndarray  # (K,) REFERENCE / CROSSING / ADDITIONAL
    lap: np.ndarray  # (K,) 0-based lap of each point
    leg: np.ndarray  # (K,) index of the reference leg (of the split route) a point belongs to
    reference_xy: np.ndarray  # (N, 2) one lap of the route, split at danger-zone borders
    leg_in_danger: np.ndarray  # (N-1,) bool: AWG applied on this leg
    M_i: np.ndarray  # (N-1,) eq. (10) per leg of the split route (0 on safe legs)
    v_mps: float  # eq. (9)
    speed_mps: float  # constant speed along the altered path that meets t_max per lap
    alpha_m: float
    tmax_s: float
    tau_s: float
    laps: int
    closed: bool  # the route is a loop (an open one is flown out and back)
    x0: float
    y0: float
    final_state: tuple[float, float]  # cat-map state after the last additional waypoint
    dropped_obstacle: int = 0  # additional waypoints dropped for known obstacles
    dropped_boundary: int = 0  # additional waypoints dropped for the boundary
    source: str = "catmap"  # entropy source of the AWG points (protean_mav.chaos.SOURCES)
    # (K,) index j = 1..M_i of each additional waypoint on its leg (eq. 7); 0 on reference
    # points. What an observer who knows the method can work out from the public route.
    index: np.ndarray | None = None

    @property
    def is_awg(self) -> np.ndarray:
        return self.kind == ADDITIONAL

    @property
    def is_reference(self) -> np.ndarray:
        return self.kind != ADDITIONAL

    @property
    def length_m(self) -> float:
        return float(np.hypot(*np.diff(self.path, axis=0).T).sum())

    @property
    def reference_length_m(self) -> float:
        return self.laps * polyline_length(self.reference_xy)

    @property
    def reference_path(self) -> np.ndarray:
        """The reference route over all laps, in flying order (what MAE compares with)."""
        laps = lap_sequence(self.reference_xy, self.laps, self.closed)
        return np.vstack([laps[0]] + [lap[1:] for lap in laps[1:]])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])


def polyline_length(points: np.ndarray) -> float:
    return float(np.hypot(*np.diff(np.asarray(points, dtype=float), axis=0).T).sum())


def speed_from_tmax(points_xy: np.ndarray, tmax_s: float) -> float:
    """v = d / t_max, eq. (9)."""
    return polyline_length(points_xy) / tmax_s  # eq. (9)


def additional_count(leg_length_m: float, v_mps: float, tau_s: float) -> int:
    """M_i = floor(|P_i P_{i+1}| / (v tau) - 1), eq. (10); never negative."""
    return max(0, math.floor(leg_length_m / (v_mps * tau_s) - 1.0))  # eq. (10)


def lap_forward(lap_no: int, closed: bool) -> bool:
    """Whether lap ``lap_no`` (0-based) flies the route in its drawn order. A closed route
    repeats; an open one is flown out and back."""
    return closed or lap_no % 2 == 0


def lap_sequence(points_xy: np.ndarray, laps: int, closed: bool) -> list[np.ndarray]:
    """The route of every lap, in flying order."""
    return [points_xy if lap_forward(k, closed) else points_xy[::-1] for k in range(laps)]


def _validate_route(points_xy) -> np.ndarray:
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise MissionInputError("a route needs at least two (x, y) points")
    if not np.all(np.isfinite(pts)):
        raise MissionInputError("route coordinates must be finite")
    seg = np.hypot(*np.diff(pts, axis=0).T)
    if np.any(seg == 0.0):
        k = int(np.argmax(seg == 0.0))
        raise MissionInputError(f"route vertices {k + 1} and {k + 2} coincide")
    return pts


def path_point_count(points_xy, tmax_s: float, laps: int, tau_s: float = 1.0, *,
                     closed: bool | None = None, danger=None) -> tuple[int, int]:
    """(points per lap, points of all ``laps``) that ``plan_local`` would compute for this
    route, before the safety filter drops any: 1 + laps * (legs + sum of M_i, eq. 10).

    O(N) and exact, in Python integers: ``tau_s`` = 1e-300 asks for ~1e300 points, which
    no array could hold; the caller compares the count with its limit before planning."""
    pts = _validate_route(points_xy)
    if closed is None:
        closed = bool(np.array_equal(pts[0], pts[-1]))
    if closed and not np.array_equal(pts[0], pts[-1]):
        pts = np.vstack([pts, pts[:1]])
    v_mps = speed_from_tmax(pts, tmax_s)  # eq. (9)
    if not v_mps * tau_s > 0.0:
        raise MissionInputError(f"tau {tau_s:g} s at {v_mps:g} m/s spaces the waypoints "
                                "0 m apart in floating point; use a larger tau")
    ref, in_danger = split_at_danger(pts, danger)
    seg_len = np.hypot(*np.diff(ref, axis=0).T).tolist()
    per_lap = len(seg_len)
    for L, d in zip(seg_len, in_danger.tolist()):
        if d:
            try:
                per_lap += additional_count(L, v_mps, tau_s)  # eq. (10)
            except OverflowError:  # |P_i P_i+1| / (v tau) is infinite: more than any limit
                per_lap += 10**309
    return per_lap, 1 + int(laps) * per_lap


def plan_local(
    points_xy,
    tmax_s: float,
    x0: float | None,
    y0: float | None,
    alpha_m: float,
    laps: int = 1,
    tau_s: float = 1.0,
    *,
    closed: bool | None = None,
    danger=None,
    obstacles=(),
    boundary=None,
    safety_buffer_m: float = 0.5,
    source=None,
) -> Plan:
    """Plan ``laps`` laps of the route ``points_xy`` (local metres) with the AWG method.

    ``danger``: shapely (Multi)Polygons of danger zones, or None for "everywhere".
    ``obstacles``: NamedPolygon or (name, polygon) pairs of known obstacles.
    ``boundary``: shapely Polygon every waypoint and leg must stay inside, or None.
    ``closed``: whether the route is a loop (default: last point equals the first).
    ``source``: the entropy source of the AWG points (protean_mav.chaos.CatMapSource or
    KeyedSource); default the paper's cat map from (x0, y0).
    """
    pts = _validate_route(points_xy)
    for name, val in (("t_max", tmax_s), ("alpha", alpha_m), ("tau", tau_s)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise MissionInputError(f"{name} must be a positive number, got {val!r}")
    if source is None:
        source = CatMapSource(x0, y0)  # checks the state
    legs = _Legs.build(pts, tmax_s, laps, tau_s, closed, danger)
    safety = SafetyFilter.build(obstacles, boundary, safety_buffer_m)
    safety.check_reference(legs.ref)
    xs, ys, (x, y) = source.unit_points(legs.lap_all, legs.leg_all, legs.M_all)
    path = legs.path(xs, ys, alpha_m)
    kind, lap, leg, index = legs.kind, legs.lap, legs.leg, legs.index
    v_mps, ref, in_danger, M_i, closed = legs.v_mps, legs.ref, legs.in_danger, legs.M_i, legs.closed

    keep, n_obst, n_bound = safety.filter(path, kind == ADDITIONAL)
    path, kind, lap, leg, index = path[keep], kind[keep], lap[keep], leg[keep], index[keep]

    seg = np.hypot(*np.diff(path, axis=0).T)
    length_m = float(seg.sum())
    speed_mps = length_m / (laps * tmax_s)
    t_s = np.concatenate([[0.0], np.cumsum(seg)]) / speed_mps
    return Plan(
        path=path,
        t_s=t_s,
        kind=kind,
        lap=lap,
        leg=leg,
        reference_xy=ref,
        leg_in_danger=in_danger,
        M_i=M_i,
        v_mps=v_mps,
        speed_mps=speed_mps,
        alpha_m=float(alpha_m),
        tmax_s=float(tmax_s),
        tau_s=float(tau_s),
        laps=laps,
        closed=bool(closed),
        x0=float(getattr(source, "x0", math.nan)),
        y0=float(getattr(source, "y0", math.nan)),
        final_state=(x, y),
        dropped_obstacle=n_obst,
        dropped_boundary=n_bound,
        source=source.name,
        index=index,
    )


@dataclass(frozen=True)
class _Legs:
    """Every leg flown, in order (lap after lap; an open route alternates direction), and
    where each planned point goes: what a plan is before its AWG points are drawn. The
    path is the start vertex, then per leg its M additional waypoints and its end vertex.
    O(N laps + K) for N reference vertices and K points."""

    ref: np.ndarray  # (N, 2) the route split at danger-zone borders
    in_danger: np.ndarray  # (N-1,) bool
    M_i: np.ndarray  # (N-1,) eq. (10)
    v_mps: float  # eq. (9)
    tau_s: float
    closed: bool
    lap_all: np.ndarray  # per flown leg: lap, leg of the split route, start/end vertex, M
    leg_all: np.ndarray
    start_all: np.ndarray
    end_all: np.ndarray
    M_all: np.ndarray
    end_pos: np.ndarray  # index in the path of each flown leg's end vertex
    kind: np.ndarray  # (K,) per point, as in Plan
    lap: np.ndarray
    leg: np.ndarray
    index: np.ndarray

    @classmethod
    def build(cls, pts: np.ndarray, tmax_s: float, laps: int, tau_s: float,
              closed: bool | None, danger) -> _Legs:
        if not isinstance(laps, int) or isinstance(laps, bool) or laps < 1:
            raise MissionInputError(f"laps must be a whole number >= 1, got {laps!r}")
        if closed is None:
            closed = bool(np.array_equal(pts[0], pts[-1]))
        if closed and not np.array_equal(pts[0], pts[-1]):
            pts = np.vstack([pts, pts[:1]])
        v_mps = speed_from_tmax(pts, tmax_s)  # eq. (9), on the user's route
        ref, in_danger = split_at_danger(pts, danger)
        seg_len = np.hypot(*np.diff(ref, axis=0).T)
        M_i = np.array(
            [additional_count(L, v_mps, tau_s) if d else 0 for L, d in zip(seg_len, in_danger)],
            dtype=np.int64,
        )
        ref_kind = reference_kinds(ref, pts)
        n_legs = len(ref) - 1
        fwd_legs = np.arange(n_legs)
        leg_seq, lap_seq, end_seq = [], [], []
        for lap_no in range(laps):
            forward = lap_forward(lap_no, closed)
            legs = fwd_legs if forward else fwd_legs[::-1]
            leg_seq.append(legs)
            lap_seq.append(np.full(n_legs, lap_no, dtype=np.int32))
            end_seq.append(legs + 1 if forward else legs)
        leg_all = np.concatenate(leg_seq)
        lap_all = np.concatenate(lap_seq)
        end_all = np.concatenate(end_seq)
        start_all = np.where(end_all == leg_all + 1, leg_all, leg_all + 1)
        M_all = M_i[leg_all]
        block = M_all + 1
        K = 1 + int(block.sum())
        end_pos = np.cumsum(block)
        is_end = np.zeros(K, dtype=bool)
        is_end[end_pos] = True
        is_end[0] = True
        kind = np.full(K, ADDITIONAL, dtype=np.int8)
        kind[0] = ref_kind[start_all[0]]
        kind[end_pos] = ref_kind[end_all]
        lap = np.concatenate([[0], np.repeat(lap_all, block)]).astype(np.int32)
        leg = np.concatenate([[0], np.repeat(leg_all, block)]).astype(np.int32)
        index = np.zeros(K, dtype=np.int32)
        index[~is_end] = (np.arange(int(M_all.sum()))
                          - np.repeat(np.cumsum(M_all) - M_all, M_all) + 1)
        return cls(ref, in_danger, M_i, v_mps, float(tau_s), bool(closed), lap_all, leg_all,
                   start_all, end_all, M_all, end_pos, kind, lap, leg, index)

    def path(self, xs, ys, alpha_m: float) -> np.ndarray:
        """(K, 2): the reference vertices and the AWG points of eq. (7) for unit-square
        points (xs, ys) in flying order (from any entropy source)."""
        Q = awg_legs_from_points(self.ref[self.start_all], self.ref[self.end_all], self.M_all,
                                 xs, ys, self.v_mps * self.tau_s, alpha_m)
        path = np.empty((len(self.kind), 2))
        path[0] = self.ref[self.start_all[0]]
        path[self.end_pos] = self.ref[self.end_all]
        path[self.kind == ADDITIONAL] = Q
        return path


def reference_kinds(ref: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """REFERENCE for each point of the split route ``ref`` that is a vertex of the user's
    route ``pts`` (exactly), CROSSING for one the danger-zone split inserted. One hash set:
    O(N), where comparing every point with every vertex was O(N^2) (10^4 vertices took
    6 s). The same exact float equality, so the same kinds as before."""
    user = set(map(tuple, np.asarray(pts, dtype=float).tolist()))
    return np.fromiter((REFERENCE if q in user else CROSSING
                        for q in map(tuple, np.asarray(ref, dtype=float).tolist())),
                       dtype=np.int8, count=len(ref))


def split_at_danger(pts: np.ndarray, danger) -> tuple[np.ndarray, np.ndarray]:
    """Insert a vertex wherever the route enters or leaves a danger zone (remark (c)).

    Returns the split route and, per leg, whether it lies inside a zone. With no zones the
    whole route is in danger.

    Every leg is cut against the zones' border with shapely's vectorised functions (GEOS
    intersection, line_locate_point, length: the operations the per-leg loop used, so the
    same crossing points to the bit); each leg costs O(border), the route O(N).
    """
    if danger is None:
        return pts, np.ones(len(pts) - 1, dtype=bool)

    zones = [getattr(z, "geometry", z) for z in danger]
    if not zones:
        return pts, np.zeros(len(pts) - 1, dtype=bool)
    zone = shapely.union_all(zones)
    border = zone.boundary
    a_all, b_all = pts[:-1], pts[1:]
    segs = shapely.linestrings(np.stack([a_all, b_all], axis=1))
    hits = shapely.intersection(segs, border)
    coords, leg_of = shapely.get_coordinates(hits, return_index=True)
    inserted: dict[int, list[np.ndarray]] = {}
    if len(coords):
        s_all = shapely.line_locate_point(segs[leg_of], shapely.points(coords))
        L_all = shapely.length(segs)
        legs, first = np.unique(leg_of, return_index=True)  # get_coordinates: legs in order
        for leg, s_leg in zip(legs.tolist(), np.split(s_all, first[1:])):
            a, b, L = a_all[leg], b_all[leg], float(L_all[leg])
            inserted[leg] = [a + (b - a) * (s / L) for s in sorted(set(s_leg.tolist()))
                             if 1e-9 < s < L - 1e-9]
    out = [pts[0]]
    for leg in range(len(a_all)):
        out.extend(inserted.get(leg, ()))
        out.append(b_all[leg])
    ref = np.asarray(out, dtype=float)
    mids = 0.5 * (ref[:-1] + ref[1:])
    inside = shapely.contains_xy(zone, mids[:, 0], mids[:, 1])
    return ref, np.asarray(inside, dtype=bool)


class RequiredSpeed:
    """The speed an altered path needs for a candidate alpha (Sec. 4, Fig. 6), from its
    geometry: the unit-square points are drawn once, and every point of eq. (7) is
    ``D + alpha * U`` (U the rotated unit-square point with the -alpha/2 offset, D the leg's
    start plus the drag v j), so the path of any alpha is one multiply-add and its length
    one vectorised ``hypot`` - no re-plan, no entropy drawn again. Obstacle-free (as the
    estimate always was); ``speed(alpha)`` equals ``plan_local(...).speed_mps`` up to the
    rounding of the multiply-add (tests/test_planner.py). O(K) per alpha, K points."""

    def __init__(self, points_xy, tmax_s: float, laps: int, *, tau_s: float = 1.0,
                 closed: bool | None = None, danger=None, source=None,
                 x0: float | None = None, y0: float | None = None):
        pts = _validate_route(points_xy)
        if source is None:
            source = CatMapSource(x0, y0)
        legs = _Legs.build(pts, tmax_s, laps, tau_s, closed, danger)
        xs, ys, _ = source.unit_points(legs.lap_all, legs.leg_all, legs.M_all)
        base = legs.path(xs, ys, 0.0)  # D: alpha 0 (the drag only)
        self._dB = np.diff(base, axis=0)
        self._dC = np.diff(legs.path(xs, ys, 1.0) - base, axis=0)  # U
        self._time_s = laps * float(tmax_s)

    def __call__(self, alpha_m: float) -> float:
        d = self._dB + alpha_m * self._dC
        return float(np.hypot(d[:, 0], d[:, 1]).sum()) / self._time_s


def estimate_alpha_max(
    points_xy,
    tmax_s: float,
    x0: float | None,
    y0: float | None,
    max_speed_mps: float,
    *,
    tau_s: float = 1.0,
    closed: bool | None = None,
    danger=None,
    sim_laps: int = 20,
    tol_m: float = 1e-3,
    source=None,
) -> float:
    """Largest alpha whose altered path needs no more than ``max_speed_mps`` (Sec. 4, Fig. 6).

    Simulates a long altered path (``sim_laps`` laps, obstacle-free, from the mission's own
    entropy source) and bisects on the required speed, which grows with alpha: the same
    bisection, to ``tol_m``, as when every trial alpha was a full re-plan, but each trial is
    ``RequiredSpeed``'s one multiply-add and sum over the path (points drawn once).
    O(K log(alpha_max / tol)) for K points of the long path.
    Raises InfeasibleMissionError when even the reference route is too fast.
    """
    pts = _validate_route(points_xy)
    v = speed_from_tmax(pts if closed is not True else np.vstack([pts, pts[:1]]), tmax_s)
    if v >= max_speed_mps:
        raise InfeasibleMissionError(
            f"t_max {tmax_s:g} s is too short: the reference route alone needs "
            f"{v:.3f} m/s and the vehicle's maximum is {max_speed_mps:g} m/s"
        )
    speed = RequiredSpeed(pts, tmax_s, sim_laps, tau_s=tau_s, closed=closed, danger=danger,
                          source=source, x0=x0, y0=y0)
    return bisect_alpha(speed, max_speed_mps, tol_m)


def bisect_alpha(speed, max_speed_mps: float, tol_m: float = 1e-3,
                 lo: float = 0.0, hi: float = 1.0, grow: bool = True) -> float:
    """Largest alpha in [lo, ...) (to ``tol_m``) with ``speed(alpha) <= max_speed_mps``, for
    a required speed that grows with alpha: ``hi`` doubles while it still fits (``grow``),
    then the bracket is halved."""
    if grow:
        while speed(hi) <= max_speed_mps:
            lo, hi = hi, hi * 2.0
            if hi > 1e6:
                return hi
    while hi - lo > tol_m:
        mid = 0.5 * (lo + hi)
        if speed(mid) <= max_speed_mps:
            lo = mid
        else:
            hi = mid
    return lo


def choose_alpha(alpha_max_m: float, margin: float = 0.9) -> float:
    """An alpha safely below alpha_max (eq. 8), rounded down to 1 cm for readable keys."""
    return math.floor(alpha_max_m * margin * 100.0) / 100.0

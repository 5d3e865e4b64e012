"""Where each vehicle of a fleet starts: the same closed route, entered at equal phase.

Vehicle ``slot`` of N starts at arc length ``phase * L`` of the reference route (L its
length), where a vertex is inserted when none is there, and flies the route from that
vertex round to it again: the same ring, rotated. All vehicles start at the fleet's one
start time.

The phases are equal in *time*, not in length (``time_phases``): vehicle 0 is planned
first, from the route's first vertex, and vehicle ``slot`` starts where vehicle 0's
schedule is ``slot / N`` of a lap after its start. The two differ because the zig-zag is
flown only inside danger zones (planner: AWG on the legs in danger, the reference leg
elsewhere) at one cruise speed: a vehicle progresses along the route more slowly in a zone
than outside it, so equal lengths of route are unequal times, and equal arc phases leave
unequal gaps (on the campus patrol, N = 3: gaps of about 150 to 200 s where lap / 3 is
167 s). Equal time phases give every point about t_max / N between visits.

**The fleet timetable** (``arc_timetable``) then holds the phase at every point, not only
at the start. Each vehicle's own schedule (its key's replay) reaches a point of the route
early or late by its own zig-zag's local length, independently per vehicle and lap, so
equal start phases alone leave revisit gaps of lap / N plus or minus the sum (campus: up to
+12 % for N = 4). The timetable is a map, per vehicle, from fleet time to a time on its own
schedule, piecewise linear between knots every ``knot_m`` of route: vehicle ``slot``
reaches the knot at arc ``a`` at fleet time ``F(a) - slot * lap / N``, where ``F`` is the
fleet's mean time profile along the route (the mean over every vehicle and lap of the time
its schedule takes from knot to knot, scaled to one lap of t_max: the schedules, whose
vehicles turn for each waypoint within the acceptance radius, fly a lap a few per cent
faster). Every knot is then visited at
exactly lap / N intervals. The start phases are equal in time on vehicle 0's schedule, not
on ``F``; the difference (a few seconds) is taken up linearly over the first lap. The
speed factor (own schedule seconds per fleet second) is held within ``[low, cap]``, the
share of the speed reserve the timetable may use: a knot the vehicle cannot reach in time
is reached as early as ``cap`` allows (a forward pass; it catches up where it may). The
time-keeper holds a vehicle to its schedule at ``schedule_time(slot, t)``.

Each vehicle's home is its start vertex (it waits there, not at a shared home where the
others pass), and every vehicle's mission names the fleet route's ENU frame origin, so
all plans share one frame. Open routes (flown out and back) are refused: their vehicles
meet head-on at every turn point.

Pure: geometry in, missions out.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..errors import MissionInputError
from ..mission.spec import GeoMission
from ..planning.plan_mission import localized_for_plan

__all__ = ["Timetable", "VehicleStart", "arc_timetable", "equal_phases", "route_length_m",
           "time_phases", "vehicle_missions"]

#: A phase point this close to a vertex starts at that vertex (no leg shorter than it).
SNAP_M = 0.5
#: Knot spacing of the fleet timetable, m of route (``arc_timetable``).
KNOT_M = 25.0
#: Share of the speed reserve (max speed / cruise - 1) the timetable may use; the rest is
#: the time-keeper's, for disturbances and the re-spacing after a drop.
RESERVE_SHARE = 0.5
#: Step at which each schedule is sampled to find when it reaches each knot, s.
PROGRESS_STEP_S = 0.25


@dataclass(frozen=True)
class VehicleStart:
    slot: int
    phase: float  # share of the reference route ahead of the fleet's first vertex
    offset_m: float  # arc length of the start along the reference route
    geo: GeoMission  # the vehicle's mission: the ring entered at its start, home there


def equal_phases(n: int) -> tuple[float, ...]:
    return tuple(k / n for k in range(n))


def time_phases(route_xy: np.ndarray, xy_at, lap_s: float, n: int,
                step_s: float = 0.5) -> tuple[float, ...]:
    """The arc phases (shares of the route's length from its first vertex) where a vehicle
    that starts at the first vertex is ``k / n`` of a lap (``lap_s``) after its start, for
    k = 0 .. n-1. ``xy_at(t)`` is its schedule, (T, 2) in the route's frame. Its progress is
    the running maximum of its positions projected onto the route (a zig-zag point that
    projects behind the one before does not move it back)."""
    if n == 1:
        return (0.0,)
    ring = LineString(np.asarray(route_xy, dtype=float))
    t = np.arange(0.0, lap_s + step_s, step_s)
    xy = xy_at(t)
    s = np.array([ring.project(Point(float(x), float(y))) for x, y in xy])
    s = np.unwrap(s, period=ring.length)  # across the first vertex: on, not back to 0
    progress = np.maximum.accumulate(np.maximum(s - s[0], 0.0))
    want = np.arange(n) * (lap_s / n)
    arc = np.interp(want, t, progress)
    return tuple(float(min(a / ring.length, np.nextafter(1.0, 0.0))) for a in arc)


def route_length_m(geo: GeoMission) -> float:
    local, _ = localized_for_plan(geo)
    r = np.asarray(local.route_xy, dtype=float)
    return float(np.hypot(*np.diff(r, axis=0).T).sum())


def vehicle_missions(geo: GeoMission, phases: tuple[float, ...]) -> list[VehicleStart]:
    """One mission per phase (module docstring); the parameters are ``geo``'s, with
    ``vehicles`` cleared (each is one vehicle's mission)."""
    if not geo.closed:
        raise MissionInputError(
            f"{geo.name}: a fleet needs a closed patrol route (a ring): on an open route, "
            "flown out and back, the vehicles would meet head-on at every turn point")
    if any(not 0.0 <= ph < 1.0 for ph in phases):
        raise MissionInputError("each vehicle's phase must be in [0, 1)")
    local, frame = localized_for_plan(geo)
    r = np.asarray(local.route_xy, dtype=float)  # closed: last == first
    seg = np.hypot(*np.diff(r, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(cum[-1])
    ring = list(geo.patrol_lonlat[:-1])  # distinct vertices, in flying order
    n_v = len(ring)
    origin = geo.frame_origin_lonlat or (frame.lon0_deg, frame.lat0_deg)
    params = replace(geo.params, vehicles=None)
    out = []
    for slot, phase in enumerate(phases):
        s = phase * total
        k = int(np.searchsorted(cum, s, side="right") - 1)
        k = min(k, n_v - 1)
        into = s - cum[k]
        if into <= SNAP_M:
            verts = ring[k:] + ring[:k]
        elif seg[k] - into <= SNAP_M:
            k1 = (k + 1) % n_v
            verts = ring[k1:] + ring[:k1]
        else:
            p = r[k] + (r[k + 1] - r[k]) * (into / seg[k])
            lon, lat = frame.to_lonlat(np.array([p[0]]), np.array([p[1]]))
            start = (round(float(lon[0]), 10), round(float(lat[0]), 10))
            verts = [start] + ring[k + 1:] + ring[:k + 1]
        patrol = tuple(verts) + (verts[0],)
        vgeo = replace(geo, patrol_lonlat=patrol, closed=True, params=params,
                       frame_origin_lonlat=origin, home_lonlat=patrol[0])
        out.append(VehicleStart(slot, float(phase), float(s), vgeo))
    return out


@dataclass(frozen=True)
class Timetable:
    """The fleet timetable: per slot, knots (fleet time, own schedule time), increasing.
    ``profile_s``: F at ``profile_m`` (arc from the route's first vertex over one lap),
    the fleet's time profile along the route."""

    knots_t_s: tuple[np.ndarray, ...]
    knots_u_s: tuple[np.ndarray, ...]
    lap_s: float
    knot_m: float
    route_length_m: float
    profile_m: np.ndarray
    profile_s: np.ndarray
    cap: float
    low: float

    def schedule_time(self, slot: int, t_s):
        """Time on ``slot``'s own schedule at fleet time ``t_s`` (before the start: 0; past
        the last knot: on at one second per second)."""
        t = np.asarray(t_s, dtype=float)
        kt, ku = self.knots_t_s[slot], self.knots_u_s[slot]
        u = np.interp(t, kt, ku, left=0.0, right=np.nan)
        u = np.where(t > kt[-1], ku[-1] + (t - kt[-1]), u)
        return float(u) if u.ndim == 0 else u

    def speed_factors(self, slot: int) -> np.ndarray:
        kt, ku = self.knots_t_s[slot], self.knots_u_s[slot]
        dt = np.diff(kt)
        return np.diff(ku)[dt > 0] / dt[dt > 0]

    def speed_range(self) -> tuple[float, float]:
        f = np.concatenate([self.speed_factors(k) for k in range(len(self.knots_t_s))])
        return (float(f.min()), float(f.max())) if len(f) else (1.0, 1.0)

    def arc_time_s(self, arc_m):
        """F: fleet time at which slot 0's timetable is at arc ``arc_m`` of its first lap."""
        return np.interp(np.mod(arc_m, self.route_length_m), self.profile_m, self.profile_s)


def _progress(ring: LineString, xy: np.ndarray, start_m: float) -> np.ndarray:
    """Arc along ``ring`` reached so far (unwrapped from ``start_m``): the running maximum
    of the positions' projections (a zig-zag point that projects behind does not count)."""
    s = shapely.line_locate_point(ring, shapely.points(xy))
    s = np.unwrap(np.concatenate([[start_m], s]), period=ring.length)[1:]
    return start_m + np.maximum.accumulate(np.maximum(s - start_m, 0.0))


def _reach_times(progress: np.ndarray, u: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """First own time at which ``progress`` (non-decreasing, at times ``u``) reaches each
    of ``arcs``, interpolated between samples."""
    i = np.clip(np.searchsorted(progress, arcs, side="left"), 1, len(u) - 1)
    p0, p1 = progress[i - 1], progress[i]
    w = np.where(p1 > p0, (arcs - p0) / np.where(p1 > p0, p1 - p0, 1.0), 1.0)
    return u[i - 1] + np.clip(w, 0.0, 1.0) * (u[i] - u[i - 1])


def arc_timetable(route_xy: np.ndarray, own_xy_at: list, offsets_m, durations_s,
                  laps: int, lap_s: float, speed_ratio: float, *, knot_m: float = KNOT_M,
                  reserve_share: float = RESERVE_SHARE,
                  step_s: float = PROGRESS_STEP_S) -> Timetable:
    """The fleet timetable (module docstring) of vehicles whose own schedules are
    ``own_xy_at[k](u) -> (T, 2)`` (route frame), starting at arc ``offsets_m[k]``, lasting
    ``durations_s[k]`` for ``laps`` laps; every lap of the timetable lasts ``lap_s`` (the
    fleet's t_max: the schedules, flown a little faster, are slowed to it).
    ``speed_ratio``: top speed over cruise speed."""
    ring = LineString(np.asarray(route_xy, dtype=float))
    length = float(ring.length)
    n = len(own_xy_at)
    intervals = max(1, int(round(length / knot_m)))
    dk = length / intervals
    a = max(0.0, speed_ratio - 1.0) * reserve_share
    cap, low = 1.0 + a, max(0.05, 1.0 - a)
    # per vehicle: its own times at every whole knot it passes
    reach = []
    sums = np.zeros(intervals)
    counts = np.zeros(intervals)
    for k in range(n):
        o, d = float(offsets_m[k]), float(durations_s[k])
        u = np.arange(0.0, d + step_s, step_s)
        u[-1] = min(u[-1], d)
        prog = _progress(ring, own_xy_at[k](u), o)
        j0 = int(np.floor(o / dk + 1e-9)) + 1
        j1 = int(np.ceil((o + laps * length) / dk - 1e-9)) - 1
        js = np.arange(j0, j1 + 1)
        ts = _reach_times(prog, u, js * dk)
        reach.append((js, ts))
        dts = np.diff(ts)
        np.add.at(sums, js[:-1] % intervals, dts)
        np.add.at(counts, js[:-1] % intervals, 1.0)
    mean = np.where(counts > 0, sums / np.maximum(counts, 1.0), np.nan)
    if np.isnan(mean).any():  # an interval no schedule crossed whole: by its length
        mean = np.where(np.isnan(mean), np.nanmean(mean) if counts.any() else dk, mean)
    mean = np.maximum(mean, 1e-6) * (lap_s / mean.sum())
    prof_m = np.arange(intervals + 1) * dk
    prof_s = np.concatenate([[0.0], np.cumsum(mean)])

    def F(arc):  # fleet time of slot 0 at unwrapped arc
        arc = np.asarray(arc, dtype=float)
        lap_i = np.floor(arc / length)
        return lap_i * lap_s + np.interp(arc - lap_i * length, prof_m, prof_s)

    kt_all, ku_all = [], []
    for k, (js, ts) in enumerate(reach):
        o, d = float(offsets_m[k]), float(durations_s[k])
        arcs = np.concatenate([[o], js * dk, [o + laps * length]])
        own = np.concatenate([[0.0], ts, [d]])
        e = (float(F(o)) - k * lap_s / n + lap_s / 2.0) % lap_s - lap_s / 2.0
        w = np.clip((arcs - o) / length, 0.0, 1.0)
        target = F(arcs) - float(F(o)) + e * w  # F(a) - k lap / N after the first lap
        keep = np.concatenate([[True], np.diff(own) > 1e-6])
        own, target = own[keep], target[keep]
        t = np.empty_like(target)
        t[0] = 0.0
        du = np.diff(own)
        for j in range(len(du)):  # within [low, cap] of own seconds per fleet second
            t[j + 1] = min(max(target[j + 1], t[j] + du[j] / cap), t[j] + du[j] / low)
        kt_all.append(t)
        ku_all.append(own)
    return Timetable(tuple(kt_all), tuple(ku_all), lap_s, dk, length, prof_m, prof_s,
                     cap, low)

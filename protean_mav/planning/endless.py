"""The endless patrol's timetable: lap N's path and schedule from the key and N alone.

A bounded mission is planned in one go (every lap, one cruise speed, one kinematic flight
from rest at home). An endless patrol cannot be: answering "where is the vehicle at 23:54"
must not plan 24 hours of laps. Two properties make a lap addressable:

- **Points.** The keyed source draws the unit-square points of lap L, leg i from one
  SHAKE256 stream per (L, i) (protean_mav.chaos.keyed_stream): lap L's AWG waypoints are
  planned alone by shifting the lap numbers the planner asks the source for
  (``_LapShift``), with exactly the bits a plan of all laps would give them. The safety
  filter drops additional waypoints only; a lap starts and ends at a reference vertex, so
  a lap filtered alone keeps what it keeps in a long plan. A cat-map key carries its state
  from lap to lap and is refused (``planning.key.endless_refusal``).
- **Time.** Every lap lasts t_max (``period_s``): lap L is flown from mission time L t_max
  to (L+1) t_max, at its own cruise speed (a DO_CHANGE_SPEED in front of its waypoints)
  chosen so that the vehicle's kinematics (the schedule of key version 3,
  protean_mav.sim.closed_form) fly it in t_max to within one physics step where such a
  speed exists (``_LapFlight.solve``: a guarded secant on 1/speed, the speed rounded to
  float32 as MAVLink carries it; a lap whose flight time jumps past t_max between two
  float32 speeds, or that no speed flies in t_max, ends off it: docs/patrol.md). No lap's
  start depends on the laps before it.

The kinematic flight of lap L >= 1 starts with the vehicle arriving at its first vertex
from lap L-1: it flies from rest at home to the start of lap L-1's last leg, that leg at
the nominal speed, then lap L; lap L's times are counted from the moment it reaches lap
L's first vertex. The entry state (speed, course) so obtained is the one a vehicle coming
from lap L-1 has, up to the phase of the physics step. The differences are millimetres of position and at most a physics step
of time per lap, which the time-keeper (``keep-time``, ``patrol``) takes out.

Lap 0 is flown from rest at home at mission time 0, like every mission.

Pure: no files, no network, no clock. O(one lap) per lap asked, a small LRU of laps.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import replace

import numpy as np

from ..errors import InfeasibleMissionError, KeyFileError, MissionInputError
from ..mission.frame import LocalFrame
from ..mission.item_builder import build_mission_items
from ..mission.items import MissionItem, home_item
from ..mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED
from ..sim.closed_form import PiecewiseTrack, schedule_rover
from ..sim.simulate import Track, simulate_items
from ..sim.targets import targets_from_items
from . import schedule_cache
from .endless_laps import Lap, LapTimetable, lap_entry, store_timetable
from .key import MissionKey, endless_refusal
from .key_binding import key_mission
from .parameters import cruise_limit_mps, resolve_tmax, schedule_timing, vehicle_limits
from .plan_mission import localized_for_plan, plan_local_mission
from .planner import ADDITIONAL, lap_forward
from .polyline import Polyline as _Polyline
from .schedule import KINEMATIC_DT_S

#: Laps a patrol keeps planned (the current one, the next, and a few a replay asked for).
LAP_CACHE = 8
#: Secant steps of the per-lap speed; each is one kinematic flight of a lap.
SPEED_ITERATIONS = 8
#: Further steps once a too-slow and a too-fast flight bracket the lap's speed (bisection).
BRACKET_ITERATIONS = 12
#: Flights of the scan that follows the secant when all its flights fell on one side.
SCAN_FLIGHTS = 6
#: The slowest trial speed is the nominal one (path length / t_max) over this: a vehicle
#: that cuts every corner by its acceptance radius flies a shorter path than the polyline,
#: so a lap may need less than the nominal speed, never a quarter of it; and its flight
#: stays well inside the horizon of ``_LapFlight.fly`` (20 t_max + 600 s).
MIN_SPEED_FACTOR_INV = 4.0


#: The endless patrol's waypoint radius is at least this many times the vehicle's turning
#: radius at the plan's cruise speed (a rover: speed / yaw rate; a copter: speed^2 / accel).
TURN_RADIUS_MARGIN = 1.1


def patrol_radius_m(params, cruise_mps: float) -> float:
    """The acceptance radius an endless patrol flies: the mission's, or, when the vehicle can
    turn inside a tighter circle at ``cruise_mps``, TURN_RADIUS_MARGIN times its turning
    radius there, rounded up to a centimetre.

    A rover or copter turns for the next waypoint as soon as it is within the radius (WP_RADIUS
    / WPNAV_RADIUS on ArduPilot, which keep no per-item radius), so a radius that is large
    against the zig-zag's spacing cuts the protean path short of its waypoints: on the campus
    patrol's 0.8 m, 3-5 % of the zig-zag waypoints are passed more than 0.6 m away, by the
    key's own timetable (100 % within 0.6 m at the 0.6 m this gives there). Not below the
    turning radius: a vehicle circling at its turn rate passes within its turning radius of
    every point inside its circle, so a radius at least that wide is always entered, while
    a narrower one can be circled for ever (the rover's known orbit, pinned in
    tests/test_sim_kinematics.py). Margin 1.1: the laps' own speeds differ from the plan's
    by a few per cent. The price (campus, 44 laps): 7 laps end up to 1.1 s off t_max, their
    flight time jumping between adjacent float32 speeds (at 0.8 m: within 0.06 s)."""
    radius_m = float(params.acceptance_radius_m)
    lim = vehicle_limits(params)
    v = min(float(cruise_mps), lim.max_speed_mps)
    if not (math.isfinite(v) and v > 0):
        return radius_m
    if lim.kind == "copter":
        turn_m = v * v / lim.max_accel_mps2
    else:
        turn_m = v / math.radians(lim.max_yaw_rate_dps)
    tight_m = math.ceil(TURN_RADIUS_MARGIN * turn_m * 100.0 - 1e-9) / 100.0
    return min(radius_m, tight_m)


def with_patrol_radius(planned, bound_mission: dict | None):
    """``planned`` with the acceptance radius an endless patrol flies (``patrol_radius_m``)
    recorded in its mission's parameters, so the key carries it (its timetable and the
    WP_RADIUS `patrol` sets are flown with it), and the sentence that says so (None when
    the mission's radius stands). A key bound before this rule existed keeps the radius it
    recorded (its timetable does not change): ``bound_mission``, the key's mission, says
    which."""
    p = planned.geo.params
    mission_m = float(p.acceptance_radius_m)
    radius_m = patrol_radius_m(p, planned.plan.speed_mps)
    if bound_mission is not None:
        recorded = key_mission(bound_mission, "key", "").params.acceptance_radius_m
        if float(recorded) == mission_m:
            return planned, None
    if radius_m >= mission_m:
        return planned, None
    geo = replace(planned.geo, params=replace(p, acceptance_radius_m=radius_m))
    return replace(planned, geo=geo), (
        f"the endless patrol flies its waypoints within {radius_m:g} m (the mission's "
        f"acceptance radius is {mission_m:g} m; the vehicle turns inside {radius_m:g} m at "
        f"{planned.plan.speed_mps:.2f} m/s, and a wider radius cuts the zig-zag)")


class _LapShift:
    """An entropy source that draws the points of laps ``base``, ``base + 1``, ... when a
    plan of laps 0, 1, ... asks for them: lap ``base + k`` planned without the laps before
    it (the keyed source is addressable by (lap, leg, index))."""

    def __init__(self, source, base: int):
        self.source, self.base = source, int(base)
        self.name = source.name
        self.key_version = source.key_version

    def unit_points(self, laps, legs, M):
        return self.source.unit_points(np.asarray(laps, dtype=np.int64) + self.base, legs, M)


def f32(v: float) -> float:
    """``v`` as MAVLink carries a float parameter (IEEE single), back as a Python float."""
    return float(np.float32(v))


class EndlessPatrol(LapTimetable):
    """The timetable of an endless patrol key: ``lap(L)``, ``lap_at(t)``, ``enu_at(t)``."""

    def __init__(self, key: MissionKey, *, cache: bool = False):
        why = endless_refusal(key)
        if why is not None:
            raise KeyFileError(why)
        geo = key_mission(key.mission, "key", "this key is not bound to a mission yet; run "
                                              "`protean-mav plan --endless`")
        self.key = key
        self.geo = geo
        self.params = geo.params
        if self.params.alpha_m is None:
            raise KeyFileError("the key's mission has no resolved alpha")
        self.alpha_m = float(self.params.alpha_m)
        self.local, self.frame = localized_for_plan(geo)
        self.local = replace(self.local, params=replace(self.local.params, laps=1))
        self.period_s = float(resolve_tmax(self.local))
        self.source = key.entropy()
        self.timing = schedule_timing(self.params)
        self.home_lonlat = geo.home_lonlat or geo.patrol_lonlat[0]
        self.home_frame = LocalFrame(*self.home_lonlat)
        self.limits = vehicle_limits(self.params)
        self.cruise_max_mps = cruise_limit_mps(self.params) or self.limits.max_speed_mps
        self._laps: OrderedDict[int, Lap] = OrderedDict()
        self._timetable_stored = False
        self._cache = cache  # laps read from and kept in the schedule cache

    # ---- laps ------------------------------------------------------------------------
    def lap(self, L: int) -> Lap:
        if not isinstance(L, (int, np.integer)) or L < 0 or L >= 2**32:
            raise MissionInputError(f"no lap {L!r} (laps count from 0)")
        L = int(L)
        lap = self._laps.get(L)
        if lap is None:
            cached = schedule_cache.load(self.key, lap_entry(L)) if self._cache else None
            if cached is not None:
                lap = Lap.from_arrays(cached)
            else:  # planned, then kept for the next process (the same bits either way)
                lap = self._plan_lap(L)
                if self._cache:
                    schedule_cache.store(self.key, lap_entry(L), lap.arrays())
                if self._cache and not self._timetable_stored:
                    store_timetable(self.key, self.period_s, self.home_frame,
                                    self.params.altitude_or_default_m)
                    self._timetable_stored = True
            self._laps[L] = lap
            while len(self._laps) > LAP_CACHE:
                self._laps.popitem(last=False)
        else:
            self._laps.move_to_end(L)
        return lap

    def _points(self, L: int):
        """The plan of the laps from ``base`` to L (one lap, or two for the warm-up leg;
        an open route's direction is that of the absolute lap number) and ``base``."""
        closed = self.local.closed
        base = max(0, L - 1)
        if not closed and base % 2:
            base -= 1  # lap_forward of the plan's own lap 0 must be that of lap `base`
        local = replace(self.local, params=replace(self.local.params, laps=L - base + 1))
        plan = plan_local_mission(local, self.period_s, _LapShift(self.source, base),
                                  self.alpha_m)
        assert lap_forward(base, closed) and all(
            lap_forward(k, closed) == lap_forward(base + k, closed) for k in range(L - base + 1))
        return plan, base

    def _plan_lap(self, L: int) -> Lap:
        plan, base = self._points(L)
        r = L - base
        own = plan.lap == r
        if r > 0:
            own[0] = False  # the plan's first vertex belongs to its lap 0
        own_idx = np.flatnonzero(own)
        xy = plan.path[own_idx]
        lon, lat = self.frame.to_lonlat(xy[:, 0], xy[:, 1])
        lonlat = np.column_stack([lon, lat])
        warm_lonlat = None
        if r > 0:
            prev = np.flatnonzero(plan.lap == r - 1)
            prev_last = prev[-1]
            last_leg = plan.leg[prev_last]
            first = prev_last
            while first - 1 >= 0 and plan.leg[first - 1] == last_leg and plan.lap[first - 1] == r - 1 \
                    and plan.kind[first - 1] == ADDITIONAL:
                first -= 1
            warm = plan.path[max(0, first - 1):prev_last + 1]  # the leg's start vertex on
            wlon, wlat = self.frame.to_lonlat(warm[:, 0], warm[:, 1])
            warm_lonlat = np.column_stack([wlon, wlat])
        start_s = L * self.period_s
        # the lap's path from its first vertex (lap L-1's last point) to its last
        lap_path = plan.path[own_idx[0] - 1:own_idx[-1] + 1] if r > 0 else xy
        seg = np.hypot(*np.diff(lap_path, axis=0).T)
        nominal = f32(float(seg.sum()) / self.period_s)
        index = _index(plan)[own_idx]
        if self.timing != "kinematic":  # the plan's constant speed: each lap takes t_max
            t = start_s + np.cumsum(seg) / nominal
            t_s = np.concatenate([[start_s], t]) if r == 0 else t
            self._check_speed(L, nominal)
            return Lap(L, xy, lonlat, plan.kind[own_idx], plan.leg[own_idx], index, t_s,
                       nominal, start_s, float(t_s[-1]))
        flight = _LapFlight(self, lonlat, warm_lonlat, nominal)
        speed, track, t0, t_due = flight.solve(self.period_s)
        self._check_speed(L, speed)
        offset = start_s - t0
        return Lap(L, xy, lonlat, plan.kind[own_idx], plan.leg[own_idx], index,
                   t_due + offset, speed, start_s, float(t_due[-1] + offset), track, offset)

    def _check_speed(self, L: int, speed: float) -> None:
        if speed > self.cruise_max_mps * (1.0 + 1e-6):
            raise InfeasibleMissionError(
                f"lap {L} of this endless patrol needs {speed:.3f} m/s to take t_max "
                f"{self.period_s:g} s; the vehicle may cruise at {self.cruise_max_mps:.3f} m/s: "
                "allow more time per lap (a new plan)")

    def lap_items(self, L: int) -> list[MissionItem]:
        """Lap L's mission items as the ring carries them: DO_CHANGE_SPEED (the lap's speed),
        then its waypoints (seq 0.., renumbered by the ring)."""
        lap = self.lap(L)
        return _items(self, lap.lonlat, lap.speed_mps)


def _index(plan) -> np.ndarray:
    return plan.index if plan.index is not None else np.zeros(len(plan.path), dtype=np.int32)


def _items(patrol: EndlessPatrol, lonlat: np.ndarray, speed_mps: float) -> list[MissionItem]:
    """DO_CHANGE_SPEED at ``speed_mps`` then one NAV_WAYPOINT per point (a rover's patrol
    items, as ``build_mission_items`` makes them)."""
    p = patrol.params
    items = build_mission_items(lonlat, altitude_m=p.altitude_or_default_m, vehicle="rover",
                                speed_mps=speed_mps, acceptance_radius_m=p.acceptance_radius_m,
                                home_lonlat=patrol.home_lonlat)
    return items


class _LapFlight:
    """Lap L's kinematic flight at a trial speed: from rest at home, (lap L-1's last leg,
    at the nominal speed,) the lap's DO_CHANGE_SPEED and its waypoints."""

    def __init__(self, patrol: EndlessPatrol, lonlat: np.ndarray, warm_lonlat, nominal: float):
        self.patrol = patrol
        items: list[MissionItem] = [home_item(patrol.home_lonlat, 0.0)]
        if warm_lonlat is not None:
            items += _items(patrol, warm_lonlat, nominal)
        self.first_own = len(items) + 1  # item of the lap's first waypoint
        items += _items(patrol, lonlat, nominal)
        items = [replace(it, seq=k) for k, it in enumerate(items)]
        self.items = items
        self.targets = targets_from_items(items, patrol.home_frame)
        self.speed_item = self.first_own - 1
        self.warm_end = self.speed_item - 1 if warm_lonlat is not None else None
        self.n_own = len(lonlat)

    def fly(self, speed: float):
        tg = list(self.targets)
        tg[self.speed_item] = replace(tg[self.speed_item], speed_mps=speed)
        p = self.patrol
        nominal = tg[1].speed_mps if tg[1].command == MAV_CMD_DO_CHANGE_SPEED else speed
        horizon_s = 20.0 * p.period_s + 600.0
        track: PiecewiseTrack | Track | None = schedule_rover(tg, p.limits, KINEMATIC_DT_S,
                               acceptance_radius_m=p.params.acceptance_radius_m,
                               cruise_speed_mps=nominal,
                               max_steps=int(math.ceil(horizon_s / KINEMATIC_DT_S)))
        if track is None:
            items = [replace(it, param2=speed) if k == self.speed_item else it
                     for k, it in enumerate(self.items)]
            track = simulate_items(items, p.limits, KINEMATIC_DT_S, frame=p.home_frame,
                                   acceptance_radius_m=p.params.acceptance_radius_m,
                                   cruise_speed_mps=nominal, tmax_s=horizon_s)
        assert track is not None
        if not track.finished:
            raise InfeasibleMissionError(
                "the simulated vehicle did not finish a lap with the given limits; check "
                "max_accel_mps2 / max_yaw_rate_dps")
        reached = {e.seq: e.t_s for e in track.events if e.how == "reached"}
        t0 = reached[self.warm_end] if self.warm_end is not None else 0.0
        due = np.array([reached[self.first_own + k] for k in range(self.n_own)])
        flown = track if isinstance(track, PiecewiseTrack) else _Polyline(
            track.t_s, track.x, track.y, track.z)
        return flown, t0, due

    def solve(self, period_s: float):
        """The float32 speed whose flight takes ``period_s`` from t0 to the last waypoint,
        to within a physics step where one exists: (speed, track, t0, due times).

        A secant on u = 1/speed (a rover's lap time is nearly affine in it), kept inside
        the speeds that can do: never below the nominal speed (path length / t_max: no
        faster flight exists) nor above the vehicle's top speed, always in the direction
        the last flight's error asks, and, once one flight was too slow and another too
        fast, inside that bracket (bisected in u when the secant leaves it). A copter's
        lap time is not even monotonic in its speed: a waypoint entered within the
        acceptance radius together with the next one at one speed is overshot and flown
        back to at a slightly higher one (seconds of a lap), and an unguarded secant
        through two such flights went to the 1e-3 m/s floor, whose flight could not
        finish (the copter patrol's "did not finish a lap", issue 17)."""
        lim = self.patrol.limits.max_speed_mps
        nominal = f32(self.targets[self.speed_item].speed_mps)
        lo_u = MIN_SPEED_FACTOR_INV / min(lim, nominal)  # u = 1/speed: the slowest flown
        hi_u = 1.0 / lim
        speed = nominal
        best = None
        prev = None
        slow: float | None = None  # u of the latest flight too slow (err > 0)
        fast: float | None = None  # u of the latest flight too fast (err < 0)
        scan: list[float] | None = None
        tried = {speed}
        for k in range(SPEED_ITERATIONS + BRACKET_ITERATIONS):
            track, t0, due = self.fly(speed)
            d = float(due[-1] - t0)
            err = d - period_s
            if best is None or abs(err) < abs(best[0]):
                best = (err, speed, track, t0, due)
            if abs(err) <= 0.5 * KINEMATIC_DT_S:
                break
            u = 1.0 / speed
            if err > 0:
                slow = u
            else:
                fast = u
            bracket = slow is not None and fast is not None
            if not bracket and (scan is not None or k + 1 >= SPEED_ITERATIONS):
                if scan is None:
                    scan = self._scan(1.0 / nominal, hi_u if err > 0 else lo_u, tried)
                scan = [v for v in scan if v not in tried]
                if not scan:
                    break
                speed = scan.pop(0)
                tried.add(speed)
                continue
            if prev is not None and prev[1] != d:
                # secant on u = 1/speed: the flight's time is nearly affine in it
                u_new = u + (period_s - d) * (u - prev[0]) / (d - prev[1])
            else:
                u_new = u * period_s / d
            prev = (u, d)
            if (u_new < u) != (err > 0):  # the secant turned back: the proportional step
                u_new = u * period_s / d
            u_new = min(lo_u, max(hi_u, u_new))
            if bracket:
                assert slow is not None and fast is not None
                a, b = min(slow, fast), max(slow, fast)
                if not a < u_new < b:
                    u_new = 0.5 * (a + b)
            nxt = f32(1.0 / u_new)
            if nxt == speed and bracket:
                break
            if not bracket and nxt in tried:  # no step left on this side: the scan
                scan = self._scan(1.0 / nominal, hi_u if err > 0 else lo_u, tried)
                if not scan:
                    break
                nxt = scan.pop(0)
            speed = nxt
            tried.add(speed)
        assert best is not None
        _, speed, track, t0, due = best
        return speed, track, t0, due

    @staticmethod
    def _scan(u0: float, far: float, tried: set) -> list[float]:
        """When every flight so far fell on one side of t_max (a copter's lap time can turn
        back as its speed rises) and the secant has no step left: SCAN_FLIGHTS speeds evenly
        in u from the nominal one to the end of that side, for a flight on the other side
        (then bisected) or, failing that, the lap nearest t_max."""
        grid = [f32(1.0 / (u0 + (far - u0) * (j + 1) / SCAN_FLIGHTS)) for j in range(SCAN_FLIGHTS)]
        return [v for v in grid if v not in tried]

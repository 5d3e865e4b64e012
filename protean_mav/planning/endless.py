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
  speed exists (``lap_flight.LapFlight.solve``; the speed is float32 as MAVLink carries
  it, and a lap whose flight time jumps past t_max between two float32 speeds ends off it
  by up to ~1 s: docs/patrol.md). No lap's start depends on the laps before it, except
  after a lap that no speed flies in t_max (``planning.lap_fit``): lap L + 1 then starts
  when lap L, flown from its own start, ends, and is flown faster to end at (L + 2) t_max
  (``_carry_s``: one lap back; `plan --endless` refuses a new key whose first laps
  overrun). That is key version 6's timetable; a version 4 key starts every lap at L t_max.

The kinematic flight of lap L >= 1 starts with the vehicle arriving at its first vertex
from lap L-1: it flies from rest at home to the start of lap L-1's last leg, that leg at
the nominal speed, then lap L; lap L's times are counted from the moment it reaches lap
L's first vertex: the entry state (speed, course) of a vehicle coming from lap L-1, up to
millimetres and a physics step per lap, which the time-keeper takes out.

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
from ..mission.items import MissionItem
from . import lap_fit, schedule_cache
from .endless_laps import FitWatch, Lap, LapTimetable, lap_entry, store_timetable
from .key import MissionKey, endless_refusal
from .key_binding import key_mission
from .lap_flight import LapFlight, f32, lap_items
from .parameters import cruise_limit_mps, resolve_tmax, schedule_timing, vehicle_limits
from .plan_mission import localized_for_plan, plan_local_mission
from .planner import ADDITIONAL, lap_forward

#: Laps a patrol keeps planned (the current one, the next, and a few a replay asked for).
LAP_CACHE = 8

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


class EndlessPatrol(LapTimetable):
    """The timetable of an endless patrol key: ``lap(L)``, ``lap_at(t)``, ``enu_at(t)``;
    ``fit_watch`` is told each lap's fit notes as it is planned or read (``FitWatch``)."""

    def __init__(self, key: MissionKey, *, cache: bool = False,
                 fit_watch: FitWatch | None = None):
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
        self._alone_laps: OrderedDict[int, Lap] = OrderedDict()  # laps flown alone, late
        self._timetable_stored = False
        self._cache = cache  # laps read from and kept in the schedule cache
        self.fit_watch = fit_watch
        self._unstored: list[Lap] = []  # planned, not in the cache yet (``hold_writes``)

    #: Set by a command that answers before it writes (`replay`): planned laps wait for
    #: ``store_planned`` (a lap's entry was 5-15 ms of a first `replay --at`).
    hold_writes = False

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
                lap = self._plan_lap(L, self._carry_s(L))
                if self._cache:
                    self._unstored.append(lap)
                    if not self.hold_writes:
                        self.store_planned()
            self._keep(lap)
        else:
            self._laps.move_to_end(L)
        return lap

    def has_lap(self, L: int) -> bool:
        """Lap L is planned here (``lap(L)`` returns at once)."""
        return int(L) in self._laps

    def adopt(self, lap: Lap) -> None:
        """Lap ``lap.lap`` as planned elsewhere from this key (patrol/lap_worker.py: the
        same function of the key and L, so the same bits), kept as ``lap`` keeps one."""
        if lap.lap not in self._laps:
            self._keep(lap)

    def _keep(self, lap: Lap) -> None:
        self._laps[lap.lap] = self._watched(lap)
        while len(self._laps) > LAP_CACHE:
            self._laps.popitem(last=False)

    @property
    def uses_cache(self) -> bool:
        """Laps are read from and kept in the schedule cache."""
        return self._cache

    def store_planned(self) -> None:
        """Put the laps planned and not stored yet in the schedule cache (best effort)."""
        laps, self._unstored = self._unstored, []
        for lap in laps:
            schedule_cache.store(self.key, lap_entry(lap.lap), lap.arrays())
        if laps and not self._timetable_stored:
            store_timetable(self.key, self.period_s, self.home_frame,
                            self.params.altitude_or_default_m)
            self._timetable_stored = True

    def lap_alone(self, L: int, searched: Lap | None = None) -> Lap:
        """Lap L flown from its own start, L t_max, whatever its speed (what lap L + 1's
        start depends on; what `plan --endless` checks, ``unfit_lap``): the lap itself
        unless it starts late, planned here otherwise (``searched``: it is, from a probe
        that ran the whole search)."""
        alone = self._alone_at_hand(L)
        if alone is None:
            alone = self._alone_laps[L] = searched or self._plan_lap(L, 0.0, check=False)
            while len(self._alone_laps) > LAP_CACHE:
                self._alone_laps.popitem(last=False)
        return alone

    def _alone_at_hand(self, L: int) -> Lap | None:
        """``lap_alone(L)`` when nothing needs flying: the lap (in memory or in the cache)
        when it starts on time, or lap L flown alone before; else None."""
        lap = self._laps.get(L)
        if lap is None and self._cache:
            cached = schedule_cache.load(self.key, lap_entry(L))
            lap = Lap.from_arrays(cached) if cached is not None else None
        if lap is not None and lap_fit.late_start_s(lap, self.period_s) == 0.0:
            return lap
        return self._alone_laps.get(L)

    def _carry_s(self, L: int) -> float:
        """How late lap L starts: lap L - 1's overrun of t_max, flown alone, beyond the
        tolerance (``lap_fit.carry_s``); 0 for lap 0 and when the laps keep constant speed
        (each then takes t_max exactly), and for a version 4 key (no catch-up).

        Lap L - 1 is flown only as far as that takes when it is not at hand: its speed
        search stops at its first flight within ``lap_fit.FIT_PROOF_S`` of t_max, which
        proves the lap fits (the full search keeps its closest flight: at least as
        close); a search that no flight stopped was the full one, and is lap L - 1 alone
        (campus patrol: 2-3 flights instead of 3-19)."""
        if L == 0 or self.timing != "kinematic" or not self.key.catches_up:
            return 0.0
        alone = self._alone_at_hand(L - 1)
        if alone is None:
            probe = self._plan_lap(L - 1, 0.0, check=False, within_s=lap_fit.FIT_PROOF_S)
            if lap_fit.proves_fit(probe, self.period_s):
                return 0.0
            alone = self.lap_alone(L - 1, probe if lap_fit.searched_in_full(probe, self.period_s)
                                else None)
        return lap_fit.carry_s(alone, self.period_s)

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

    def _plan_lap(self, L: int, carry_s: float, *, check: bool = True,
                  within_s: float | None = None) -> Lap:
        """Lap L, starting ``carry_s`` after L t_max (lap L - 1 overran: then flown from
        the vehicle finishing lap L - 1, at the speed that ends it at (L + 1) t_max, up to
        the vehicle's top speed); ``check``: refuse a speed above the cruise limit;
        ``within_s``: the speed search's first flight within that of the lap's time
        (``LapFlight.solve``), not the lap itself: a probe of its fit (``_carry_s``)."""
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
        warm_speed = None
        if r > 0:
            prev = np.flatnonzero(plan.lap == r - 1)
            prev_last = prev[-1]
            last_leg = plan.leg[prev_last]
            first = prev_last
            while first - 1 >= 0 and plan.leg[first - 1] == last_leg and plan.lap[first - 1] == r - 1 \
                    and plan.kind[first - 1] == ADDITIONAL:
                first -= 1
            if carry_s > 0.0:  # the vehicle is still on lap L - 1: all of it, at its speed
                first = prev[0]
                warm_speed = self.lap_alone(L - 1).speed_mps
            warm = plan.path[max(0, first - 1):prev_last + 1]  # the leg's start vertex on
            wlon, wlat = self.frame.to_lonlat(warm[:, 0], warm[:, 1])
            warm_lonlat = np.column_stack([wlon, wlat])
        start_s = L * self.period_s + carry_s
        # the time the lap has; never below a quarter of t_max (lap L - 1 more than 1.75
        # t_max: this lap ends late too, and says so, lap_fit.fit_notes)
        lap_time_s = max(self.period_s - carry_s, 0.25 * self.period_s)
        # the lap's path from its first vertex (lap L-1's last point) to its last
        lap_path = plan.path[own_idx[0] - 1:own_idx[-1] + 1] if r > 0 else xy
        seg = np.hypot(*np.diff(lap_path, axis=0).T)
        nominal = f32(float(seg.sum()) / lap_time_s)
        if carry_s > 0.0:  # the search starts at the nominal speed: not above the top one
            nominal = min(nominal, f32(self.limits.max_speed_mps))
        index = _index(plan)[own_idx]
        if self.timing != "kinematic":  # the plan's constant speed: each lap takes t_max
            t = start_s + np.cumsum(seg) / nominal
            t_s = np.concatenate([[start_s], t]) if r == 0 else t
            self._check_speed(L, nominal)
            return Lap(L, xy, lonlat, plan.kind[own_idx], plan.leg[own_idx], index, t_s,
                       nominal, start_s, float(t_s[-1]))
        flight = LapFlight(self, lonlat, warm_lonlat, nominal, warm_speed)
        speed, track, t0, t_due = flight.solve(lap_time_s, within_s=within_s)
        if check and carry_s == 0.0:  # a late lap may use the speed reserve: it catches up
            self._check_speed(L, speed)
        offset = start_s - t0
        return Lap(L, xy, lonlat, plan.kind[own_idx], plan.leg[own_idx], index,
                   t_due + offset, speed, start_s, float(t_due[-1] + offset), track, offset)

    def above_cruise(self, speed_mps: float) -> bool:
        """Is ``speed_mps`` above the vehicle's cruise limit (its top speed less the speed
        reserve), beyond float32 rounding?"""
        return speed_mps > self.cruise_max_mps * (1.0 + 1e-6)

    def _check_speed(self, L: int, speed: float) -> None:
        if self.above_cruise(speed):
            raise InfeasibleMissionError(
                f"lap {L} of this endless patrol needs {speed:.3f} m/s to take t_max "
                f"{self.period_s:g} s; the vehicle may cruise at {self.cruise_max_mps:.3f} m/s: "
                "allow more time per lap (a new plan)")

    def lap_items(self, L: int) -> list[MissionItem]:
        """Lap L's mission items as the ring carries them: DO_CHANGE_SPEED (the lap's speed),
        then its waypoints (seq 0.., renumbered by the ring)."""
        lap = self.lap(L)
        return lap_items(self, lap.lonlat, lap.speed_mps)


def _index(plan) -> np.ndarray:
    return plan.index if plan.index is not None else np.zeros(len(plan.path), dtype=np.int32)


#: Laps `plan --endless` flies before it writes a key (``unfit_lap``): a rover's lap is a
#: closed-form schedule (~0.05 s each on the campus patrol: 0.37 s for 8); a copter's is stepped
#: (``simulate_items``, 0.3-4 s a lap of the 150 s yard), so it checks fewer.
PLAN_CHECK_LAPS = {"rover": 8, "copter": 2}


def unfit_lap(patrol: EndlessPatrol, laps: int | None = None) -> str | None:
    """Why the first of ``patrol``'s first laps (PLAN_CHECK_LAPS of its vehicle) that
    cannot be flown in t_max cannot, with what would change it; None when they all fit.
    A lap fits when it ends within ``lap_fit.OVERRUN_TOLERANCE_S`` of its t_max at a speed
    within the vehicle's cruise limit (its top speed less the speed reserve)."""
    P = patrol.period_s
    n = laps if laps is not None else PLAN_CHECK_LAPS.get(patrol.limits.kind, 1)
    top, cruise = patrol.limits.max_speed_mps, patrol.cruise_max_mps
    vehicle = patrol.params.vehicle
    for L in range(n):  # (lap L starts on time: lap L - 1 passed this very check)
        lap = patrol.lap_alone(L)  # flown alone (no cruise check: said below)
        fast = patrol.above_cruise(lap.speed_mps)
        if lap_fit.overruns(lap, P) or fast:
            break
    else:
        return None
    over = lap_fit.overrun_s(lap, P)
    why = []
    if over > lap_fit.OVERRUN_TOLERANCE_S:
        at_top = lap.speed_mps >= f32(top) * (1.0 - 1e-6)
        why.append(f"the {vehicle} takes {P + over:.2f} s " + (
            f"at its top speed of {top:g} m/s" if at_top else
            f"at best, at {lap.speed_mps:.2f} m/s (no speed up to its top speed of {top:g} "
            "m/s does better)") + ", slowing for the zig-zag's sharp turns, so its laps "
            "would overlap")
    if fast:
        why.append(f"it needs {lap.speed_mps:.3f} m/s, above the {cruise:.3f} m/s the "
                   f"{vehicle} may cruise at (its top speed less the --speed-reserve a late "
                   "vehicle catches up with)")
    p = patrol.params
    # Not a longer t_max: the zig-zag has a waypoint every tau s (eq. 10), so a longer lap
    # brings as many more turns as it gives time (case study 1: 173 s of flight for 120 s,
    # 273 s for 180 s, 337 s for 240 s).
    return (f"lap {L} of this endless patrol cannot be flown in its t_max of {P:g} s: "
            + "; ".join(why) + "; fly fewer or gentler zig-zags: a larger --tau (now "
            f"{p.tau_s:g} s; a longer --tmax adds as many turns as time), a smaller --alpha "
            f"(now {p.alpha_m:g} m), or a wider --acceptance-radius (now "
            f"{p.acceptance_radius_m:g} m: the {vehicle} turns sooner)")

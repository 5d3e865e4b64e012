"""Ally replay: where the vehicle is at time t, from the mission key alone.

The key holds the mission and the secret cat-map state; re-planning it gives the same
timed path the vehicle was given (bit-identical, see tests/test_golden.py).

Two schedules, chosen by the mission:
- constant speed (default): the vehicle flies the path at the plan's speed, starting at
  t = 0 on the first patrol waypoint; the prediction interpolates the path at t.
- kinematic (the mission gives the vehicle's ``max_accel_mps2``): the mission as uploaded
  is flown by protean_mav.sim, the SITL's own kinematics, from rest at home at t = 0 (the
  moment the autopilot acknowledged the start); the prediction interpolates that track.
Before 0 the position is the start; after the end, the last point.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import replace
from functools import cached_property

import numpy as np

from ..encryption import Unlock
from ..errors import MissionInputError
from ..mission.frame import LocalFrame
from ..mission.start_time import MissionStart, read_start
from ..sim.piecewise import PiecewiseTrack
from . import schedule_cache
from .endless import EndlessPatrol
from .endless_laps import EndlessTrack, FitWatch
from .key import MissionKey, load_key
from .key_binding import planned_from_key
from .planned import PlannedMission
from .polyline import Polyline as _Polyline
from .timed_track import TimedTrack


class Replay(TimedTrack):
    def __init__(self, planned: PlannedMission, start_utc: str | MissionStart | None = None):
        self.planned = planned
        self._set_start(start_utc)
        plan = planned.plan
        self._t_wp: np.ndarray | None = None  # waypoint due times, computed on first use
        self._track: _Polyline | PiecewiseTrack | EndlessTrack
        if planned.track is None:
            self._frame = planned.frame
            self._track = _Polyline(plan.t_s, plan.path[:, 0], plan.path[:, 1],
                                    np.full(len(plan.t_s), planned.altitude_m))
        else:
            tr = planned.track
            self._frame = LocalFrame(*planned.home_lonlat)
            self._track = (tr if isinstance(tr, PiecewiseTrack)
                           else _Polyline(tr.t_s, tr.x, tr.y, tr.z))

    @classmethod
    def from_key(cls, key: MissionKey, start_utc: str | MissionStart | None = None, *,
                 cache: bool = False, fit_watch: FitWatch | None = None) -> Replay:
        """The replay of ``key``: its bounded mission, or an endless patrol's timetable
        (``EndlessReplay``: laps planned one at a time, as they are asked for). With
        ``cache`` (the key is kept in plaintext, so a plaintext copy of its track adds no
        exposure) the track, or each lap planned, is put in the schedule cache
        (``planning.schedule_cache``), which ``replay --at`` reads before planning.
        ``fit_watch``: an endless lap's fit notes (``lap_fit.LapFitNotes``)."""
        if key.endless:
            return EndlessReplay(key, start_utc or key.start_utc, cache=cache,
                                 fit_watch=fit_watch)
        replay = cls(planned_from_key(key), start_utc or key.start_utc)
        if cache:
            replay.cache(key)
        return replay

    def cache(self, key: MissionKey) -> None:
        """Put this mission's track in the schedule cache for ``key`` (best effort)."""
        schedule_cache.store_mission(key, self._track, self._frame)  # type: ignore[arg-type]

    def hold_cache_writes(self) -> None:
        """Keep what is planned from now on for the schedule cache in memory until
        ``store_planned`` (`replay` answers first): an endless patrol's laps. A bounded
        mission's track was put there by ``from_key``."""

    def store_planned(self) -> None:
        """Put what ``hold_cache_writes`` held in the schedule cache (best effort)."""

    @classmethod
    def from_key_file(cls, path: str | os.PathLike,
                      start_utc: str | MissionStart | None = None,
                      unlock: Unlock | None = None, fit_watch: FitWatch | None = None
                      ) -> Replay:
        return cls.from_key(load_key(path, unlock), start_utc, fit_watch=fit_watch)

    def schedule_lag_s(self, lat: float, lon: float, t_s: float,
                       window_s: float = 30.0) -> float:
        """How far behind the key's timetable a vehicle seen at (lat, lon) at mission time
        ``t_s`` is, in seconds (negative: ahead). It is ``t_s - tau``, where ``tau`` is the
        time in [t_s - window_s, t_s + window_s] at which the predicted path passes closest
        to the vehicle; the window keeps a path that crosses itself from matching a pass of
        another lap."""
        return float(t_s - self._closest_time(lat, lon, t_s - window_s, t_s + window_s))

    def _closest_time(self, lat: float, lon: float, lo: float, hi: float) -> float:
        """The time in [lo, hi] at which the predicted path passes closest to (lat, lon).
        The prediction is linear in time between its knots, so each piece has one closest
        point in closed form."""
        e, n = self._frame.to_enu(np.array([lon]), np.array([lat]))
        p = np.array([float(e[0]), float(n[0])])
        inside = self._track.knots(lo, hi)
        knots = np.unique(np.clip(np.concatenate([[lo], inside, [hi]]),
                                  0.0, self._track.duration_s))
        if knots.size == 1:
            return float(knots[0])
        xa, ya = self.enu_at(knots)
        a = np.column_stack([xa[:-1], ya[:-1]])
        d = np.column_stack([np.diff(xa), np.diff(ya)])
        dd = np.einsum("ij,ij->i", d, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(dd > 0, np.einsum("ij,ij->i", p - a, d) / dd, 0.0)
        u = np.clip(u, 0.0, 1.0)
        dist = np.hypot(*(a + u[:, None] * d - p).T)
        k = int(np.argmin(dist))
        return float(knots[k] + u[k] * (knots[k + 1] - knots[k]))

    def waypoint_index(self, seq: int, home_is_item0: bool = True) -> int:
        """Index into the planned path of the NAV_WAYPOINT a vehicle reports as mission item
        ``seq`` (the mission's layout as that vehicle stores it)."""
        return self.planned.layout.stored(home_is_item0).waypoint_index(seq)

    def item_lag_s(self, lat: float, lon: float, t_s: float, index: int) -> float | None:
        """Seconds behind the timetable (negative: ahead) of a vehicle at (lat, lon) at
        mission time ``t_s`` flying towards waypoint ``index`` of the path: ``t_s - tau``,
        where ``tau`` is when the prediction, while it too flies towards that waypoint
        (between the due times of waypoints ``index - 1`` and ``index``), passes closest to
        the vehicle. Unlike ``schedule_lag_s`` it cannot match a pass of another zig-zag
        leg (the current item says which leg). On the kinematic schedule the prediction
        brakes into each turn and is "at" a waypoint when within the acceptance radius, as
        the vehicle is; taking progress along the straight leg at a constant rate instead
        read a vehicle on time as 0.3 s behind (issue 24, copter in wind). None when
        ``index`` is not a waypoint after the first."""
        if not 1 <= index < len(self.planned.plan.path):
            return None  # before the first waypoint there is no leg of the path to measure
        if self._t_wp is None:
            self._t_wp = self.planned.waypoint_t_s
        t_wp = self._t_wp
        return float(t_s - self._closest_time(lat, lon, float(t_wp[index - 1]),
                                              float(t_wp[index])))

    def timetable_lag_s(self, lat: float, lon: float, t_s: float,
                        index: int | None = None) -> float:
        """The lag the time-keeper steers by: ``item_lag_s`` when the vehicle says which
        waypoint it flies to, else ``schedule_lag_s`` over a 15 s window."""
        lag = None if index is None else self.item_lag_s(lat, lon, t_s, index)
        return lag if lag is not None else self.schedule_lag_s(lat, lon, t_s, window_s=15.0)


class EndlessReplay(Replay):
    """The replay of an endless patrol (protean_mav.planning.endless): any time of any
    lap, planning only the lap(s) asked for. ``duration_s`` is infinite; ``planned`` (the
    key's mission as a bounded plan, for what draws its route and zones) is planned on
    first use only. A ring's slot is no fixed waypoint, so ``waypoint_index`` knows none:
    the lag is taken from the nearest pass of the path (``schedule_lag_s``)."""

    #: how much of the timetable a preview (the command post's time slider) shows
    preview_s = 3600.0

    def __init__(self, key: MissionKey, start_utc: str | MissionStart | None = None, *,
                 cache: bool = False, fit_watch: FitWatch | None = None):
        self.key = key
        self.patrol = EndlessPatrol(key, cache=cache, fit_watch=fit_watch)
        self._set_start(start_utc)
        self._t_wp = None
        self._frame = self.patrol.home_frame
        self._track = EndlessTrack(self.patrol, self.patrol.params.altitude_or_default_m)

    def hold_cache_writes(self) -> None:
        self.patrol.hold_writes = True

    def store_planned(self) -> None:
        self.patrol.store_planned()
        self.patrol.hold_writes = False

    @cached_property
    def planned(self) -> PlannedMission:  # type: ignore[override]
        return planned_from_key(replace(self.key, endless=False, version=3))

    def started_at(self, start_utc: str | MissionStart | None) -> EndlessReplay:
        """This timetable, with the laps it has planned, given the mission's start (a
        patrol learns it after the ring was planned; planning the laps again would stall
        its loop: a copter's lap takes seconds)."""
        self._set_start(start_utc)
        return self

    #: Set by whoever knows which waypoint the vehicle flies to (the patrol's ring): the
    #: times it and the one before are due, (lo, hi), or None.
    leg_window: Callable[[], tuple[float, float] | None] | None = None

    def waypoint_index(self, seq: int, home_is_item0: bool = True) -> int:
        return -1

    def timetable_lag_s(self, lat: float, lon: float, t_s: float,
                        index: int | None = None) -> float:
        """As ``Replay.timetable_lag_s``: on the leg the vehicle flies (``leg_window``, the
        ring's current item), else the nearest pass within 15 s. A vehicle past the leg's
        end is past the waypoint the ring thinks it flies to: a MISSION_CURRENT it has
        not heard (lost on the radio, or dropped while its loop planned a lap); the time
        since that waypoint was due is no lag (bench_patrol_soak, copter at 8x: read as
        1.3 s late on time, the ceiling asked for 0.8 s, 0.47 s early for good inside the
        copter's dead band, replay p95 0.53 m): the nearest pass then."""
        window = self.leg_window() if self.leg_window is not None else None
        if window is not None:
            tau = self._closest_time(lat, lon, *window)
            if tau < window[1] - 1e-6:
                return float(t_s - tau)
        return self.schedule_lag_s(lat, lon, t_s, window_s=15.0)

    def item_lag_s(self, lat: float, lon: float, t_s: float, index: int) -> float | None:
        return None


def replay_for_flight(key_path, start_utc: str | None = None, start_file=None,
                      unlock: Unlock | None = None, fit_watch: FitWatch | None = None
                      ) -> Replay:
    """The replay of a flying mission, for `watch` and `keep-time`: the key, and the start
    time from ``start_utc`` (ISO-8601), from ``start_file`` (start.json or the folder
    holding it, with the vehicle's clock it records) or else from the key;
    MissionInputError when there is none. ``fit_watch``: as ``Replay.from_key``."""
    if start_utc and start_file:
        raise MissionInputError("give --start or --start-file, not both")
    start: str | MissionStart | None = start_utc
    if start_file is not None:
        start = read_start(start_file)
    replay = Replay.from_key_file(key_path, start, unlock, fit_watch)
    if replay.start is None:
        raise MissionInputError(
            "no mission start time: give --start, or --start-file with the start.json "
            "written by `upload --start` (the key holds none)")
    return replay


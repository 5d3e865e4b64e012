"""An endless patrol's timetable over its laps (``Lap``): the positions and the knots of
any mission time from the lap flown then, and laps kept in the schedule cache.

``LapTimetable`` is what ``planning.endless.EndlessPatrol`` (which plans a lap from the key
and its number) and ``CachedLaps`` (which only reads laps from the schedule cache,
``planning.schedule_cache``) share: ``replay --at`` of an endless key tries the cache
first, importing neither the planner nor the kinematic solver, and plans the lap only when
the cache does not hold it (``LapNotCached``). A lap in the cache is the very lap planned
(every array bit for bit), so the answer is the same either way.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..mission.frame import LocalFrame
from ..sim.piecewise import PiecewiseTrack
from . import lap_fit, schedule_cache
from .cache_names import TIMETABLE_ENTRY, lap_entry
from .key import MissionKey
from .polyline import Polyline as _Polyline

__all__ = ["TIMETABLE_ENTRY", "CachedLaps", "EndlessTrack", "FitWatch", "Lap", "LapNotCached",
           "LapTimetable", "lap_entry", "store_timetable"]

#: Told each lap's ``lap_fit.fit_notes`` as the timetable reads or plans the lap
#: (``lap_fit.LapFitNotes``: the warning a command prints once for a lap that overruns).
FitWatch = Callable[[list[tuple[int, str]]], None]


class LapNotCached(LookupError):
    """The schedule cache does not hold this lap: plan it (``EndlessPatrol``)."""


@dataclass(frozen=True)
class Lap:
    """Lap ``lap`` of an endless patrol: its own points (lap 0 starts with the first
    vertex; lap L >= 1 starts after it, where lap L-1 ended), each due at ``t_s`` (mission
    seconds), flown at ``speed_mps``."""

    lap: int
    xy: np.ndarray  # (K, 2) ENU metres in the mission's frame
    lonlat: np.ndarray  # (K, 2)
    kind: np.ndarray  # (K,) planner.REFERENCE / CROSSING / ADDITIONAL
    leg: np.ndarray  # (K,) leg of the split route
    index: np.ndarray  # (K,) j = 1..M_i of an additional waypoint, 0 on a vertex
    t_s: np.ndarray  # (K,) mission time each point is reached (due)
    speed_mps: float  # the lap's cruise speed (float32-exact)
    start_s: float  # mission time the lap starts (L * period; later after a lap that
    #                 overran it: planning.lap_fit)
    end_s: float  # when its last point is due ((L + 1) * period, within a step, unless the
    #               lap overruns: planning.lap_fit)
    track: PiecewiseTrack | _Polyline | None = None  # the kinematic flight, or None
    track_offset_s: float = 0.0  # mission time = track time + offset

    @property
    def items(self) -> int:
        """Mission items of the lap in the ring: its DO_CHANGE_SPEED and its waypoints."""
        return 1 + len(self.xy)



    def arrays(self) -> dict[str, np.ndarray]:
        """The lap as named arrays (the schedule cache's entry)."""
        out = {"lap_xy": self.xy, "lap_lonlat": self.lonlat, "lap_kind": self.kind,
               "lap_leg": self.leg, "lap_index": self.index, "lap_t_s": self.t_s,
               "lap_scalars": np.array([float(self.lap), self.speed_mps, self.start_s,
                                        self.end_s, self.track_offset_s])}
        if self.track is not None:
            out.update(schedule_cache.track_arrays(self.track))
        return out

    @classmethod
    def from_arrays(cls, a) -> Lap:
        lap, speed, start, end, offset = (float(v) for v in a["lap_scalars"])
        track = schedule_cache.track_from_arrays(a) if "track_kind" in a else None
        return cls(int(lap), a["lap_xy"], a["lap_lonlat"], a["lap_kind"], a["lap_leg"],
                   a["lap_index"], a["lap_t_s"], speed, start, end, track, offset)


class LapTimetable:
    """Positions and knots at mission times from laps of ``period_s`` (``lap(L)``) around
    ``home_frame``'s origin."""

    key: MissionKey
    period_s: float
    home_frame: LocalFrame
    fit_watch: FitWatch | None  # given to the constructor (``FitWatch``)

    def lap(self, L: int) -> Lap:
        raise NotImplementedError

    def _watched(self, lap: Lap) -> Lap:
        if self.fit_watch is not None:
            self.fit_watch(lap_fit.fit_notes(lap, self.period_s, self.key.catches_up))
        return lap

    def lap_number(self, t_s: float) -> int:
        """The lap flown at mission time ``t_s`` (0 before the start)."""
        return max(0, int(math.floor(float(t_s) / self.period_s)))

    def enu_at(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Predicted east/north (metres around home) at mission times ``t_s``."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        x, y = np.empty(t.shape), np.empty(t.shape)
        laps = np.maximum(0, np.floor(t / self.period_s)).astype(np.int64)
        # sorted(set()), not np.unique: numpy 2's unique asks np.ma.is_masked, and importing
        # numpy.ma was 30-80 ms of a first `replay --at` (BENCHMARKS.md, endless section)
        for L in sorted(set(laps.tolist())):
            sel = laps == L
            lap = self.lap(int(L))
            tt = np.minimum(t[sel], lap.end_s)
            x[sel], y[sel] = self._lap_enu(lap, tt)
        return x, y

    def _lap_enu(self, lap: Lap, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if lap.track is not None:
            e, n, _ = lap.track.enu_at(t - lap.track_offset_s)
            return e, n
        e, n = self.home_frame.to_enu(lap.lonlat[:, 0], lap.lonlat[:, 1])
        if lap.lap > 0:  # from the previous lap's last point, due at the lap's start
            prev = self.lap(lap.lap - 1)
            pe, pn = self.home_frame.to_enu(prev.lonlat[-1:, 0], prev.lonlat[-1:, 1])
            e, n = np.concatenate([pe, e]), np.concatenate([pn, n])
            tk = np.concatenate([[lap.start_s], lap.t_s])
        else:
            tk = lap.t_s
        return np.interp(t, tk, e), np.interp(t, tk, n)

    def knots(self, lo_s: float, hi_s: float) -> np.ndarray:
        """Times strictly between lo and hi at which the prediction may bend."""
        out = []
        for L in range(self.lap_number(lo_s), self.lap_number(hi_s) + 1):
            lap = self.lap(L)
            if lap.track is not None:
                k = lap.track.knots(lo_s - lap.track_offset_s, hi_s - lap.track_offset_s)
                out.append(k + lap.track_offset_s)
            else:
                out.append(lap.t_s)
            out.append(np.array([lap.start_s, lap.end_s]))
        k = np.concatenate(out) if out else np.empty(0)
        return np.unique(k[(k > lo_s) & (k < hi_s)])


class CachedLaps(LapTimetable):
    """An endless key's timetable read from the schedule cache only: ``lap(L)`` raises
    LapNotCached when the cache does not hold lap L."""

    def __init__(self, key: MissionKey, period_s: float, home_frame: LocalFrame,
                 altitude_m: float, fit_watch: FitWatch | None = None):
        self.key, self.period_s, self.home_frame = key, period_s, home_frame
        self.altitude_m = altitude_m
        self.fit_watch = fit_watch
        self._laps: dict[int, Lap] = {}

    @classmethod
    def from_cache(cls, key: MissionKey, fit_watch: FitWatch | None = None
                   ) -> CachedLaps | None:
        a = schedule_cache.load(key, TIMETABLE_ENTRY)
        if a is None:
            return None
        period_s, lon0, lat0, alt = (float(v) for v in a["timetable"])
        return cls(key, period_s, LocalFrame(lon0, lat0), alt, fit_watch)

    def lap(self, L: int) -> Lap:
        lap = self._laps.get(int(L))
        if lap is None:
            a = schedule_cache.load(self.key, lap_entry(L))
            if a is None:
                raise LapNotCached(L)
            lap = self._laps[int(L)] = self._watched(Lap.from_arrays(a))
        return lap


class EndlessTrack:
    """An endless patrol's timetable as the track interface a replay reads
    (``planning.timed_track``): positions from ``timetable`` around home at
    ``altitude_m``, no end."""

    duration_s = math.inf

    def __init__(self, timetable: LapTimetable, altitude_m: float):
        self.patrol, self.altitude_m = timetable, altitude_m

    def enu_at(self, t_s):
        x, y = self.patrol.enu_at(t_s)
        t = np.asarray(t_s, dtype=float)
        return x.reshape(t.shape), y.reshape(t.shape), np.full(t.shape, self.altitude_m)

    def knots(self, lo_s: float, hi_s: float) -> np.ndarray:
        return self.patrol.knots(lo_s, hi_s)


def store_timetable(key: MissionKey, period_s: float, home_frame: LocalFrame,
                    altitude_m: float) -> None:
    schedule_cache.store(key, TIMETABLE_ENTRY, {"timetable": np.array(
        [period_s, home_frame.lon0_deg, home_frame.lat0_deg, altitude_m])})


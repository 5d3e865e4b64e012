"""Where a vehicle is predicted at a mission time, in lon/lat: a timed track in the local
frame around its origin, and the mission's start.

The part of the ally replay (``planning.replay``) that needs neither the planner nor the
kinematic solver: what ``replay --at`` needs once the track is known (from the schedule
cache, ``planning.schedule_cache``), so that answering imports numpy and pyproj only.
``cached_replay`` is that replay of a key, or None when the cache does not hold it; of an
endless key, its positions raise ``endless_laps.LapNotCached`` for a lap not cached yet.
"""

from __future__ import annotations

import math
from datetime import datetime

import numpy as np

from ..errors import ProteanError
from ..mission.frame import LocalFrame
from ..mission.start_time import MissionStart, parse_utc
from ..sim.piecewise import PiecewiseTrack
from . import schedule_cache
from .cache_names import lap_entry
from .endless_laps import CachedLaps, EndlessTrack, FitWatch
from .key import MissionKey
from .lap_fit import fit_notes
from .step_table import chunk_of, step_at


class TimedTrack:
    """``track`` (``enu_at(t)``, ``knots(lo, hi)``, ``duration_s``: a PiecewiseTrack, a
    Polyline, an endless timetable) in ``frame``; times are seconds since the start."""

    _track: object
    _frame: LocalFrame

    def __init__(self, track, frame: LocalFrame,
                 start_utc: str | MissionStart | None = None):
        self._track, self._frame = track, frame
        self._set_start(start_utc)

    def _set_start(self, start_utc: str | MissionStart | None) -> None:
        #: the start with the clock it was taken on (start.json), or a UTC start, or None
        self.start_record: MissionStart | None = (
            start_utc if isinstance(start_utc, MissionStart)
            else MissionStart(parse_utc(start_utc)) if start_utc else None)
        self.start: datetime | None = self.start_record.utc if self.start_record else None

    @property
    def duration_s(self) -> float:
        return self._track.duration_s  # type: ignore[attr-defined]

    def seconds_since_start(self, when: datetime) -> float:
        if self.start is None:
            raise ProteanError(
                "no mission start time: give --start (ISO-8601) or the start.json written by "
                "`upload --start`, or use seconds since start"
            )
        return (when - self.start).total_seconds()

    def enu_at(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        x, y, _ = self._track.enu_at(t_s)  # type: ignore[attr-defined]
        return x, y

    def positions(self, t_s) -> np.ndarray:
        """(n, 3) lat, lon, alt for an array of times."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        e, n, alt = self._track.enu_at(t)  # type: ignore[attr-defined]
        lon, lat = self._frame.to_lonlat(e, n)
        return np.column_stack([lat, lon, alt])

    def keep_step_tables(self, key: MissionKey, times, *, max_chunks: int | None = 8) -> None:
        """Write the schedule cache's step tables (planning.step_table) of what answers
        ``times``, so that ``replay --at``'s next ask there needs neither numpy nor pyproj:
        the chunks of a bounded mission's kinematic track, or of an endless patrol's laps
        (and its timetable), that hold the times, at most ``max_chunks`` of them. `replay`
        calls it after answering the long way; `plan` does not: a table costs pyproj one
        call per step (0.15-0.3 s for the campus patrol), which every plan would pay for a
        replay that may never come. ``max_chunks`` None: every chunk the times touch
        (`replay --keep-tables`, an ally preparing a tablet for a whole patrol)."""
        track = self._track
        wanted: dict[str, set[int]] = {}  # entry -> its chunks
        what: dict[str, tuple[PiecewiseTrack, float, float | None, float]] = {}
        for t in times:
            if not math.isfinite(t):
                continue
            if isinstance(track, EndlessTrack):
                L = max(0, math.floor(t / track.patrol.period_s))
                lap = track.patrol.lap(L)  # just answered: in memory
                # no table for a lap that overruns t_max or starts late: the step tables
                # answer without reading the lap, so replay would no longer say so
                if not isinstance(lap.track, PiecewiseTrack) or fit_notes(
                        lap, track.patrol.period_s):
                    continue
                name, t_track = lap_entry(L), min(t, lap.end_s) - lap.track_offset_s
                what[name] = (lap.track, lap.track_offset_s, lap.end_s, track.altitude_m)
            elif isinstance(track, PiecewiseTrack):
                name, t_track = "mission", t
                what[name] = (track, 0.0, None, 0.0)
            else:
                return  # a constant-speed polyline: no steps to tabulate
            tr = what[name][0]
            k, _ = step_at(t_track, tr.dt_s, tr.n_steps)
            wanted.setdefault(name, set()).add(chunk_of(k, tr.n_steps))
            if max_chunks is not None and sum(map(len, wanted.values())) >= max_chunks:
                break
        frame = track.patrol.home_frame if isinstance(track, EndlessTrack) else self._frame
        for name, chunks in wanted.items():
            tr, offset, end, alt = what[name]
            schedule_cache.store_step_table(key, name, tr, frame, chunks, offset_s=offset,
                                            end_s=end, alt_m=alt)
        if isinstance(track, EndlessTrack) and wanted:
            schedule_cache.store_timetable_table(key, track.patrol.period_s, track.altitude_m)

    def position_at(self, t_s: float) -> tuple[float, float, float]:
        lat, lon, alt = self.positions([t_s])[0]
        return float(lat), float(lon), float(alt)


def cached_replay(key: MissionKey, start_utc: str | MissionStart | None = None,
                  fit_watch: FitWatch | None = None) -> TimedTrack | None:
    """The replay of ``key`` from the schedule cache, nothing planned; None when the cache
    holds no track of it (a bounded key) or no timetable (an endless key). ``fit_watch``:
    an endless lap's fit notes (``lap_fit.LapFitNotes``)."""
    start = start_utc or key.start_utc
    if key.endless:
        laps = CachedLaps.from_cache(key, fit_watch)
        if laps is None:
            return None
        return TimedTrack(EndlessTrack(laps, laps.altitude_m), laps.home_frame, start)
    a = schedule_cache.load(key, "mission")
    if a is None:
        return None
    return TimedTrack(schedule_cache.track_from_arrays(a), schedule_cache.frame_from_arrays(a),
                      start)

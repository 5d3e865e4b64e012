"""Step tables: a kinematic track's position after every physics step, already in lon/lat,
kept in the schedule cache so that ``replay --at`` answers in pure Python.

Why: a cold ``replay --at`` from the schedule cache's numpy entry spent most of its time
importing numpy and pyproj (0.25-0.4 s each on this machine, more under load; BENCHMARKS.md,
endless section), above the 0.5 s issue 23 allows. A step table is read with ``open``,
``seek`` and ``struct``: two records per asked time, nothing to import.

What a track's tables hold (``<stem>.steps`` files beside the ``.npz`` entry, named the
same way, ``planning.cache_names``): each a magic line and a JSON header line (the entry's
own name and what follows). The index (``what + " steps"``): ``dt_s``, ``n_steps``, the
lap's ``offset_s``/``end_s``, ``alt_m``. Chunk c (``what + " steps c"``): steps ``k0`` to
``k1`` (CHUNK_STEPS of them and the next one), then a record for each, two little-endian
float64: the (lon, lat) pyproj gives (``LocalFrame.to_lonlat``) for the position after
that step (``PiecewiseTrack.xy_at_step``). An endless key also has a timetable ("endless
timetable steps": period, altitude).

Why the answer is the same bytes as the replay's (tests/test_step_table.py checks it): the
replay computes the position at ``t`` as ``p_k + f (p_k+1 - p_k)`` in ENU with
``u = t / dt``, ``k = floor(u)``, ``f = u - k`` and projects that point with pyproj; here
the same ``k`` and ``f`` interpolate the projected ends. A step is a few centimetres, so
the two differ by the projection's curvature over it (~1e-17 degrees) plus pyproj's own
rounding (a few ulps, ~1e-14 degrees): under ``EPS_DEG``. The answer is printed rounded to
1e-9 degrees; when a coordinate lies within ``EPS_DEG`` of a rounding boundary (about one
ask in 250), or near the antimeridian or a pole, the table does not answer (None) and the
replay computes it as before, with numpy and pyproj.

Tables are written by ``replay`` when it answered the long way (``TimedTrack.
keep_step_tables``, through ``schedule_cache.store_step_table``: the chunks of the times
asked, of an endless lap or a bounded mission), so the next ask there is fast; they are read only by ``KeyTables``; like every entry they are
private (0600, checked on reading).
"""

from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path
from typing import Any

from ..fileio import secret_file_problem
from . import cache_names
from .cache_names import TIMETABLE_ENTRY, lap_entry

#: Bump when a table's layout or meaning changes (it is also in the entry's name).
STEP_FORMAT = 1
MAGIC = b"protean-mav step table 1\n"
SUFFIX = ".steps"
#: How far the interpolated lon/lat may be from pyproj's, degrees (0.1 micrometre): the
#: largest difference seen over 100,000 times of five campus laps was 4.3e-14 (6 ulps of
#: the latitude); tests/test_step_table.py checks it stays under EPS_DEG / 10.
EPS_DEG = 1e-12
#: Decimals of the printed lat/lon (cli/replay.py).
DECIMALS = 9
#: Steps per chunk file (1,000 s of flight at 50 Hz, 0.8 MB, 0.1-0.2 s of pyproj to write):
#: an endless lap of 500 s is one chunk; the 12 km lap's 14,000 s is 15, each written when a
#: time in it is first asked.
CHUNK_STEPS = 50_000
TIMETABLE = TIMETABLE_ENTRY + " steps"
_RECORD = struct.Struct("<2d")
_TWO = struct.Struct("<4d")


def table_what(what: str) -> str:
    """The step index's name for the entry ``what`` ("mission", "endless lap 3"): its
    header says the track's step, its steps, its lap's offset and end, its altitude."""
    return what + " steps"


def chunk_what(what: str, c: int) -> str:
    """Chunk ``c`` of ``what``'s steps: the records of steps c * CHUNK_STEPS up to (and
    with) (c + 1) * CHUNK_STEPS, the last one shared with the next chunk."""
    return f"{what} steps {int(c)}"


def step_at(t_s: float, dt_s: float, n_steps: int) -> tuple[int, float]:
    """The step before ``t_s`` s of the track and how far past it, as
    ``PiecewiseTrack.enu_at`` takes them (``u = clip(t / dt, 0, n)``, ``k = floor(u)``)."""
    u = min(max(t_s / dt_s, 0.0), float(n_steps))
    k = math.floor(u)
    return k, u - k


def chunk_of(k: int, n_steps: int) -> int:
    """The chunk holding steps ``k`` and ``min(k + 1, n_steps)``."""
    return min(k, max(n_steps - 1, 0)) // CHUNK_STEPS


def table_path(folder: Path, stem_json: str, what: str) -> tuple[str, Path]:
    """(the entry's stem, its file) of the table ``what`` of the key whose JSON without its
    start is ``stem_json``."""
    stem = cache_names.entry_stem(stem_json, what)
    return stem, folder / (stem + SUFFIX)


# ---- the file ---------------------------------------------------------------------------

def encode(header: dict, lonlat_le: bytes = b"") -> bytes:
    """A table's bytes: the magic line, ``header`` as a JSON line, the records (written by
    ``schedule_cache.store_step_table``, which has numpy and pyproj)."""
    return MAGIC + json.dumps(header, allow_nan=False).encode() + b"\n" + lonlat_le


# ---- reading: pure Python ---------------------------------------------------------------

class _Table:
    """One open step file (an index, a chunk, a timetable): its header and its records."""

    def __init__(self, path: Path, stem: str):
        self.f = open(path, "rb")  # noqa: SIM115 (kept open while KeyTables answers)
        if self.f.read(len(MAGIC)) != MAGIC:
            raise ValueError("not a step table")
        self.h: dict[str, Any] = json.loads(self.f.readline())
        if self.h.get("entry") != stem:
            raise ValueError("another entry")
        if self.h.get("chunk_steps", CHUNK_STEPS) != CHUNK_STEPS:
            raise ValueError("another chunk size")
        self.data_at = self.f.tell()
        records = self.h["k1"] - self.h["k0"] + 1 if "k0" in self.h else 0
        if os.fstat(self.f.fileno()).st_size != self.data_at + records * _RECORD.size:
            raise ValueError("a truncated step table")

    def records(self, k: int, k_next: int) -> tuple[float, float, float, float]:
        """(lon, lat) of steps ``k`` and ``k_next`` (k or k + 1) of this chunk."""
        k0, k1 = self.h["k0"], self.h["k1"]
        if not k0 <= k <= k_next <= k1:
            raise ValueError("a step outside the chunk")
        self.f.seek(self.data_at + (k - k0) * _RECORD.size)
        if k_next == k + 1:
            return _TWO.unpack(self.f.read(_TWO.size))
        lon, lat = _RECORD.unpack(self.f.read(_RECORD.size))
        return lon, lat, lon, lat

    def close(self) -> None:
        self.f.close()


def _settled(v: float) -> bool:
    """True when every value within EPS_DEG of ``v`` prints the same (round to DECIMALS)."""
    return round(v - EPS_DEG, DECIMALS) == round(v + EPS_DEG, DECIMALS)


class KeyTables:
    """The step tables of a plaintext key file, read without numpy, pyproj or the key
    module (``open`` returns None when the file is not a plaintext key this can answer)."""

    def __init__(self, folder: Path, stem_json: str, endless: bool, start_utc: str | None):
        self.folder, self.stem_json, self.endless = folder, stem_json, endless
        self.start_utc = start_utc
        self._tables: dict[str, _Table | None] = {}

    @classmethod
    def open(cls, key_path: str | os.PathLike) -> KeyTables | None:
        """The key's tables, or None: cache off, or the file sealed, not a key, not private
        (the key module then says why, as for any command)."""
        folder = cache_names.cache_dir()
        if folder is None:
            return None
        p = Path(key_path)
        try:
            raw = p.read_bytes()
            if secret_file_problem(p, private=True) is not None:
                return None
            doc = json.loads(raw.decode("utf-8"), parse_constant=_reject)
        except (OSError, UnicodeDecodeError, ValueError):
            return None  # a sealed key (not JSON), unreadable: the key module decides
        if not isinstance(doc, dict) or doc.get("format") != "protean-mav-key":
            return None
        start = doc.get("start_utc")
        doc["start_utc"] = None
        try:  # as MissionKey.to_json writes it: a key file written by us is this very text
            stem_json = json.dumps(doc, sort_keys=True, indent=1, allow_nan=False) + "\n"
        except (TypeError, ValueError):
            return None
        return cls(folder, stem_json, doc.get("patrol") == "endless",
                   start if isinstance(start, str) else None)

    def _table(self, what: str) -> _Table | None:
        if what not in self._tables:
            stem, path = table_path(self.folder, self.stem_json, what)
            table = None
            try:
                if path.is_file() and secret_file_problem(path) is None:
                    table = _Table(path, stem)
            except (OSError, ValueError, KeyError):
                table = None  # damaged or not private: the replay reads the .npz entry
            self._tables[what] = table
        return self._tables[what]

    def positions(self, times: list[float]) -> list[tuple[float, float, float]] | None:
        """(lat, lon, alt_m) at mission times ``times`` as the replay answers them (to
        DECIMALS), or None when a table is missing or a time is not settled."""
        try:
            return self._positions(times)
        except (OSError, ValueError, KeyError, TypeError, struct.error):
            return None
        finally:
            for t in self._tables.values():
                if t is not None:
                    t.close()
            self._tables.clear()

    def _lonlat(self, what: str, index: _Table, t_track: float) -> tuple[float, float] | None:
        """(lon, lat) after ``t_track`` s of ``what``'s track, or None (a chunk not kept, or
        where the interpolation may not be pyproj's to EPS_DEG)."""
        n = index.h["n_steps"]
        k, f = step_at(t_track, index.h["dt_s"], n)
        chunk = self._table(chunk_what(what, chunk_of(k, n)))
        if chunk is None:
            return None
        lon0, lat0, lon1, lat1 = chunk.records(k, min(k + 1, n))
        if abs(lon1 - lon0) > 1.0 or abs(lat0) > 89.0:  # the antimeridian, a pole
            return None
        return lon0 + f * (lon1 - lon0), lat0 + f * (lat1 - lat0)

    def _positions(self, times: list[float]) -> list[tuple[float, float, float]] | None:
        timetable = self._table(TIMETABLE) if self.endless else None
        if self.endless and timetable is None:
            return None
        out = []
        for t in times:
            if not math.isfinite(t):
                return None
            if timetable is not None:  # LapTimetable.enu_at: the lap flown then
                what = lap_entry(max(0, math.floor(t / timetable.h["period_s"])))
                index = self._table(table_what(what))
                if index is None:
                    return None
                t_track = min(t, index.h["end_s"]) - index.h["offset_s"]
            else:
                what = "mission"
                index = self._table(table_what(what))
                if index is None:
                    return None
                t_track = t
            ll = self._lonlat(what, index, t_track)
            if ll is None or not (_settled(ll[0]) and _settled(ll[1])):
                return None
            out.append((ll[1], ll[0], index.h["alt_m"]))
        return out


def _reject(name: str):
    raise ValueError(name)

"""The schedule cache: a key's replay track kept on disk, so that ``replay --at`` answers
without planning the mission and flying its kinematic schedule again.

Why: an ally's replay recomputes the mission from the key (the planner, then the kinematic
schedule: about 0.7-1 s for a 12 km, 6,000-waypoint lap, more under load) while the
answer it gives is a lookup in that track. Issue 23 allows a lap's schedule "computable
from the key and the lap number, or cached": computed once (by ``plan``, or by the first
replay on this machine), then read.

What makes it safe to trust:

- **Keyed by content.** An entry's name is a SHA-256 of a domain string, the cache format,
  the package's version, a digest of the package's source files (their names, sizes and
  modification times: a changed planner or solver is a new entry), and the key's contents
  (its JSON, with the start time left out: the start does not move the track), plus what
  is cached (the bounded mission, or lap N of an endless patrol). Nothing of the key can be
  read back from the name.
- **Never another answer.** An entry holds the track's arrays exactly (float64 bit for
  bit, numpy's ``.npz`` of ``.npy`` arrays, no pickles) and its own name; an entry that
  fails to read, or names another, is ignored (and written again). tests/test_schedule_cache.py
  checks that a cached replay gives the very bytes an uncached one does.
- **Private.** The track is the vehicle's future path, as secret as the key: the folder is
  created 0700, each entry 0600 (written atomically); an entry readable by others or owned
  by another user is not read (``fileio.secret_file_problem``).

Where: ``$PROTEAN_MAV_CACHE_DIR`` if set (``off`` turns the cache off), else
``$XDG_CACHE_HOME/protean-mav/schedules``, else ``~/.cache/protean-mav/schedules``.
Writing is best effort: a cache that cannot be written (read-only home) costs the next
replay its time, never an error. The folder is kept under ``MAX_BYTES`` (256 MiB): the
least recently written entries go first.
"""

from __future__ import annotations

import contextlib
import io
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError
from ..fileio import secret_file_problem, write_atomic
from ..mission.frame import LocalFrame
from ..sim.piecewise import PiecewiseTrack
from . import step_table
from .cache_names import CACHE_FORMAT, ENV_DIR, cache_dir, entry_stem, source_digest
from .key import MissionKey
from .polyline import Polyline

__all__ = ["CACHE_FORMAT", "ENV_DIR", "MAX_BYTES", "cache_dir", "entry_name", "load", "store",
           "source_digest", "store_mission", "store_step_table", "store_timetable_table",
           "trim"]

#: The cache's size: beyond it the least recently written entries go.
MAX_BYTES = 256 * 1024 * 1024
#: The suffixes of the cache's files: numpy entries, and step tables (planning.step_table).
SUFFIXES = (".npz", ".steps")


def key_json(key: MissionKey) -> str:
    """``key``'s JSON without its start, which names its entries: the last key's kept (a
    replay names 5-6 entries of one key, 3-4 ms of json each on this machine). One tuple,
    read once: a thread naming another key's entry meanwhile cannot pair the two."""
    global _last_key
    last = _last_key
    if last[0] is not key:
        last = _last_key = (key, key.with_start(None).to_json())
    return last[1]


_last_key: tuple[MissionKey | None, str] = (None, "")


def entry_name(key: MissionKey, what: str) -> str:
    """The entry's file name for ``what`` ("mission", "lap 17", ...) of ``key``."""
    return entry_stem(key_json(key), what) + ".npz"


def track_arrays(track: PiecewiseTrack | Polyline) -> dict[str, np.ndarray]:
    if isinstance(track, PiecewiseTrack):
        return {"track_kind": np.array([0]), **track.arrays()}
    return {"track_kind": np.array([1]), "t_s": track.t_s, "x": track.x, "y": track.y,
            "z": track.z}


def track_from_arrays(a) -> PiecewiseTrack | Polyline:
    if int(a["track_kind"][0]) == 0:
        return PiecewiseTrack.from_arrays(a)
    return Polyline(a["t_s"], a["x"], a["y"], a["z"])


def store(key: MissionKey, what: str, arrays: dict[str, np.ndarray]) -> Path | None:
    """Write an entry (best effort: None when the cache is off or cannot be written)."""
    folder = cache_dir()
    if folder is None:
        return None
    name = entry_name(key, what)
    buf = io.BytesIO()
    named: dict[str, Any] = {"entry": np.frombuffer(name.encode(), dtype=np.uint8), **arrays}
    np.savez(buf, **named)
    # not durable (no fsync): whatever a crash leaves of a zip fails its CRC-32 or its
    # directory on reading, and is written again. Step tables stay durable: they carry no
    # checksum, and a file of the right length whose pages were never written reads as zeros
    return _put(folder, folder / name, buf.getvalue(), durable=False)


def _put(folder: Path, path: Path, data: bytes, *, durable: bool = True) -> Path | None:
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        out = write_atomic(path, data, secret=True, durable=durable)
        trim(folder)
        return out
    except (OSError, OutputError):  # a cache never fails the command
        return None


def store_step_table(key: MissionKey, what: str, track: PiecewiseTrack, frame: LocalFrame,
                     chunks, *, offset_s: float = 0.0, end_s: float | None = None,
                     alt_m: float = 0.0) -> None:
    """Write the step tables (planning.step_table) of ``track`` in ``frame`` for the entry
    ``what`` of ``key``: its index and the ``chunks`` asked, each unless it exists; best
    effort. A chunk costs pyproj one call per step: about 0.05 s for an endless lap of
    500 s, 0.1-0.2 s for a full chunk."""
    folder = cache_dir()
    if folder is None:
        return
    stem_json = key_json(key)
    stem, path = step_table.table_path(folder, stem_json, step_table.table_what(what))
    n = int(track.n_steps)
    if not path.exists():
        header = {"entry": stem, "dt_s": float(track.dt_s), "n_steps": n,
                  "offset_s": float(offset_s),
                  "end_s": None if end_s is None else float(end_s), "alt_m": float(alt_m),
                  "chunk_steps": step_table.CHUNK_STEPS}
        if _put(folder, path, step_table.encode(header)) is None:
            return
    for c in sorted(set(chunks)):
        stem, path = step_table.table_path(folder, stem_json, step_table.chunk_what(what, c))
        if path.exists():
            continue
        k0 = c * step_table.CHUNK_STEPS
        k1 = min(k0 + step_table.CHUNK_STEPS, n)
        x, y = track.xy_at_step(np.arange(k0, k1 + 1, dtype=np.int64))
        lon, lat = frame.to_lonlat(x, y)
        _put(folder, path, step_table.encode(
            {"entry": stem, "k0": k0, "k1": k1},
            np.column_stack([lon, lat]).astype("<f8").tobytes()))


def store_timetable_table(key: MissionKey, period_s: float, alt_m: float) -> Path | None:
    """An endless key's timetable for the step tables (period, altitude)."""
    folder = cache_dir()
    if folder is None:
        return None
    stem, path = step_table.table_path(folder, key_json(key), step_table.TIMETABLE)
    if path.exists():
        return path
    return _put(folder, path, step_table.encode({"entry": stem, "period_s": float(period_s),
                                                 "alt_m": float(alt_m)}))


def trim(folder: Path) -> None:
    """Remove the least recently written entries beyond MAX_BYTES (a 12 km lap's track is
    about 2 MB, an endless lap's 40 kB)."""
    entries = []
    for e in os.scandir(folder):
        if e.name.endswith(SUFFIXES) and e.is_file(follow_symlinks=False):
            st = e.stat()
            entries.append((st.st_mtime_ns, st.st_size, e.path))
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries):
        if total <= MAX_BYTES:
            break
        with contextlib.suppress(OSError):
            os.unlink(path)
        total -= size


def load(key: MissionKey, what: str) -> dict[str, np.ndarray] | None:
    """The entry's arrays, or None (off, missing, not private, unreadable, another's)."""
    folder = cache_dir()
    if folder is None:
        return None
    name = entry_name(key, what)
    path = folder / name
    try:
        if not path.is_file() or secret_file_problem(path) is not None:
            return None
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None  # a damaged entry: computed again (and written again)
    entry = arrays.pop("entry", None)
    if entry is None or entry.tobytes() != name.encode():
        return None
    return arrays


def frame_arrays(frame: LocalFrame, altitude_m: float = 0.0) -> dict[str, np.ndarray]:
    return {"frame": np.array([frame.lon0_deg, frame.lat0_deg, altitude_m])}


def frame_from_arrays(a) -> LocalFrame:
    lon0, lat0, _ = (float(v) for v in a["frame"])
    return LocalFrame(lon0, lat0)


def store_mission(key: MissionKey, track: PiecewiseTrack | Polyline,
                  frame: LocalFrame) -> Path | None:
    """Cache a bounded mission's replay track (what ``cached_replay`` reads)."""
    return store(key, "mission", {**track_arrays(track), **frame_arrays(frame)})


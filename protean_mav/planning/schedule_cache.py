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
import hashlib
import io
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import OutputError
from ..fileio import secret_file_problem, write_atomic
from ..mission.frame import LocalFrame
from ..sim.piecewise import PiecewiseTrack
from .key import MissionKey
from .polyline import Polyline

#: Bump when what an entry holds changes.
CACHE_FORMAT = 1
ENV_DIR = "PROTEAN_MAV_CACHE_DIR"
#: The cache's size: beyond it the least recently written entries go.
MAX_BYTES = 256 * 1024 * 1024
_PACKAGE = Path(__file__).resolve().parent.parent
_source_digest: bytes | None = None


def cache_dir() -> Path | None:
    """The cache's folder, or None when the cache is off."""
    env = os.environ.get(ENV_DIR)
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "no") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "protean-mav" / "schedules"


def _walk_sources(folder: str, rel: str, h) -> None:
    # ``rel``: the folder's path inside the package (built up, not os.path.relpath: that was
    # a third of a cached replay's own time)
    for e in sorted(os.scandir(folder), key=lambda e: e.name):
        if e.is_dir(follow_symlinks=False):
            if e.name != "__pycache__":
                _walk_sources(e.path, rel + e.name + "/", h)
        elif e.name.endswith((".py", ".c", ".so")):  # the compiled kernel too
            st = e.stat()
            h.update(f"{rel}{e.name}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())


def source_digest() -> bytes:
    """A digest of the package's source files (names, sizes, modification times): changes
    when the code that computes a schedule may have (an upgrade, an edit)."""
    global _source_digest
    if _source_digest is None:
        h = hashlib.sha256()
        _walk_sources(str(_PACKAGE), "", h)
        _source_digest = h.digest()
    return _source_digest


def entry_name(key: MissionKey, what: str) -> str:
    """The entry's file name for ``what`` ("mission", "lap 17", ...) of ``key``."""
    h = hashlib.sha256(b"protean-mav schedule cache\0")
    h.update(f"{CACHE_FORMAT}\0{__version__}\0{what}\0".encode())
    h.update(source_digest())
    h.update(key.with_start(None).to_json().encode())
    return h.hexdigest() + ".npz"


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
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        path = write_atomic(folder / name, buf.getvalue(), secret=True)
        _trim(folder)
        return path
    except (OSError, OutputError):  # a cache never fails the command
        return None


def _trim(folder: Path) -> None:
    """Remove the least recently written entries beyond MAX_BYTES (a 12 km lap's track is
    about 2 MB, an endless lap's 40 kB)."""
    entries = []
    for e in os.scandir(folder):
        if e.name.endswith(".npz") and e.is_file(follow_symlinks=False):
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


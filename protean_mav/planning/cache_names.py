"""Where the schedule cache lives and what its entries are called, in pure Python.

Apart from ``planning.schedule_cache`` (which reads and writes numpy arrays) so that the
fast answer of ``replay --at`` (``planning.step_table``) finds its entry without importing
numpy. An entry's name is a SHA-256 of a domain string, the cache format, the package's
version, a digest of the package's source files (their names, sizes and modification
times: a changed planner, solver or key format is a new entry), what is cached ("mission",
"endless lap 17", ...) and the key's JSON with the start time left out (the start does not
move the track). Nothing of the key can be read back from the name.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from .. import __version__

#: Bump when what an entry holds changes.
CACHE_FORMAT = 1
ENV_DIR = "PROTEAN_MAV_CACHE_DIR"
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


def entry_stem(key_json_without_start: str, what: str) -> str:
    """The entry's name without its suffix: ``key_json_without_start`` is
    ``MissionKey.with_start(None).to_json()`` (or a key file's document re-dumped the same
    way, ``step_table``)."""
    h = hashlib.sha256(b"protean-mav schedule cache\0")
    h.update(f"{CACHE_FORMAT}\0{__version__}\0{what}\0".encode())
    h.update(source_digest())
    h.update(key_json_without_start.encode())
    return h.hexdigest()


#: The entry names of an endless key's timetable (period, home) and of its laps.
TIMETABLE_ENTRY = "endless timetable"


def lap_entry(L: int) -> str:
    return f"endless lap {int(L)}"

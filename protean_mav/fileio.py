"""Atomic file output: nothing half-written is ever left behind, secrets stay private.

Every file the tool produces is written to a temporary file in the destination folder and
renamed over the target only when complete. Secret files - mission keys, signing keys,
and every output that reveals the future path (mission files, path.geojson, the preview
page, a replay series, a downloaded mission) - are created with mode 0600 from the start,
so the secret never exists with wider permissions. Other files get what the user's umask
leaves of 0666, as any program's output does (a stricter umask is honoured for secrets
too: 0600 is the widest they get).

A problem writing (a folder that cannot be created, no permission, a full disk) is an
``OutputError``: one sentence naming the file, and no target touched.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

from .errors import OutputError

SECRET_MODE = 0o600


def current_umask() -> int:
    """The process umask, read without changing it (Linux /proc); else the set-and-restore
    dance of os.umask."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o077)
    os.umask(old)
    return old


def output_mode(secret: bool) -> int:
    """The mode a new output file gets: 0600 (or stricter, by the umask) for a secret,
    0666 less the umask otherwise."""
    base = SECRET_MODE if secret else 0o666
    return base & ~current_umask()


def write_atomic(path: str | os.PathLike, data: bytes | str, *, secret: bool = False,
                 durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically; mode 0600 when ``secret`` (module docstring)."""
    write_many_atomic({path: data}, secret=secret, durable=durable)
    return Path(path)


def write_many_atomic(files: dict, *, secret: bool = False, durable: bool = True) -> list[Path]:
    """Write several files so that either all of them are replaced or none is.

    All contents are first written to temporary files beside their targets; only when every
    one of them is complete are they renamed into place. Any OSError before that point
    leaves every target as it was and is raised as an OutputError naming the file.
    ``durable=False`` skips the fsync before the rename (4-5 ms a file here, more on a busy
    disk): only for a cache file whose reader detects any damage a crash may leave (the
    schedule cache's checksummed zips), never for an output.
    """
    mode = output_mode(secret)
    staged: list[tuple[str, Path]] = []
    made: list[Path] = []  # folders created here, removed again if the batch fails
    target = Path(".")
    try:
        try:
            for path, data in files.items():
                target = Path(path)
                if target.is_dir():
                    raise IsADirectoryError(21, "is a folder")
                missing = [d for d in (target.parent, *target.parent.parents)
                           if not d.exists()]
                for d in reversed(missing):
                    d.mkdir()
                    made.append(d)
                fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                           dir=target.parent)
                staged.append((tmp, target))
                with os.fdopen(fd, "wb") as fh:
                    os.fchmod(fh.fileno(), mode)
                    fh.write(data.encode("utf-8") if isinstance(data, str) else data)
                    fh.flush()
                    if durable:
                        os.fsync(fh.fileno())
        except OSError as exc:
            raise OutputError(target, _reason(exc, target)) from None
        for tmp, target in staged:
            os.replace(tmp, target)
        staged, made = [], []
    finally:
        for tmp, _ in staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        for d in reversed(made):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if still empty
    return [Path(p) for p in files]


def _reason(exc: OSError, target: Path) -> str:
    if isinstance(exc, FileExistsError | NotADirectoryError):
        for d in target.parents:  # the part of the path that is a file, not a folder
            if d.exists() and not d.is_dir():
                return f"{d} is a file, not a folder"
    return exc.strerror or exc.__class__.__name__


def secret_file_problem(path: str | os.PathLike, *, private: bool = True) -> str | None:
    """Why a secret file (a key, a token) should not be trusted, as a sentence with the fix;
    None when it is fine.

    As OpenSSH judges its private keys: readable by its owner only (unless not
    ``private``: a key sealed with age may be read by others); owned by the user running us
    (or by root, who can change any file anyway); and in no folder that another user may
    write to - one writable by all without the sticky bit (as /tmp has) lets anyone rename
    the key away and put their own in its place. Every folder up to / is checked.
    """
    p = Path(path)
    st = os.stat(p)
    if private and st.st_mode & 0o077:
        return f"{p} is readable by others; run: chmod 600 {p}"
    me = os.geteuid()
    if st.st_uid not in (me, 0):
        return (f"{p} belongs to another user (uid {st.st_uid}), who could replace it; "
                f"use a copy of your own (cp {p} NEW && chmod 600 NEW)")
    folder = p.resolve().parent
    for d in (folder, *folder.parents):
        m = os.stat(d).st_mode
        if m & stat.S_IWOTH and not m & stat.S_ISVTX:
            return (f"{p} is in {d}, a folder anyone may write to (no sticky bit), where "
                    f"another user could swap the file; move it to a private folder or "
                    f"run: chmod o-w {d}")
    return None

"""MAVLink 2 signing keys: the 32-byte secret, stored as 64 hex digits in a 0600 file.

The key file holds one line of 64 hexadecimal characters (a comment line starting with '#'
is allowed). The secret is never printed; ``fingerprint`` gives a short, safe-to-say tag.
"""

from __future__ import annotations

import hashlib
import os
import secrets
from pathlib import Path

from ..errors import KeyFileError
from ..fileio import secret_file_problem, write_atomic

KEY_BYTES = 32


def create_signing_key(path: str | os.PathLike) -> bytes:
    """Create a new random signing key file (mode 0600) and return the secret."""
    key = secrets.token_bytes(KEY_BYTES)
    write_atomic(path, "# MAVLink 2 signing key (secret)\n" + key.hex() + "\n", secret=True)
    return key


def load_signing_key(path: str | os.PathLike) -> bytes:
    """Read a signing key file; a clear KeyFileError for anything wrong with it."""
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"cannot read signing key {p}: {exc.__class__.__name__}") from None
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if len(lines) != 1:
        raise KeyFileError(f"signing key {p}: expected one line of 64 hex digits")
    try:
        key = bytes.fromhex(lines[0])
    except ValueError:
        raise KeyFileError(f"signing key {p}: not hexadecimal") from None
    if len(key) != KEY_BYTES:
        raise KeyFileError(f"signing key {p}: {len(key)} bytes, expected {KEY_BYTES}")
    problem = secret_file_problem(p)
    if problem:
        raise KeyFileError(f"signing key {problem}")
    return key


def fingerprint(key: bytes) -> str:
    """A short tag two people can compare aloud without revealing the key."""
    h = hashlib.sha256(b"protean-mav signing key\0" + key).hexdigest()[:12]
    return "-".join(h[i : i + 4] for i in range(0, 12, 4))

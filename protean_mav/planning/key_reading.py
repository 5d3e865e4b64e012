"""Reading a secret file (a mission key, planning.key, or a fleet key, fleet.keys): its
plaintext, opened when sealed with age, after the file checks every secret file gets, and
the checks of the parts of a key document both kinds share (mission, start)."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

from ..encryption import Envelope, Protection, Unlock, is_sealed, open_sealed
from ..errors import KeyFileError, ProteanError
from ..fileio import secret_file_problem
from ..mission.start_time import parse_utc


def parse_start(value: str) -> datetime:
    """ISO-8601 with a timezone ('Z' allowed) -> aware datetime (``start_time.parse_utc``)."""
    return parse_utc(value)


def read_secret_file(p: Path, unlock: Unlock | None = None, what: str = "key"
                     ) -> tuple[bytes, Envelope | None, Protection | None]:
    """A key file's plaintext, with how it was protected: (plaintext, its age envelope or
    None, the Protection that seals it again or None). Mission keys and fleet keys
    (protean_mav.fleet.keys) are read here: the same checks, the same age sealing."""
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"cannot read {what} {p}: "
                           f"{exc.strerror or exc.__class__.__name__}") from None
    sealed = is_sealed(raw)
    # A sealed key is made to travel (others may read it); a plaintext one is not. Either
    # must be the user's own file in a folder no one else can swap it in (fileio): anyone
    # can seal a key of their own to the user's recipient.
    problem = secret_file_problem(p, private=not sealed)
    if problem:
        raise KeyFileError(f"{what} {problem}")
    if not sealed:
        return raw, None, None
    return open_sealed(raw, str(p), unlock)


def mission_and_start(doc: dict, p: Path) -> tuple[dict | None, str | None]:
    """A key document's ``mission`` and ``start_utc``, checked (mission keys and fleet
    keys, protean_mav.fleet.keys, share them)."""
    mission = doc.get("mission")
    if mission is not None and not isinstance(mission, dict):
        raise KeyFileError(f"{p}: the mission section is damaged")
    start = doc.get("start_utc")
    if start is not None:
        try:
            parse_start(start)
        except ProteanError:
            raise KeyFileError(f"{p}: start_utc is not an ISO-8601 time") from None
    return mission, start


def reject_constant(name: str):
    raise ValueError(name)

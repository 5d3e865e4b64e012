"""The mission start time: the one ISO-8601 parser and the one reader of the start.json
that ``upload --start`` writes (``mavlink.control.write_start_file``).

A start time is ISO-8601 with a time zone (``Z`` allowed, as Python 3.11's
``datetime.fromisoformat`` reads it once ``Z`` is spelled ``+00:00``); times without a zone
are refused, because allies in other zones would read them differently.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path

from ..errors import MissionInputError

START_FILE_NAME = "start.json"
START_FILE_FORMAT = "protean-mav start"


def parse_utc(text: str, *, source: str = "start time") -> datetime:
    """ISO-8601 with a time zone -> an aware datetime in UTC; ``source`` names the input in
    the one-line MissionInputError."""
    try:
        dt = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except (TypeError, ValueError):
        raise MissionInputError(
            f"{source}: {text!r} is not an ISO-8601 time (e.g. 2026-12-13T10:00:00Z)") from None
    if dt.tzinfo is None:
        raise MissionInputError(f"{source}: {text!r} has no time zone (add Z for UTC)")
    return dt.astimezone(UTC)


def read_start_file(path: str | os.PathLike) -> tuple[str, datetime]:
    """(start_utc as written, as a UTC datetime) from a start.json, or from the folder that
    holds one."""
    p = Path(path)
    if p.is_dir():
        p = p / START_FILE_NAME
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionInputError(f"{p}: no such start file (run upload --start first)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MissionInputError(
            f"{p}: not a readable start file ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != START_FILE_FORMAT:
        raise MissionInputError(f"{p}: not a protean-mav start file")
    text = doc.get("start_utc", "")
    return text, parse_utc(text, source=str(p))

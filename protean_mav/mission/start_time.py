"""The mission start time: the one ISO-8601 parser and the one reader of the start.json
that ``upload --start`` writes (``mavlink.control.write_start_file``).

A start time is ISO-8601 with a time zone (``Z`` allowed, as Python 3.11's
``datetime.fromisoformat`` reads it once ``Z`` is spelled ``+00:00``); times without a zone
are refused, because allies in other zones would read them differently.

``MissionStart`` says on whose clock a start was taken: a start given as UTC (the key's,
``--start``, a version-1 start.json) is plain UTC; ``upload --start`` (version 2) records
the vehicle's own clock at the acknowledgement of MISSION_START, its boot clock
(``time_boot_ms``) and, when the vehicle sends SYSTEM_TIME, its GPS time, which is then
``start_utc`` (``protean_mav.planning.vehicle_clock`` turns this into mission time).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from ..errors import MissionInputError

START_FILE_NAME = "start.json"
START_FILE_FORMAT = "protean-mav start"

#: On whose clock a start was taken (``MissionStart.clock``).
START_UTC = "utc"  # given as UTC: a key, --start, a version-1 start.json
START_VEHICLE_GPS = "vehicle gps"  # the vehicle's GPS time (SYSTEM_TIME) at the start
START_VEHICLE_BOOT = "vehicle boot"  # only the vehicle's boot clock (no GPS time then)


@dataclass(frozen=True)
class MissionStart:
    """When a mission started. ``utc`` is the start on the clock ``clock`` names (for
    START_VEHICLE_BOOT, the ground station's clock at the acknowledgement, for the
    record); ``boot_ms`` is the vehicle's ``time_boot_ms`` at the start, when recorded."""

    utc: datetime
    clock: str = START_UTC
    boot_ms: int | None = None

    @property
    def unix_s(self) -> float:
        return self.utc.timestamp()

    @property
    def iso(self) -> str:
        return iso_utc(self.utc)

    @property
    def clock_name(self) -> str:
        """The clock in words, for status lines."""
        if self.clock == START_VEHICLE_GPS:
            return "vehicle GPS time"
        if self.clock == START_VEHICLE_BOOT:
            return f"vehicle boot clock at {self.boot_ms} ms"
        return "UTC"


def iso_utc(when: datetime) -> str:
    """``2026-12-13T10:00:00.123456Z``: the one way start times are written."""
    return when.astimezone(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")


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
    text, start = _read(path)
    return text, start.utc


def read_start(path: str | os.PathLike) -> MissionStart:
    """The start a start.json (or the folder holding one) records, with its clock."""
    return _read(path)[1]


def _read(path: str | os.PathLike) -> tuple[str, MissionStart]:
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
    utc = parse_utc(text, source=str(p))
    clock = doc.get("start_clock", START_UTC)
    boot_ms = doc.get("start_time_boot_ms")
    if clock not in (START_UTC, START_VEHICLE_GPS, START_VEHICLE_BOOT) or not (
            boot_ms is None or (isinstance(boot_ms, int) and 0 <= boot_ms < 2**32)):
        raise MissionInputError(f"{p}: start_clock {clock!r} / start_time_boot_ms "
                                f"{boot_ms!r} not understood")
    if clock != START_UTC and boot_ms is None:
        raise MissionInputError(f"{p}: a start on the vehicle's clock needs start_time_boot_ms")
    return text, MissionStart(utc, clock, boot_ms)

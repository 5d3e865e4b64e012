"""The shared mission key, ``patrol.key`` (paper Sec. 4: the parameters "can be viewed as
components of a secret-key" that lets allies predict the robot).

A versioned JSON document, self-contained: the secret cat-map initial state plus, once a
mission is bound to it, the whole mission (geometry as a normalised GeoJSON
FeatureCollection and every resolved parameter), so that ``replay`` needs nothing else.

    {"format": "protean-mav-key", "version": 1,
     "secret": {"x0": "0x1.99...p-2", "y0": "0x1.49...p-1"},     # exact float64, hex
     "mission": {...FeatureCollection...} | null,
     "start_utc": "2026-12-13T10:00:00Z" | null}

The file is created with mode 0600 and its contents are never printed or logged; the
*fingerprint* (a short hash of the whole key) is what two people compare aloud.
Changing how a key's contents turn into waypoints is a breaking change: bump VERSION.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path

from .chaos import MIN_DYADIC_DEPTH, check_initial_state, dyadic_depth
from .errors import KeyFileError, ProteanError
from .fileio import check_secret_mode, write_atomic
from .start_time import parse_utc

FORMAT = "protean-mav-key"
VERSION = 1


@dataclass(frozen=True)
class MissionKey:
    x0: float
    y0: float
    mission: dict | None = None  # normalised GeoJSON FeatureCollection, or None (unbound)
    start_utc: str | None = None

    def __repr__(self) -> str:  # never show the secret
        return f"MissionKey(fingerprint={self.fingerprint()!r}, bound={self.mission is not None})"

    __str__ = __repr__

    def to_json(self) -> str:
        doc = {
            "format": FORMAT,
            "version": VERSION,
            "secret": {"x0": float(self.x0).hex(), "y0": float(self.y0).hex()},
            "mission": self.mission,
            "start_utc": self.start_utc,
        }
        return json.dumps(doc, sort_keys=True, indent=1, allow_nan=False) + "\n"

    def fingerprint(self) -> str:
        """12 hex digits in three groups; safe to say aloud (the secret has 104 bits)."""
        h = hashlib.sha256(b"protean-mav key v1\0" + self.to_json().encode()).hexdigest()[:12]
        return "-".join(h[i : i + 4] for i in range(0, 12, 4))

    def mission_digest(self) -> str | None:
        return None if self.mission is None else mission_digest(self.mission)

    def bound_to(self, mission: dict) -> MissionKey:
        return replace(self, mission=mission)

    def with_start(self, start_utc: str | None) -> MissionKey:
        return replace(self, start_utc=start_utc)


def mission_digest(mission: dict) -> str:
    canon = json.dumps(mission, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canon.encode()).hexdigest()


def _random_unit() -> float:
    """A CSPRNG value in (0, 1) with at least MIN_DYADIC_DEPTH binary digits."""
    while True:
        v = secrets.randbits(53) / float(1 << 53)
        if v > 0.0 and dyadic_depth(v) >= MIN_DYADIC_DEPTH:
            return v


def new_key() -> MissionKey:
    """A fresh unbound key from the operating system's CSPRNG."""
    return MissionKey(x0=_random_unit(), y0=_random_unit())


def save_key(key: MissionKey, path: str | os.PathLike) -> Path:
    return write_atomic(path, key.to_json(), secret=True)


def parse_start(value: str) -> datetime:
    """ISO-8601 with a timezone ('Z' allowed) -> aware datetime (``start_time.parse_utc``)."""
    return parse_utc(value)


def load_key(path: str | os.PathLike) -> MissionKey:
    """Read and validate a key file; every problem is one KeyFileError sentence."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"cannot read key {p}: {exc.strerror or exc.__class__.__name__}") from None
    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError):
        raise KeyFileError(f"{p} is not a protean-mav key (not JSON)") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise KeyFileError(f"{p} is not a protean-mav key")
    if doc.get("version") != VERSION:
        raise KeyFileError(
            f"{p} is a version {doc.get('version')!r} key; this protean-mav reads version {VERSION}"
        )
    try:
        sec = doc["secret"]
        x0, y0 = float.fromhex(sec["x0"]), float.fromhex(sec["y0"])
    except (KeyError, TypeError, ValueError):
        raise KeyFileError(f"{p}: the secret is missing or damaged") from None
    if not (math.isfinite(x0) and math.isfinite(y0)):
        raise KeyFileError(f"{p}: the secret is damaged")
    try:
        check_initial_state(x0, y0)
    except ProteanError:
        raise KeyFileError(f"{p}: the secret is not a usable cat-map state") from None
    mission = doc.get("mission")
    if mission is not None and not isinstance(mission, dict):
        raise KeyFileError(f"{p}: the mission section is damaged")
    start = doc.get("start_utc")
    if start is not None:
        try:
            parse_start(start)
        except ProteanError:
            raise KeyFileError(f"{p}: start_utc is not an ISO-8601 time") from None
    if not check_secret_mode(p):
        raise KeyFileError(f"key {p} is readable by others; run: chmod 600 {p}")
    return MissionKey(x0=x0, y0=y0, mission=mission, start_utc=start)


def _reject_constant(name: str):
    raise ValueError(name)

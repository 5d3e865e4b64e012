"""The shared mission key, ``patrol.key`` (paper Sec. 4: the parameters "can be viewed as
components of a secret-key" that lets allies predict the robot).

A versioned JSON document, self-contained: the secret of the entropy source plus, once a
mission is bound to it, the whole mission (geometry as a normalised GeoJSON
FeatureCollection and every resolved parameter), so that ``replay`` needs nothing else.

Versions 2 and 3 name the source (protean_mav.chaos.SOURCES) and carry its secret:

    {"format": "protean-mav-key", "version": 3, "source": "keyed",
     "secret": {"keyed": "<64 hex digits: 256 bits from the OS CSPRNG>"},
     "mission": {...FeatureCollection...} | null,
     "start_utc": "2026-12-13T10:00:00Z" | null}

    {"format": "protean-mav-key", "version": 3, "source": "catmap",
     "secret": {"x0": "0x1.99...p-2", "y0": "0x1.49...p-1"}, ...}   # exact float64, hex

The version is the recipe that turns the key's contents into waypoints and a schedule, so
a key keeps planning exactly what it planned when it was made (tests/test_golden.py,
tests/test_key_compat.py):

- version 1 (no "source"): the cat-map keys of the first releases; the kinematic schedule
  is the mission follower stepped at 50 Hz (protean_mav.sim.simulate_items).
- version 2: adds the keyed source, one HMAC-SHA256 per point (chaos.keyed_points);
  schedule as version 1.
- version 3 (every new key): the keyed source draws one SHAKE256 stream per (lap, leg)
  (chaos.keyed_stream_points); the kinematic schedule is the same discrete follower solved
  per segment in closed form (protean_mav.sim.closed_form), for both sources. The cat map
  is the same in every version.

- version 4: an *endless* patrol (``"patrol": "endless"``, ``MissionKey.endless``): the
  points are version 3's (one SHAKE256 stream per (lap, leg): lap N is addressable), the
  timetable is protean_mav.planning.endless's (every lap lasts t_max, flown at its own
  speed). Only endless keys are written as version 4, so that an older release, which
  would ignore the "patrol" field and replay the mission as ``laps`` bounded laps at one
  speed (a wrong position, silently), refuses the key instead. A bounded key's version and
  waypoints do not change. (The endless keys up to acc0b9c: new ones are version 6.)

- version 5: *keyed timing* (``"timing": {"kind": "keyed", "spread": S, "group": G}``,
  ``MissionKey.timing``): version 3's points and schedule recipe, and the zig-zag's speed
  drawn from the key too, one factor per group of G segments within 1 +- S
  (protean_mav.planning.keyed_timing), flown as one DO_CHANGE_SPEED item per change. Only
  such keys are version 5, so that an older release refuses one instead of replaying it at
  one speed (a wrong position, silently).

- version 6 (new endless keys): version 4 with *catch-up* (``MissionKey.catches_up``,
  planning.lap_fit): after a lap that overruns t_max, the next lap starts when it ends and
  is flown faster to end on time; a version 4 key starts it at its t_max all the same (the
  laps overlap, and the commands say so per late lap). An older release refuses a version
  6 key instead of replaying that lap at the old time. Endless keys have no keyed timing:
  versions 5 and 6 do not combine (``endless_refusal``).

A key is saved in the version it was read in (a version 1 key byte for byte as before, so
that older protean-mav releases keep reading it); new keys are version 3, version 5 with
keyed timing, version 6 when endless (a version 4 key planned again stays version 4).

The file is created with mode 0600 and its contents are never printed or logged; the
*fingerprint* (a short hash of the whole key) is what two people compare aloud. The file may
also be this JSON sealed with age, under a passphrase or to allies' public keys
(protean_mav.encryption): ``load_key`` opens it in memory, and the fingerprint is the
key's, not the ciphertext's.
Changing how a key's contents turn into waypoints or a schedule is a breaking change: bump
VERSION.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..chaos import (
    KEYED_SECRET_BYTES,
    KEYED_TIMING_VERSION,
    MIN_DYADIC_DEPTH,
    NEWEST_KEY_VERSION,
    SOURCES,
    CatMapSource,
    KeyedSource,
    check_initial_state,
    dyadic_depth,
)
from ..encryption import Envelope, Protection, Unlock
from ..errors import KeyFileError, ProteanError
from ..fileio import write_atomic
from .key_reading import mission_and_start, read_secret_file, reject_constant
from .key_reading import parse_start as parse_start  # the key's name for it (keygen, plan)

FORMAT = "protean-mav-key"
VERSION = NEWEST_KEY_VERSION  # the newest format; this release writes new keys in it
READABLE_VERSIONS = (1, 2, 3, 4, KEYED_TIMING_VERSION, 6)

#: The key-format version of keyed timing (see the module docstring).
TIMING_VERSION = KEYED_TIMING_VERSION

#: The key-format version of a new endless patrol's key (with catch-up), and those of every
#: endless key (version 4: no catch-up). See the module docstring.
ENDLESS_VERSION = 6
ENDLESS_VERSIONS = (4, ENDLESS_VERSION)

#: The source of keys made without an explicit choice (keygen, plan without --key).
#: Keyed, because the cat map falls to the state-recovery attack: docs/adversary.md.
DEFAULT_SOURCE = "keyed"


@dataclass(frozen=True)
class MissionKey:
    x0: float | None  # cat-map secret (source "catmap"); None for a keyed key
    y0: float | None
    mission: dict | None = None  # normalised GeoJSON FeatureCollection, or None (unbound)
    start_utc: str | None = None
    source: str = "catmap"
    keyed_secret: bytes | None = field(default=None, repr=False)  # 32 bytes (source "keyed")
    version: int = VERSION  # key-format version: the recipe (module docstring)
    endless: bool = False  # an endless patrol (version 4 or 6): laps without end, one per t_max
    timing: tuple[float, int] | None = None  # keyed timing (spread, group): version 5 only

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ProteanError(f"unknown entropy source {self.source!r}")
        if self.version not in READABLE_VERSIONS:
            raise ProteanError(f"no key-format version {self.version!r}")
        if self.version == 1 and self.source != "catmap":
            raise ProteanError("a version 1 key is a cat-map key")
        if self.endless != (self.version in ENDLESS_VERSIONS):
            raise ProteanError(f"an endless patrol's key is version {ENDLESS_VERSION} (or 4, "
                               "made before), and only it")
        if self.endless and self.source != "keyed":
            raise ProteanError(endless_refusal(self))
        if (self.timing is not None) != (self.version == TIMING_VERSION):
            raise ProteanError(f"keyed timing is key-format version {TIMING_VERSION}, and only it")
        if self.timing is not None:
            if self.source != "keyed":
                raise ProteanError("keyed timing needs a keyed key")
            check_timing(*self.timing)

    def __repr__(self) -> str:  # never show the secret
        return (f"MissionKey(source={self.source!r}, fingerprint={self.fingerprint()!r}, "
                f"bound={self.mission is not None})")

    __str__ = __repr__

    def entropy(self):
        """The entropy source this key's secret drives (protean_mav.chaos)."""
        if self.source == "keyed":
            return KeyedSource(self._keyed_secret(), key_version=self.version,
                               timing=self.timing)
        return CatMapSource(self.x0, self.y0, key_version=self.version)

    def _keyed_secret(self) -> bytes:
        if self.keyed_secret is None:
            raise ProteanError("a keyed key without its secret")
        return self.keyed_secret

    def to_json(self) -> str:
        if self.source == "keyed":
            secret = {"keyed": self._keyed_secret().hex()}
        else:
            if self.x0 is None or self.y0 is None:
                raise ProteanError("a cat-map key without its state")
            secret = {"x0": float(self.x0).hex(), "y0": float(self.y0).hex()}
        doc = {"format": FORMAT, "version": self.version, "secret": secret,
               "mission": self.mission, "start_utc": self.start_utc}
        if self.version > 1:  # version 1 exactly as the first releases wrote it: no source
            doc["source"] = self.source
        if self.endless:
            doc["patrol"] = "endless"
        if self.timing is not None:
            doc["timing"] = {"kind": "keyed", "spread": float(self.timing[0]),
                             "group": int(self.timing[1])}
        return json.dumps(doc, sort_keys=True, indent=1, allow_nan=False) + "\n"

    def fingerprint(self) -> str:
        """12 hex digits in three groups; safe to say aloud (the secret has 104 or 256 bits)."""
        h = hashlib.sha256(b"protean-mav key v1\0" + self.to_json().encode()).hexdigest()[:12]
        return "-".join(h[i : i + 4] for i in range(0, 12, 4))

    def mission_digest(self) -> str | None:
        return None if self.mission is None else mission_digest(self.mission)

    def bound_to(self, mission: dict) -> MissionKey:
        return replace(self, mission=mission)

    def with_start(self, start_utc: str | None) -> MissionKey:
        return replace(self, start_utc=start_utc)

    @property
    def catches_up(self) -> bool:
        """Does the lap after a late one start when that one ends (version 6, lap_fit)?"""
        return self.version == ENDLESS_VERSION

    def as_endless(self) -> MissionKey:
        """This key for an endless patrol (version 6; an endless key as it is: a version 4
        key keeps its timetable): version 3's waypoints, laps without end. Only a keyed key
        of version 3 or later can be endless (``endless_refusal`` says why not)."""
        why = endless_refusal(self)
        if why is not None:
            raise KeyFileError(why)
        if self.endless:
            return self
        return replace(self, endless=True, version=ENDLESS_VERSION)


def endless_refusal(key: MissionKey) -> str | None:
    """Why ``key`` cannot drive an endless patrol, one sentence; None when it can."""
    if key.source != "keyed":
        return ("a cat-map key carries its state from lap to lap, so lap N cannot be "
                "computed without every lap before it; an endless patrol needs a keyed key "
                "(`protean-mav plan --endless` without --key draws one)")
    if key.version < 3:
        return (f"a version {key.version} keyed key draws one HMAC per point and has no "
                "endless timetable; plan the patrol with a new key")
    if key.timing is not None:
        return ("an endless patrol has no keyed timing yet (its laps are flown at one speed "
                "each); plan it with a key made without --keyed-timing")
    return None


def check_timing(spread: float, group: int) -> None:
    """Keyed timing's parameters: 0 < spread < 1 (the speed factor's half-width) and a
    whole group >= 1 of zig-zag segments per factor; a ProteanError otherwise."""
    if isinstance(spread, bool) or not isinstance(spread, (int, float)) or \
            not (0.0 < float(spread) < 1.0):
        raise ProteanError(f"keyed timing needs 0 < spread < 1, got {spread!r}")
    if isinstance(group, bool) or not isinstance(group, int) or group < 1:
        raise ProteanError(f"keyed timing needs a whole group >= 1, got {group!r}")


def mission_digest(mission: dict) -> str:
    canon = json.dumps(mission, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canon.encode()).hexdigest()


def _random_unit() -> float:
    """A CSPRNG value in (0, 1) with at least MIN_DYADIC_DEPTH binary digits."""
    while True:
        v = secrets.randbits(53) / float(1 << 53)
        if v > 0.0 and dyadic_depth(v) >= MIN_DYADIC_DEPTH:
            return v


def new_key(source: str = DEFAULT_SOURCE,
            timing: tuple[float, int] | None = None) -> MissionKey:
    """A fresh unbound key of ``source`` from the operating system's CSPRNG; ``timing``
    (spread, group): keyed timing, a version 5 key (keyed only)."""
    if timing is not None and source != "keyed":
        raise ProteanError("keyed timing needs the keyed source")
    if source == "keyed":
        return MissionKey(x0=None, y0=None, source="keyed",
                          keyed_secret=secrets.token_bytes(KEYED_SECRET_BYTES),
                          timing=None if timing is None else (float(timing[0]), int(timing[1])),
                          version=TIMING_VERSION if timing is not None else VERSION)
    if source != "catmap":
        raise ProteanError(f"unknown entropy source {source!r}; choose {' or '.join(SOURCES)}")
    return MissionKey(x0=_random_unit(), y0=_random_unit())


def save_key(key: MissionKey, path: str | os.PathLike,
             protection: Protection | None = None) -> Path:
    """Write ``key`` (mode 0600, atomically): its JSON, or that JSON sealed by
    ``protection``; the plaintext of a sealed key never reaches the disk."""
    return write_atomic(path, key_file_bytes(key, protection), secret=True)


def key_file_bytes(key: MissionKey, protection: Protection | None = None) -> bytes:
    """What a key file holds: the key's JSON, or that JSON sealed by ``protection`` (for a
    caller writing the key in one batch with other files, as ``plan`` does)."""
    data = key.to_json().encode("utf-8")
    return data if protection is None else protection.seal(data)


@dataclass(frozen=True)
class KeyFile:
    """A key as read from its file, with how that file was protected."""

    path: Path
    key: MissionKey
    envelope: Envelope | None  # None: a plaintext key
    protection: Protection | None  # seals it again as it was; None for plaintext or recipients

    @property
    def sealed(self) -> bool:
        return self.envelope is not None


def load_key(path: str | os.PathLike, unlock: Unlock | None = None) -> MissionKey:
    """Read and validate a key file, plaintext or sealed with age (opened with ``unlock``);
    every problem is one KeyFileError sentence."""
    return open_key(path, unlock).key


def open_key(path: str | os.PathLike, unlock: Unlock | None = None) -> KeyFile:
    """The one way every command reads a key: the file, opened when sealed, validated."""
    p = Path(path)
    plain, envelope, protection = read_secret_file(p, unlock)
    return KeyFile(p, parse_key(plain, p), envelope, protection)


def parse_key(raw: bytes, p: Path) -> MissionKey:
    """A key from its JSON bytes (``p`` names it in messages)."""
    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=reject_constant)
    except (UnicodeDecodeError, ValueError):
        raise KeyFileError(f"{p} is not a protean-mav key (not JSON)") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise KeyFileError(f"{p} is not a protean-mav key")
    version = doc.get("version")
    if version not in READABLE_VERSIONS or isinstance(version, bool):
        raise KeyFileError(
            f"{p} is a version {version!r} key; this protean-mav reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    source = "catmap" if version == 1 else doc.get("source")
    if source not in SOURCES:
        raise KeyFileError(f"{p}: unknown entropy source {source!r}")
    x0: float | None = None
    y0: float | None = None
    keyed_secret: bytes | None = None
    try:
        sec = doc["secret"]
        if source == "keyed":
            keyed_secret = bytes.fromhex(sec["keyed"])
        else:
            x0, y0 = float.fromhex(sec["x0"]), float.fromhex(sec["y0"])
    except (KeyError, TypeError, ValueError):
        raise KeyFileError(f"{p}: the secret is missing or damaged") from None
    if keyed_secret is not None:
        if len(keyed_secret) != KEYED_SECRET_BYTES:
            raise KeyFileError(f"{p}: the keyed secret must be {KEYED_SECRET_BYTES} bytes")
    elif x0 is not None and y0 is not None:
        if not (math.isfinite(x0) and math.isfinite(y0)):
            raise KeyFileError(f"{p}: the secret is damaged")
        try:
            check_initial_state(x0, y0)
        except ProteanError:
            raise KeyFileError(f"{p}: the secret is not a usable cat-map state") from None
    mission, start = mission_and_start(doc, p)
    endless = version in ENDLESS_VERSIONS
    patrol = doc.get("patrol", None if endless else "bounded")
    if (patrol == "endless") != endless or patrol not in ("bounded", "endless"):
        raise KeyFileError(f"{p}: the patrol kind {patrol!r} does not fit a version "
                           f"{version} key")
    if patrol == "endless" and source != "keyed":
        raise KeyFileError(f"{p}: an endless patrol's key must be keyed")
    timing = _timing_of(doc, version, source, p)
    return MissionKey(x0=x0, y0=y0, mission=mission, start_utc=start, source=source,
                      keyed_secret=keyed_secret, version=version, endless=patrol == "endless",
                      timing=timing)


def _timing_of(doc: dict, version: int, source: str, p: Path) -> tuple[float, int] | None:
    """A key document's keyed timing (version 5), checked; None for the other versions."""
    t = doc.get("timing")
    if version != TIMING_VERSION:
        if t is not None:
            raise KeyFileError(f"{p}: a version {version} key has no keyed timing")
        return None
    if source != "keyed" or not isinstance(t, dict) or t.get("kind") != "keyed":
        raise KeyFileError(f"{p}: a version {TIMING_VERSION} key needs its keyed timing")
    spread, group = t.get("spread"), t.get("group")
    try:
        check_timing(spread, group)  # type: ignore[arg-type]
    except ProteanError as exc:
        raise KeyFileError(f"{p}: {exc}") from None
    return float(spread), int(group)  # type: ignore[arg-type]

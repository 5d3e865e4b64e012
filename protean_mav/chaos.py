"""Entropy source of the AWG method: Arnold's cat map, eq. (1) of the paper.

    x_j = (x_{j-1} + y_{j-1}) mod 1
    y_j = (x_{j-1} + 2 y_{j-1}) mod 1                                   (1)

iterated in IEEE float64 exactly as written (Python's ``%`` on floats), so that every
machine computes bit-identical sequences: the ally who holds the key recomputes the same
waypoints. No closed form (A^j mod 1) is used: it would not reproduce the float recurrence.

Initial values must lie in (0, 1)^2 (paper Sec. 4, Phase 1). Floats are dyadic rationals;
a point k/2^m has a cat-map orbit whose period divides 3*2^(m-1), so values with few binary
digits (0.5, 0.25, 0.375 ...) give short, visibly periodic orbits and are refused.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct

import numpy as np

from .errors import MissionInputError

#: Fewest binary digits a coordinate may have: orbit periods then exceed 3*2^39 ~ 1.6e12.
MIN_DYADIC_DEPTH = 40


def dyadic_depth(v: float) -> int:
    """Smallest m with v * 2^m an integer (v a finite float in [0, 1))."""
    num, den = float(v).as_integer_ratio()
    return den.bit_length() - 1 if num else 0


def check_initial_state(x0: float | None, y0: float | None) -> None:
    """Raise MissionInputError unless (x0, y0) is a usable, non-degenerate cat-map state."""
    for name, v in (("x0", x0), ("y0", y0)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise MissionInputError(f"cat-map {name} must be a finite number")
        if not 0.0 < v < 1.0:
            raise MissionInputError(f"cat-map {name}={v!r} must lie strictly inside (0, 1)")
        if dyadic_depth(v) < MIN_DYADIC_DEPTH:
            raise MissionInputError(
                f"cat-map {name}={v!r} has only {dyadic_depth(v)} binary digits; its orbit is "
                f"short and periodic - use a value with at least {MIN_DYADIC_DEPTH} "
                "(e.g. from `protean-mav keygen`)"
            )


def cat_map(x: float, y: float) -> tuple[float, float]:
    """One step of eq. (1)."""
    return (x + y) % 1.0, (x + 2.0 * y) % 1.0  # eq. (1)


def cat_map_orbit(x0: float, y0: float, n: int) -> tuple[list[float], list[float]]:
    """The n states after (x0, y0): lists xs[j-1] = x_j, ys[j-1] = y_j for j = 1..n.

    A plain Python loop on floats: the recurrence is sequential, and Python floats are
    IEEE doubles with correctly rounded + and exact %, which is what the spec asks.
    """
    xs = [0.0] * n
    ys = [0.0] * n
    x, y = float(x0), float(y0)
    for j in range(n):
        x, y = (x + y) % 1.0, (x + 2.0 * y) % 1.0  # eq. (1)
        xs[j] = x
        ys[j] = y
    return xs, ys


# ------------------------------------------------------------------------------------------
# Entropy sources: where the AWG's unit-square points come from.
#
# The cat map above is linear mod 1: an observer who knows the method recovers its state from
# two waypoints and predicts every later one (protean_mav.adversary.recovery). The keyed
# source replaces it with a standard pseudo-random function, so that observing any number of
# points reveals nothing about the next ones, while the key holder recomputes them exactly.
#
# Two recipes, chosen by the key-format version of the key (protean_mav.planning.key):
# version 2 keys draw one HMAC-SHA256 per point (``keyed_point``), version 3 keys one
# SHAKE256 output stream per (lap, leg) (``keyed_stream``), about 5x faster. Both are kept:
# a key keeps planning what it planned when it was made.

SOURCES = ("catmap", "keyed")

#: The newest key-format version (protean_mav.planning.key.VERSION); an entropy source made
#: without a key follows its recipe.
NEWEST_KEY_VERSION = 3
#: The key-format version of a keyed key with keyed timing (protean_mav.planning.key).
KEYED_TIMING_VERSION = 5

#: Bytes of secret of a keyed source (256 bits from the OS CSPRNG).
KEYED_SECRET_BYTES = 32

_KEYED_DOMAIN = b"protean-mav keyed v1\0"
_TWO_53 = float(1 << 53)

#: SHAKE256's rate (bytes per Keccak-f[1600] block, FIPS 202): the keyed stream's prefix
#: (domain and secret) fills exactly one block, as KMAC's bytepad does with its key.
_SHAKE256_RATE = 136
_KEYED_STREAM_DOMAIN = b"protean-mav keyed v3\0"
_LAP_LEG = struct.Struct(">II")


def keyed_point(secret: bytes, lap: int, leg: int, index: int) -> tuple[float, float]:
    """The unit-square point (x, y) of the keyed source for lap ``lap``, leg ``leg`` (of the
    split route) and index ``index`` (j = 1..M_i), all 0 <= n < 2^32.

    HMAC-SHA256 (RFC 2104, FIPS 180-4; Python's standard ``hmac``) of the 33-byte message
    ``b"protean-mav keyed v1\\0" + struct.pack(">III", lap, leg, index)`` under ``secret``.
    Of the 32-byte digest, bytes 0-7 and 8-15 are read as big-endian unsigned 64-bit
    integers; the top 53 bits of each, divided by 2^53, give x and y in [0, 1). Integers and
    one exact division: every machine gets the same bits.
    """

    d = hmac.digest(secret, _KEYED_DOMAIN + struct.pack(">III", lap, leg, index), "sha256")
    return ((int.from_bytes(d[0:8], "big") >> 11) / _TWO_53,
            (int.from_bytes(d[8:16], "big") >> 11) / _TWO_53)


def keyed_points(secret: bytes, laps, legs, M):
    """``keyed_point`` for every index j = 1..M[k] of every flown leg k (lap laps[k], leg
    legs[k]), in flying order: the version-2 keyed counterpart of ``cat_map_orbit``. Returns
    two float64 arrays, bit-identical to ``keyed_point``: the digests' first 16 bytes are
    joined and read as big-endian uint64 by numpy. One HMAC per point (about 0.5 M points/s);
    version 3 keys use ``keyed_stream_points``."""

    _check_secret(secret)
    pack = struct.Struct(">III").pack
    digest = hmac.digest
    blob = b"".join(
        digest(secret, _KEYED_DOMAIN + pack(int(lap), int(leg), j), "sha256")[:16]
        for lap, leg, m in zip(laps, legs, M) for j in range(1, int(m) + 1)
    )
    return _unit_pairs(blob)


def _check_secret(secret: bytes) -> None:
    if not isinstance(secret, bytes) or len(secret) != KEYED_SECRET_BYTES:
        raise MissionInputError(f"a keyed source needs a {KEYED_SECRET_BYTES}-byte secret")


def _stream_prefix(secret: bytes) -> bytes:
    """One SHAKE256 rate block: the domain, the secret, zero padding."""
    return (_KEYED_STREAM_DOMAIN + secret).ljust(_SHAKE256_RATE, b"\0")


def keyed_stream(secret: bytes, lap: int, leg: int, M: int) -> bytes:
    """The 16 * M bytes of the version-3 keyed source for lap ``lap`` and leg ``leg`` (of
    the split route), 0 <= lap, leg < 2^32: SHAKE256 (FIPS 202; Python's standard
    ``hashlib``) of one 136-byte block ``b"protean-mav keyed v3\\0" + secret`` padded with
    zero bytes, followed by ``struct.pack(">II", lap, leg)``, read to 16 * M bytes. Point j
    (1..M) is bytes 16(j-1) .. 16j: two big-endian unsigned 64-bit integers whose top 53 bits,
    divided by 2^53, give x and y in [0, 1), as for ``keyed_point``.

    The secret is a prefix of a sponge whose output is read, not a hash's input to a MAC
    construction: Keccak has no length extension, and a keyed sponge with a 256-bit key is a
    pseudo-random function (Bertoni et al., "On the security of the keyed sponge
    construction", 2011) - the construction of KMAC (NIST SP 800-185), which the standard
    library does not offer (cSHAKE's padding differs from SHAKE's). A point depends on
    (lap, leg, j) only: a longer stream starts with the shorter one."""
    _check_secret(secret)
    return hashlib.shake_256(_stream_prefix(secret) + _LAP_LEG.pack(lap, leg)).digest(16 * M)


def _unit_pairs(blob: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Consecutive big-endian uint64 pairs -> (x, y): their top 53 bits over 2^53 (exact:
    a value below 2^53 converts to float64 without rounding)."""
    words = np.frombuffer(blob, dtype=">u8").reshape(-1, 2)
    xs = (words[:, 0] >> np.uint64(11)).astype(np.float64) / _TWO_53
    ys = (words[:, 1] >> np.uint64(11)).astype(np.float64) / _TWO_53
    return xs, ys


def keyed_stream_points(secret: bytes, laps, legs, M) -> tuple[np.ndarray, np.ndarray]:
    """The version-3 keyed points j = 1..M[k] of every flown leg k (lap laps[k], leg
    legs[k]), in flying order: one ``keyed_stream`` call per leg, the streams joined and read
    by numpy. O(total points)."""
    _check_secret(secret)
    prefix = _stream_prefix(secret)
    pack = _LAP_LEG.pack
    shake = hashlib.shake_256
    blob = b"".join(shake(prefix + pack(int(lap), int(leg))).digest(16 * int(m))
                    for lap, leg, m in zip(laps, legs, M) if m > 0)
    return _unit_pairs(blob)


def _check_key_version(key_version: int, allowed: tuple[int, ...]) -> int:
    if key_version not in allowed or isinstance(key_version, bool):
        raise MissionInputError(f"no such key-format version {key_version!r} for this source")
    return int(key_version)


class CatMapSource:
    """The paper's source: one cat-map orbit from (x0, y0), carried leg to leg and lap to
    lap (Sec. 4, lines 6-13). Every key-format version draws the same points;
    ``key_version`` (that of the key the state comes from) tells the planner which schedule
    recipe the key was made with."""

    name = "catmap"

    def __init__(self, x0: float | None, y0: float | None,
                 key_version: int = NEWEST_KEY_VERSION):
        check_initial_state(x0, y0)
        assert x0 is not None and y0 is not None  # checked above
        self.x0, self.y0 = float(x0), float(y0)
        self.key_version = _check_key_version(key_version, (1, 2, 3))

    def __repr__(self) -> str:  # never show the secret
        return "CatMapSource(...)"

    def unit_points(self, laps, legs, M):
        """(xs, ys, final_state): the unit-square points of every flown leg in order."""
        total = int(sum(int(m) for m in M))
        if total == 0:
            return [], [], (self.x0, self.y0)
        xs, ys = cat_map_orbit(self.x0, self.y0, total)
        return xs, ys, (xs[-1], ys[-1])


class KeyedSource:
    """A pseudo-random function of a 256-bit secret: each point depends on (lap, leg, index)
    only. ``key_version`` 3 (new keys): ``keyed_stream_points``; 2: ``keyed_points``."""

    name = "keyed"

    def __init__(self, secret: bytes, key_version: int = NEWEST_KEY_VERSION,
                 timing: tuple[float, int] | None = None):
        _check_secret(secret)
        self.secret = secret
        # 4 and 6: an endless patrol's key (planning.key), drawing version 3's points;
        # 5: keyed timing (planning.keyed_timing), version 3's points and schedule recipe
        self.key_version = _check_key_version(key_version, (2, 3, 4, KEYED_TIMING_VERSION, 6))
        if (timing is not None) != (self.key_version == KEYED_TIMING_VERSION):
            raise MissionInputError(f"keyed timing is key-format version {KEYED_TIMING_VERSION}, "
                                    "and only it")
        #: (spread, group) of keyed timing, or None: the plan's one speed
        self.timing = None if timing is None else (float(timing[0]), int(timing[1]))

    def __repr__(self) -> str:  # never show the secret
        return "KeyedSource(...)"

    def unit_points(self, laps, legs, M):
        draw = keyed_points if self.key_version == 2 else keyed_stream_points
        xs, ys = draw(self.secret, laps, legs, M)
        return xs, ys, (float("nan"), float("nan"))

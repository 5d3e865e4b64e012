"""What the real world does to a vehicle that the schedule did not plan for: wind and a
vehicle that cannot reach the speed it is told (battery sag, grass, a heavy payload).

Deterministic: gusts come from a seeded generator advanced once per physics step, so the
same seed, mission and step give a bit-identical flight (protean-sitl ``--seed``).

- ``speed_factor`` K: the vehicle reaches only K x the speed it is commanded.
- Wind ``wind_mps`` blowing *from* ``wind_from_deg`` (compass, as weather reports give it),
  with gusts: a first-order Gauss-Markov process of standard deviation ``gust_mps`` and
  time constant ``GUST_TAU_S`` added to the mean speed. A copter is carried by the part of
  the wind its position controller has not cancelled (``COPTER_WIND_RESIDUAL``, our model:
  the controller lags the wind, it does not ignore it; the share fades as the copter slows
  to hold a point), so it drifts and its ground speed
  changes with heading (it keeps aiming at the waypoint). A rover feels drag:
  the headwind component (tail wind: negative) takes ``ROVER_DRAG_PER_MPS`` m/s off its
  speed per m/s of wind.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

GUST_TAU_S = 2.0
COPTER_WIND_RESIDUAL = 0.1
COPTER_HOLD_SPEED_MPS = 2.0  # below this ground speed the residual fades (it holds station)
ROVER_DRAG_PER_MPS = 0.1


@dataclass
class Disturbance:
    wind_mps: float = 0.0
    wind_from_deg: float = 0.0
    gust_mps: float = 0.0
    speed_factor: float = 1.0
    seed: int = 0
    _gust: float = field(default=0.0, init=False)
    _rng: random.Random = field(default_factory=random.Random, init=False, repr=False)

    def __post_init__(self):
        for name in ("wind_mps", "gust_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        if not (math.isfinite(self.speed_factor) and 0 < self.speed_factor <= 2):
            raise ValueError(f"speed factor must be in (0, 2], got {self.speed_factor!r}")
        if not math.isfinite(self.wind_from_deg):
            raise ValueError(f"wind direction must be finite, got {self.wind_from_deg!r}")
        self._rng = random.Random(self.seed)

    @property
    def active(self) -> bool:
        return self.wind_mps > 0 or self.gust_mps > 0 or self.speed_factor != 1.0

    def advance(self, dt_s: float) -> None:
        """One physics step of the gust process."""
        if self.gust_mps > 0:
            a = math.exp(-dt_s / GUST_TAU_S)
            self._gust = a * self._gust + self.gust_mps * math.sqrt(1 - a * a) * self._rng.gauss(0, 1)

    def wind_enu(self) -> tuple[float, float]:
        """The wind's velocity now (east, north), m/s: it blows *towards* from + 180 deg."""
        speed = max(0.0, self.wind_mps + self._gust)
        to = math.radians(self.wind_from_deg + 180.0)
        return speed * math.sin(to), speed * math.cos(to)

    def copter_drift_enu(self, speed_mps: float) -> tuple[float, float]:
        """The ground velocity the wind adds to a copter flying at ``speed_mps``, m/s (east,
        north): the residual share of the wind, fading to nothing as the copter slows to
        hold a point (where its position controller has the wind in hand)."""
        wx, wy = self.wind_enu()
        k = COPTER_WIND_RESIDUAL * min(1.0, speed_mps / COPTER_HOLD_SPEED_MPS)
        return k * wx, k * wy

    def rover_speed(self, want_mps: float, yaw_rad: float) -> float:
        """The speed a rover heading ``yaw_rad`` (ENU) reaches when told ``want_mps``."""
        wx, wy = self.wind_enu()
        head = -(wx * math.cos(yaw_rad) + wy * math.sin(yaw_rad))  # headwind component
        return max(0.0, want_mps * self.speed_factor - ROVER_DRAG_PER_MPS * head)

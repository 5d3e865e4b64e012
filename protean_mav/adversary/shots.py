"""What the adversary sees and how a shot is scored.

A *target* is a timed path: positions ``xy`` at times ``t_s``, linear in between (a planned
path flown at constant speed, or a flown track from protean_mav.sim), plus the waypoints the
vehicle visits and when (what a "knows the method" observer counts).

The observer samples the target at ``rate_hz`` over the last ``history_s`` before the shot
decision time t0, each sample with isotropic Gaussian noise ``sigma_m``. The shooter then
needs ``aim_s`` of sight alignment on a predicted point, fires, and the projectile needs
``flight_s`` to arrive: the prediction is for t0 + aim_s + flight_s, and the shot hits when
the vehicle is then within ``radius_m`` of the aim point.

Pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import shapely

#: Time resolution of a target's exposure (inside a danger zone), seconds.
EXPOSED_GRID_S = 0.1
#: The issue's sweep of projectile flight times, seconds.
FLIGHT_TIMES_S = (0.5, 1.0, 2.0, 4.0)


@dataclass(frozen=True)
class Observer:
    rate_hz: float = 10.0
    sigma_m: float = 0.05
    history_s: float = 4.0

    def __post_init__(self):
        if not (self.rate_hz > 0 and self.sigma_m >= 0 and self.history_s * self.rate_hz >= 2):
            raise ValueError("observer needs rate > 0, sigma >= 0 and at least 3 samples")

    @property
    def rel_t_s(self) -> np.ndarray:
        """Sample times relative to t0 (the last one is t0 itself)."""
        n = int(round(self.history_s * self.rate_hz))
        return (np.arange(n + 1) - n) / self.rate_hz


@dataclass(frozen=True)
class Shooter:
    aim_s: float = 1.0
    radius_m: float = 0.5
    flight_times_s: tuple[float, ...] = FLIGHT_TIMES_S

    def __post_init__(self):
        if not (self.aim_s >= 0 and self.radius_m > 0 and self.flight_times_s
                and all(t > 0 for t in self.flight_times_s)):
            raise ValueError("shooter needs aim >= 0, radius > 0 and positive flight times")

    @property
    def horizons_s(self) -> np.ndarray:
        return self.aim_s + np.asarray(self.flight_times_s, dtype=float)


@dataclass(frozen=True)
class Target:
    """A timed path to shoot at, and what is public about how it was made."""

    name: str  # "reference", "awg-catmap", "awg-keyed", "fto", "hybrid", "random-walk"
    flown: bool  # a flown track (protean_mav.sim) rather than the planned path
    t_s: np.ndarray  # (T,) increasing
    xy: np.ndarray  # (T, 2)
    # Waypoints visited, in order, with the time each was reached (for "knows the method"):
    # on a planned path the waypoint itself, on a flown track the track's position when the
    # vehicle reached it (what an observer sees; within the acceptance radius of the plan).
    wp_xy: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    wp_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    wp_lap: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    wp_leg: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    wp_index: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))  # 0: ref
    # Times (on a grid of EXPOSED_GRID_S) at which the vehicle is inside a danger zone, where
    # the adversary is; None: exposed all the time (a mission without danger zones).
    exposed_t_s: np.ndarray | None = None

    def at(self, t_s) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        return np.stack([np.interp(t, self.t_s, self.xy[:, 0]),
                         np.interp(t, self.t_s, self.xy[:, 1])], -1)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    def exposed_in(self, zone) -> Target:
        """This target with its exposure to ``zone`` (a shapely geometry, or None)."""

        if zone is None:
            return self

        grid = np.arange(float(self.t_s[0]), float(self.t_s[-1]), EXPOSED_GRID_S)
        p = self.at(grid)
        return replace(self, exposed_t_s=grid[shapely.contains_xy(zone, p[:, 0], p[:, 1])])


def draw_shots(target: Target, observer: Observer, shooter: Shooter, n: int, rng):
    """n shot decision times t0, the noisy observations (n, S, 2) before each, the true
    positions (n, F, 2) at each arrival time, and the observation noise of the visited
    waypoints (n, 2, 2) for the last two of them."""
    lo = float(target.t_s[0]) + observer.history_s
    hi = float(target.t_s[-1]) - float(shooter.horizons_s.max())
    if hi <= lo:
        raise ValueError(f"target {target.name} is too short for this observer and shooter")
    if target.exposed_t_s is None:
        t0 = lo + (hi - lo) * rng.random(n)
    else:  # uniform over the exposed time: a grid cell at random, then uniform in it
        cells = target.exposed_t_s[(target.exposed_t_s >= lo) & (target.exposed_t_s < hi)]
        if len(cells) == 0:
            raise ValueError(f"target {target.name} never enters the zone where shots are taken")
        t0 = cells[rng.integers(0, len(cells), n)] + EXPOSED_GRID_S * rng.random(n)
    rel = observer.rel_t_s
    obs = target.at(t0[:, None] + rel[None, :])
    obs = obs + rng.normal(0.0, observer.sigma_m, size=obs.shape)
    truth = target.at(t0[:, None] + shooter.horizons_s[None, :])
    wp_noise = rng.normal(0.0, observer.sigma_m, size=(n, 2, 2))
    return t0, obs, truth, wp_noise


def wilson_interval(hits: int, n: int, z: float = 2.5758293035489004) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (z = 2.576: 99 %)."""
    if n <= 0:
        return (float("nan"), float("nan"))
    p = hits / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, float(c - h)), min(1.0, float(c + h)))

"""Unpredictability metrics of Sec. 5.1: MAE (eq. 11), ANDC, MAA (eq. 12) and RA.

The paper is loose about angles, so both readings are implemented:

- ``"orientation"``: theta_k is the angle of segment k's *line* with the x-axis, in
  (-pi/2, pi/2] (atan, as the paper's AWG uses), and a change |theta_{k+1} - theta_k| is
  taken modulo pi into [0, pi/2]. For directions spread uniformly this averages pi/4 =
  0.7854, which is what the paper reports (0.7815 for case 1, 0.7854 for case 2): this is
  the reading that reproduces the paper, and the default of ``maa``.
- ``"heading"``: theta_k is the direction of travel, atan2, in (-pi, pi], and a change is
  the turn wrapped into [0, pi]. This is what RA's (-pi, pi] speaks of: turns of either
  sign up to a full reversal, i.e. the "go-backward" segments.

All functions take (K, 2) point arrays in metres; none does I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ANGLE_MODES = ("orientation", "heading")
_EPS_RAD = 1e-9


def _cumlen(path: np.ndarray) -> np.ndarray:
    seg = np.hypot(*np.diff(path, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def points_at_fractions(path, fractions) -> np.ndarray:
    """Points of a polyline at the given fractions of its length (0 = start, 1 = end)."""
    path = np.asarray(path, dtype=float)
    s = _cumlen(path)
    target = np.asarray(fractions, dtype=float) * s[-1]
    x = np.interp(target, s, path[:, 0])
    y = np.interp(target, s, path[:, 1])
    return np.column_stack([x, y])


def mae(reference, altered, L: int) -> float:
    """Mean absolute error, eq. (11): mean distance between L corresponding points.

    P*_l are L equally spaced points on the reference path and P'_l the points dividing
    the altered path in the same length ratio, l = 1..L (fractions l/L).
    """
    if L < 1:
        raise ValueError("L must be >= 1")
    f = np.arange(1, L + 1) / L
    d = points_at_fractions(reference, f) - points_at_fractions(altered, f)
    return float(np.hypot(d[:, 0], d[:, 1]).mean())  # eq. (11)


def segment_angles(path, mode: str = "orientation") -> np.ndarray:
    """theta_k of every non-degenerate segment (see the module docstring for ``mode``)."""
    d = np.diff(np.asarray(path, dtype=float), axis=0)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 0]
    if mode == "heading":
        return np.arctan2(d[:, 1], d[:, 0])
    if mode == "orientation":
        with np.errstate(divide="ignore"):
            th = np.arctan(d[:, 1] / d[:, 0])
        return np.where(d[:, 0] == 0, math.pi / 2, th)  # vertical lines: pi/2
    raise ValueError(f"angle mode must be one of {ANGLE_MODES}, got {mode!r}")


def direction_changes(path, mode: str = "heading") -> np.ndarray:
    """Signed changes theta_{k+1} - theta_k, wrapped to (-pi, pi] (heading) or
    (-pi/2, pi/2] (orientation)."""
    th = segment_angles(path, mode)
    period = 2 * math.pi if mode == "heading" else math.pi
    dth = np.diff(th)
    return -((-dth + period / 2) % period - period / 2)


def maa(path, mode: str = "orientation") -> float:
    """Mean absolute angle of direction changes, eq. (12)."""
    dth = direction_changes(path, mode)
    return float(np.abs(dth).mean()) if dth.size else 0.0  # eq. (12)


def andc(path, duration_s: float) -> float:
    """Average number of direction changes per second over ``duration_s``."""
    n = int(np.count_nonzero(np.abs(direction_changes(path, "heading")) > _EPS_RAD))
    return n / duration_s


def angle_range(path, mode: str = "heading") -> tuple[float, float]:
    """RA: the smallest and largest signed direction change observed."""
    dth = direction_changes(path, mode)
    if dth.size == 0:
        return (0.0, 0.0)
    return float(dth.min()), float(dth.max())


def describe_range(lo: float, hi: float) -> str:
    """An observed RA as multiples of pi with two decimals, e.g. '[-0.99pi, +1.00pi]'.
    (The paper writes the theoretical ranges, '(-pi, pi]' or '[-pi/2, pi/2]'; this is the
    observed one, to be read beside them.)"""

    def frac(v: float) -> str:
        return f"{v / math.pi:+.2f}pi"

    return f"[{frac(lo)}, {frac(hi)}]"


@dataclass(frozen=True)
class Metrics:
    mae_m: float
    L: int
    andc_per_s: float
    maa_rad: float
    maa_heading_rad: float
    ra_rad: tuple[float, float]

    def as_dict(self) -> dict:
        return {
            "mae_m": self.mae_m,
            "L": self.L,
            "andc_per_s": self.andc_per_s,
            "maa_rad": self.maa_rad,
            "maa_heading_rad": self.maa_heading_rad,
            "ra_rad": list(self.ra_rad),
            "ra": describe_range(*self.ra_rad),
        }


def plan_metrics(plan, points_per_lap: int = 120) -> Metrics:
    """All four metrics of a Plan; MAE with ``points_per_lap`` points per lap (paper: 120)."""
    L = points_per_lap * plan.laps
    return Metrics(
        mae_m=mae(plan.reference_path, plan.path, L),
        L=L,
        andc_per_s=andc(plan.path, plan.duration_s),
        maa_rad=maa(plan.path, "orientation"),
        maa_heading_rad=maa(plan.path, "heading"),
        ra_rad=angle_range(plan.path, "heading"),
    )


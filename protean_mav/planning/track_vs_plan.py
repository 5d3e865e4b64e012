"""Compare a flown track with its plan: were the reference waypoints reached in order, and
how far was the vehicle from where ally replay said it would be?

Used by the end-to-end test and `make demo`; pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def motion_start_s(t_s: np.ndarray, speed_mps: np.ndarray, alt_m=None) -> float:
    """Clock origin of a vehicle track: the last sample at rest before it first moves (the
    start was acknowledged within one sample of it). With ``alt_m``, climbing counts as
    moving (a copter's mission begins with a vertical take-off)."""
    moving_mask = np.asarray(speed_mps) > 0
    if alt_m is not None:
        alt = np.asarray(alt_m, dtype=float)
        moving_mask |= np.abs(alt - alt[0]) > 0.005
    moving = np.flatnonzero(moving_mask)
    if moving.size == 0:
        raise ValueError("the vehicle never moved")
    return float(t_s[moving[0] - 1] if moving[0] > 0 else t_s[0])


def reference_misses(ref_xy: np.ndarray, x: np.ndarray, y: np.ndarray, radius_m: float) -> list:
    """Reference waypoints (in order) the track did not pass within ``radius_m`` of:
    a list of (index, closest distance in metres). Empty when all were reached in order."""
    k = 0
    misses = []
    for i, (px, py) in enumerate(np.asarray(ref_xy)):
        d = np.hypot(x[k:] - px, y[k:] - py)
        j = int(np.argmin(d))
        if d[j] > radius_m:
            misses.append((i, float(d[j])))
        k += j
    return misses


@dataclass(frozen=True)
class ReplayError:
    n: int
    median_m: float
    p95_m: float
    max_m: float
    flown_s: float
    predicted_s: float
    within_0_5_m: float = float("nan")  # fraction of the samples within 0.5 m of the replay

    def __str__(self) -> str:
        return (f"replay error over {self.n} track samples: median {self.median_m:.3f} m, "
                f"p95 {self.p95_m:.3f} m, max {self.max_m:.3f} m "
                f"(flown {self.flown_s:.1f} s, predicted {self.predicted_s:.1f} s)")


def replay_error(replay, frame, t_s, lat, lon, speed_mps, from_s: float = 0.0,
                 alt_m=None) -> ReplayError:
    """Distance between each track sample and the replay's prediction at the same time,
    over the mission (from the start, or ``from_s`` seconds after it, to the predicted end;
    a vehicle parked after its mission says nothing more about the prediction)."""
    t_s = np.asarray(t_s, dtype=float)
    t0 = motion_start_s(t_s, speed_mps, alt_m)
    after = (t_s >= t0 + from_s) & (t_s - t0 <= replay.duration_s)
    x, y = frame.to_enu(np.asarray(lon)[after], np.asarray(lat)[after])
    pred = replay.positions(t_s[after] - t0)
    px, py = frame.to_enu(pred[:, 1], pred[:, 0])
    err = np.hypot(px - x, py - y)
    return ReplayError(int(after.sum()), float(np.median(err)), float(np.percentile(err, 95)),
                       float(err.max()), _flown_s(t_s, speed_mps, t0), float(replay.duration_s),
                       float(np.mean(err <= 0.5)))


def _flown_s(t_s: np.ndarray, speed_mps, t0: float) -> float:
    """Time from the start to the last sample in motion."""
    moving = np.flatnonzero(np.asarray(speed_mps) > 0)
    return float(t_s[moving[-1]] - t0)

"""A timed polyline: positions linear in time between samples (the constant-speed plan, a
stepped track), the first before them, the last after. Shared by the replay and the
endless timetable."""

from __future__ import annotations

import numpy as np


class Polyline:
    """A timed polyline (the constant-speed plan or a stepped track): positions linear in
    time between its samples, the first before them, the last after."""

    def __init__(self, t_s: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray):
        self.t_s, self.x, self.y, self.z = t_s, x, y, z

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def enu_at(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t_s, dtype=float)
        return (np.interp(t, self.t_s, self.x), np.interp(t, self.t_s, self.y),
                np.interp(t, self.t_s, self.z))

    def knots(self, lo_s: float, hi_s: float) -> np.ndarray:
        return self.t_s[(self.t_s > lo_s) & (self.t_s < hi_s)]

"""A copter's kinematic flight of a lap, compiled: ``simulate_items`` (sim/simulate.py) for
the missions the endless patrol's lap flight makes, by ``sim/_copter_kernel.c``.

A copter lap of the campus patrol is ~30,000 physics steps, and ``LapFlight.solve`` flies it
3-14 times (one flight per trial speed): 7-13 us a step in Python, 0.7-4 s of CPU a lap,
which the endless patrol spent inside its message loop (BENCHMARKS.md, "Copter lap
planning"). The kernel takes the same steps in C, the same float operations in the same
order (``math.hypot`` asked of Python, as sim/_rover_kernel.c does), so it returns the
track the Python follower flies bit for bit (tests/test_copter_kernel.py); where it is not
built, or for any other mission, the caller steps the Python follower. The Python follower
stays the specification.

Covered: a copter from rest at the origin, DO_CHANGE_SPEED and NAV_WAYPOINTs with a
position, an altitude and no hold (what ``lap_flight.lap_items`` makes), the straight-line
navigator, no disturbance. Left out because nothing of the track depends on them: the yaw
(the copter's heading follows its course; no step reads it) and the speed column of
``Track`` (the lap keeps t, x, y, z). The step's test of the velocity change against
``max_accel * dt`` compares squares first and asks for the norm only when the change may
be the larger (below ``(1 - 1e-9) dv^2`` the norm is below dv whatever its rounding).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from ..mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT
from .events import ReachedEvent
from .kinematics import COPTER, VehicleLimits
from .targets import Target

_kernel: ModuleType | None
try:  # the compiled kernel (sim/_copter_kernel.c), built by `pip install`; optional
    from . import _copter_kernel as _kernel
except ImportError:  # not built (no C compiler): the caller steps the Python follower
    _kernel = None

_T_WAYPOINT, _T_SPEED, _T_OTHER = 0, 1, 2


@dataclass(frozen=True)
class CopterTrack:
    """The flown track (every physics step, ENU metres, simulated seconds), its reached
    events in order, and whether the mission ended within ``max_steps``: the parts of
    ``simulate.Track`` a lap reads."""

    t_s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    events: tuple[ReachedEvent, ...]
    finished: bool


def _code(t: Target) -> int:
    if t.command == MAV_CMD_DO_CHANGE_SPEED:
        return _T_SPEED
    if (t.command == MAV_CMD_NAV_WAYPOINT and t.has_xy and not math.isnan(t.z)
            and t.hold_s == 0.0):
        return _T_WAYPOINT
    return _T_OTHER


def fly_copter(targets: Sequence[Target], limits: VehicleLimits, dt_s: float, *,
               acceptance_radius_m: float, cruise_speed_mps: float | None, max_steps: int,
               start_seq: int = 1) -> CopterTrack | None:
    """The track ``simulate_items`` flies for these targets (from rest at the origin,
    ``start_seq`` the first index flown, every item's own radius): None when the kernel is
    not built, the vehicle is not a copter, or the mission has items it does not cover."""
    if _kernel is None or limits.kind != COPTER:
        return None
    if not (math.isfinite(acceptance_radius_m) and acceptance_radius_m > 0):
        return None  # the follower's own error says why
    targets = list(targets)
    f64 = np.float64
    codes = np.array([_code(t) for t in targets], dtype=np.int8)
    cols = [np.array([getattr(t, a) for t in targets], dtype=f64)
            for a in ("x", "y", "z", "radius_m", "speed_mps")]
    top = limits.max_speed_mps
    cruise = min(top, cruise_speed_mps or top)  # WpnavSpeed._init_speed
    out = _kernel.fly(codes.tobytes(), *(c.tobytes() for c in cols), float(dt_s),
                      limits.max_accel_mps2, top, limits.max_climb_mps, limits.max_descent_mps,
                      limits.max_vert_accel_mps2, float(acceptance_radius_m), float(cruise),
                      int(max_steps), int(start_seq), math.hypot)
    if out is None:
        return None
    finished, t, x, y, z, ev_i, ev_t = out
    idx = np.frombuffer(ev_i, dtype=np.int64)
    times = np.frombuffer(ev_t, dtype=f64)
    events = tuple(ReachedEvent(targets[int(i)].seq, float(s), "reached")
                   for i, s in zip(idx, times))
    t_s, xs, ys, zs = (np.frombuffer(b, dtype=f64) for b in (t, x, y, z))
    return CopterTrack(t_s, xs, ys, zs, events, bool(finished))

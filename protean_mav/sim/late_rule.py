"""The paper's rule for additional waypoints inside *unknown* obstacles (Sec. 4 and 5.2): "an
additional waypoint is left aside if it is not reached in a given time (e.g., two times
higher than the time to reach it in an environment without obstacles)".

``LateWaypointRule`` applies it to a ``MissionFollower`` flown with an obstacle-avoiding
navigator (protean-sitl ``--world``): when a waypoint becomes the target, its obstacle-free
time is its straight-line distance from where the vehicle is then, at the cruise speed, plus
the time to reach that speed from rest (``cruise / max_accel``, as ``sim.offline`` counts
it), plus, for a rover, the time to turn to face it at its yaw-rate limit; a waypoint still
not reached after ``factor`` times that (counted in flown steps) is given up. Reference
waypoints (the route's vertices and its danger-zone crossings, given as ``reference_xy``)
are never given up by this rule: the paper keeps them (the navigator may still call one
unreachable).

Without the rule a waypoint walled into an unknown block is only given up once TangentBug
has gone once round the block (a 3 x 3 m block: 15-20 s per waypoint at 0.7 m/s, against
about 1 s of plan), which is what kept scene_large's mission from finishing on the SITL.
"""

from __future__ import annotations

import math

import numpy as np

from ..mission.mavlink_enums import MAV_CMD_NAV_WAYPOINT

#: A mission item's position is stored in 1e-7 degree (about 1.1 cm): an item within this
#: of a reference point is that reference point.
REFERENCE_TOL_M = 0.03


class LateWaypointRule:
    """Sec. 4's time limit for additional waypoints; see the module docstring.

    ``reference_xy``: (N, 2) ENU metres of the points never given up. ``factor``: the
    paper's "two times". ``max_accel_mps2``: the vehicle's, for the start-up time.
    """

    def __init__(self, reference_xy, *, factor: float = 2.0, max_accel_mps2: float = 1.0):
        if not (math.isfinite(factor) and factor > 1.0):
            raise ValueError(f"the time factor must be a number above 1, got {factor!r}")
        if not (math.isfinite(max_accel_mps2) and max_accel_mps2 > 0):
            raise ValueError("max_accel_mps2 must be a positive number")
        self.reference_xy = np.asarray(reference_xy, dtype=float).reshape(-1, 2)
        self.factor = float(factor)
        self.max_accel_mps2 = float(max_accel_mps2)
        self._seq = -1
        self._elapsed_s = 0.0
        self._budget_s = math.inf

    def is_reference(self, x: float, y: float) -> bool:
        if not len(self.reference_xy):
            return False
        d = np.hypot(self.reference_xy[:, 0] - x, self.reference_xy[:, 1] - y)
        return bool(d.min() <= REFERENCE_TOL_M)

    def late(self, follower, dt_s: float) -> bool:
        """True when the follower's current waypoint is an additional one whose time is up
        (the caller gives it up: ``follower.skip_current()``). Call it after every flown
        step of ``dt_s``: only flown time counts (a vehicle paused out of AUTO is not late)."""
        if follower.finished:
            return False
        seq = follower.current_seq
        if seq != self._seq:  # a new target: start its obstacle-free clock
            self._seq = seq
            self._elapsed_s = 0.0
            self._budget_s = math.inf
            tgt = follower.active_target
            if (tgt is not None and tgt.command == MAV_CMD_NAV_WAYPOINT and tgt.has_xy
                    and not self.is_reference(tgt.x, tgt.y)):
                s = follower.mover.state
                v = max(follower.cruise_mps, 1e-3)
                dx, dy = tgt.x - s.x, tgt.y - s.y
                free_s = math.hypot(dx, dy) / v + v / self.max_accel_mps2
                lim = follower.mover.limits
                if not follower.mover.is_copter:  # a rover first turns to face it
                    err = (math.atan2(dy, dx) - s.yaw_rad + math.pi) % (2 * math.pi) - math.pi
                    free_s += abs(err) / math.radians(lim.max_yaw_rate_dps)
                self._budget_s = self.factor * free_s
            return False
        self._elapsed_s += dt_s
        return self._elapsed_s >= self._budget_s

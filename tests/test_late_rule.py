"""The paper's Sec. 4 time rule as protean-sitl --world applies it (sim/late_rule.py): an
additional waypoint is late after 2x its obstacle-free time of *flown* steps; a reference
waypoint never is."""

from __future__ import annotations

import numpy as np
import pytest

from protean_mav.sim.follower import MissionFollower, Mover
from protean_mav.sim.kinematics import VehicleLimits
from protean_mav.sim.late_rule import LateWaypointRule
from protean_mav.sim.targets import targets_from_xy

DT = 0.02


def _follower(goal_xy) -> MissionFollower:
    wp = np.array([(0.0, 0.0), goal_xy])
    return MissionFollower(targets_from_xy(wp), Mover(VehicleLimits.default("rover")),
                           start_seq=1, cruise_speed_mps=1.0)


def _steps_until_late(rule: LateWaypointRule, f: MissionFollower, most: int) -> int | None:
    for k in range(most):
        if rule.late(f, DT):
            return k
    return None


def test_additional_waypoint_is_late_after_twice_its_free_time_of_flown_steps():
    f = _follower((5.0, 0.0))
    rule = LateWaypointRule([(0.0, 0.0), (9.0, 9.0)], max_accel_mps2=1.0)
    # 2 x (5 m / 1 m/s + 1 m/s / 1 m/s^2) = 12 s = 600 steps after the first call
    f.t_s += 1000.0  # the follower's clock (a pause out of AUTO) does not count
    k = _steps_until_late(rule, f, 700)
    assert k == pytest.approx(600, abs=1)


def test_reference_waypoint_is_never_late():
    f = _follower((9.0, 9.0))
    rule = LateWaypointRule([(0.0, 0.0), (9.0, 9.0 + 0.02)], max_accel_mps2=1.0)
    assert _steps_until_late(rule, f, 5000) is None


def test_bad_factor_is_refused():
    with pytest.raises(ValueError):
        LateWaypointRule([(0.0, 0.0)], factor=1.0)

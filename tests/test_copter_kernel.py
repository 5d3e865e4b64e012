"""The compiled copter flight (sim/_copter_kernel.c via sim/copter_kernel.py) against the
Python follower it compiles (simulate_items): the same track, every float bit for bit, and
None for what it does not fly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protean_mav.mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT
from protean_mav.sim import copter_kernel
from protean_mav.sim.follower import MissionFollower, Mover
from protean_mav.sim.kinematics import VehicleLimits
from protean_mav.sim.simulate import fly_follower
from protean_mav.sim.targets import Target

pytestmark = pytest.mark.skipif(copter_kernel._kernel is None,
                                reason="the copter kernel is not built (no C compiler)")


def zigzag(rng, n: int, *, speeds=(), radius_every: int = 0, z_m: float = 10.0) -> list[Target]:
    """Home, then n waypoints a few metres apart (sharp and shallow turns, some within one
    acceptance radius of the next), with DO_CHANGE_SPEED items at the given indices."""
    out = [Target(0, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0)]
    p = np.zeros(2)
    for k in range(n):
        if k in speeds:
            out.append(Target(len(out), MAV_CMD_DO_CHANGE_SPEED, speed_mps=float(speeds[k])))
        p = p + rng.normal(0.0, 4.0, 2) + (3.0, 0.0)
        radius = 0.3 if radius_every and k % radius_every == 0 else 0.0
        out.append(Target(len(out), MAV_CMD_NAV_WAYPOINT, float(p[0]), float(p[1]),
                          z_m + float(rng.normal(0.0, 0.5)), radius_m=radius))
    return out


def python_flight(targets, limits, dt, radius, cruise, max_steps):
    follower = MissionFollower(targets, Mover(limits), acceptance_radius_m=radius,
                               cruise_speed_mps=cruise, start_seq=1)
    return fly_follower(follower, dt, max_steps=max_steps)


CASES = [
    # (seed, waypoints, speed items {index: m/s}, radius m, cruise m/s, limits)
    (1, 60, {0: 1.1, 30: 2.5}, 0.8, 1.0, VehicleLimits.default("copter")),
    (2, 40, {}, 0.6, None, VehicleLimits("copter", max_speed_mps=4.0, max_accel_mps2=2.5)),
    (3, 50, {10: 6.0, 11: 0.7, 40: -1.0}, 1.5, 3.0,
     VehicleLimits("copter", max_speed_mps=4.0, max_accel_mps2=1.0, max_climb_mps=1.0)),
    (4, 30, {0: 9.0}, 0.3, 2.0, VehicleLimits.default("copter")),
]


@pytest.mark.parametrize("seed,n,speeds,radius,cruise,limits", CASES)
def test_kernel_flies_the_python_followers_track_bit_for_bit(seed, n, speeds, radius, cruise,
                                                              limits):
    rng = np.random.default_rng(seed)
    targets = zigzag(rng, n, speeds=speeds, radius_every=7 if seed % 2 else 0)
    dt, max_steps = 0.02, 200_000
    want = python_flight(targets, limits, dt, radius, cruise, max_steps)
    got = copter_kernel.fly_copter(targets, limits, dt, acceptance_radius_m=radius,
                                   cruise_speed_mps=cruise, max_steps=max_steps)
    assert got is not None and want.finished and got.finished
    for a in ("t_s", "x", "y", "z"):
        assert np.array_equal(getattr(got, a), getattr(want, a)), a
    assert got.events == want.events
    assert len(want.t_s) > 1000  # a flight of many steps, not a trivial one


def test_kernel_stops_at_max_steps_unfinished_as_the_follower_does():
    rng = np.random.default_rng(5)
    targets = zigzag(rng, 20)
    lim = VehicleLimits.default("copter")
    want = python_flight(targets, lim, 0.02, 0.8, 1.0, 700)
    got = copter_kernel.fly_copter(targets, lim, 0.02, acceptance_radius_m=0.8,
                                   cruise_speed_mps=1.0, max_steps=700)
    assert got is not None and not got.finished and not want.finished
    assert np.array_equal(got.x, want.x) and got.events == want.events


@pytest.mark.parametrize("change", ["hold", "no_altitude", "rover", "other_command"])
def test_kernel_leaves_what_it_does_not_fly_to_the_python_follower(change):
    rng = np.random.default_rng(6)
    targets = zigzag(rng, 5)
    lim = VehicleLimits.default("copter")
    t = targets[3]
    if change == "hold":
        targets[3] = Target(t.seq, t.command, t.x, t.y, t.z, hold_s=2.0)
    elif change == "no_altitude":
        targets[3] = Target(t.seq, t.command, t.x, t.y, math.nan)
    elif change == "other_command":
        targets[3] = Target(t.seq, 17, t.x, t.y, t.z)  # NAV_LOITER_UNLIM
    else:
        lim = VehicleLimits.default("rover")
    assert copter_kernel.fly_copter(targets, lim, 0.02, acceptance_radius_m=0.8,
                                    cruise_speed_mps=1.0, max_steps=10_000) is None

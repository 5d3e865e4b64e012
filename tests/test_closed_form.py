"""The rover's schedule per segment (sim.closed_form, key-format version 3) against the
stepped follower it replaces (sim.simulate.simulate_items, the SITL's own code path): the
same waypoints reached at the same physics steps, positions equal to float rounding."""

from __future__ import annotations

import numpy as np
import pytest

from protean_mav.mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT
from protean_mav.sim.closed_form import PiecewiseTrack, schedule_rover
from protean_mav.sim.kinematics import ROVER, VehicleLimits
from protean_mav.sim.simulate import simulate_items
from protean_mav.sim.targets import Target, targets_from_xy

DT = 0.02


def zigzag(rng, n: int, spacing_m: float) -> np.ndarray:
    """A random zig-zag along +x: the kind of path AWG makes (sharp turns, go-backs)."""
    x = np.cumsum(rng.uniform(0.2, 1.0, n)) * spacing_m
    y = rng.uniform(-1.0, 1.0, n) * spacing_m
    jump = rng.random(n) < 0.1  # now and then a long straight leg
    x = x + np.cumsum(jump * rng.uniform(10.0, 40.0, n))
    return np.column_stack([x, y])


def fly_both(wps, lim, radius_m, cruise_mps, speed_change=None):
    targets = targets_from_xy(wps)
    if speed_change is not None:  # a DO_CHANGE_SPEED in the middle, as the time-keeper sends
        k, speed = speed_change
        targets = [*targets[:k], Target(-1, MAV_CMD_DO_CHANGE_SPEED, speed_mps=speed),
                   *targets[k:]]
        targets = [Target(i, t.command, t.x, t.y, t.z, t.radius_m, t.hold_s, t.speed_mps)
                   for i, t in enumerate(targets)]
    stepped = simulate_items(np.array([[t.x, t.y] for t in targets if t.has_xy]), lim, DT,
                             acceptance_radius_m=radius_m, cruise_speed_mps=cruise_mps) \
        if speed_change is None else None
    if speed_change is not None:
        from protean_mav.sim.follower import MissionFollower, Mover
        from protean_mav.sim.simulate import fly_follower

        f = MissionFollower(targets, Mover(lim), acceptance_radius_m=radius_m,
                            cruise_speed_mps=cruise_mps, start_seq=0)
        stepped = fly_follower(f, DT, max_steps=10 ** 7)
    closed = schedule_rover(targets, lim, DT, acceptance_radius_m=radius_m,
                            cruise_speed_mps=cruise_mps, max_steps=10 ** 7, start_seq=0)
    assert isinstance(closed, PiecewiseTrack)
    return stepped, closed


def assert_same(stepped, closed):
    assert stepped.finished and closed.finished
    assert [e.seq for e in closed.events] == [e.seq for e in stepped.events]
    reach_steps = np.rint(np.array([e.t_s for e in stepped.events]) / DT).astype(int)
    assert np.array_equal(np.rint(np.array([e.t_s for e in closed.events]) / DT).astype(int),
                          reach_steps)
    assert closed.n_steps == len(stepped.t_s) - 1
    k = np.arange(closed.n_steps + 1)
    x, y = closed.xy_at_step(k)
    err = np.hypot(x - stepped.x, y - stepped.y)
    assert err.max() < 1e-8, err.max()
    # between steps the replay interpolates linearly, as np.interp over the stepped track
    t = np.linspace(-1.0, closed.duration_s + 1.0, 997)
    ex, ey, ez = closed.enu_at(t)
    assert np.abs(ex - np.interp(t, stepped.t_s, stepped.x)).max() < 1e-8
    assert np.abs(ey - np.interp(t, stepped.t_s, stepped.y)).max() < 1e-8
    assert not ez.any()


@pytest.mark.parametrize("seed, spacing, radius, cruise, accel, yaw_rate", [
    (1, 3.0, 0.5, 3.9, 1.0, 120.0),   # the 12 km lap's numbers: zig-zag 3-7 m, 0.5 m radius
    (2, 1.5, 0.5, 1.2, 1.0, 120.0),   # the yard patrol's
    (3, 6.0, 2.0, 5.0, 2.0, 90.0),    # ArduPilot's 2 m WP_RADIUS, a quicker rover
    (4, 2.0, 0.3, 2.5, 0.5, 45.0),    # sluggish: long turns at the rate limit, pivots
    (5, 8.0, 1.0, 4.5, 3.0, 200.0),
])
def test_closed_form_reaches_every_waypoint_at_the_stepped_followers_step(
        seed, spacing, radius, cruise, accel, yaw_rate):
    rng = np.random.default_rng(seed)
    lim = VehicleLimits(kind=ROVER, max_speed_mps=5.0, max_accel_mps2=accel,
                        max_yaw_rate_dps=yaw_rate)
    stepped, closed = fly_both(zigzag(rng, 150, spacing), lim, radius, cruise)
    assert_same(stepped, closed)
    # most steps are in closed form, not taken and stored one by one (the rest: tracking
    # the braking curve, the step that changes the rule; about 2 % on the 12 km lap)
    assert len(closed.px) < 0.3 * closed.n_steps


def test_a_speed_change_mid_mission_is_followed_as_the_stepped_follower_does():
    rng = np.random.default_rng(7)
    lim = VehicleLimits.default(ROVER)
    for change in ((40, 1.5), (40, 4.8)):  # slower (braking above cruise), then faster
        stepped, closed = fly_both(zigzag(rng, 80, 4.0), lim, 0.5, 3.0, speed_change=change)
        assert_same(stepped, closed)


def test_missions_the_closed_form_does_not_cover_are_left_to_the_stepped_follower():
    lim = VehicleLimits.default(ROVER)
    hold = [Target(0, MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 0.0, hold_s=2.0)]
    assert schedule_rover(hold, lim, DT, acceptance_radius_m=0.5, cruise_speed_mps=2.0,
                          max_steps=10 ** 5, start_seq=0) is None
    copter = VehicleLimits.default("copter")
    assert schedule_rover(targets_from_xy([[5.0, 0.0]]), copter, DT, acceptance_radius_m=0.5,
                          cruise_speed_mps=2.0, max_steps=10 ** 5, start_seq=0) is None
    # out of steps: not finished, as simulate_items at tmax_s
    short = schedule_rover(targets_from_xy([[500.0, 0.0]]), lim, DT, acceptance_radius_m=0.5,
                           cruise_speed_mps=2.0, max_steps=100, start_seq=0)
    assert short is not None and not short.finished and short.n_steps == 100


def _python_and_compiled(monkeypatch, targets, lim, **kw):
    """The flight by the Python closed form and by the compiled kernel."""
    from protean_mav.sim import closed_form

    assert closed_form._kernel is not None, "the compiled kernel is built by `make install`"
    compiled = schedule_rover(targets, lim, DT, **kw)
    with monkeypatch.context() as m:
        m.setattr(closed_form, "_kernel", None)
        python = schedule_rover(targets, lim, DT, **kw)
    return python, compiled


def test_the_compiled_kernel_gives_the_python_closed_forms_track_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(11)
    cases = [(VehicleLimits(kind=ROVER, max_speed_mps=5.0, max_accel_mps2=accel,
                            max_yaw_rate_dps=yaw), zigzag(rng, 120, spacing), radius, cruise)
             for spacing, radius, cruise, accel, yaw in [
                 (3.0, 0.5, 3.9, 1.0, 120.0), (2.0, 0.3, 2.5, 0.5, 45.0),
                 (6.0, 2.0, 5.0, 2.0, 90.0), (8.0, 1.0, 4.5, 3.0, 200.0)]]
    for lim, wps, radius, cruise in cases:
        targets = targets_from_xy(wps)
        # speed changes (slower, faster, invalid) and a waypoint with its own radius
        targets[30:30] = [Target(-1, MAV_CMD_DO_CHANGE_SPEED, speed_mps=1.5)]
        targets[70:70] = [Target(-1, MAV_CMD_DO_CHANGE_SPEED, speed_mps=9.0),
                          Target(-1, MAV_CMD_DO_CHANGE_SPEED, speed_mps=-1.0)]
        targets[90] = Target(90, MAV_CMD_NAV_WAYPOINT, targets[90].x, targets[90].y, 0.0,
                             radius_m=1.5)
        targets = [Target(i, t.command, t.x, t.y, t.z, t.radius_m, t.hold_s, t.speed_mps)
                   for i, t in enumerate(targets)]
        for max_steps in (10 ** 7, 4321):  # finished, and out of steps mid-segment
            python, compiled = _python_and_compiled(
                monkeypatch, targets, lim, acceptance_radius_m=radius, cruise_speed_mps=cruise,
                max_steps=max_steps, start_seq=0)
            assert python is not None and compiled is not None
            assert (compiled.n_steps, compiled.finished) == (python.n_steps, python.finished)
            assert compiled.events == python.events
            for name in PiecewiseTrack.ARRAYS:
                a, b = getattr(python, name), getattr(compiled, name)
                assert a.dtype == b.dtype and a.shape == b.shape, name
                assert a.tobytes() == b.tobytes(), name
    # a mission it does not cover (a hold) is None from both, as soon as the hold is met
    lim = cases[0][0]
    held = [*targets_from_xy([[5.0, 0.0]]), Target(1, MAV_CMD_NAV_WAYPOINT, 9.0, 0.0, hold_s=2.0)]
    for start in (0, 1):
        assert _python_and_compiled(monkeypatch, held, lim, acceptance_radius_m=0.5,
                                    cruise_speed_mps=2.0, max_steps=10 ** 5,
                                    start_seq=start) == (None, None)

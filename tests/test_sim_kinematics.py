"""protean_mav.sim: deterministic kinematics and the mission follower (no network)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
)
from protean_mav.sim.kinematics import COPTER, ROVER, VehicleLimits
from protean_mav.sim.simulate import simulate_items

SQUARE = np.array([[50.0, 0.0], [50.0, 50.0], [0.0, 50.0], [0.0, 0.0]])


def _item(seq, frame, cmd, e=None, n=None, z=0.0, p1=0.0, p2=0.0):
    fr = LocalFrame(8.5, 47.4)
    x = y = 0
    if e is not None:
        lon, lat = fr.to_lonlat(e, n)
        x, y = deg_to_e7(float(lat)), deg_to_e7(float(lon))
    return MissionItem(seq, frame, cmd, param1=p1, param2=p2, x=x, y=y, z=z)


def test_bit_identical_runs():
    for kind in (ROVER, COPTER):
        a = simulate_items(SQUARE, VehicleLimits.default(kind), 0.02)
        b = simulate_items(SQUARE, VehicleLimits.default(kind), 0.02)
        for col in ("t_s", "x", "y", "z", "speed_mps", "current_seq"):
            assert getattr(a, col).tobytes() == getattr(b, col).tobytes()
        assert a.events == b.events and a.finished


@pytest.mark.xfail(strict=True, reason="known bug, found by hypothesis: a fast rover with a "
                   "slow turn rate circles a waypoint close to it off its heading instead of "
                   "slowing to turn inside the acceptance radius (2 m ahead-left at 10 m/s, "
                   "20 deg/s: 44 s to reach it). ArduPilot Rover cannot orbit: a waypoint is "
                   "reached within WP_RADIUS or once past the line through it square to the "
                   "leg (libraries/AR_WPNav/AR_WPNav.cpp, advance_wp_target_along_track: "
                   "past_interval_finish_line). Adding that rule changes the kinematic "
                   "schedule wherever a rover now crosses that line outside the radius and "
                   "turns back, so it needs a key-format decision of its own. Not the copter "
                   "patrol's lap failure (issue 17: tests/test_lap_speed.py); the endless "
                   "patrol's radius is at least its turning radius (planning/endless.py "
                   "patrol_radius_m): a rover circling at its turn rate passes within its "
                   "turning radius of every point inside its circle")
def test_rover_reaches_a_close_waypoint_off_its_heading():
    lim = VehicleLimits(kind=ROVER, max_speed_mps=10.0, max_accel_mps2=3.0,
                        max_yaw_rate_dps=20.0)
    tr = simulate_items(np.array([(0.0, 2.0), (0.0, 7.0)]), lim, 0.02,
                        acceptance_radius_m=1.0, tmax_s=61.4)
    assert tr.finished and [e.seq for e in tr.events] == [0, 1]


@st.composite
def _turnable_limits(draw):
    """(max speed, max accel, yaw rate) of a rover whose turning circle at full speed (radius
    v / yaw rate) is at most the 1 m acceptance radius. A wider one can circle a waypoint
    inside its circle for ever: the known bug pinned above, which a CI run drew here once
    (11 m/s at 20 deg/s, radius 31.5 m, a waypoint 2 m behind: never reached)."""
    yaw_dps = draw(st.floats(30.0, 360.0))
    vmax = draw(st.floats(0.5, min(15.0, math.radians(yaw_dps) * 1.0)))
    return vmax, draw(st.floats(0.3, 5.0)), yaw_dps


# derandomize: the same 25 examples on every run (the random search found the case above,
# now pinned as a known bug; a CI run must not depend on which examples it draws).
@settings(max_examples=25, deadline=None, derandomize=True)
@given(_turnable_limits(),
       st.lists(st.tuples(st.floats(-80, 80), st.floats(-80, 80)), min_size=2, max_size=6))
def test_rover_respects_its_limits(limits, pts):
    vmax, amax, yaw_dps = limits
    lim = VehicleLimits(kind=ROVER, max_speed_mps=vmax, max_accel_mps2=amax,
                        max_yaw_rate_dps=yaw_dps)
    dt = 0.02
    w = np.vstack([[0.0, 0.0], pts])
    length_m = float(np.hypot(*np.diff(w, axis=0).T).sum())
    tmax_s = 3.0 * length_m / vmax + len(pts) * (360.0 / yaw_dps + 2 * vmax / amax) + 10.0
    tr = simulate_items(np.array(pts), lim, dt, acceptance_radius_m=1.0, tmax_s=tmax_s)
    assert tr.speed_mps.max() <= vmax + 1e-9
    assert np.all(np.abs(np.diff(tr.speed_mps)) <= amax * dt + 1e-9)
    heading = np.arctan2(np.diff(tr.y), np.diff(tr.x))
    moving = tr.speed_mps[1:] > 1e-6
    h = heading[moving]
    if len(h) > 1:
        # consecutive moving steps: course changes at most yaw rate * dt
        consecutive = np.diff(np.flatnonzero(moving)) == 1
        dh = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)[consecutive]
        assert np.all(dh <= math.radians(yaw_dps) * dt + 1e-6)
    assert tr.finished and [e.seq for e in tr.events] == list(range(len(pts)))


def test_copter_vertical_limits_and_takeoff_land_rtl():
    lim = VehicleLimits(kind=COPTER, max_speed_mps=8.0, max_accel_mps2=2.0, max_climb_mps=2.0,
                        max_descent_mps=1.0, max_vert_accel_mps2=1.5)
    R = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [
        _item(0, R, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
        _item(1, R, MAV_CMD_NAV_TAKEOFF, z=12.0),
        _item(2, R, MAV_CMD_NAV_WAYPOINT, 40.0, 0.0, z=12.0),
        _item(3, MAV_FRAME_MISSION, MAV_CMD_DO_CHANGE_SPEED, p2=3.0),
        _item(4, R, MAV_CMD_NAV_WAYPOINT, 40.0, 40.0, z=6.0),
        _item(5, R, MAV_CMD_NAV_RETURN_TO_LAUNCH),
    ]
    tr = simulate_items(items, lim, 0.02, frame=LocalFrame(8.5, 47.4))
    assert tr.finished
    assert [e.seq for e in tr.events] == [1, 2, 3, 4, 5]
    vz = np.diff(tr.z) / 0.02
    assert vz.max() <= 2.0 + 1e-9 and vz.min() >= -1.0 - 1e-9
    assert tr.z.max() == pytest.approx(12.0, abs=0.6)
    # after the speed change the copter never exceeds 3 m/s
    t3 = tr.events[2].t_s
    assert tr.speed_mps[tr.t_s > t3 + 0.02].max() <= 3.0 + 1e-9
    # RTL for a copter ends on the ground at home
    assert abs(tr.x[-1]) < 2.1 and abs(tr.y[-1]) < 2.1 and tr.z[-1] == 0.0


def test_land_item_and_acceptance_radius_from_param2():
    R = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    fr = LocalFrame(8.5, 47.4)
    lim = VehicleLimits.default(COPTER)
    items = [_item(0, R, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0), _item(1, R, MAV_CMD_NAV_TAKEOFF, z=5),
             _item(2, R, MAV_CMD_NAV_WAYPOINT, 30.0, 0.0, z=5.0, p2=8.0),
             _item(3, R, MAV_CMD_NAV_LAND, 30.0, 10.0)]
    tr = simulate_items(items, lim, 0.02, frame=fr, acceptance_radius_m=0.5)
    t2 = tr.events[1].t_s
    k = int(np.searchsorted(tr.t_s, t2))
    d = math.dist((tr.x[k], tr.y[k], tr.z[k]), (30.0, 0.0, 5.0))
    assert 7.0 < d <= 8.0 + 1e-6  # switched at the item's own 8 m radius, not 0.5 m
    assert tr.z[-1] == 0.0 and math.dist((tr.x[-1], tr.y[-1]), (30, 10)) <= 0.5 + 0.05


def test_unsupported_command_is_ignored_and_reported():
    pts = [_item(0, 3, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0), _item(1, 3, 183),  # DO_SET_SERVO
           _item(2, 3, MAV_CMD_NAV_WAYPOINT, 10.0, 0.0)]
    tr = simulate_items(pts, VehicleLimits.default(ROVER), 0.02, frame=LocalFrame(8.5, 47.4))
    assert [(e.seq, e.how) for e in tr.events] == [(1, "ignored"), (2, "reached")]


def test_skip_current_and_time_on_item():
    """The paper's rule: drop a waypoint not reached in 2x its obstacle-free time."""
    far = np.array([[10.0, 0.0], [5000.0, 0.0], [20.0, 0.0]])
    lim = VehicleLimits.default(ROVER)

    def give_up(f):
        if f.current_seq == 1 and f.time_on_item_s > 30.0:
            f.skip_current()

    tr = simulate_items(far, lim, 0.02, on_step=give_up)
    assert [(e.seq, e.how) for e in tr.events] == [(0, "reached"), (1, "skipped"),
                                                   (2, "reached")]
    assert tr.events[1].t_s == pytest.approx(tr.events[0].t_s + 30.0, abs=0.03)


class _Detour:
    """A navigator that goes round an imaginary obstacle via a fixed point."""

    def __init__(self):
        self.resets = []
        self.calls = 0

    def reset(self, start_xy, goal_xy):
        self.resets.append((tuple(start_xy), tuple(goal_xy)))
        self.via_done = False

    def steer(self, pos_xy, goal_xy, t_s):
        self.calls += 1
        via = np.array([25.0, 20.0])
        if not self.via_done and np.hypot(*(pos_xy - via)) < 1.0:
            self.via_done = True
        return goal_xy if self.via_done else via


def test_navigator_seam():
    nav = _Detour()
    tr = simulate_items(np.array([[50.0, 0.0]]), VehicleLimits.default(ROVER), 0.02,
                        navigator=nav)
    assert tr.finished and len(nav.resets) == 1 and nav.calls == len(tr) - 1
    assert np.min(np.hypot(tr.x - 25.0, tr.y - 20.0)) < 1.0  # it really went round
    straight = simulate_items(np.array([[50.0, 0.0]]), VehicleLimits.default(ROVER), 0.02)
    assert tr.t_s[-1] > straight.t_s[-1]


def test_bad_inputs():
    with pytest.raises(ValueError):
        VehicleLimits(kind="boat")
    with pytest.raises(ValueError):
        VehicleLimits(max_speed_mps=-1)
    with pytest.raises(ValueError):
        simulate_items(SQUARE, VehicleLimits(), 0.0)
    with pytest.raises(ValueError):
        simulate_items([MissionItem(0, 3, 16)], VehicleLimits(), 0.02)  # no frame

"""When the follower (protean-sitl, simulate_items, the schedule) runs a DO command: as
ArduPilot's libraries/AP_Mission/AP_Mission.cpp does (docs/sitl.md, "When DO commands run").

The DO commands between navigation items k and k+1 run when k completes, before k+1 starts
(``advance_current_nav_cmd`` starts the first one it passes on its way to k+1,
``advance_current_do_cmd`` the others after it, stopping at k+1), never while k is flown.
No sockets: the follower alone, a few hundred simulated seconds at 20 Hz.
"""

from __future__ import annotations

import numpy as np

from protean_mav.mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_JUMP,
    MAV_CMD_NAV_WAYPOINT,
)
from protean_mav.sim.follower import MissionFollower, Mover
from protean_mav.sim.kinematics import VehicleLimits
from protean_mav.sim.targets import Target

DT = 0.05


def wp(seq: int, x: float, y: float = 0.0) -> Target:
    return Target(seq, MAV_CMD_NAV_WAYPOINT, x, y, 0.0)


def speed(seq: int, mps: float) -> Target:
    return Target(seq, MAV_CMD_DO_CHANGE_SPEED, speed_mps=mps)


def fly(targets, limit_s: float = 600.0):
    """Fly to the end; (follower, seqs reported, [(t_s, speed_mps)] every step)."""
    f = MissionFollower(targets, Mover(VehicleLimits()), acceptance_radius_m=1.0,
                        cruise_speed_mps=1.0)
    trace = []
    while not f.finished and f.t_s < limit_s:
        f.step(DT)
        trace.append((f.t_s, f.mover.state.speed_mps, f.cruise_mps))
    return f, [e.seq for e in f.events], np.array(trace)


def test_a_speed_item_after_waypoint_k_runs_when_k_is_reached_not_while_k_is_flown():
    # 0 home, 1 WP (40, 0), 2 WP (80, 0), 3 DO 3 m/s, 4 WP (160, 0): the leg into 2 at the
    # cruise speed, 2 -> 4 at 3 m/s (the "one leg early" reading would fly 1 -> 2 at 3 m/s)
    t = [wp(0, 0.0), wp(1, 40.0), wp(2, 80.0), speed(3, 3.0), wp(4, 160.0)]
    f, seqs, tr = fly(t)
    assert f.finished and seqs == [1, 2, 3, 4]
    at = {e.seq: e.t_s for e in f.events}
    assert at[3] == at[2]  # run in the same step as waypoint 2 was reached
    before = tr[tr[:, 0] < at[2] - DT / 2]  # every step before the one that reached 2
    after = tr[tr[:, 0] > at[2] - DT / 2]
    assert before[:, 1].max() <= 1.0 + 1e-9 and np.all(before[:, 2] == 1.0)
    assert np.all(after[:, 2] == 3.0) and after[:, 1].max() > 2.9


def test_every_do_between_two_waypoints_runs_once_in_order_and_the_last_speed_holds():
    t = [wp(0, 0.0), wp(1, 30.0), speed(2, 2.0), Target(3, 183), speed(4, 2.5), wp(5, 90.0)]
    f, seqs, tr = fly(t)  # 183: DO_SET_SERVO, ignored here
    assert f.finished and seqs == [1, 2, 3, 4, 5]
    assert [e.how for e in f.events] == ["reached", "reached", "ignored", "reached", "reached"]
    assert np.all(tr[tr[:, 0] > f.events[0].t_s][:, 2] == 2.5)


def test_a_counted_jump_on_its_last_run_skips_the_do_at_its_target_as_ardupilot_does():
    # 1 WP a, 2 DO 2 m/s (the jump's target), 3 WP b, 4 DO 1.5 m/s, 5 DO_JUMP -> 2 once,
    # 6 DO 3 m/s, 7 WP c. Leaving b the first time, advance_current_nav_cmd starts 4, takes
    # the jump (its one run) and passes 2 over on its way to b; advance_current_do_cmd then
    # goes on after 4 without counting, finds the jump used up and runs 6. So b is flown
    # again at 3 m/s (not 2), and 6 runs a second time when b is left for c.
    jump = Target(5, MAV_CMD_DO_JUMP, jump_seq=2, repeat=1)
    t = [wp(0, 0.0), wp(1, 20.0), speed(2, 2.0), wp(3, 60.0, 20.0), speed(4, 1.5), jump,
         speed(6, 3.0), wp(7, 100.0)]
    f, seqs, tr = fly(t)
    assert f.finished and seqs == [1, 2, 3, 4, 6, 3, 4, 6, 7]
    second_b = [e.t_s for e in f.events if e.seq == 6]
    leg = tr[(tr[:, 0] > second_b[0]) & (tr[:, 0] <= [e.t_s for e in f.events
                                                         if e.seq == 3][1])]
    assert np.all(leg[:, 2] == 3.0)


def test_a_do_after_the_last_waypoint_runs_but_is_never_reported():
    # advance_current_nav_cmd starts it, finds no navigation item and completes the mission:
    # update() returns before the DO is verified, so no MISSION_ITEM_REACHED for it
    f, seqs, _ = fly([wp(0, 0.0), wp(1, 20.0), speed(2, 2.0), speed(3, 4.0)])
    assert f.finished and seqs == [1] and f.cruise_mps == 2.0


def test_the_schedule_and_its_compiled_kernel_agree_on_a_trailing_do(monkeypatch):
    from protean_mav.sim import closed_form
    from protean_mav.sim.closed_form import schedule_rover

    t = [wp(0, 0.0), wp(1, 20.0), speed(2, 2.0), wp(3, 40.0, 5.0), speed(4, 4.0)]
    f, seqs, _ = fly(t)
    assert seqs == [1, 2, 3]
    kw = dict(acceptance_radius_m=1.0, cruise_speed_mps=1.0, max_steps=10 ** 5)
    compiled = schedule_rover(t, VehicleLimits(), DT, **kw)
    monkeypatch.setattr(closed_form, "_kernel", None)
    python = schedule_rover(t, VehicleLimits(), DT, **kw)
    for track in (compiled, python):
        assert track is not None and track.finished
        assert [(e.seq, round(e.t_s / DT)) for e in track.events] == \
            [(e.seq, round(e.t_s / DT)) for e in f.events]

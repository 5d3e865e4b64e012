"""protean-sitl's copter speed against ArduCopter's source (docs/sitl.md, "Copter versions"):
what a PARAM_SET, a DO_CHANGE_SPEED command and a mode change out of AUTO and back do to
the speed flown, as 4.4 and as 4.5.

In process and without a loop thread: the vehicle's services get the messages a ground
station would send (the parameter and command services' own handlers) and the physics is
stepped by hand, so each case costs milliseconds and nothing races. The mission is
ArduCopter-shaped: home, NAV_TAKEOFF, DO_CHANGE_SPEED 3 m/s, two far waypoints; WPNAV_SPEED
is its default 10 m/s, so every speed below says which rule ran.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M
from sitl_helpers import fly, mission_speed, param_set

from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_MISSION_TYPE_MISSION,
)
from protean_mav.sim.kinematics import COPTER
from protean_mav.sitl import SitlConfig, Vehicle

HOME = (47.397742, 8.545594, 488.0)
PLANNED_MPS = 3.0  # the mission's DO_CHANGE_SPEED
WPNAV_MPS = 10.0  # WPNAV_SPEED's default, 1000 cm/s


def _mission() -> list[MissionItem]:
    lat, lon, alt = HOME
    rel = MAV_FRAME_GLOBAL_RELATIVE_ALT

    def wp(seq, north_deg):
        return MissionItem(seq, rel, MAV_CMD_NAV_WAYPOINT, x=deg_to_e7(lat + north_deg),
                           y=deg_to_e7(lon), z=10.0)

    return [MissionItem(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, x=deg_to_e7(lat),
                        y=deg_to_e7(lon), z=alt),
            MissionItem(1, rel, MAV_CMD_NAV_TAKEOFF, z=10.0),
            MissionItem(2, rel, MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=PLANNED_MPS),
            wp(3, 0.01), wp(4, 0.02)]  # 1.1 km each: no waypoint is reached in a test


@pytest.fixture(params=["4.4.4", "4.5.7"])
def copter(request):
    """A copter SITL as ``version`` flying the mission's first leg (item 3 current,
    2 simulated seconds after the take-off)."""
    v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", vehicle=COPTER, home=HOME,
                           speedup=0.0, copter_version=request.param))
    v.open()
    try:
        v.mission.replace_plan(MAV_MISSION_TYPE_MISSION, _mission())
        v.flight.set_mode(v.setup.modes["AUTO"])
        v.flight.arm()
        _fly_until(v, lambda: v.state.mission_current == 3)
        fly(v, 2.0)
        yield v
    finally:
        v.close()




def _fly_until(v: Vehicle, done, limit_s: float = 60.0) -> None:
    for _ in range(int(limit_s / v.setup.dt_s)):
        if done():
            return
        v.flight.step()
    raise AssertionError(f"not done within {limit_s} simulated s")






def _change_speed(v: Vehicle, mps: float) -> None:
    v.commands.handlers()["COMMAND_LONG"](M.MAVLink_command_long_message(
        1, 1, MAV_CMD_DO_CHANGE_SPEED, 0, 1.0, mps, -1.0, 0, 0, 0, 0))


def _is_44(v: Vehicle) -> bool:
    return v.cfg.copter_version == "4.4.4"


def test_the_first_leg_flies_what_each_version_flies(copter):
    """The ground truth of the cases below: 4.4 lost the speed item at the take-off."""
    assert mission_speed(copter) == (WPNAV_MPS if _is_44(copter) else PLANNED_MPS)


def test_a_param_set_of_another_parameter_leaves_a_commanded_speed_alone(copter):
    """``AC_WPNav::update_wpnav`` takes WPNAV_SPEED only when it differs from the value it
    last took: a PARAM_SET of WPNAV_RADIUS, or of WPNAV_SPEED to the value it has, leaves a
    commanded speed as it was (the SITL re-applied WPNAV_SPEED on any PARAM_SET)."""
    _change_speed(copter, 4.0)
    param_set(copter, "WPNAV_RADIUS", 150.0)
    param_set(copter, "WPNAV_SPEED", 1000.0)
    fly(copter, 0.5)
    assert mission_speed(copter) == 4.0
    assert copter.mission.follower.acceptance_radius_m == 1.5  # the radius does apply


def test_a_changed_wpnav_speed_applies_in_flight_only_where_wpnav_runs_on_its_default(copter):
    """4.4's WPNav was set up at its default after the take-off (``wp_start`` ->
    ``wp_and_spline_init(0)``: ``_check_wp_speed_change``), so a new WPNAV_SPEED applies at
    once; 4.5's was set up at the commanded speed (``desired_speed_override``), so it flies
    on at that and keeps the new WPNAV_SPEED for the next set-up."""
    param_set(copter, "WPNAV_SPEED", 600.0)
    fly(copter, 0.5)
    assert mission_speed(copter) == (6.0 if _is_44(copter) else PLANNED_MPS)
    assert copter.mission.follower.default_cruise_mps == 6.0


def test_a_change_speed_command_sets_the_speed_not_the_parameter(copter):
    """COMMAND_LONG DO_CHANGE_SPEED: WPNav's desired speed (``set_speed_xy``), accepted;
    WPNAV_SPEED stays 1000 cm/s (the SITL wrote the parameter)."""
    _change_speed(copter, 4.0)
    fly(copter, 0.5)
    assert mission_speed(copter) == 4.0
    assert copter.params.table["WPNAV_SPEED"] == 1000.0


def test_auto_left_and_entered_again_flies_wpnav_speed_on_every_version(copter):
    """``ModeAuto::init`` calls ``wp_and_spline_init()`` (and 4.5 clears
    ``desired_speed_override``): after AUTO -> GUIDED -> AUTO the leg goes on at
    WPNAV_SPEED until the next speed item (the SITL kept the speed it had); a DO_CHANGE_SPEED
    after that applies again. MISSION_START's AUTO while in AUTO changes nothing."""
    modes = copter.setup.modes
    _change_speed(copter, 4.0)
    copter.flight.set_mode(modes["AUTO"])  # already AUTO: no mode change, no set-up
    assert mission_speed(copter) == 4.0
    copter.flight.set_mode(modes["GUIDED"])
    fly(copter, 1.0)
    copter.flight.set_mode(modes["AUTO"])
    fly(copter, 0.5)
    assert copter.state.mission_current == 3  # resumed, not restarted
    assert mission_speed(copter) == WPNAV_MPS
    _change_speed(copter, 5.0)
    assert mission_speed(copter) == 5.0


# ---- what the time-keeper does about it ------------------------------------------------------


def test_the_time_keeper_commands_its_speed_again_when_a_copter_reenters_auto():
    """A patrol or keep-time copter paused by its operator (AUTO -> GUIDED -> AUTO) flies
    WPNAV_SPEED after the pause (the rule above): the keeper, told the speed it commanded
    is gone by the vehicle's HEARTBEATs, commands the law's speed at the next fix. So does a
    rover (``ModeAuto::_enter`` -> ``wp_nav.init()``: WP_SPEED; tests/test_params_sitl_rover_
    speed.py). AUTO reported again, never left, changes nothing."""
    from conftest import yard_mission

    from protean_mav.mavlink.autopilot import Vehicle
    from protean_mav.mavlink.keeper_link import KeeperRun
    from protean_mav.mission.geojson import parse_mission
    from protean_mav.planning.plan_mission import plan_new_mission
    from protean_mav.planning.replay import Replay

    planned = plan_new_mission(parse_mission(yard_mission("rover", 1), source="test"), 0.4, 0.644)
    replay = Replay(planned, "2026-12-13T10:00:00Z")
    wire = M.MAVLink(None, srcSystem=1, srcComponent=1)

    def heartbeat(vehicle_type: int, custom_mode: int):
        return wire.decode(bytearray(M.MAVLink_heartbeat_message(
            vehicle_type, 3, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode, 4,
            3).pack(wire)))

    cruise = planned.plan.speed_mps
    for vehicle_type, auto, other in ((2, 3, 4), (10, 10, 4)):  # copter, rover
        run = KeeperRun(None, Vehicle(1, 1, 3, vehicle_type), replay)
        k = run.keeper
        run.handle(heartbeat(vehicle_type, auto))
        run.handle(heartbeat(vehicle_type, auto))  # AUTO again, never left: nothing
        assert k.update(10.0, 0.0) is None  # on time at the plan's speed: nothing to send
        run.handle(heartbeat(vehicle_type, other))
        run.handle(heartbeat(vehicle_type, auto))
        assert k.update(10.1, 0.0) == cruise


def _copter_keeper():
    """A keep-time run of a yard copter plan (no link: messages handed to it) and the
    vehicle's messages: heartbeat(custom mode), the DO_CHANGE_SPEED ack(result)."""
    from conftest import yard_mission

    from protean_mav.mavlink.autopilot import Vehicle
    from protean_mav.mavlink.keeper_link import KeeperRun
    from protean_mav.mission.geojson import parse_mission
    from protean_mav.planning.plan_mission import plan_new_mission
    from protean_mav.planning.replay import Replay

    planned = plan_new_mission(parse_mission(yard_mission("copter", 1), source="test"), 0.4, 0.644)
    replay = Replay(planned, "2026-12-13T10:00:00Z")
    wire = M.MAVLink(None, srcSystem=1, srcComponent=1)

    def msg(m):
        return wire.decode(bytearray(m.pack(wire)))

    def hb(custom_mode):
        return msg(M.MAVLink_heartbeat_message(2, 3, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                               custom_mode, 4, 3))

    def ack(result):
        return msg(M.MAVLink_command_ack_message(MAV_CMD_DO_CHANGE_SPEED, result))

    return (lambda: KeeperRun(None, Vehicle(1, 1, 3, 2), replay)), hb, ack


AUTO, GUIDED, LOITER = 3, 4, 5  # ArduCopter's custom modes


def test_no_ack_overwrites_the_speed_reset_of_a_return_to_auto():
    """A copter paused (GUIDED, LOITER) drops the command in flight: an ack that arrives
    after that, before or after the HEARTBEAT saying AUTO again, confirms nothing, and the
    law commands its speed again in AUTO. (ArduPilot acks in its command handler,
    ``GCS_MAVLINK::handle_command_long``, and a HEARTBEAT carries the mode when sent, so on
    a link that keeps the vehicle's order an ack after AUTO's HEARTBEAT is of a command
    taken in AUTO; confirming it would be right too, and costs one command less.)"""
    new_run, hb, ack = _copter_keeper()
    ok = ack(M.MAV_RESULT_ACCEPTED)
    for order in ((hb(GUIDED), ok, hb(AUTO)), (hb(GUIDED), hb(AUTO), ok)):
        run = new_run()
        run.handle(hb(AUTO))
        run.pending = [1.234, 0, 0.0, 1]  # a DO_CHANGE_SPEED in flight, sent in AUTO
        for m in order:
            run.handle(m)
        assert run.pending is None and run.acked == 0
        assert run.keeper.commanded_mps != run.keeper.commanded_mps  # NaN: reset
        assert run.keeper.update(10.0, 0.0) is not None


def test_a_copter_paused_in_loiter_does_not_end_the_keeper():
    """ArduCopter 4.5+ answers a DO_CHANGE_SPEED in LOITER with FAILED (the mode has no
    ``set_speed_NE_ms``; GCS_MAVLink_Copter.cpp ``handle_MAV_CMD_DO_CHANGE_SPEED``), and its
    HEARTBEAT says LOITER up to a second after the switch: the keeper ended the run with a
    LinkError at an operator's pause. Now the next HEARTBEAT judges a FAILED: LOITER
    forgives it, and nothing is commanded until AUTO; FAILED in AUTO still ends the run."""
    from protean_mav.errors import LinkError

    new_run, hb, ack = _copter_keeper()
    failed = ack(M.MAV_RESULT_FAILED)
    run = new_run()
    run.handle(hb(AUTO))
    run.pending = [1.5, 0, 0.0, 1]  # sent in AUTO, handled in LOITER
    run.handle(failed)
    assert run.pending is None
    run.handle(hb(LOITER))  # forgiven
    run.pending = [1.5, 0, 0.0, 1]
    run.handle(failed)  # refused in LOITER, the mode known: nothing to judge
    run.handle(hb(LOITER))
    run.handle(hb(AUTO))
    assert run.keeper.update(10.0, 0.0) is not None  # AUTO again: the law's speed again
    run.handle(failed)
    with pytest.raises(LinkError, match="failed MAV_CMD_DO_CHANGE_SPEED"):
        run.handle(hb(AUTO))
    for result in (M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED):  # as before, at once
        with pytest.raises(LinkError):
            new_run().handle(ack(result))

"""protean-sitl's rover speed against ArduPilot Rover's source (docs/sitl.md, "Speeds
commanded"), and the speed types of DO_CHANGE_SPEED on both vehicles.

In process and without a loop thread, as tests/test_params_sitl_wpnav.py: the services get
the messages a ground station would send and the physics is stepped by hand. The rover's
mission: home, DO_CHANGE_SPEED 2 m/s, two far waypoints; WP_SPEED is the SITL's 5 m/s, so
each speed below says which rule ran.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M
from sitl_helpers import fly, mission_speed, param_set

from protean_mav.mission import mavlink_enums as E
from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.sim.kinematics import COPTER, ROVER
from protean_mav.sitl import SitlConfig, Vehicle

HOME = (47.397742, 8.545594, 488.0)
PLANNED_MPS = 2.0  # the mission's DO_CHANGE_SPEED
WP_SPEED_MPS = 5.0  # the SITL rover's WP_SPEED


def _wp(seq: int, north_deg: float) -> MissionItem:
    lat, lon, _ = HOME
    return MissionItem(seq, E.MAV_FRAME_GLOBAL_RELATIVE_ALT, E.MAV_CMD_NAV_WAYPOINT,
                       x=deg_to_e7(lat + north_deg), y=deg_to_e7(lon), z=0.0)


def _mission(speed_item: bool = True) -> list[MissionItem]:
    lat, lon, alt = HOME
    home = MissionItem(0, E.MAV_FRAME_GLOBAL, E.MAV_CMD_NAV_WAYPOINT, x=deg_to_e7(lat),
                       y=deg_to_e7(lon), z=alt)
    body = [MissionItem(0, E.MAV_FRAME_GLOBAL_RELATIVE_ALT, E.MAV_CMD_DO_CHANGE_SPEED,
                        param1=1.0, param2=PLANNED_MPS)] if speed_item else []
    body += [_wp(0, 0.01), _wp(0, 0.02)]  # 1.1 km each: no waypoint is reached in a test
    return [home] + [MissionItem(i + 1, it.frame, it.command, param1=it.param1,
                                 param2=it.param2, x=it.x, y=it.y, z=it.z)
                     for i, it in enumerate(body)]


def _open(kind: str) -> Vehicle:
    v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", vehicle=kind, home=HOME, speedup=0.0))
    v.open()
    return v


@pytest.fixture
def rover():
    """A rover in AUTO flying the mission's first leg at the speed item's 2 m/s."""
    v = _open(ROVER)
    try:
        v.mission.replace_plan(E.MAV_MISSION_TYPE_MISSION, _mission())
        v.flight.set_mode(v.setup.modes["AUTO"])
        v.flight.arm()
        fly(v, 2.0)
        assert v.state.mission_current == 2
        yield v
    finally:
        v.close()








def _change_speed(v: Vehicle, mps: float, speed_type: float = 1.0) -> int:
    """COMMAND_LONG DO_CHANGE_SPEED; the COMMAND_ACK's result."""
    acks = []
    send = v.commands._send
    v.commands._send = lambda m: acks.append(m) if m.get_type() == "COMMAND_ACK" else send(m)
    try:
        v.commands.handlers()["COMMAND_LONG"](M.MAVLink_command_long_message(
            1, 1, E.MAV_CMD_DO_CHANGE_SPEED, 0, speed_type, mps, -1.0, 0, 0, 0, 0))
    finally:
        v.commands._send = send
    assert len(acks) == 1
    return acks[0].result


def test_the_command_sets_the_speed_not_wp_speed(rover):
    """``GCS_MAVLINK_Rover``: ``control_mode->set_desired_speed`` -> ``AR_WPNav::
    set_speed_max`` (``_base_speed_max``); WP_SPEED keeps its value (the SITL wrote it)."""
    assert mission_speed(rover) == PLANNED_MPS
    assert _change_speed(rover, 4.0) == M.MAV_RESULT_ACCEPTED
    assert mission_speed(rover) == 4.0
    assert rover.params.table["WP_SPEED"] == WP_SPEED_MPS


def test_a_param_set_changes_no_speed_in_flight(rover):
    """``AR_WPNav`` reads WP_SPEED only in ``init()``: a PARAM_SET of another parameter
    leaves a commanded speed alone, and a new WP_SPEED is not flown until WPNav is set up
    again (the SITL's rover took WP_SPEED again on any PARAM_SET)."""
    param_set(rover, "WP_SPEED", 3.0)
    assert mission_speed(rover) == PLANNED_MPS  # the speed item's, not the new WP_SPEED
    _change_speed(rover, 4.0)
    param_set(rover, "WP_RADIUS", 3.0)
    assert rover.mission.follower.acceptance_radius_m == 3.0  # the radius does apply
    fly(rover, 0.5)
    assert mission_speed(rover) == 4.0


def test_auto_entered_again_flies_wp_speed_as_it_is_then(rover):
    """``ModeAuto::_enter`` -> ``g2.wp_nav.init()``: after AUTO -> HOLD -> AUTO the leg goes
    on at WP_SPEED (the SITL flew the commanded speed it had written there), and a WP_SPEED
    set in flight is flown from the next entry; AUTO while in AUTO changes nothing."""
    modes = rover.setup.modes
    _change_speed(rover, 4.0)
    rover.flight.set_mode(modes["AUTO"])
    assert mission_speed(rover) == 4.0
    rover.flight.set_mode(modes["HOLD"])
    fly(rover, 1.0)
    rover.flight.set_mode(modes["AUTO"])
    assert rover.state.mission_current == 2  # resumed, not restarted
    assert mission_speed(rover) == WP_SPEED_MPS
    param_set(rover, "WP_SPEED", 3.0)
    assert mission_speed(rover) == WP_SPEED_MPS
    rover.flight.set_mode(modes["HOLD"])
    rover.flight.set_mode(modes["AUTO"])
    assert mission_speed(rover) == 3.0


def test_the_command_is_refused_where_rover_refuses_it(rover):
    """Climb and descent speeds are DENIED (a rover has none), airspeed is ground speed;
    below ``AR_WPNAV_SPEED_MIN`` (0.05 m/s), or in HOLD (``Mode::set_desired_speed``),
    FAILED. The SITL accepted each, taking climb and descent speeds as horizontal."""
    assert _change_speed(rover, 3.0, speed_type=2.0) == M.MAV_RESULT_DENIED
    assert _change_speed(rover, 3.0, speed_type=3.0) == M.MAV_RESULT_DENIED
    assert mission_speed(rover) == PLANNED_MPS
    assert _change_speed(rover, 0.01) == M.MAV_RESULT_FAILED
    assert _change_speed(rover, 3.0, speed_type=0.0) == M.MAV_RESULT_ACCEPTED
    assert mission_speed(rover) == 3.0
    rover.flight.set_mode(rover.setup.modes["HOLD"])
    assert _change_speed(rover, 4.0) == M.MAV_RESULT_FAILED


def test_a_whole_upload_in_auto_keeps_the_speed(rover):
    """A new mission in AUTO sets no WPNav up (``ModeAuto::update``: a mission change
    restarts the current command, ``restart_current_nav_cmd``): a mission without a speed
    item flies on at the speed the old one's item set (the SITL restarted it at WP_SPEED)."""
    rover.mission.replace_plan(E.MAV_MISSION_TYPE_MISSION, _mission(speed_item=False))
    fly(rover, 0.5)
    assert mission_speed(rover) == PLANNED_MPS


def test_a_new_guided_target_keeps_the_speed():
    """``ModeGuided::set_desired_location`` does not set WPNav up; entering GUIDED does:
    a second target flies the commanded speed (the SITL went back to WP_SPEED), GUIDED
    entered again WP_SPEED."""
    v = _open(ROVER)
    try:
        v.flight.arm()
        assert v.flight.guided_item(_wp(0, 0.01))
        assert _change_speed(v, 3.0) == M.MAV_RESULT_ACCEPTED
        fly(v, 0.5)
        assert v.flight.guided_item(_wp(0, 0.02))
        assert v.flight.guided.cruise_mps == 3.0
        v.flight.set_mode(v.setup.modes["HOLD"])
        assert v.flight.guided_item(_wp(0, 0.01))
        assert v.flight.guided.cruise_mps == WP_SPEED_MPS
    finally:
        v.close()


def test_a_copter_flies_climb_and_descent_speeds_as_vertical_rates():
    """ArduCopter (``handle_MAV_CMD_DO_CHANGE_SPEED``; pre-4.5 ``handle_command_long_
    packet``): type 2 ``set_speed_up``, type 3 ``set_speed_down``, the horizontal speed
    untouched (the SITL flew them as horizontal speeds); a mode change sets the controllers
    up from WPNAV_SPEED_UP / _DN again."""
    v = _open(COPTER)
    try:
        body = v.state.body
        assert _change_speed(v, 1.0, speed_type=2.0) == M.MAV_RESULT_ACCEPTED
        assert _change_speed(v, 0.5, speed_type=3.0) == M.MAV_RESULT_ACCEPTED
        assert (body.limits.max_climb_mps, body.limits.max_descent_mps) == (1.0, 0.5)
        param_set(v, "WPNAV_RADIUS", 150.0)
        assert body.limits.max_climb_mps == 1.0  # a PARAM_SET keeps it
        assert _change_speed(v, 1.0, speed_type=4.0) == M.MAV_RESULT_DENIED
        assert _change_speed(v, 1.0, speed_type=7.0) == M.MAV_RESULT_FAILED
        assert _change_speed(v, 0.0) == M.MAV_RESULT_DENIED
        v.flight.set_mode(v.setup.modes["GUIDED"])
        assert (body.limits.max_climb_mps, body.limits.max_descent_mps) == (2.5, 1.5)
    finally:
        v.close()

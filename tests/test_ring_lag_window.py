"""The patrol's lag on the leg the ring says the vehicle flies (EndlessReplay.leg_window,
set by mavlink/ring_writer.PatrolRun): a vehicle past that leg's end has passed a waypoint
whose MISSION_CURRENT the ring has not heard (lost on the radio, or dropped while the
patrol's loop planned a lap); the time since that waypoint was due is no lag.

Found by bench_patrol_soak's copter probe at 8x: on time, read as 1.3 s late; the law
asked its ceiling for 0.8 s, and the copter's dead band then held it 0.47 s early for good
(replay p95 0.53 m). Offline, about a second: the campus key's lap 0, no SITL.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import KEYED_SECRET

from protean_mav.mission.bundled import resolve
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.patrol.stream import KeyStream
from protean_mav.planning.key import MissionKey
from protean_mav.planning.plan_mission import plan_new_mission
from protean_mav.planning.replay import EndlessReplay


@pytest.fixture(scope="module")
def replay() -> EndlessReplay:
    geo = load_mission(resolve("missions/campus_patrol.geojson"))
    key = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET)
    planned = plan_new_mission(geo, source=key.entropy())
    return EndlessReplay(key.bound_to(mission_document(planned.geo)).as_endless())


def latlon_at(replay: EndlessReplay, t_s: float) -> tuple[float, float]:
    x, y = replay.patrol.enu_at(np.array([t_s]))
    lon, lat = replay.patrol.home_frame.to_lonlat(x, y)
    return float(lat[0]), float(lon[0])


def three_waypoints(replay: EndlessReplay) -> tuple[float, float, float]:
    """When three waypoints of lap 0 in a row are due, the legs between them 3 s or more."""
    s = KeyStream(replay.patrol)
    due = [s.due_s(n) for n in range(1, 80) if s.is_nav(n)]
    for a, b, c in zip(due, due[1:], due[2:]):
        if b - a >= 3.0 and c - b >= 3.0:
            return a, b, c
    raise AssertionError("no two 3 s legs in a row in lap 0")


def test_a_vehicle_past_the_rings_leg_is_judged_on_the_nearest_pass(replay):
    a, b, c = three_waypoints(replay)
    t = b + 1.3  # on time on the leg to c, 1.3 s after b was due
    lat, lon = latlon_at(replay, t)
    replay.leg_window = lambda: (a, b)  # the ring has not heard the vehicle reach b
    try:
        assert replay.timetable_lag_s(lat, lon, t) == pytest.approx(0.0, abs=0.01)
        # on the leg the ring names, the lag is that leg's, early or late
        for lag in (-0.4, 0.3, 1.0):
            lat, lon = latlon_at(replay, b - 1.5 - lag)
            assert replay.timetable_lag_s(lat, lon, b - 1.5) == pytest.approx(lag, abs=0.01)
        replay.leg_window = lambda: (b, c)
        lat, lon = latlon_at(replay, t - 0.3)
        assert replay.timetable_lag_s(lat, lon, t) == pytest.approx(0.3, abs=0.01)
    finally:
        replay.leg_window = None


def test_a_new_lap_is_not_commanded_its_own_speed(replay):
    # The ring's DO_CHANGE_SPEED in front of each lap sets the lap's speed; the law took
    # the old lap's speed for the vehicle's and sent the new one again at every lap start
    # (the copter soak's 3 commands in 0.5 h at 8x on main: all three that, 1.084 -> 1.106,
    # 1.106 -> 1.076, 1.076 -> 1.099 m/s). On time at the lap start: nothing to command.
    from protean_mav.mavlink.ring_writer import PatrolRun
    from protean_mav.planning.timekeeper import KeeperLimits, TimeKeeper

    P = replay.patrol.period_s
    L = next(k for k in range(1, 6) if abs(replay.patrol.lap(k).speed_mps
                                             - replay.patrol.lap(k - 1).speed_mps) > 0.03)
    run = PatrolRun.__new__(PatrolRun)  # the loop's lap bookkeeping, no link
    run.replay, run._cruise_lap = replay, -1
    v0 = replay.patrol.lap(L - 1).speed_mps
    run.keeper = TimeKeeper(KeeperLimits(cruise_mps=v0, max_speed_mps=2 * v0))
    run.t_s = (L - 1) * P + 10.0
    run._lap_speed()
    assert run.keeper.update(run.t_s, 0.0) is None
    run.t_s = L * P + 1.0
    run._lap_speed()
    assert run.keeper.limits.cruise_mps == replay.patrol.lap(L).speed_mps
    assert run.keeper.update(run.t_s, 0.0) is None
    assert run.keeper.update(run.t_s + 1.0, 1.0) is not None  # a lag is still acted on

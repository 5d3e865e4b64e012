"""Replay.schedule_lag_s: how far behind (or ahead of) the key's timetable a vehicle is."""

import pytest
from cli_helpers import MISSIONS

from protean_mav.mission.geojson import load_mission
from protean_mav.planning.plan_mission import plan_geo_mission
from protean_mav.planning.replay import Replay


@pytest.fixture(scope="module")
def replay():
    mission = load_mission(MISSIONS / "campus_patrol.geojson")
    planned = plan_geo_mission(mission, 0.4, 0.644)
    return Replay(planned)


@pytest.mark.parametrize("lag_s", [-7.25, -1.0, 0.0, 0.4, 3.0, 12.5])
def test_vehicle_on_the_path_late_or_early_by_a_known_time(replay, lag_s):
    t_s = 100.0
    lat, lon, _ = replay.position_at(t_s - lag_s)
    assert replay.schedule_lag_s(lat, lon, t_s) == pytest.approx(lag_s, abs=1e-3)


def test_lag_is_bounded_by_the_window(replay):
    lat, lon, _ = replay.position_at(10.0)
    assert replay.schedule_lag_s(lat, lon, 200.0, window_s=30.0) <= 30.0 + 1e-9

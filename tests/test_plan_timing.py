"""Right by default (issue 9): `plan` schedules by the vehicle's kinematics with the vehicle
type's default limits, records the timing and limits in the key, keeps a speed reserve, and
refuses an acceptance radius that would cut the zig-zag."""

from __future__ import annotations

import json

import pytest
from cli_helpers import MISSIONS, paper_key, plan_json, run_cli, snapshot
from conftest import KEYED_SECRET

from protean_mav.mission.geojson import load_mission
from protean_mav.planning.key import MissionKey, load_key, save_key
from protean_mav.planning.key_binding import planned_from_key
from protean_mav.planning.parameters import resolve_new_mission
from protean_mav.sim.kinematics import VehicleLimits

CAMPUS = MISSIONS / "campus_patrol.geojson"


def _patrol(tmp_path, **props) -> str:
    """The issue's new-user mission: a 60 x 40 m rover rectangle, nothing but t_max and alpha."""
    lon0, lat0, dlon, dlat = 8.5456, 47.3977, 60 / 75_300.0, 40 / 111_200.0
    ring = [[lon0, lat0], [lon0 + dlon, lat0], [lon0 + dlon, lat0 + dlat], [lon0, lat0 + dlat],
            [lon0, lat0]]
    doc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {
        "role": "patrol", "name": "yard", "tmax_s": 200, "alpha_m": 2.0, **props},
        "geometry": {"type": "LineString", "coordinates": ring}}]}
    path = tmp_path / "yard.geojson"
    path.write_text(json.dumps(doc))
    return str(path)


def test_out_of_the_box_the_schedule_is_kinematic_with_the_autopilot_defaults(tmp_path):
    # A fixed keyed key (the golden vectors' secret): with new keys keyed (issue 8), a random
    # key's flown and constant-speed durations can all but cancel (turns cost time, the
    # acceptance radius saves some; one draw gave 0.04 s), so the check below runs on a key
    # where they do not, every run (this one flies 202.44 s of a 200 s schedule).
    save_key(MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET),
             tmp_path / "fixed.key")
    info = plan_json(_patrol(tmp_path), tmp_path / "o", "--key", tmp_path / "fixed.key")
    rover = VehicleLimits.default("rover")
    assert info["timing"] == "kinematic"
    assert (info["max_accel_mps2"], info["max_yaw_rate_dps"]) == (1.0, 120.0)
    assert (rover.max_accel_mps2, rover.max_yaw_rate_dps) == (1.0, 120.0)  # ArduPilot's
    assert info["speed_reserve_pct"] == 15.0
    # the flown schedule is not the constant-speed one (turns cost time, the acceptance
    # radius saves some)
    assert abs(info["flown_duration_s"] - info["duration_s"]) > 1.0
    props = load_key(tmp_path / "fixed.key").mission["features"][0]["properties"]
    assert props["timing"] == "kinematic" and props["max_accel_mps2"] == 1.0
    assert props["max_yaw_rate_dps"] == 120.0 and props["speed_reserve_pct"] == 15.0
    # and replay from the key uses exactly that schedule
    planned = planned_from_key(load_key(tmp_path / "fixed.key"))
    assert planned.track is not None
    assert round(planned.track.duration_s, 3) == info["flown_duration_s"]


def test_copter_defaults_are_wpnav_accel_and_speed():
    geo = load_mission(CAMPUS)
    from dataclasses import replace

    geo = replace(geo, params=replace(geo.params, vehicle="copter", max_speed_mps=None))
    p = resolve_new_mission(geo).params
    assert (p.max_accel_mps2, p.max_speed_mps, p.max_yaw_rate_dps) == (2.5, 10.0, None)


def test_constant_speed_only_when_asked(tmp_path):
    info = plan_json(_patrol(tmp_path), tmp_path / "o", "--timing", "constant-speed")
    assert info["timing"] == "constant-speed" and info["flown_duration_s"] is None
    props = load_key(tmp_path / "o" / "patrol.key").mission["features"][0]["properties"]
    assert props["timing"] == "constant-speed"
    assert planned_from_key(load_key(tmp_path / "o" / "patrol.key")).track is None
    info = plan_json(_patrol(tmp_path, timing="constant-speed"), tmp_path / "f")
    assert info["timing"] == "constant-speed"


def test_a_plan_without_speed_reserve_is_refused_with_the_numbers(tmp_path):
    out = tmp_path / "o"
    proc = run_cli("plan", _patrol(tmp_path, max_speed_mps=1.5), "-o", out)
    assert proc.returncode != 0
    line = proc.stderr.strip()
    assert "\n" not in line and "Traceback" not in proc.stderr
    assert "speed reserve is 15 %" in line and "1.5 m/s" in line and "cruise at most 1.275 m/s" in line
    assert snapshot(out) == {}
    ok = plan_json(_patrol(tmp_path, max_speed_mps=1.5), out, "--speed-reserve", "0")
    assert ok["required_speed_mps"] <= 1.5
    proc = run_cli("plan", _patrol(tmp_path), "-o", tmp_path / "b", "--speed-reserve", "95")
    assert proc.returncode != 0 and "speed_reserve_pct" in proc.stderr


def test_alpha_chosen_under_the_reserve(tmp_path):
    # alpha left to the planner: the chosen one fits the cruise limit, not the top speed
    path = _patrol(tmp_path, max_speed_mps=2.0)
    doc = json.loads(open(path).read())
    del doc["features"][0]["properties"]["alpha_m"]
    open(path, "w").write(json.dumps(doc))
    info = plan_json(path, tmp_path / "c")
    assert info["alpha_selected"] and info["required_speed_mps"] <= 0.85 * 2.0


def test_acceptance_radius_too_large_for_the_zigzag_is_refused(tmp_path):
    proc = run_cli("plan", _patrol(tmp_path), "-o", tmp_path / "o", "--acceptance-radius", "2")
    assert proc.returncode != 0
    line = proc.stderr.strip()
    assert "\n" not in line and "acceptance radius 2 m is too large" in line
    assert "median" in line and "use at most" in line
    assert snapshot(tmp_path / "o") == {}


@pytest.mark.parametrize("name", ["case1_octagon", "case2_square", "campus_patrol"])
def test_bundled_missions_plan_by_default(tmp_path, name):
    info = plan_json(MISSIONS / f"{name}.geojson", tmp_path / "o", "--key", paper_key(tmp_path))
    assert info["timing"] == "kinematic"

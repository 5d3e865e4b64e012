"""Keyed timing (planning/keyed_timing.py, issue 21's counter-measure, key-format version
5): the lap time is unchanged, the speeds come from the key alone and stay within the spread
and the cruise limit, and a version 5 key plans, writes its speed items and replays from the
key alone (the golden vectors: tests/test_golden.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import MISSIONS
from click.testing import CliRunner

from protean_mav.chaos import KeyedSource
from protean_mav.cli import cli
from protean_mav.mission.geojson import load_mission
from protean_mav.mission.item_builder import patrol_layout
from protean_mav.mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT
from protean_mav.planning import keyed_timing
from protean_mav.planning.key import TIMING_VERSION, load_key
from protean_mav.planning.key_binding import key_mismatch, planned_from_key
from protean_mav.planning.parameters import cruise_limit_mps
from protean_mav.planning.plan_mission import plan_geo_mission
from protean_mav.planning.planned import mission_items
from protean_mav.planning.planner import ADDITIONAL
from protean_mav.planning.replay import Replay

SECRET = bytes(range(32))


@pytest.fixture(scope="module")
def plan():
    geo = load_mission(MISSIONS / "campus_patrol.geojson")
    return plan_geo_mission(geo, source=KeyedSource(SECRET)).plan


def test_keyed_speeds_keep_each_lap_time_and_the_safe_legs(plan):
    sp = keyed_timing.segment_speeds(plan, SECRET, 0.4, 4)
    timed = keyed_timing.retimed(plan, sp)
    assert np.array_equal(timed.path, plan.path)
    for L in range(plan.laps):  # the time of every lap's end is the plan's
        end = np.flatnonzero(plan.lap == L)[-1]
        assert timed.t_s[end] == pytest.approx(plan.t_s[end], abs=1e-6)
    zig = (plan.kind[:-1] == ADDITIONAL) | (plan.kind[1:] == ADDITIONAL)
    assert np.all(sp[~zig] == plan.speed_mps)  # nobody shoots on the safe legs
    f = sp[zig] / plan.speed_mps
    lap = plan.lap[1:][zig]
    for L in range(plan.laps):  # +-40 %, then each lap's factors scaled by one number
        fl = f[lap == L]
        assert 1.4 / 0.6 * 0.8 < fl.max() / fl.min() <= 1.4 / 0.6
    # the factor changes once per group of 4 zig-zag segments, from the key alone
    assert len(np.unique(np.round(f, 12))) <= np.count_nonzero(zig) / 4 + plan.laps
    assert np.array_equal(sp, keyed_timing.segment_speeds(plan, SECRET, 0.4, 4))
    other = keyed_timing.segment_speeds(plan, bytes(31) + b"\1", 0.4, 4)
    assert not np.allclose(other[zig], sp[zig])
    # one DO_CHANGE_SPEED per group: about a quarter more items
    ratio = keyed_timing.items_per_lap(plan, 4) / keyed_timing.items_per_lap(plan, 0)
    assert 1.2 < ratio <= 1.25
    with pytest.raises(ValueError):
        keyed_timing.segment_speeds(plan, SECRET, 1.0, 4)


def test_the_cap_keeps_every_speed_within_the_cruise_limit_and_the_lap_time(plan):
    cap = 1.25  # less headroom than spread 0.4 needs: the fast groups are clipped
    sp = keyed_timing.segment_speeds(plan, SECRET, 0.4, 4, cap)
    assert sp.max() <= plan.speed_mps * cap * (1 + 1e-12)
    assert np.count_nonzero(np.isclose(sp, plan.speed_mps * cap)) > 4  # clipped groups
    timed = keyed_timing.retimed(plan, sp)
    for L in range(plan.laps):  # never slower than planned, and as fast to 1e-6 s
        end = np.flatnonzero(plan.lap == L)[-1]
        assert timed.t_s[end] == pytest.approx(plan.t_s[end], abs=1e-6)
    with pytest.raises(Exception, match="headroom"):
        keyed_timing.segment_speeds(plan, SECRET, 0.4, 4, 1.0)


def test_speed_items_between_waypoints_keep_the_layout_one_answer():
    lay = patrol_layout("rover", 6, speed_before=(2, 3, 5))
    assert lay.items == 1 + 6 + 3
    seqs = [lay.waypoint_seq(k) for k in range(6)]
    assert seqs == [1, 2, 4, 6, 7, 9]
    assert [lay.waypoint_index(s) for s in seqs] == list(range(6))
    assert lay.waypoint_index(3) == 2 and lay.waypoint_index(8) == 5  # a speed item: the next
    assert lay.waypoint_index(0) < 0 and lay.waypoint_index(10) >= 6
    stored = lay.stored(home_is_item0=True)
    assert [stored.waypoint_seq(k) for k in range(6)] == [s + 1 for s in seqs]


def test_a_version_5_key_plans_writes_its_speeds_and_replays_from_the_key(tmp_path):
    out = tmp_path / "kt"
    runner = CliRunner()  # in-process: the CLI as a user runs it, without a start-up
    res = runner.invoke(cli, ["plan", str(MISSIONS / "campus_patrol.geojson"), "-o", str(out),
                              "--laps", "1", "--keyed-timing", "0.4,4", "--json"])
    assert res.exit_code == 0, res.output
    key = load_key(out / "patrol.key")
    assert key.version == TIMING_VERSION and key.timing == (0.4, 4) and key.source == "keyed"
    planned = planned_from_key(key)  # what an ally recomputes
    items, _ = mission_items(planned)
    speeds = [it.param2 for it in items if it.command == MAV_CMD_DO_CHANGE_SPEED]
    assert speeds[0] == pytest.approx(planned.plan.speed_mps)
    assert speeds[1:] == [v for _, v in planned.speed_changes]
    assert max(speeds) <= cruise_limit_mps(planned.geo.params) + 1e-9
    wps = [i for i, it in enumerate(items) if it.command == MAV_CMD_NAV_WAYPOINT]
    assert wps == [planned.layout.waypoint_seq(k) for k in range(len(planned.plan.path))]
    assert 1.15 < len(items) / (len(wps) + 1) <= 1.25  # a quarter more items, at most
    # the mission file is the key's, item for item (what upload --verify and watch check)
    from protean_mav.formats.wpl import read_waypoints

    _home, written = read_waypoints((out / "mission.waypoints").read_text())
    assert key_mismatch(key, written) is None
    # the schedule flies the speed items: the lap takes as long as the same points at one
    # speed (version 3) to 1 %, and replay from the key gives the schedule's positions
    today = plan_geo_mission(planned.geo, source=KeyedSource(key.keyed_secret))
    assert np.array_equal(today.plan.path, planned.plan.path)
    assert planned.waypoint_t_s[-1] == pytest.approx(today.waypoint_t_s[-1], rel=0.01)
    replay = Replay.from_key(key)
    t = planned.waypoint_t_s[[10, 40, 80]]
    lat_lon = replay.positions(t)[:, :2]
    assert np.allclose(lat_lon[:, ::-1], planned.lonlat[[10, 40, 80]], atol=1e-7)
    again = runner.invoke(cli, ["plan", str(MISSIONS / "campus_patrol.geojson"), "-o",
                                str(out), "--keyed-timing", "0.4,4"])
    assert again.exit_code != 0 and "new keyed key" in str(again.exception)


def test_keygen_makes_a_keyed_timing_key_that_plan_then_uses(tmp_path):
    runner = CliRunner()
    kt = tmp_path / "kt.key"
    res = runner.invoke(cli, ["keygen", str(kt), "--keyed-timing", "0.4,4"])
    assert res.exit_code == 0, res.output
    key = load_key(kt)
    assert key.version == TIMING_VERSION and key.timing == (0.4, 4) and key.mission is None
    assert (kt.stat().st_mode & 0o777) == 0o600
    res = runner.invoke(cli, ["plan", str(MISSIONS / "case2_square.geojson"), "-o",
                              str(tmp_path / "out"), "--key", str(kt), "--json"])
    assert res.exit_code == 0, res.output
    bound = load_key(kt)
    assert bound.timing == (0.4, 4) and planned_from_key(bound).speed_changes
    for bad in (["--state", "0.4,0.644"], ["--source", "catmap"]):
        res = runner.invoke(cli, ["keygen", str(tmp_path / "x.key"), "--keyed-timing", "0.4,4",
                                  *bad])
        assert res.exit_code != 0 and "keyed source" in str(res.exception)
    res = runner.invoke(cli, ["keygen", str(tmp_path / "y.key"), "--keyed-timing", "1.5,4"])
    assert res.exit_code != 0 and "SPREAD,GROUP" in str(res.exception)


@pytest.mark.parametrize("doc, msg", [
    ({"version": 5}, "needs its keyed timing"),
    ({"version": 3, "timing": {"kind": "keyed", "spread": 0.4, "group": 4}},
     "has no keyed timing"),
    ({"version": 5, "timing": {"kind": "keyed", "spread": 1.0, "group": 4}}, "0 < spread < 1"),
    ({"version": 5, "timing": {"kind": "keyed", "spread": 0.4, "group": 0.5}}, "group >= 1"),
])
def test_a_damaged_keyed_timing_is_one_key_file_error(doc, msg):
    from pathlib import Path

    from protean_mav.errors import KeyFileError
    from protean_mav.planning.key import parse_key

    full = {"format": "protean-mav-key", "source": "keyed", "secret": {"keyed": "00" * 32},
            "mission": None, "start_utc": None, **doc}
    with pytest.raises(KeyFileError, match=msg):
        parse_key(json.dumps(full).encode(), Path("bad.key"))

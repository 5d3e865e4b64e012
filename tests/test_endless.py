"""The endless patrol's timetable (protean_mav.planning.endless): lap N from the key and N
alone, the same waypoints as a plan of every lap, continuous across laps, and the key that
says so (version 6, or 4 made before; bounded keys unchanged: tests/test_golden.py)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import KEYED_SECRET

from protean_mav.cli import cli
from protean_mav.errors import KeyFileError
from protean_mav.mission.bundled import resolve
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.mission.items import home_item
from protean_mav.planning.endless import EndlessPatrol, patrol_radius_m
from protean_mav.planning.key import MissionKey, load_key, parse_key, save_key
from protean_mav.planning.plan_mission import (
    localized_for_plan,
    plan_local_mission,
    plan_new_mission,
)
from protean_mav.planning.replay import EndlessReplay, Replay
from protean_mav.sim.closed_form import schedule_rover
from protean_mav.sim.targets import targets_from_items


@pytest.fixture(scope="module")
def campus_key() -> MissionKey:
    """The bundled campus patrol bound to the fixed test secret, endless."""
    geo = load_mission(resolve("missions/campus_patrol.geojson"))
    key = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET)
    planned = plan_new_mission(geo, source=key.entropy())
    return key.bound_to(mission_document(planned.geo)).as_endless()


@pytest.fixture(scope="module")
def patrol(campus_key) -> EndlessPatrol:
    return EndlessPatrol(campus_key)


def test_lap_alone_has_the_waypoints_of_a_plan_of_every_lap(patrol):
    """Lap 3 planned alone = lap 3 of a 5-lap plan, bit for bit: the keyed source is
    addressable by (lap, leg, index) and the safety filter keeps the same points."""
    local, _ = localized_for_plan(patrol.geo)
    local = replace(local, params=replace(local.params, laps=5))
    full = plan_local_mission(local, patrol.period_s, patrol.source,
                              float(patrol.params.alpha_m))
    for L in (0, 3):
        own = full.lap == L
        if L > 0:
            own[0] = False
        lap = patrol.lap(L)
        assert np.array_equal(lap.xy, full.path[own])
        assert np.array_equal(lap.index, full.index[own])


def test_every_lap_lasts_tmax_within_a_step(patrol):
    for L in (0, 1, 2, 171):
        lap = patrol.lap(L)
        assert lap.start_s == L * patrol.period_s
        assert abs(lap.end_s - (L + 1) * patrol.period_s) <= 0.02 + 1e-9
        assert np.all(np.diff(lap.t_s) > 0) and lap.t_s[0] >= lap.start_s
        assert lap.speed_mps == float(np.float32(lap.speed_mps))  # as MAVLink carries it
        assert 0 < lap.speed_mps <= patrol.cruise_max_mps


def test_stitched_timetable_is_the_continuous_flight(patrol):
    """Four laps flown as one mission (each lap's DO_CHANGE_SPEED then its waypoints, as
    the ring carries them) by the SITL's kinematics, from rest at home: the lap-by-lap
    timetable stays within a few centimetres of it and does not drift lap to lap."""
    items = [home_item(patrol.home_lonlat, 0.0)]
    for L in range(4):
        items += patrol.lap_items(L)
    items = [replace(it, seq=k) for k, it in enumerate(items)]
    track = schedule_rover(targets_from_items(items, patrol.home_frame), patrol.limits, 0.02,
                           acceptance_radius_m=patrol.params.acceptance_radius_m,
                           cruise_speed_mps=None, max_steps=10**7)
    t = np.arange(0.0, 4 * patrol.period_s, 0.25)
    x, y, _ = track.enu_at(t)
    px, py = patrol.enu_at(t)
    err = np.hypot(x - px, y - py)
    assert err.max() < 0.1, err.max()
    per_lap = [err[(t >= L * patrol.period_s) & (t < (L + 1) * patrol.period_s)].max()
               for L in range(4)]
    assert per_lap[3] < 0.1 and per_lap[1] < 0.1


def test_endless_replay_answers_any_hour(patrol, campus_key):
    replay = Replay.from_key(campus_key, "2026-12-17T20:00:00Z")
    assert isinstance(replay, EndlessReplay)
    t = np.array([60.0, 3600.0, 23.9 * 3600])
    pos = replay.positions(t)
    assert pos.shape == (3, 3) and np.all(np.isfinite(pos))
    # the same point as the timetable, back-projected
    x, y = patrol.enu_at(t)
    lon, lat = patrol.home_frame.to_lonlat(x, y)
    assert np.allclose(pos[:, 0], lat) and np.allclose(pos[:, 1], lon)
    # a vehicle exactly where the key says is on time
    lat1, lon1, _ = replay.position_at(7200.0)
    assert abs(replay.timetable_lag_s(lat1, lon1, 7200.0)) < 0.05
    assert replay.duration_s == float("inf") and replay.waypoint_index(5) == -1


def test_key_records_an_endless_patrol(tmp_path, campus_key):
    assert campus_key.version == 6 and campus_key.endless and campus_key.catches_up
    doc = json.loads(campus_key.to_json())
    assert doc["patrol"] == "endless" and doc["version"] == 6
    path = save_key(campus_key, tmp_path / "patrol.key")
    back = load_key(path)
    assert back == campus_key and back.fingerprint() == campus_key.fingerprint()
    # a version 4 key (made before catch-up) reads back as one, and stays one
    v4 = replace(campus_key, version=4)
    back = load_key(save_key(v4, tmp_path / "v4.key"))
    assert back == v4 and not back.catches_up and back.as_endless() is back
    # a bounded key of the same secret keeps version 3 and no "patrol" field
    bounded = replace(campus_key, endless=False, version=3)
    assert "patrol" not in json.loads(bounded.to_json())
    # damaged combinations are refused in one line
    for bad in ({**doc, "version": 3}, {**doc, "patrol": "bounded"}, {**doc, "patrol": 7}):
        with pytest.raises(KeyFileError, match="patrol kind"):
            parse_key(json.dumps(bad).encode(), tmp_path / "k")


def test_catmap_and_old_keyed_keys_cannot_be_endless():
    cat = MissionKey(x0=0.4 + 2**-45, y0=0.644 + 2**-47)
    with pytest.raises(KeyFileError, match="carries its state from lap to lap"):
        cat.as_endless()
    v2 = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET, version=2)
    with pytest.raises(KeyFileError, match="version 2 keyed key"):
        v2.as_endless()


def test_plan_endless_cli(tmp_path):
    runner = CliRunner()
    out = tmp_path / "o"
    res = runner.invoke(cli, ["plan", "missions/campus_patrol.geojson", "-o", str(out), "--endless"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["path.geojson", "patrol.key"]
    key = load_key(out / "patrol.key")
    assert key.endless
    # the campus rover turns inside 0.6 m at its ~1.1 m/s: the key records the radius flown
    # (the mission's 0.8 m cut 3-5 % of the zig-zag's waypoints by more than 0.6 m)
    radius_m = EndlessPatrol(key).params.acceptance_radius_m
    assert 0.55 <= radius_m <= 0.62  # 0.59-0.60 for 36 fresh keys; 0.61 in a clean clone
    assert f"flies its waypoints within {radius_m:g} m" in res.stderr
    res = runner.invoke(cli, ["plan", "missions/campus_patrol.geojson", "-o", str(out),
                              "--endless"])  # planned again with its key: the same radius
    assert res.exit_code == 0, res.output
    assert load_key(out / "patrol.key") == key
    res = runner.invoke(cli, ["replay", str(out / "patrol.key"), "--at", str(23.9 * 3600)])
    assert res.exit_code == 0, res.output
    # the answer on stdout (stderr may say a lap near it overruns: ~1 lap in 80 of a fresh
    # key, 500.58 s for lap 171 of one, planning.lap_fit)
    row = json.loads(res.stdout)
    assert row["t_s"] == 86040.0 and 47.39 < row["lat"] < 47.40
    res = runner.invoke(cli, ["plan", "missions/campus_patrol.geojson", "-o", str(tmp_path / "c"),
                              "--endless", "--source", "catmap"])
    assert res.exit_code != 0 and "carries its state from lap to lap" in str(res.exception)
    assert not (tmp_path / "c" / "patrol.key").exists()


def test_patrol_radius_is_the_missions_unless_the_vehicle_turns_inside_a_tighter_one(
        campus_key):
    p = EndlessPatrol(campus_key).params  # bound as a plan of the file: 0.8 m, 2 m/s rover
    assert patrol_radius_m(p, 1.12) == 0.59  # 1.1 x 1.12 m/s / 120 deg/s = 0.588 m
    assert patrol_radius_m(p, 1.6) == 0.8  # turns in 0.76 m: the mission's radius stands
    copter = replace(p, vehicle="copter", max_accel_mps2=2.5)
    assert patrol_radius_m(copter, 1.9) == 0.8  # a copter at 1.9 m/s turns in 1.44 m
    assert patrol_radius_m(copter, 1.0) == 0.44  # 1.1 x 1 m/s squared / 2.5 m/s^2


def test_key_stream_walks_the_laps_and_finds_an_item_again(patrol, campus_key):
    """The ring's stream (protean_mav.patrol.stream): lap after lap, each lap's speed item
    then its waypoints, due on the timetable; an item read back from a vehicle is found in
    the key's laps around its mission time (a resume's origin)."""
    from protean_mav.mavlink.ring_start import find_origin, same_item
    from protean_mav.mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED
    from protean_mav.patrol.ring import RingError
    from protean_mav.patrol.stream import KeyStream, StreamPos, sentinel_factory

    s = KeyStream(patrol)
    n1 = len(patrol.lap_items(0))  # lap 1's speed item
    assert s.pos(n1) == StreamPos(1, 0) and not s.is_nav(n1)
    assert s.item(n1).command == MAV_CMD_DO_CHANGE_SPEED
    assert s.item(n1).param2 == pytest.approx(patrol.lap(1).speed_mps)
    assert s.due_s(n1) == patrol.period_s and s.due_s(n1 + 1) == patrol.lap(1).t_s[0]
    replay = EndlessReplay(campus_key)
    it = s.item(n1 + 5)
    assert find_origin(replay, it, s.due_s(n1 + 5) + 3.0) == StreamPos(1, 5)
    # resumed from there, the stream carries on with the same items
    again = KeyStream(patrol, origin=17, at=StreamPos(1, 5))
    assert all(same_item(again.item(17 + k), s.item(n1 + 5 + k)) for k in range(200))
    with pytest.raises(RingError, match="not one of this key's items"):
        find_origin(replay, replace(it, x=it.x + 100), s.due_s(n1 + 5))
    for action in ("rtl", "hold", "loiter"):
        block = sentinel_factory(s, action, home_item(patrol.home_lonlat, 0.0))(n1 + 9)
        assert len(block) == 2 and block[-1].command == 17  # NAV_LOITER_UNLIM ends it


def test_patrol_cli_refuses_bad_input_in_one_line(tmp_path, campus_key):
    """Before any link is opened: --hours 0, a bounded mission's key."""
    runner = CliRunner()
    out = tmp_path / "p"
    out.mkdir(mode=0o700)
    save_key(campus_key, out / "patrol.key")
    res = runner.invoke(cli, ["patrol", str(out), "--connect", "udpout:127.0.0.1:9",
                              "--hours", "0"])
    assert res.exit_code != 0 and "--hours must be more than 0" in str(res.exception)
    save_key(replace(campus_key, endless=False, version=3), out / "patrol.key")
    res = runner.invoke(cli, ["patrol", str(out), "--connect", "udpout:127.0.0.1:9"])
    assert res.exit_code != 0 and "bounded mission's key" in str(res.exception)


def test_keep_time_recognises_the_patrols_ring(patrol, campus_key):
    """keep-time on an endless key checks the vehicle holds a ring of the key's items."""
    from datetime import UTC, datetime, timedelta
    from types import SimpleNamespace

    from protean_mav.patrol.ring import Ring, RingLayout
    from protean_mav.patrol.stream import KeyStream, ring_mismatch, sentinel_factory

    start = datetime(2026, 12, 17, 20, 0, tzinfo=UTC)
    replay = EndlessReplay(campus_key, start.isoformat().replace("+00:00", "Z"))
    stream = KeyStream(patrol)
    home = home_item(patrol.home_lonlat, 0.0)
    _, items = Ring.start(RingLayout.for_capacity(60, 1), stream,
                          sentinel_factory(stream, "rtl", home))
    stored = [home] + items
    vehicle = SimpleNamespace(home_is_item0=True, is_copter=False)
    later = start + timedelta(seconds=120)
    assert ring_mismatch(replay, stored, vehicle, later) is None
    moved = list(stored)
    moved[7] = replace(moved[7], x=moved[7].x + 50)
    assert "item 7 is not one of this key's waypoints" in ring_mismatch(replay, moved, vehicle,
                                                                        later)
    assert "no ring" in ring_mismatch(replay, stored[:-1], vehicle, later)

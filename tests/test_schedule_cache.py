"""The schedule cache (protean_mav.planning.schedule_cache): `replay` answers from a cached
track with the very bytes it answers without one, entries are private and named by the
key's content, and a damaged or exposed entry is never read."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import KEYED_SECRET

from protean_mav.cli import cli
from protean_mav.mission.bundled import resolve
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.planning import schedule_cache
from protean_mav.planning.endless import EndlessPatrol
from protean_mav.planning.endless_laps import CachedLaps, LapNotCached, lap_entry
from protean_mav.planning.key import MissionKey, load_key
from protean_mav.planning.plan_mission import plan_new_mission
from protean_mav.planning.replay import EndlessReplay
from protean_mav.planning.timed_track import cached_replay

CAMPUS = "missions/campus_patrol.geojson"
SERIES = ["--from", "0", "--to", "520", "--step", "6.7"]


def _run(args, cache) -> str:
    res = CliRunner().invoke(cli, args, env={schedule_cache.ENV_DIR: str(cache)},
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res.stdout


@pytest.fixture(scope="module")
def planned_key(tmp_path_factory):
    """The campus patrol planned by `plan` (kinematic schedule) with its cache entry."""
    tmp = tmp_path_factory.mktemp("cache")
    cache = tmp / "cache"
    _run(["plan", str(resolve(CAMPUS)), "-o", str(tmp / "out")], cache)
    return tmp / "out" / "patrol.key", cache


def test_plan_writes_a_private_entry_replay_reads_with_the_same_bytes(planned_key,
                                                                      monkeypatch):
    key_path, cache = planned_key
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(cache))
    entries = list(cache.iterdir())
    assert len(entries) == 1
    assert stat.S_IMODE(os.stat(cache).st_mode) == 0o700
    assert stat.S_IMODE(os.stat(entries[0]).st_mode) == 0o600
    key = load_key(key_path)
    assert cached_replay(key) is not None  # the answer below comes from the entry
    assert entries[0].name == schedule_cache.entry_name(key, "mission")
    cached = _run(["replay", str(key_path), *SERIES], cache)
    fresh = _run(["replay", str(key_path), *SERIES], "off")
    assert cached == fresh and cached.count("\n") == 78
    # that replay kept the track's step tables too (planning.step_table: the index and the
    # chunk of steps the series asked), and the next answer comes from them, the same bytes
    tables = sorted(p.suffix for p in cache.iterdir())
    assert tables == [".npz", ".steps", ".steps"]
    assert all(stat.S_IMODE(os.stat(p).st_mode) == 0o600 for p in cache.iterdir())
    assert _run(["replay", str(key_path), *SERIES], cache) == fresh


def test_entries_are_named_by_content_not_by_start(planned_key):
    key = load_key(planned_key[0])
    name = schedule_cache.entry_name(key, "mission")
    assert schedule_cache.entry_name(key.with_start("2026-12-17T10:00:00Z"), "mission") == name
    other = MissionKey(None, None, source="keyed", keyed_secret=bytes(32),
                       mission=key.mission)
    assert schedule_cache.entry_name(other, "mission") != name
    assert schedule_cache.entry_name(key, "endless lap 0") != name
    assert key.keyed_secret.hex() not in name


@pytest.mark.parametrize("damage", ["truncated", "readable by others", "another key's"])
def test_a_damaged_or_exposed_entry_is_not_read(planned_key, tmp_path, monkeypatch, damage):
    key_path, cache = planned_key
    key = load_key(key_path)
    data = (cache / schedule_cache.entry_name(key, "mission")).read_bytes()
    mine = tmp_path / "cache"
    mine.mkdir(mode=0o700)
    if damage == "another key's":  # key's entry under another key's name: its name inside
        key = MissionKey(None, None, source="keyed", keyed_secret=bytes(32),
                         mission=key.mission)
    entry = mine / schedule_cache.entry_name(key, "mission")
    entry.write_bytes(data[: len(data) // 2] if damage == "truncated" else data)
    os.chmod(entry, 0o644 if damage == "readable by others" else 0o600)
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(mine))
    assert schedule_cache.load(key, "mission") is None
    if damage != "another key's":  # replay plans instead, the same answer, and mends it
        assert _run(["replay", str(key_path), "--at", "123.4"], mine) == \
            _run(["replay", str(key_path), "--at", "123.4"], "off")
        assert schedule_cache.load(key, "mission") is not None


def test_endless_laps_come_back_from_the_cache_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(tmp_path / "cache"))
    geo = load_mission(resolve(CAMPUS))
    key = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET)
    key = key.bound_to(mission_document(plan_new_mission(geo, source=key.entropy()).geo))
    key = key.as_endless()
    assert cached_replay(key) is None  # nothing planned yet
    times = np.array([5.0, 250.0, 3 * 500.0 + 17.25, 3 * 500.0 + 499.0])
    assert EndlessReplay(key).positions(times[:1]) is not None  # no cache asked: none
    assert CachedLaps.from_cache(key) is None
    planned = EndlessReplay(key, cache=True).positions(times)  # plans laps 0 and 3, keeps them
    lap3 = EndlessPatrol(key, cache=True).lap(3)  # from the cache now
    laps = CachedLaps.from_cache(key)
    assert laps is not None
    again = laps.lap(3)
    for name in ("xy", "lonlat", "kind", "leg", "index", "t_s"):
        assert np.array_equal(getattr(again, name), getattr(lap3, name))
    assert (again.speed_mps, again.start_s, again.end_s) == (lap3.speed_mps, lap3.start_s,
                                                             lap3.end_s)
    replay = cached_replay(key)
    assert replay is not None
    assert np.array_equal(replay.positions(times), planned)
    with pytest.raises(LapNotCached):
        replay.positions([7 * 500.0 + 1.0])
    assert schedule_cache.load(key, lap_entry(7)) is None


def test_an_encrypted_key_is_never_cached(tmp_path):
    """A key kept sealed at rest: neither `plan` nor `replay` writes its track in plaintext
    into the cache (and the answer is the same)."""
    cache = tmp_path / "cache"
    env = {schedule_cache.ENV_DIR: str(cache), "PROTEAN_MAV_PASSPHRASE": "correct horse 23"}
    runner = CliRunner()
    out = tmp_path / "out"
    res = runner.invoke(cli, ["plan", str(resolve(CAMPUS)), "-o", str(out), "--passphrase"],
                        env=env, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["replay", str(out / "patrol.key"), "--at", "77"], env=env,
                        catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert '"t_s": 77.0' in res.stdout
    assert not cache.exists() or not any(cache.iterdir())


def test_the_cache_keeps_under_its_size(tmp_path, monkeypatch):
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(tmp_path))
    monkeypatch.setattr(schedule_cache, "MAX_BYTES", 3000)
    key = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET)
    for k in range(6):  # ~1 kB each: the oldest go
        assert schedule_cache.store(key, f"t{k}", {"a": np.zeros(100)}) is not None
        os.utime(tmp_path / schedule_cache.entry_name(key, f"t{k}"), ns=(k * 10**9, k * 10**9))
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert len(kept) in (2, 3)
    assert schedule_cache.load(key, "t5") is not None and schedule_cache.load(key, "t0") is None

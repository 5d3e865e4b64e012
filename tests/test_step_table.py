"""Step tables (protean_mav.planning.step_table): `replay --at` of an endless patrol answers
from the schedule cache in pure Python (neither numpy nor pyproj imported) with the very
bytes the replay computes with them, for laps 0, 7 and 172 (23.9 h); a table that is
damaged or exposed is never read; a time near a rounding boundary goes the long way."""

from __future__ import annotations

import os
import random
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import KEYED_SECRET

from protean_mav.cli import cli
from protean_mav.mission.bundled import resolve
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.planning import cache_names, schedule_cache, step_table
from protean_mav.planning.cache_names import lap_entry
from protean_mav.planning.key import MissionKey, save_key
from protean_mav.planning.plan_mission import plan_new_mission
from protean_mav.planning.replay import EndlessReplay

LAPS = (0, 7, 172)


def _replay(key_path, times, cache, at: bool = False) -> str:
    args = (["--at", repr(times[0])] if at else
            ["--from", str(times[0]), "--to", str(times[1]), "--step", str(times[2])])
    # OPENBLAS_NUM_THREADS: `replay` sets it for its own numpy import; restored after
    res = CliRunner().invoke(cli, ["replay", str(key_path), *args],
                             env={schedule_cache.ENV_DIR: str(cache), "OPENBLAS_NUM_THREADS":
                                  os.environ.get("OPENBLAS_NUM_THREADS")},
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res.stdout


@pytest.fixture(scope="module")
def endless(tmp_path_factory):
    """The campus patrol as an endless key (a fixed secret), laps 0, 7 and 172 planned by a
    replay that keeps them: their .npz entries and step tables (as `replay` writes them)."""
    tmp = tmp_path_factory.mktemp("steps")
    cache = tmp / "cache"
    geo = load_mission(resolve("missions/campus_patrol.geojson"))
    key = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET)
    key = key.bound_to(mission_document(plan_new_mission(geo, source=key.entropy()).geo))
    key = key.as_endless()
    key_path = save_key(key, tmp / "patrol.key")
    mp = pytest.MonkeyPatch()
    mp.setenv(schedule_cache.ENV_DIR, str(cache))
    replay = EndlessReplay(key, cache=True)
    period = replay.patrol.period_s
    times = [L * period + 1.0 for L in LAPS]
    replay.positions(np.array(times))  # plans them, keeps their .npz entries
    replay.keep_step_tables(key, times)  # what `replay` does after answering the long way
    yield key_path, cache, replay, period
    mp.undo()


def test_the_tables_answer_with_the_replays_bytes(endless, monkeypatch):
    key_path, cache, replay, period = endless
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(cache))
    tables = step_table.KeyTables.open(key_path)
    assert tables is not None and tables.endless
    answered = asked = 0
    for L in LAPS:  # a series over each lap: the table's answer is the uncached one
        series = (L * period - 3.3 if L else -3.3, L * period + period + 2.0, period / 13)
        fresh = _replay(key_path, series, "off")
        assert _replay(key_path, series, cache) == fresh
        lines = fresh.splitlines()
        times = [series[0] + k * series[2] for k in range(len(lines))]
        for t, line in zip(times, lines):  # each time alone, from the table
            fast = tables.positions([t])
            asked += max(0, int(t // period)) in LAPS  # (the next lap is not cached)
            if fast is not None:  # None: within EPS_DEG of a rounding boundary
                lat, lon, alt = fast[0]
                assert (f'"lat": {round(lat, 9)!r}, "lon": {round(lon, 9)!r}, '
                        f'"alt_m": {round(alt, 3)!r}') in line
                answered += 1
    assert asked >= 40 and answered >= 0.9 * asked


def test_a_first_ask_of_each_lap_answers_with_the_uncached_bytes(endless, tmp_path):
    """`replay --at` of laps 0, 7 and 172 on a machine with nothing cached (lap 0 plans with
    no timetable cached, laps 7 and 172 with it), then again from the tables it left: each
    answer the very bytes of the replay with the cache off."""
    key_path, _, _, period = endless
    cache = tmp_path / "cache"
    times = [L * period + f for L, f in zip(LAPS, (61.3, 0.7 * period, period - 0.05))]
    off = [_replay(key_path, (t, t, 1.0), "off", at=True) for t in times]
    assert [_replay(key_path, (t, t, 1.0), cache, at=True) for t in times] == off
    assert len({p.name for p in cache.iterdir() if p.suffix == ".steps"}) == 1 + 2 * len(LAPS)
    tables = step_table.KeyTables.open(key_path)
    assert tables is not None and tables.positions(times) is not None  # (all settled here)
    assert [_replay(key_path, (t, t, 1.0), cache, at=True) for t in times] == off


def test_interpolated_lonlat_is_pyprojs_to_a_tenth_of_eps(endless, monkeypatch):
    key_path, cache, replay, period = endless
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(cache))
    tables = step_table.KeyTables.open(key_path)
    assert tables is not None
    rng = random.Random(23)
    times = [L * period + rng.uniform(0.0, period) for L in LAPS for _ in range(1000)]
    ref = replay.positions(np.array(times))
    worst = 0.0
    unsettled = 0
    laps = {L: tables._table(step_table.table_what(lap_entry(L))) for L in LAPS}
    for t, (lat, lon, _) in zip(times, ref):
        L = int(t // period)
        index = laps[L]
        assert index is not None
        ll = tables._lonlat(lap_entry(L), index,
                            min(t, index.h["end_s"]) - index.h["offset_s"])
        assert ll is not None
        worst = max(worst, abs(ll[0] - lon), abs(ll[1] - lat))
        unsettled += not (step_table._settled(ll[0]) and step_table._settled(ll[1]))
    assert worst < step_table.EPS_DEG / 10
    assert unsettled < 0.02 * len(times)  # 2 EPS_DEG of every 1e-9 degrees: ~0.4 %


def test_a_fresh_process_answers_without_numpy_or_pyproj(endless):
    key_path, cache, _, period = endless
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "protean_mav", "replay",
                           str(key_path), "--at", repr(172 * period + 100.25)],
                          env=dict(os.environ, **{schedule_cache.ENV_DIR: str(cache)}),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    imported = {line.split("|")[-1].strip() for line in proc.stderr.splitlines()
                if line.startswith("import time:")}
    assert '"t_s": ' in proc.stdout
    assert "protean_mav.planning.step_table" in imported
    assert not {"numpy", "pyproj", "protean_mav.planning.key"} & imported


@pytest.mark.parametrize("damage", ["truncated", "readable by others", "another key's"])
def test_a_damaged_or_exposed_table_is_not_read(endless, tmp_path, monkeypatch, damage):
    key_path, cache, _, period = endless
    t = 7 * period + 42.5
    what = step_table.chunk_what(lap_entry(7), 0)  # a lap of 500 s: one chunk
    mine = tmp_path / "cache"
    mine.mkdir(mode=0o700)
    for p in cache.iterdir():  # a copy of the cache, lap 7's table damaged
        (mine / p.name).write_bytes(p.read_bytes())
        os.chmod(mine / p.name, 0o600)
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(mine))
    tables = step_table.KeyTables.open(key_path)
    assert tables is not None
    stem, path = step_table.table_path(mine, tables.stem_json, what)
    assert tables.positions([t]) is not None
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "readable by others":
        os.chmod(path, 0o644)
    else:  # another lap's table under lap 7's name: its own name inside says so
        _, other = step_table.table_path(mine, tables.stem_json,
                                         step_table.chunk_what(lap_entry(0), 0))
        path.write_bytes(other.read_bytes())
    tables = step_table.KeyTables.open(key_path)
    assert tables is not None and tables.positions([t]) is None
    series = (t, t + 1.0, 1.0)
    assert _replay(key_path, series, mine) == _replay(key_path, series, "off")


def test_a_bounded_missions_chunks_are_written_as_times_are_asked(tmp_path, monkeypatch):
    """The campus patrol as a bounded mission: 70,987 steps, two chunks; a series across
    the chunks' shared step (t = 1000 s) and the track's end comes back the same from them."""
    cache = tmp_path / "cache"
    monkeypatch.setenv(schedule_cache.ENV_DIR, str(cache))
    res = CliRunner().invoke(cli, ["plan", str(resolve("missions/campus_patrol.geojson")),
                                   "-o", str(tmp_path / "out")],
                             env={schedule_cache.ENV_DIR: str(cache)}, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    key_path = tmp_path / "out" / "patrol.key"
    series = (999.9, 1000.1, 0.01)  # steps 49,995 to 50,005: both chunks
    fresh = _replay(key_path, series, "off")
    assert _replay(key_path, series, cache) == fresh  # from the .npz; keeps chunks 0 and 1
    tables = step_table.KeyTables.open(key_path)
    assert tables is not None and not tables.endless
    n = tables._table(step_table.table_what("mission")).h["n_steps"]
    assert n > step_table.CHUNK_STEPS
    assert {p.name for p in cache.iterdir() if p.suffix == ".steps"} == {
        step_table.table_path(cache, tables.stem_json, w)[1].name
        for w in (step_table.table_what("mission"), step_table.chunk_what("mission", 0),
                  step_table.chunk_what("mission", 1))}
    lines = fresh.splitlines()
    times = [series[0] + k * series[2] for k in range(len(lines))]
    answered = tables.positions(times) or [tables.positions([t]) for t in times]
    assert sum(a is not None for a in answered) >= 0.9 * len(times)
    assert _replay(key_path, series, cache) == fresh  # now from the tables
    end = (n * 0.02 - 0.05, n * 0.02 + 3.0, 0.5)  # the last step, and after the end
    assert _replay(key_path, end, cache) == _replay(key_path, end, "off")
    assert _replay(key_path, end, cache) == _replay(key_path, end, "off")


def test_entry_names_follow_the_key_asked(endless):
    """schedule_cache keeps the last key's JSON: asking for two keys in turn names each
    one's own entries, as the key's JSON itself does."""
    key_path, _, replay, _ = endless
    a = replay.key
    b = a.with_start("2026-12-17T10:00:00Z")  # the same entries: the start is left out
    c = MissionKey(None, None, source="keyed", keyed_secret=bytes(32))
    for key in (a, c, b, c, a):
        assert schedule_cache.entry_name(key, "mission") == cache_names.entry_stem(
            key.with_start(None).to_json(), "mission") + ".npz"
    assert schedule_cache.entry_name(a, "x") == schedule_cache.entry_name(b, "x")
    assert schedule_cache.entry_name(a, "x") != schedule_cache.entry_name(c, "x")


def test_keep_tables_keeps_every_lap_a_series_touches(endless, tmp_path):
    """`replay --from --to --keep-tables`: an ally prepares a tablet once, and every lap of the
    series has its step table (without the flag: the first 8 chunks only); the answers are the
    uncached replay's bytes, and --keep-tables with --at is refused in one line."""
    key_path, _, _, period = endless
    series = (0.0, 10 * period - 1.0, period / 2)
    plain, kept = tmp_path / "plain", tmp_path / "kept"
    out_plain = _replay(key_path, series, plain)
    res = CliRunner().invoke(cli, ["replay", str(key_path), "--from", str(series[0]), "--to",
                                   str(series[1]), "--step", str(series[2]), "--keep-tables"],
                             env={schedule_cache.ENV_DIR: str(kept), "OPENBLAS_NUM_THREADS":
                                  os.environ.get("OPENBLAS_NUM_THREADS")},
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert res.stdout == out_plain == _replay(key_path, series, "off")

    def tabled_laps(cache):  # the laps whose step table answers (two times each: one may
        monkey = pytest.MonkeyPatch()  # sit on a rounding boundary and go the long way)
        monkey.setenv(schedule_cache.ENV_DIR, str(cache))
        try:
            tables = step_table.KeyTables.open(key_path)
            assert tables is not None
            return {L for L in range(10) if any(tables.positions([L * period + f]) is not None
                                                 for f in (7.0, 0.4 * period))}
        finally:
            monkey.undo()

    assert tabled_laps(plain) == set(range(8))
    assert tabled_laps(kept) == set(range(10))
    bad = CliRunner().invoke(cli, ["replay", str(key_path), "--at", "5", "--keep-tables"])
    assert bad.exit_code != 0 and "--keep-tables goes with a series" in str(bad.exception)
    off = CliRunner().invoke(cli, ["replay", str(key_path), "--from", "0", "--to", "9",
                                   "--keep-tables"], env={schedule_cache.ENV_DIR: "off"})
    assert off.exit_code != 0 and "the schedule cache is off" in str(off.exception)

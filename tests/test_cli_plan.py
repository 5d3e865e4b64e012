"""`protean-mav plan`, `keygen`, `replay`, `metrics` run as a user would."""

from __future__ import annotations

import json
import stat

import numpy as np
import pytest
from cli_helpers import MISSIONS, paper_key, plan_json, run_cli, run_cli_here, snapshot

from protean_mav.planning.replay import Replay

CAMPUS = MISSIONS / "campus_patrol.geojson"
OCT = MISSIONS / "case1_octagon.geojson"


def test_plan_writes_all_files_and_a_0600_key(tmp_path):
    info = plan_json(CAMPUS, tmp_path / "out")
    out = tmp_path / "out"
    for name in ("mission.plan", "mission.waypoints", "path.geojson", "patrol.key"):
        assert (out / name).is_file(), name
    assert stat.S_IMODE((out / "patrol.key").stat().st_mode) == 0o600
    assert info["waypoints"] > info["additional_waypoints"] > 0
    assert info["required_speed_mps"] <= info["max_speed_mps"]
    assert info["altered_length_m"] > info["reference_length_m"]
    # The secret never reaches stdout.
    key = json.loads((out / "patrol.key").read_text())
    proc = run_cli("plan", CAMPUS, "-o", tmp_path / "out2", "--key", out / "patrol.key", "--json")
    for secret in key["secret"].values():
        assert secret not in proc.stdout and secret not in proc.stderr
        assert str(float.fromhex(secret)) not in proc.stdout


def test_same_key_same_mission_byte_identical(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    # about 1 in 30 fresh keys draws a zig-zag too tight for the campus's 0.8 m acceptance
    # radius, and `plan --key` must refuse it (it cannot draw another as a keyless plan
    # does); this test is about determinism, so it takes the next key then
    for _attempt in range(6):
        run_cli("keygen", tmp_path / "k.key", "--force", check=True)
        first = run_cli("plan", CAMPUS, "-o", a, "--json", "--key", tmp_path / "k.key")
        if first.returncode == 0 or "too large for this zig-zag" not in first.stderr:
            break
    assert first.returncode == 0, first.stderr
    bound = (tmp_path / "k.key").read_bytes()
    plan_json(CAMPUS, b, "--key", tmp_path / "k.key")
    assert (tmp_path / "k.key").read_bytes() == bound  # not rewritten the second time
    for name in ("mission.plan", "mission.waypoints", "path.geojson"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_different_keys_different_paths(tmp_path):
    plan_json(CAMPUS, tmp_path / "a")
    plan_json(CAMPUS, tmp_path / "b")
    assert (tmp_path / "a/mission.plan").read_bytes() != (tmp_path / "b/mission.plan").read_bytes()


def test_case1_summary_matches_paper_parameters(tmp_path):
    info = plan_json(OCT, tmp_path / "o", "--key", paper_key(tmp_path))
    assert round(info["v_mps"], 4) == 0.4024
    assert info["M_i"] == [16, 11, 16, 11, 16, 11, 16, 11]
    assert info["alpha_m"] == 1.7


@pytest.mark.parametrize("timing", ["constant-speed", "kinematic"])
def test_replay_returns_waypoints_at_their_times(tmp_path, timing):
    """path.geojson's t_s is the key's schedule. At constant speed the replay is exactly at
    each waypoint at its time; on the kinematic schedule the waypoint is reached when the
    vehicle enters its acceptance radius (0.2 m in this mission)."""
    from protean_mav.mission.frame import LocalFrame

    out = tmp_path / "o"
    key = paper_key(tmp_path)
    info = plan_json(OCT, out, "--key", key, "--timing", timing)
    assert info["timing"] == timing
    gj = json.loads((out / "path.geojson").read_text())
    pts = [f for f in gj["features"] if f["geometry"]["type"] == "Point" and "t_s" in f["properties"]]
    assert len(pts) > 10
    # every waypoint through the library the command runs, and the first, a middle and the
    # last one through the command itself (each run re-plans the key: ~2 s)
    at = Replay.from_key_file(key).positions([f["properties"]["t_s"] for f in pts])
    by_cli = {0, len(pts) // 2, len(pts) - 1}
    for i, f in enumerate(pts):
        t = f["properties"]["t_s"]
        if i in by_cli:
            got = json.loads(run_cli("replay", key, "--at", t, check=True).stdout)
        else:
            got = {"lat": at[i, 0], "lon": at[i, 1]}
        lon, lat = f["geometry"]["coordinates"][:2]
        if timing == "constant-speed":
            assert abs(got["lat"] - lat) < 1e-7 and abs(got["lon"] - lon) < 1e-7
        else:
            e, n = LocalFrame(lon, lat).to_enu(np.array([got["lon"]]), np.array([got["lat"]]))
            assert float(np.hypot(e[0], n[0])) <= 0.2 + 0.02  # + one 20 ms physics step


def test_replay_series_and_iso_time(tmp_path):
    out = tmp_path / "o"
    key = paper_key(tmp_path, start="2026-12-13T10:00:00Z")
    plan_json(OCT, out, "--key", key)
    proc = run_cli("replay", key, "--from", 0, "--to", 10, "--step", 2.5, check=True)
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["t_s"] for r in rows] == [0.0, 2.5, 5.0, 7.5, 10.0]
    iso = run_cli("replay", key, "--at", "2026-12-13T10:00:05Z", check=True)
    assert json.loads(iso.stdout)["lat"] == rows[2]["lat"]
    no_start = run_cli("replay", key, "--at", "2026-12-13T10:00:05Z", "--start", "bad")
    assert no_start.returncode != 0 and "ISO-8601" in no_start.stderr


def test_metrics_command(tmp_path):
    key = paper_key(tmp_path)
    plan_json(OCT, tmp_path / "o", "--laps", "12", "--key", key)
    proc = run_cli("metrics", key, "--json", check=True)
    m = json.loads(proc.stdout)
    # the command reports plan_metrics of the key's 12-lap plan (README: MAE 1.0602)
    from protean_mav.planning.key import load_key
    from protean_mav.planning.key_binding import planned_from_key
    from protean_mav.planning.metrics import plan_metrics

    want = plan_metrics(planned_from_key(load_key(key)).plan)
    assert m["L"] == want.L == 1440 and m["mae_m"] == want.mae_m and round(m["mae_m"], 4) == 1.0602
    assert m["maa_rad"] == want.maa_rad
    key.rename(tmp_path / "o" / "patrol.key")  # an OUTDIR stands for its patrol.key
    proc = run_cli("metrics", tmp_path / "o", "--json", check=True)
    assert json.loads(proc.stdout) == m


def test_max_items_reduces_laps_and_says_so(tmp_path):
    key = paper_key(tmp_path)
    full = plan_json(OCT, tmp_path / "a", "--laps", "6", "--key", key)
    proc = run_cli("plan", OCT, "-o", tmp_path / "b", "--laps", "6", "--max-items", "300", "--json",
                   "--key", paper_key(tmp_path / "b"))
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["laps"] < full["laps"] and "reduced laps from 6" in proc.stderr
    too_small = run_cli("plan", OCT, "-o", tmp_path / "c", "--max-items", "20", "--key", key)
    assert too_small.returncode != 0 and "even one lap" in too_small.stderr


def _write(path, text):
    path.write_text(text)
    return path


BAD_INPUTS = {
    "not_json": ("{ nope", "JSON"),
    "not_fc": ('{"type": "Feature"}', "FeatureCollection"),
    "no_patrol": ('{"type":"FeatureCollection","features":[]}', "patrol"),
    "wrong_type": ('{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"role":"patrol"},'
                   '"geometry":{"type":"Point","coordinates":[21.2,45.7]}}]}', "Point"),
    "nan": ('{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"role":"patrol"},'
            '"geometry":{"type":"LineString","coordinates":[[21.2,45.7],[NaN,45.71]]}}]}', "NaN"),
    "out_of_range": ('{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"role":"patrol"},'
                     '"geometry":{"type":"LineString","coordinates":[[21.2,45.7],[21.2,95.0]]}}]}', "latitude"),
    "bowtie": ('{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"role":"patrol","tmax_s":100,"alpha_m":1},'
               '"geometry":{"type":"LineString","coordinates":[[21.2,45.7],[21.201,45.7]]}},'
               '{"type":"Feature","properties":{"role":"obstacle"},"geometry":{"type":"Polygon","coordinates":'
               '[[[21.3,45.8],[21.31,45.81],[21.31,45.8],[21.3,45.81],[21.3,45.8]]]}}]}', "self-intersect"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_mission_files_fail_cleanly(tmp_path, case):
    text, needle = BAD_INPUTS[case]
    f = _write(tmp_path / "m.geojson", text)
    out = tmp_path / "out"
    proc = run_cli("plan", f, "-o", out)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert needle.lower() in lines[0].lower(), lines[0]
    assert not out.exists()


@pytest.mark.parametrize("args,needle", [
    (["--alpha", "0"], "alpha"), (["--alpha", "-2"], "alpha"), (["--tmax", "10"], "too short"),
    (["--alpha", "25"], "fits alpha up to"), (["--laps", "0"], "laps"),
    (["--tmax", "100", "--speed", "1"], "not both"),
])
def test_bad_parameters_fail_cleanly_and_change_nothing(tmp_path, args, needle):
    out = tmp_path / "out"
    plan_json(CAMPUS, out)
    before = snapshot(out)
    proc = run_cli("plan", OCT, "-o", out, "--key", tmp_path / "fresh.key", *args)
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert needle in proc.stderr
    assert snapshot(out) == before and not (tmp_path / "fresh.key").exists()


def test_bad_keys_fail_cleanly(tmp_path):
    out = tmp_path / "out"
    plan_json(OCT, out, "--key", paper_key(tmp_path))
    (tmp_path / "paper.key").rename(out / "patrol.key")
    before = snapshot(out)
    junk = _write(tmp_path / "junk.key", "not a key")
    junk.chmod(0o600)
    for key, needle in [(junk, "not a protean-mav key"), (tmp_path / "missing" / "k.key", None)]:
        proc = run_cli("replay", key, "--at", "1")
        assert proc.returncode != 0 and len(proc.stderr.strip().splitlines()) == 1
        if needle:
            assert needle in proc.stderr
    # a key bound to another mission
    proc = run_cli("plan", CAMPUS, "-o", out, "--key", out / "patrol.key")
    assert proc.returncode != 0 and "another mission" in proc.stderr
    assert snapshot(out) == before
    # a key readable by others is refused
    (out / "patrol.key").chmod(0o644)
    proc = run_cli("replay", out / "patrol.key", "--at", "1")
    assert proc.returncode != 0 and "chmod 600" in proc.stderr


def test_help_has_examples():
    from protean_mav.cli import COMMANDS

    for cmd in COMMANDS:  # help texts: in this process (cli_helpers.run_cli_here)
        proc = run_cli_here(cmd, "--help", check=True)
        assert "Examples:" in proc.stdout and "protean-mav " + cmd in proc.stdout


def test_replay_matches_library_positions(tmp_path):
    from protean_mav.planning.replay import Replay

    key = paper_key(tmp_path)
    plan_json(OCT, tmp_path / "o", "--key", key)
    r = Replay.from_key_file(key)
    proc = run_cli("replay", key, "--at", 33.3, check=True)
    got = json.loads(proc.stdout)
    lat, lon, _ = r.position_at(33.3)
    assert np.isclose(got["lat"], lat, atol=1e-9) and np.isclose(got["lon"], lon, atol=1e-9)

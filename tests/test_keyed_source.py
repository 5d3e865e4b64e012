"""The keyed entropy source (key format versions 2 and 3), beside the paper's cat map."""

from __future__ import annotations

import hashlib
import hmac
import json
import stat
import struct

import numpy as np
import pytest
from cli_helpers import MISSIONS, plan_json, run_cli, snapshot
from conftest import KEYED_SECRET, V1_KEY

from protean_mav.chaos import (
    KeyedSource,
    keyed_point,
    keyed_points,
    keyed_stream,
    keyed_stream_points,
)
from protean_mav.mission.geojson import load_mission
from protean_mav.paper.published import PAPER_STATE
from protean_mav.planning.key import MissionKey, load_key, new_key, save_key
from protean_mav.planning.key_binding import planned_from_key
from protean_mav.planning.outputs import render_outputs
from protean_mav.planning.plan_mission import plan_geo_mission

OCT = MISSIONS / "case1_octagon.geojson"
CAMPUS = MISSIONS / "campus_patrol.geojson"


def test_keyed_point_is_the_documented_hmac_in_plain_numbers():
    # Pinned literals, and the documented recipe spelled out with hmac.new.
    assert [v.hex() for v in keyed_point(KEYED_SECRET, 0, 0, 1)] == \
        ["0x1.b8c814b20fea0p-2", "0x1.9687d9cb7e570p-4"]
    assert [v.hex() for v in keyed_point(KEYED_SECRET, 2, 7, 31)] == \
        ["0x1.4539b3e57ac28p-1", "0x1.c03251be92361p-1"]
    d = hmac.new(KEYED_SECRET, b"protean-mav keyed v1\0" + struct.pack(">III", 2, 7, 31),
                 hashlib.sha256).digest()
    x = (int.from_bytes(d[:8], "big") >> 11) / 2.0 ** 53
    y = (int.from_bytes(d[8:16], "big") >> 11) / 2.0 ** 53
    assert keyed_point(KEYED_SECRET, 2, 7, 31) == (x, y)
    xs, ys = keyed_points(KEYED_SECRET, [2], [7], [31])
    assert (xs[-1], ys[-1]) == (x, y) and len(xs) == 31
    assert all(0.0 <= v < 1.0 for v in list(xs) + list(ys))
    assert [keyed_point(KEYED_SECRET, 2, 7, j) for j in range(1, 32)] == list(zip(xs, ys))


def test_keyed_stream_is_the_documented_shake256_in_plain_numbers():
    # Version 3: one SHAKE256 stream per (lap, leg); the documented recipe spelled out.
    block = (b"protean-mav keyed v3\0" + KEYED_SECRET).ljust(136, b"\0")
    d = hashlib.shake_256(block + struct.pack(">II", 2, 7)).digest(16 * 31)
    assert keyed_stream(KEYED_SECRET, 2, 7, 31) == d
    x = (int.from_bytes(d[16 * 30:16 * 30 + 8], "big") >> 11) / 2.0 ** 53
    y = (int.from_bytes(d[16 * 30 + 8:16 * 31], "big") >> 11) / 2.0 ** 53
    xs, ys = keyed_stream_points(KEYED_SECRET, [0, 2], [3, 7], [5, 31])
    assert len(xs) == 36 and (xs[-1], ys[-1]) == (x, y)
    assert [xs[0].hex(), ys[0].hex()] == ["0x1.9085e34c028e0p-4", "0x1.7b7a88f670656p-1"]
    # a point depends on (lap, leg, j) only: a shorter stream is a prefix of a longer one
    assert keyed_stream(KEYED_SECRET, 2, 7, 3) == d[:48]
    assert all(0.0 <= v < 1.0 for v in list(xs) + list(ys))
    # the two recipes differ, and each key version keeps its own
    assert (xs[0], ys[0]) != keyed_point(KEYED_SECRET, 0, 3, 1)
    laps, legs, M = [0, 1], [0, 4], [3, 2]
    assert np.array_equal(KeyedSource(KEYED_SECRET, key_version=2).unit_points(laps, legs, M)[0],
                          keyed_points(KEYED_SECRET, laps, legs, M)[0])
    assert np.array_equal(KeyedSource(KEYED_SECRET).unit_points(laps, legs, M)[1],
                          keyed_stream_points(KEYED_SECRET, laps, legs, M)[1])


def test_keyed_plans_are_deterministic_and_depend_on_the_secret():
    geo = load_mission(CAMPUS)
    a = plan_geo_mission(geo, source=KeyedSource(KEYED_SECRET))
    b = plan_geo_mission(geo, source=KeyedSource(KEYED_SECRET))
    c = plan_geo_mission(geo, source=KeyedSource(bytes(32)))
    assert a.plan.source == "keyed"
    assert render_outputs(a) == render_outputs(b)
    assert not np.array_equal(a.plan.path, c.plan.path)
    # A point depends on (lap, leg, index) only: the same leg in another lap differs.
    p = a.plan
    sel0 = (p.lap == 0) & (p.index > 0)
    sel1 = (p.lap == 1) & (p.index > 0)
    assert not np.array_equal(p.path[sel0][:5], p.path[sel1][:5])


def test_keyed_key_round_trip_never_shows_the_secret(tmp_path):
    key = new_key("keyed")
    assert key.source == "keyed" and len(key.keyed_secret) == 32
    assert key.keyed_secret.hex() not in repr(key) + str(key)
    path = save_key(key, tmp_path / "k.key")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    doc = json.loads(path.read_text())
    assert doc["version"] == 3 and doc["source"] == "keyed"
    back = load_key(path)
    assert back == key
    bound = back.bound_to({"type": "FeatureCollection", "features": []})
    assert bound.fingerprint() != key.fingerprint()


@pytest.mark.parametrize("doc, msg", [
    ({**V1_KEY, "version": 2, "source": "chacha"}, "unknown entropy source"),
    ({**V1_KEY, "version": 2, "source": "keyed", "secret": {"keyed": "00" * 16}}, "32 bytes"),
    ({**V1_KEY, "version": 2, "source": "keyed", "secret": {"keyed": "zz"}}, "damaged"),
    # 4 and 6 are an endless patrol's (test_endless.py), 5 keyed timing's (test_keyed_timing.py)
    ({**V1_KEY, "version": 7}, "version 7"),
    ({**V1_KEY, "version": 3, "source": "keyed", "secret": {"keyed": "00" * 16}}, "32 bytes"),
])
def test_damaged_version_2_and_3_keys_are_one_sentence(tmp_path, doc, msg):
    path = tmp_path / "bad.key"
    path.write_text(json.dumps(doc))
    path.chmod(0o600)
    proc = run_cli("replay", path, "--at", "1")
    assert proc.returncode != 0 and msg in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_cli_default_key_is_keyed_state_key_is_catmap_and_sources_must_agree(tmp_path):
    run_cli("keygen", tmp_path / "k.key", check=True)
    assert json.loads((tmp_path / "k.key").read_text())["source"] == "keyed"
    run_cli("keygen", tmp_path / "p.key", "--state", "0.4,0.644", check=True)
    assert json.loads((tmp_path / "p.key").read_text())["version"] == 3
    info = plan_json(OCT, tmp_path / "o", "--source", "catmap")
    assert info["source"] == "catmap"
    assert json.loads((tmp_path / "o/patrol.key").read_text())["version"] == 3
    # A keyed key asked to plan as catmap: one line, nothing written.
    before = snapshot(tmp_path)
    proc = run_cli("plan", OCT, "-o", tmp_path / "x", "--key", tmp_path / "k.key",
                   "--source", "catmap")
    assert proc.returncode != 0 and "is a keyed key" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert snapshot(tmp_path) == before
    proc = run_cli("keygen", tmp_path / "q.key", "--state", "0.4,0.644", "--source", "keyed")
    assert proc.returncode != 0 and not (tmp_path / "q.key").exists()


def test_keyed_key_replays_bit_identically(tmp_path):
    info = plan_json(CAMPUS, tmp_path / "o")
    assert info["source"] == "keyed"
    key = load_key(tmp_path / "o/patrol.key")
    planned = planned_from_key(key)
    again = render_outputs(planned)
    for name, text in again.items():
        assert (tmp_path / "o" / name).read_text() == text, name


def test_mission_property_source_chooses_a_new_keys_source(tmp_path):
    doc = json.loads(OCT.read_text())
    doc["features"][0]["properties"]["source"] = "catmap"
    m = tmp_path / "m.geojson"
    m.write_text(json.dumps(doc))
    assert plan_json(m, tmp_path / "o")["source"] == "catmap"
    doc["features"][0]["properties"]["source"] = "lfsr"
    m.write_text(json.dumps(doc))
    proc = run_cli("plan", m, "-o", tmp_path / "p")
    assert proc.returncode != 0 and "'source' must be one of" in proc.stderr
    assert MissionKey(*PAPER_STATE).source == "catmap"


def test_fto_seed_from_a_keyed_key_is_deterministic_and_per_key():
    from protean_mav.sim.fto import FtoParams

    k1 = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET)
    k2 = MissionKey(None, None, source="keyed", keyed_secret=bytes(32))
    p1 = FtoParams.from_key(k1)
    assert (p1.x0, p1.y0) == (FtoParams.from_key(k1).x0, FtoParams.from_key(k1).y0)
    assert (p1.x0, p1.y0) != (FtoParams.from_key(k2).x0, FtoParams.from_key(k2).y0)
    assert 0.0 < p1.x0 < 1.0 and 0.0 < p1.y0 < 1.0

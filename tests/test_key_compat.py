"""Keys made before the kinematic default still replay bit-identically.

tests/data/v1_keys/ holds key files (format version 1, bound to their mission) written by
`protean-mav keygen --state 0.4,0.644` and `protean-mav plan --key` at commit a591de8,
before `plan` learnt to record "timing" and the vehicle's default limits in the mission:
two without limits (constant-speed schedule) and one planned with --max-accel 2
--max-yaw-rate 90 (kinematic schedule). The hashes below were taken with that commit's code;
an ally holding one of these keys must see exactly the same files and positions today.
One deliberate exception: campus_kin's path.geojson, whose per-waypoint t_s were the
constant-speed times although its replay is kinematic; they are now the kinematic schedule's
(pinned below as 292b660b96650671, was b9e60da9bb371ffc). Its replay is unchanged.
mission.plan and mission.waypoints are pinned as issue 12 re-encoded them (frame 3 instead of
6, QGC's altitude keys, yaw 0: tests/test_golden.py says why); the waypoints they carry, the
replay and the fingerprints are those of a591de8.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest

from protean_mav.planning.key import load_key
from protean_mav.planning.key_binding import planned_from_key
from protean_mav.planning.outputs import render_outputs
from protean_mav.planning.replay import Replay

DATA = Path(__file__).parent / "data" / "v1_keys"

PINNED = {
    "campus_patrol": {"mission.plan": "029b8b3ad1542dbd", "mission.waypoints": "0afa90af2c61e88a",
                      "path.geojson": "4590efd0c1834ee2", "replay": "6b27251d7b3fd092",
                      "fingerprint": "a91f-8495-f1bc"},
    "case2_square": {"mission.plan": "609c32f481a813d6", "mission.waypoints": "8500da215f36f5b6",
                     "path.geojson": "34da8831ef7fd7ce", "replay": "b0f5b75ca5c5cf33",
                     "fingerprint": "5b71-e862-4a3a"},
    "campus_kin": {"mission.plan": "723429d34e9556b8", "mission.waypoints": "d1fbb9cfb5076f63",
                   "path.geojson": "292b660b96650671", "replay": "0db52493beb2cd22",
                   "fingerprint": "3a65-d86c-481f"},
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_v1_key_replays_bit_identically(name, tmp_path):
    path = tmp_path / f"{name}.key"
    shutil.copy(DATA / f"{name}.key", path)
    path.chmod(0o600)  # git does not keep the 0600 mode; a key file must have it
    key = load_key(path)
    assert "timing" not in key.mission["features"][0]["properties"]
    planned = planned_from_key(key)
    got = {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in render_outputs(planned).items()}
    r = Replay(planned)
    t = np.linspace(-5, r.duration_s + 5, 2001)
    got["replay"] = hashlib.sha256(r.positions(t).tobytes()).hexdigest()[:16]
    got["fingerprint"] = key.fingerprint()
    assert got == PINNED[name]

"""Golden vectors: same key + same mission = byte-identical outputs, on every machine.

GOLDEN pins cat-map keys of key-format version 1; GOLDEN_KEYED pins keyed keys of version 2;
GOLDEN_V3_* pin both sources in version 3 (protean_mav.planning.key.VERSION, what new keys
are). If a change alters them, it changed what allies recompute from a key: that is a
breaking change of the key format - bump VERSION and add vectors for the new version in the
same commit, saying why; the old versions' vectors must not move.

The mission.plan / mission.waypoints vectors changed once without a key-format change (issue
12): the planned waypoints, path.geojson and the fingerprints stayed bit-identical; only how
the files encode the same mission changed, so the ground stations' loaders read it as meant:
frame 3 (GLOBAL_RELATIVE_ALT) instead of 6, QGC's three altitude keys on every positioned
.plan item, no float cruiseSpeed/hoverSpeed, and yaw (param4) 0 instead of NaN/null, which
ArduPilot never stores for NAV_WAYPOINT / NAV_TAKEOFF (docs/formats.md). The keyed vectors'
file hashes were regenerated for the same reason when issue 12 met issue 8; their
path_sha256, path.geojson and fingerprints did not move.

The vectors are of what `protean-mav plan` makes (``plan_new_mission``). Fingerprints changed
when `plan` began to record the schedule's timing ("kinematic" by default), the vehicle's
default limits and the speed reserve in the mission bound into the key (issue 9): the
mission files' bytes did not change, the key's mission document did. case1_octagon.geojson
gained "speed_reserve_pct": 0 (the paper's vehicle has no reserve), which changed its key
too. path.geojson changed because its per-waypoint t_s is now the key's schedule (the
kinematic one: when the flown track reaches each waypoint), not the constant-speed times.
issue 9 left mission.plan and mission.waypoints unchanged. Keys made before keep replaying
bit-identically: tests/test_key_compat.py.

The keyed vectors pin the waypoint array itself (``path_sha256``: SHA-256 of the plan's
path as little-endian float64) apart from the files, so that a change of how files encode
the same waypoints (frame, speed item) moves only the file hashes. To regenerate after such
a change, print ``keyed_vectors(name)`` for each mission and paste it in.

When issue 9 met issue 8, the keyed vectors were regenerated with ``keyed_vectors`` because
they too are now of what `plan` makes (``plan_new_mission``: the kinematic default timing,
the default limits and the speed reserve recorded in the key's mission). Only their
path.geojson (its t_s is the kinematic schedule) and fingerprints (the key's mission
document) moved; mission.plan, mission.waypoints and path_sha256 stayed bit-identical.
"""

import hashlib
import json

import numpy as np
import pytest
from cli_helpers import MISSIONS
from conftest import KEYED_SECRET, V1_KEY

from protean_mav.mission.geojson import load_mission
from protean_mav.paper.published import PAPER_STATE
from protean_mav.planning.key import VERSION, MissionKey, load_key, save_key
from protean_mav.planning.key_binding import bind_key
from protean_mav.planning.outputs import render_outputs
from protean_mav.planning.plan_mission import plan_new_mission
from protean_mav.planning.planned import mission_items

GOLDEN = {
    "case1_octagon": {
        "mission.plan": "611bb58ed994e092",
        "mission.waypoints": "9aae0ec69001bacf",
        "path.geojson": "123698effe3b7a92",
        "fingerprint": "219c-1c45-90af",
    },
    "case2_square": {
        "mission.plan": "609c32f481a813d6",
        "mission.waypoints": "8500da215f36f5b6",
        "path.geojson": "d4622cf65ddb88cb",
        "fingerprint": "2cf8-9e8b-e0e3",
    },
    "campus_patrol": {
        "mission.plan": "029b8b3ad1542dbd",
        "mission.waypoints": "0afa90af2c61e88a",
        "path.geojson": "d20e6745a578bb8b",
        "fingerprint": "2508-d9a7-133f",
    },
}


GOLDEN_KEYED = {
    "campus_patrol": {
        "mission.plan": "c52b74e804ac0038",
        "mission.waypoints": "2a338dfc96d68fa1",
        "path.geojson": "618eb8593b9befe1",
        "path_sha256": "e2ccb1862c54aec5",
        "fingerprint": "16e5-d370-bf52",
    },
    "case1_octagon": {
        "mission.plan": "e622369aa7a54e12",
        "mission.waypoints": "d93b65c5c0b00da1",
        "path.geojson": "b6961c990ee2fc7c",
        "path_sha256": "8cc227dd314f3623",
        "fingerprint": "e52e-8950-e437",
    },
    "case2_square": {
        "mission.plan": "0bbb7610214134db",
        "mission.waypoints": "2132c736fd7fcf1f",
        "path.geojson": "6032d3582196e68a",
        "path_sha256": "498553db08f467ed",
        "fingerprint": "8d24-47d0-00a0",
    },
}


# Version 3 (issue 23): the same cat-map waypoints (mission.plan, mission.waypoints as in
# GOLDEN); path.geojson differs from GOLDEN's only in "duration_s", which the closed-form
# schedule writes as steps x 0.02 s (130.98) where the stepped one summed 0.02 s per step
# (130.9799999999932): every waypoint's reach step is the same. The keyed waypoints are new
# (SHAKE256 streams). Fingerprints: the version in the key.
GOLDEN_V3_CATMAP = {
    "campus_patrol": {"mission.plan": "029b8b3ad1542dbd", "mission.waypoints": "0afa90af2c61e88a",
                      "path.geojson": "d69154d3c93b3854", "fingerprint": "810a-9458-a686"},
    "case1_octagon": {"mission.plan": "611bb58ed994e092", "mission.waypoints": "9aae0ec69001bacf",
                      "path.geojson": "59e3102ff0f6a48d", "fingerprint": "e5b6-ca03-87e9"},
    "case2_square": {"mission.plan": "609c32f481a813d6", "mission.waypoints": "8500da215f36f5b6",
                     "path.geojson": "396c5d8eafcbc6e3", "fingerprint": "9f79-ed20-22f1"},
}
GOLDEN_V3_KEYED = {
    "campus_patrol": {"mission.plan": "b519b022215b8402", "mission.waypoints": "222fd58976364101",
                      "path.geojson": "bed503c4f6ab1e73", "path_sha256": "af2bc6f8f8cbac3d",
                      "fingerprint": "f85c-5b37-b37b"},
    "case1_octagon": {"mission.plan": "f6a136f4fa92ab00", "mission.waypoints": "5144bde946490cad",
                      "path.geojson": "e992a9662afbab78", "path_sha256": "4f44379685737808",
                      "fingerprint": "3ba6-c918-1bfa"},
    "case2_square": {"mission.plan": "2a45c47071fba18c", "mission.waypoints": "50c5fc95b6a97f9c",
                     "path.geojson": "3e82fe59ed7c379e", "path_sha256": "8a8343d6e89c1e99",
                     "fingerprint": "c360-423f-ff21"},
}


def keyed_vectors(name: str, version: int = 2, timing=None) -> dict:
    """The pinned quantities of the keyed source on one bundled mission."""
    key = MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET, version=version,
                     timing=timing)
    planned = plan_new_mission(load_mission(MISSIONS / f"{name}.geojson"), source=key.entropy())
    got = {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in render_outputs(planned).items()}
    path = np.ascontiguousarray(planned.plan.path, dtype="<f8").tobytes()
    got["path_sha256"] = hashlib.sha256(path).hexdigest()[:16]
    got["fingerprint"] = bind_key(key, planned)[0].fingerprint()
    if planned.segment_speeds_mps is not None:
        sp = np.ascontiguousarray(planned.segment_speeds_mps, dtype="<f8").tobytes()
        got["speeds_sha256"] = hashlib.sha256(sp).hexdigest()[:16]
    return got


# Version 5 (issue 21): keyed timing (spread 0.4, group 4). The waypoints are version 3's
# (path_sha256 as in GOLDEN_V3_KEYED); the speeds (speeds_sha256: SHA-256 of the per-segment
# speeds as little-endian float64), the DO_CHANGE_SPEED items between the waypoints, the
# schedule and the key's "timing" are new.
GOLDEN_V5_KEYED = {
    "campus_patrol": {"mission.plan": "9ce3f6652aa8e63c", "mission.waypoints": "7dde046349b4b712",
                      "path.geojson": "fe683469b01a3e4a", "path_sha256": "af2bc6f8f8cbac3d",
                      "fingerprint": "ae15-5d3d-cecd", "speeds_sha256": "1dbe06ebdfef9b5a"},
    "case2_square": {"mission.plan": "a76932f2bd9c9bbf", "mission.waypoints": "ff311e97212ceecf",
                     "path.geojson": "450404c38c8d9836", "path_sha256": "8a8343d6e89c1e99",
                     "fingerprint": "a522-b37c-63a9", "speeds_sha256": "7cf880bc8d19ffb8"},
}


@pytest.mark.parametrize("name", sorted(GOLDEN_V5_KEYED))
def test_version_5_keyed_timing_outputs_are_pinned(name):
    assert keyed_vectors(name, 5, (0.4, 4)) == GOLDEN_V5_KEYED[name]


def test_key_format_version_is_the_one_pinned():
    # Version 2 added the keyed source, version 3 its SHAKE256 streams and the closed-form
    # schedule; a key is written in its own version, so that the files, fingerprints and
    # vectors of version 1 and 2 keys stay what they were. New keys are version 3.
    assert VERSION == 3
    assert '"version": 1' in MissionKey(*PAPER_STATE, version=1).to_json()
    assert '"version": 2' in MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET,
                                        version=2).to_json()
    assert '"version": 3' in MissionKey(*PAPER_STATE).to_json()
    assert MissionKey(None, None, source="keyed", keyed_secret=KEYED_SECRET).version == 3


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_keyed_outputs_are_pinned(name):
    assert keyed_vectors(name) == GOLDEN_KEYED[name]


def catmap_vectors(name: str, version: int = 1) -> dict:
    """The pinned quantities of a cat-map key with the paper's state on one bundled mission."""
    key = MissionKey(*PAPER_STATE, version=version)
    planned = plan_new_mission(load_mission(MISSIONS / f"{name}.geojson"), source=key.entropy())
    got = {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in render_outputs(planned).items()}
    got["fingerprint"] = bind_key(key, planned)[0].fingerprint()
    return got


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_outputs_are_pinned(name):
    assert catmap_vectors(name) == GOLDEN[name]


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_version_3_outputs_are_pinned(name):
    assert catmap_vectors(name, 3) == GOLDEN_V3_CATMAP[name]
    assert keyed_vectors(name, 3) == GOLDEN_V3_KEYED[name]


def test_first_waypoints_of_case1_in_plain_numbers():
    planned = plan_new_mission(load_mission(MISSIONS / "case1_octagon.geojson"), *PAPER_STATE)
    items, fence = mission_items(planned)
    assert items[0].command == 178  # DO_CHANGE_SPEED with the required speed
    assert [(it.x, it.y) for it in items[1:5]] == [
        (473977420, 85456602), (473977461, 85456602), (473977383, 85456631), (473977488, 85456525),
    ]
    assert len(items) == 118 and fence == []


def test_no_golden_vector_is_written_twice():
    """A dict literal with a repeated key keeps only the last value silently (the
    "fingerprint" of case2_square once stood there twice): every key of every dict literal
    in this file is unique."""
    import ast
    from pathlib import Path

    tree = ast.parse(Path(__file__).read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            keys = [k.value for k in node.keys if isinstance(k, ast.Constant)]
            assert len(keys) == len(set(keys)), f"line {node.lineno}: a key repeats: {keys}"
    assert all(len(v) == 4 for v in GOLDEN.values())


def test_a_version_1_key_loads_as_catmap_and_plans_the_golden_files(tmp_path):
    path = tmp_path / "old.key"
    path.write_text(json.dumps(V1_KEY))
    path.chmod(0o600)
    key = load_key(path)
    assert key.source == "catmap" and (key.x0, key.y0) == PAPER_STATE
    # GOLDEN is of what `plan` makes (plan_new_mission: issue 9's kinematic default timing
    # gives path.geojson the kinematic schedule), so the key plans through it here too.
    planned = plan_new_mission(load_mission(MISSIONS / "case1_octagon.geojson"), source=key.entropy())
    got = {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in render_outputs(planned).items()}
    assert got == {k: v for k, v in GOLDEN["case1_octagon"].items() if k != "fingerprint"}
    # Saved again it is still a version 1 file, byte for byte as written by earlier releases.
    save_key(key, tmp_path / "again.key")
    assert json.loads((tmp_path / "again.key").read_text())["version"] == 1

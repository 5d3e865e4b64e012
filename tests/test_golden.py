"""Golden vectors: same key + same mission = byte-identical outputs, on every machine.

These hashes pin key-format version 1 (protean_mav.key.VERSION). If a change alters them,
it changed what allies recompute from a key: that is a breaking change of the key format -
bump VERSION and update the vectors in the same commit, saying why.

The mission.plan / mission.waypoints vectors changed once without a key-format change (issue
12): the planned waypoints, path.geojson and the fingerprints stayed bit-identical; only how
the files encode the same mission changed, so the ground stations' loaders read it as meant:
frame 3 (GLOBAL_RELATIVE_ALT) instead of 6, QGC's three altitude keys on every positioned
.plan item, no float cruiseSpeed/hoverSpeed, and yaw (param4) 0 instead of NaN/null, which
ArduPilot never stores for NAV_WAYPOINT / NAV_TAKEOFF (docs/formats.md).

The vectors are of what `protean-mav plan` makes (``plan_new_mission``). Fingerprints changed
when `plan` began to record the schedule's timing ("kinematic" by default), the vehicle's
default limits and the speed reserve in the mission bound into the key (issue 9): the
mission files' bytes did not change, the key's mission document did. case1_octagon.geojson
gained "speed_reserve_pct": 0 (the paper's vehicle has no reserve), which changed its key
too. path.geojson changed because its per-waypoint t_s is now the key's schedule (the
kinematic one: when the flown track reaches each waypoint), not the constant-speed times.
issue 9 left mission.plan and mission.waypoints unchanged. Keys made before keep replaying
bit-identically: tests/test_key_compat.py.
"""

import hashlib

import pytest
from cli_helpers import MISSIONS

from protean_mav.geo import load_mission
from protean_mav.key import VERSION, MissionKey
from protean_mav.paper import PAPER_STATE
from protean_mav.pipeline import bind_key, mission_items, plan_new_mission, render_outputs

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


def test_key_format_version_is_the_one_pinned():
    assert VERSION == 1


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_outputs_are_pinned(name):
    geo = load_mission(MISSIONS / f"{name}.geojson")
    planned = plan_new_mission(geo, *PAPER_STATE)
    got = {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in render_outputs(planned).items()}
    key, _ = bind_key(MissionKey(*PAPER_STATE), planned)
    got["fingerprint"] = key.fingerprint()
    assert got == GOLDEN[name]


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

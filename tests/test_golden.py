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
"""

import hashlib

import pytest
from cli_helpers import MISSIONS

from protean_mav.geo import load_mission
from protean_mav.key import VERSION, MissionKey
from protean_mav.paper import PAPER_STATE
from protean_mav.pipeline import bind_key, mission_items, plan_geo_mission, render_outputs

GOLDEN = {
    "case1_octagon": {
        "mission.plan": "611bb58ed994e092",
        "mission.waypoints": "9aae0ec69001bacf",
        "path.geojson": "947ae7e63289bb24",
        "fingerprint": "8b13-da50-59da",
    },
    "case2_square": {
        "mission.plan": "609c32f481a813d6",
        "mission.waypoints": "8500da215f36f5b6",
        "path.geojson": "34da8831ef7fd7ce",
        "fingerprint": "5b71-e862-4a3a",
    },
    "campus_patrol": {
        "mission.plan": "029b8b3ad1542dbd",
        "mission.waypoints": "0afa90af2c61e88a",
        "path.geojson": "4590efd0c1834ee2",
        "fingerprint": "a91f-8495-f1bc",
    },
}


def test_key_format_version_is_the_one_pinned():
    assert VERSION == 1


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_outputs_are_pinned(name):
    geo = load_mission(MISSIONS / f"{name}.geojson")
    planned = plan_geo_mission(geo, *PAPER_STATE)
    got = {k: hashlib.sha256(v.encode()).hexdigest()[:16] for k, v in render_outputs(planned).items()}
    key, _ = bind_key(MissionKey(*PAPER_STATE), planned)
    got["fingerprint"] = key.fingerprint()
    assert got == GOLDEN[name]


def test_first_waypoints_of_case1_in_plain_numbers():
    planned = plan_geo_mission(load_mission(MISSIONS / "case1_octagon.geojson"), *PAPER_STATE)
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

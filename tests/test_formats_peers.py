"""Independent tools read our mission files: MAVSDK's importers and MAVProxy's conversion.

* MAVSDK 4 (``MissionRaw.import_qgroundcontrol_mission_from_string`` and
  ``import_mission_planner_mission_from_string``) parses .plan and .waypoints into
  MISSION_ITEM_INT items; they must equal ours item for item (``MissionItem.key()``).
* MAVProxy loads a .waypoints with pymavlink's ``MAVWPLoader`` and sends every item through
  ``MissionItemProtocolModule.wp_to_mission_item_int`` (truncating ``int(lat * 1e7)``); the
  packed-and-decoded MISSION_ITEM_INT must again equal ours.

Both run in a subprocess: MAVSDK needs its own process-wide logging hook, and MAVProxy needs
pymavlink imported with MAVLINK20=1, which must not leak into other tests.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from protean_mav.formats.qgc_plan import plan_json
from protean_mav.formats.wpl import waypoints_text
from protean_mav.mission.item_builder import build_fence_items, build_mission_items
from protean_mav.mission.items import MissionItem, home_item

# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = pytest.mark.xdist_group("formats_peers")

REPO = Path(__file__).resolve().parents[1]
HOME = (8.545594, 47.397742, 0.0)

MAVSDK_SCRIPT = textwrap.dedent("""
    import json, socket, sys, time
    from mavsdk.component_type import ComponentType
    from mavsdk.logging import log_subscribe
    from mavsdk.mavsdk import Configuration, Mavsdk
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

    log_subscribe(lambda *a: True)
    jobs = json.load(open(sys.argv[1]))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ap = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    assert int(ap.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
    gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    assert int(gcs.add_any_connection(f"udpout://127.0.0.1:{port}")) == 0
    mr = MissionRaw(gcs.first_autopilot(20.0))

    def dump(items):
        return [[i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1, i.param2,
                 i.param3, i.param4, i.x, i.y, i.z, i.mission_type] for i in items]

    out = []
    for plan_path, wpl_path in jobs:
        p = mr.import_qgroundcontrol_mission_from_string(open(plan_path).read())
        w = mr.import_mission_planner_mission_from_string(open(wpl_path).read())
        out.append({"plan_mission": dump(p.mission_items), "plan_fence": dump(p.geofence_items),
                    "plan_rally": dump(p.rally_items), "wpl_mission": dump(w.mission_items)})
    json.dump(out, open(sys.argv[2], "w"))
""")

MAVPROXY_SCRIPT = textwrap.dedent("""
    import json, sys
    from pymavlink import mavutil, mavwp
    from MAVProxy.modules.lib.mission_item_protocol import MissionItemProtocolModule

    assert mavutil.mavlink20()
    # The module's conversion only consults has_location(), a plain method of the class.
    module = object.__new__(MissionItemProtocolModule)
    mav = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    out = []
    for path in json.load(open(sys.argv[1])):
        loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
        loader.load(path)
        items = []
        for i in range(loader.count()):
            msg = module.wp_to_mission_item_int(loader.wp(i))
            wire = mav.decode(bytearray(msg.pack(mav)))   # what goes over the link
            items.append([wire.seq, wire.frame, wire.command, wire.current, wire.autocontinue,
                          wire.param1, wire.param2, wire.param3, wire.param4, wire.x, wire.y,
                          wire.z, wire.mission_type])
        out.append(items)
    json.dump(out, open(sys.argv[2], "w"))
""")


def run_script(script: str, payload, tmp_path: Path, env_extra=None):
    job = tmp_path / "job.json"
    result = tmp_path / "result.json"
    job.write_text(json.dumps(payload))
    env = dict(os.environ)
    env.pop("MAVLINK20", None)
    env.update(env_extra or {})
    proc = subprocess.run([sys.executable, "-c", script, str(job), str(result)], cwd=REPO,
                          capture_output=True, text=True, timeout=90, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(result.read_text())


def as_key(row) -> tuple:
    seq, frame, command, current, autocontinue, p1, p2, p3, p4, x, y, z, mtype = row
    return MissionItem(seq=seq, frame=frame, command=command, current=current,
                       autocontinue=autocontinue, param1=p1, param2=p2, param3=p3, param4=p4,
                       x=x, y=y, z=z, mission_type=mtype).key()


def synthetic_copter(tmp_path: Path):
    rng = np.random.default_rng(11)
    wps = np.column_stack([HOME[0] + rng.uniform(-0.003, 0.003, 80),
                           HOME[1] + rng.uniform(-0.003, 0.003, 80)])
    items = build_mission_items(wps, altitude_m=17.3, vehicle="copter", speed_mps=2.3456789,
                                acceptance_radius_m=0.35, home_lonlat=HOME[:2])
    fence = build_fence_items(
        [(8.541, 47.394), (8.550, 47.394), (8.550, 47.401), (8.541, 47.401)],
        [[(8.5456, 47.3978), (8.5458, 47.3978), (8.5457, 47.3980)]])
    plan = tmp_path / "copter.plan"
    wpl = tmp_path / "copter.waypoints"
    plan.write_text(plan_json(items, fence, HOME, "copter"))
    wpl.write_text(waypoints_text(items, HOME))
    return items, fence, plan, wpl


def planned_campus(tmp_path: Path):
    """The real output of `protean-mav plan` on the bundled campus example."""
    from protean_mav.formats.qgc_plan import read_plan

    out = tmp_path / "campus"
    proc = subprocess.run([sys.executable, "-m", "protean_mav", "plan",
                           str(REPO / "missions" / "campus_patrol.geojson"), "-o", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    plan, wpl = out / "mission.plan", out / "mission.waypoints"
    items, fence, _ = read_plan(plan.read_text())
    return items, fence, plan, wpl


@pytest.fixture(scope="module")
def peer_files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("peers")
    return [synthetic_copter(tmp), planned_campus(tmp)]


def test_mavsdk_imports_plan_and_waypoints_identically(peer_files, tmp_path):
    jobs = [[str(plan), str(wpl)] for _, _, plan, wpl in peer_files]
    results = run_script(MAVSDK_SCRIPT, jobs, tmp_path)
    for (items, fence, _, _), got in zip(peer_files, results):
        assert len(fence) > 0 and len(items) > 10
        assert [as_key(r) for r in got["plan_mission"]] == [it.key() for it in items]
        assert [as_key(r) for r in got["plan_fence"]] == [it.key() for it in fence]
        assert got["plan_rally"] == []
        home = home_item(HOME[:2], HOME[2])
        wpl_keys = [as_key(r) for r in got["wpl_mission"]]
        assert wpl_keys[0] == home.key()
        assert wpl_keys[1:] == [it.with_seq(it.seq + 1).key() for it in items]


def test_mavproxy_sends_exactly_our_items(peer_files, tmp_path):
    paths = [str(wpl) for _, _, _, wpl in peer_files]
    results = run_script(MAVPROXY_SCRIPT, paths, tmp_path, {"MAVLINK20": "1"})
    for (items, _, _, _), rows in zip(peer_files, results):
        keys = [as_key(r) for r in rows]
        assert keys[0] == home_item(HOME[:2], HOME[2]).key()
        assert keys[1:] == [it.with_seq(it.seq + 1).key() for it in items]

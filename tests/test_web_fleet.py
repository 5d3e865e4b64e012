"""The command post's fleet state from real MAVLink 2 frames (packed and parsed by
pymavlink, no sockets): who counts as a vehicle, how keys are matched, what a stale fix
does to the state."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402
from cli_helpers import MISSIONS, run_cli  # noqa: E402

from protean_mav.mavlink.link import mavutil  # noqa: E402
from protean_mav.web.fleet import Fleet  # noqa: E402
from protean_mav.web.sources import load_mission  # noqa: E402

# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = pytest.mark.xdist_group("web_fleet")

START_UNIX = 1_800_000_000.0


def frame(sysid: int, build):
    """A message from system ``sysid`` as it arrives: packed, then parsed by pymavlink."""
    mod = mavutil().mavlink
    tx = mod.MAVLink(None, srcSystem=sysid, srcComponent=1)
    rx = mod.MAVLink(None)
    msg = rx.parse_char(build(mod).pack(tx))
    assert msg is not None and msg.get_srcSystem() == sysid
    return msg


def heartbeat(sysid, mav_type=10, autopilot=3):
    return frame(sysid, lambda m: m.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, 4, 3))


def position(sysid, lat, lon, alt_m=488.0):
    return frame(sysid, lambda m: m.MAVLink_global_position_int_message(
        0, round(lat * 1e7), round(lon * 1e7), round(alt_m * 1000), 0, 0, 0, 0, 65535))


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    d = tmp_path_factory.mktemp("fleet") / "campus"
    run_cli("plan", MISSIONS / "campus_patrol.geojson", "-o", d, check=True)
    m = load_mission(d)
    from datetime import UTC, datetime

    from protean_mav.mission.start_time import MissionStart
    from protean_mav.planning.replay import Replay

    m.replay = Replay(m.planned, MissionStart(datetime.fromtimestamp(START_UNIX, tz=UTC)))
    return m


class Clock:
    def __init__(self, t):
        self.t = t

    def __call__(self):
        return self.t


def test_only_autopilots_count_and_state_has_the_exact_shape(mission):
    clock = Clock(START_UNIX + 100.0)
    fleet = Fleet({1: mission}, clock=clock)
    lat, lon, _ = mission.replay.position_at(100.0)
    fleet.handle(position(1, lat, lon))  # before any heartbeat: still counted for a keyed id
    fleet.handle(heartbeat(200, mav_type=6, autopilot=8))  # a ground station
    fleet.handle(heartbeat(241))  # a watch --ghost vehicle
    fleet.handle(position(200, lat, lon))
    fleet.handle(heartbeat(1))
    st = fleet.state()
    assert [v["sysid"] for v in st["vehicles"]] == [1]
    v = st["vehicles"][0]
    assert set(v) == {"sysid", "actual", "predicted", "error_m", "schedule_s",
                      "current_item", "link_ok", "clock"}
    assert v["link_ok"] is True and v["actual"]["alt_m"] == 488.0
    assert v["clock"] == "ground station clock"  # no stamp of the vehicle's to go by
    assert v["error_m"] < 0.05 and abs(v["schedule_s"]) < 0.1  # it is where its key says


def test_stale_fix_keeps_position_but_drops_error_and_link(mission):
    clock = Clock(START_UNIX + 50.0)
    fleet = Fleet({1: mission}, clock=clock)
    fleet.handle(heartbeat(1))
    lat, lon, _ = mission.replay.position_at(40.0)  # 10 s behind its timetable
    fleet.handle(position(1, lat, lon))
    v = fleet.state()["vehicles"][0]
    assert v["error_m"] > 5.0 and 9.0 < v["schedule_s"] < 11.0
    clock.t += 10.0  # nothing heard for 10 s
    fleet.refresh()
    v = fleet.state()["vehicles"][0]
    assert v["link_ok"] is False and v["error_m"] is None and v["schedule_s"] is None
    assert v["actual"]["lat"] == round(lat, 7)  # the last fix stays on the map
    plat, plon, _ = mission.replay.position_at(60.0)
    assert v["predicted"] == {"lat": round(plat, 7), "lon": round(plon, 7)}  # moved on


def test_a_key_without_system_id_goes_to_the_first_vehicle_heard(mission):
    fleet = Fleet({}, [mission], clock=Clock(START_UNIX))
    heard = []
    fleet.on_new_vehicle = lambda s, m: heard.append((s, m))
    fleet.handle(heartbeat(7))
    fleet.handle(heartbeat(8))
    assert heard == [(7, mission), (8, None)]
    vs = fleet.state()["vehicles"]
    assert vs[0]["predicted"] is not None and vs[1]["predicted"] is None

"""The fleet on MAVLink without a vehicle: which link reaches which vehicle, and the drop
record (``fleet drop``) that keep-time --fleet applies and allies replay from."""

from __future__ import annotations

import json

import pytest
from fleet_helpers import SQUARE, mission

from protean_mav.cli import main
from protean_mav.errors import MissionInputError
from protean_mav.fleet.document import FleetFileError
from protean_mav.fleet.keys import new_fleet_key
from protean_mav.fleet.records import connect_map, drop_document, read_drop
from protean_mav.web.sources import load_fleet


def test_connect_map():
    ids = [11, 12, 13]
    assert connect_map(["udpin:0.0.0.0:14550"], ids) == dict.fromkeys(ids, "udpin:0.0.0.0:14550")
    assert connect_map(["a:1", "b:2", "c:3"], ids) == {11: "a:1", 12: "b:2", 13: "c:3"}
    assert connect_map(["11=a:1", "12,13=b:2"], ids) == {11: "a:1", 12: "b:2", 13: "b:2"}
    for specs, words in [(["a:1", "b:2"], "given 2 times for 3"),
                         (["11=a:1", "b:2"], "every link as SYSIDS=URL, or none"),
                         (["11=a:1", "12=b:2"], "no link for vehicle 13"),
                         (["11,12=a:1", "12,13=b:2"], "vehicle 12 is given two links"),
                         (["14=a:1"], "no vehicle 14 in this fleet"), ([], "needs --connect")]:
        with pytest.raises(MissionInputError, match=words):
            connect_map(specs, ids)


def test_drop_record_is_authenticated_by_the_fleet_key():
    k = new_fleet_key()
    raw = drop_document(k, 12, 1, 700.25, "test")
    assert read_drop(raw, "drop.json", k)["drop_s"] == 700.25
    with pytest.raises(FleetFileError, match="not written with this fleet key"):
        read_drop(raw, "drop.json", new_fleet_key())
    doc = json.loads(raw)
    doc["drop_s"] = 100.0  # edited by hand
    with pytest.raises(FleetFileError, match="MAC does not match"):
        read_drop(json.dumps(doc).encode(), "drop.json", k)


def test_fleet_drop_then_where(tmp_path, capsys):
    src = mission(tmp_path, "sq", SQUARE)
    out = tmp_path / "f"
    assert main(["plan", src, "-o", str(out), "--vehicles", "3", "--system-ids", "4,5,6"]) == 0
    fleet = str(out / "fleet.json")
    # the command post (serve --fleet) on the fleet timetable, until drop.json appears
    served = load_fleet(fleet, None)
    served.drops.poll_s = 0.0  # look at every prediction (the server: every 0.5 s)
    before = {s: m.schedule_time(100.0) for s, m in served.missions.items()}
    assert None not in before.values()
    capsys.readouterr()
    assert main(["fleet", "drop", fleet, "5"]) == 2  # no --at and nothing flying
    assert "fleet-start.json is missing" in capsys.readouterr().err
    assert main(["fleet", "drop", fleet, "5", "--at", "30"]) == 0
    assert "vehicle 5 dropped at 30.0 s" in capsys.readouterr().out
    assert main(["fleet", "drop", fleet, "6", "--at", "40"]) == 2
    assert "one drop per fleet" in capsys.readouterr().err
    # `fleet where` reads the recorded drop as --drop 5@30 says it
    assert main(["fleet", "where", fleet, "--at", "100", "--json"]) == 0
    recorded = json.loads(capsys.readouterr().out)
    assert main(["fleet", "where", fleet, "--at", "100", "--drop", "5@30", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == recorded
    assert [r["lat"] is None for r in recorded] == [False, True, False]
    # ... then predicts what `fleet where` replays: the others re-spaced, 5 nowhere
    after = {s: m.schedule_time(100.0) for s, m in served.missions.items()}
    assert after == {r["system_id"]: r["schedule_s"] for r in recorded}
    assert after[4] != before[4] and after[6] != before[6]
    assert served.missions[5].schedule_time(29.0) is not None  # before its drop: predicted
    # a drop.json of another fleet key is said once and not applied
    other = load_fleet(fleet, None)
    other.drops.poll_s = 0.0
    (out / "drop.json").write_bytes(drop_document(new_fleet_key(), 5, 1, 30.0, "forged"))
    capsys.readouterr()
    assert [other.missions[s].schedule_time(100.0) for s in (4, 5)] == [before[4], before[5]]
    assert capsys.readouterr().err.count("not written with this fleet key") == 1


def test_keeper_steers_by_the_newest_fix_of_a_read_turn():
    """Of a turn's backlog each vehicle's law gets every other message in order, then only
    its newest position (a fix costs the law ~1 ms: taking every one, a loaded keeper fell
    seconds behind); a vehicle of another link or dropped gets nothing."""
    from types import SimpleNamespace

    from pymavlink.dialects.v20 import ardupilotmega as M

    from protean_mav.mavlink.fleet_keeper import FleetKeeper

    def msg(sysid, m):
        m._header = SimpleNamespace(srcSystem=sysid, srcComponent=1)
        return m

    def fix(sysid, t_ms):
        return msg(sysid, M.MAVLink_global_position_int_message(t_ms, 0, 0, 0, 0, 0, 0, 0, 0))

    backlog = [fix(1, 100), msg(1, M.MAVLink_mission_current_message(3)), fix(2, 100),
               fix(1, 200), msg(2, M.MAVLink_command_ack_message(178, 0)), fix(1, 300),
               fix(3, 100), fix(2, 200)]
    link = SimpleNamespace(recv=lambda _t: backlog.pop(0) if backlog else None)
    got: dict[int, list] = {1: [], 2: [], 3: []}
    members = [SimpleNamespace(system_id=s, link=link, dropped=s == 3,
                               run=SimpleNamespace(handle=got[s].append)) for s in (1, 2, 3)]
    keeper = SimpleNamespace(members=members)
    FleetKeeper._read_turn(keeper, link)  # type: ignore[arg-type]
    seen = {s: [(m.get_type(), getattr(m, "time_boot_ms", None)) for m in got[s]] for s in got}
    assert seen == {1: [("MISSION_CURRENT", None), ("GLOBAL_POSITION_INT", 300)],
                    2: [("COMMAND_ACK", None), ("GLOBAL_POSITION_INT", 200)], 3: []}


def test_speed_acks_are_taken_only_when_addressed_to_us():
    """On a radio shared with another ground station (several vehicles behind one port),
    a COMMAND_ACK counts for the time-keeper only when it targets its system and component
    (or 0), as MAVLink routing delivers it."""
    from types import SimpleNamespace

    from pymavlink.dialects.v20 import ardupilotmega as M

    from protean_mav.mavlink.keeper_link import KeeperRun

    run = SimpleNamespace(link=SimpleNamespace(source_system=255, source_component=190))
    for target, ours in (((255, 190), True), ((0, 0), True), ((254, 190), False),
                         ((255, 1), False)):
        ack = M.MAVLink_command_ack_message(178, 0, 0, 0, *target)
        assert KeeperRun._acks_us(run, ack) is ours, target  # type: ignore[arg-type]

"""Failure cases a mission client must survive, with a scripted pymavlink vehicle.

These are the behaviours MAVSDK's autopilot cannot be made to show (never answering,
NO_SPACE, dropping the link halfway, legacy MISSION_REQUEST, shuffled and repeated
requests, a lost final ACK). Each failing command must end within its --timeout with
exactly one line on stderr, no traceback, and a non-zero exit code.
"""

from __future__ import annotations

import time

import pytest
from upload_helpers import ScriptedVehicle, run_cli, sample_items, stderr_lines

from protean_mav.formats.qgc_plan import plan_json
from protean_mav.mavlink.autopilot import find_autopilot
from protean_mav.mavlink.link import open_link
from protean_mav.mavlink.mission_client import MissionClient
from protean_mav.mavlink.upload import with_home

HOME = (8.5456, 47.3977, 408.0)


@pytest.fixture
def plan_dir(tmp_path):
    out = tmp_path / "m"
    out.mkdir()
    (out / "mission.plan").write_text(plan_json(sample_items(30), [], HOME, "rover"))
    return out


def _fails_cleanly(proc, elapsed_s, timeout_s, *words):
    lines = stderr_lines(proc)
    assert proc.returncode not in (0, None), proc.stdout
    assert "Traceback" not in proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("protean-mav: error: ")
    for w in words:
        assert w in lines[0], lines[0]
    # + interpreter start-up, generously: the command itself is bounded by --timeout
    assert elapsed_s < timeout_s + 4.0
    return lines[0]


def _run(*args):
    t0 = time.monotonic()
    proc = run_cli(*args, timeout_s=60)
    return proc, time.monotonic() - t0


def test_vehicle_never_answers_heartbeat(plan_dir):
    with ScriptedVehicle("mute") as v:
        proc, dt = _run("upload", str(plan_dir), "--connect", v.url, "--timeout", "3")
    _fails_cleanly(proc, dt, 3, "no heartbeat", "signed MAVLink")


def test_vehicle_never_answers_mission_count(plan_dir):
    with ScriptedVehicle("silent") as v:
        proc, dt = _run("upload", str(plan_dir), "--connect", v.url, "--timeout", "4")
    _fails_cleanly(proc, dt, 4, "no answer from", "signed MAVLink")


def test_no_space_reports_capacity_found_by_asking(plan_dir):
    with ScriptedVehicle("no_space", capacity=17) as v:
        proc, dt = _run("upload", str(plan_dir), "--connect", v.url, "--timeout", "10")
        counts = list(v.counts_seen)
    line = _fails_cleanly(proc, dt, 10, "no room for 30 items", "at most 17", "by 13 items")
    assert "found by asking" in line
    assert counts[0] == 30 and len(counts) > 2  # it really probed


def test_link_dropped_halfway(plan_dir):
    # the retry budget, not the deadline, ends it (a few seconds once the vehicle falls
    # silent); the deadline is generous so that a slow start on a loaded machine cannot
    # spend it first and end the upload with the generic "no answer before the timeout"
    with ScriptedVehicle("drop", drop_after=12) as v:
        proc, dt = _run("upload", str(plan_dir), "--connect", v.url, "--timeout", "30")
    _fails_cleanly(proc, dt, 30, "stopped at item 12 of 30")
    print(f"link drop reported after {dt:.1f} s")


def test_bad_url_and_missing_file_are_one_line(tmp_path, plan_dir):
    proc, dt = _run("upload", str(plan_dir), "--connect", "bogus://x", "--timeout", "3")
    _fails_cleanly(proc, dt, 3, "not understood")
    proc, dt = _run("upload", str(tmp_path / "nope"), "--connect", "udpout:127.0.0.1:9")
    _fails_cleanly(proc, dt, 3, "no such file")


# -- protocol behaviours, at library level ------------------------------------------------


def _client(v, timeout_s=10.0):
    link = open_link(v.url)
    vehicle = find_autopilot(link, timeout_s=5)
    return link, vehicle, MissionClient(link, vehicle, deadline=time.monotonic() + timeout_s)


@pytest.mark.parametrize("behaviour", ["legacy", "shuffle", "lose_ack"])
def test_awkward_but_valid_vehicles(behaviour):
    items = sample_items(25)
    with ScriptedVehicle(behaviour, seed=3) as v:
        link, _vehicle, client = _client(v)
        try:
            res = client.upload(items)
            stored = client.download()
        finally:
            link.close()
    assert [s.key() for s in stored] == [i.key() for i in items]
    assert res.confirmed_by_readback == (behaviour == "lose_ack")


def test_ardupilot_gets_home_as_item0_and_px4_does_not():
    items = sample_items(10)
    with ScriptedVehicle("normal", autopilot=3, vehicle_type=10) as v:
        link, vehicle, client = _client(v)
        try:
            assert vehicle.home_is_item0 and vehicle.flavour == "ArduPilot"
            full = with_home(items, vehicle, HOME)
            client.upload(full)
            stored = client.download()
        finally:
            link.close()
    assert len(stored) == 11
    assert stored[0].x == 473977000 and stored[0].y == 85456000 and stored[0].z == 408.0
    assert [s.key()[1:] for s in stored[1:]] == [i.key()[1:] for i in items]
    with ScriptedVehicle("normal", autopilot=12, vehicle_type=2) as v:
        link, vehicle, _ = _client(v)
        link.close()
    assert not vehicle.home_is_item0 and vehicle.is_copter
    assert with_home(items, vehicle, HOME) == items


def test_ghost_and_gcs_heartbeats_are_not_the_vehicle():
    from protean_mav.mavlink.autopilot import DEFAULT_GHOST_SYSTEM_ID

    with ScriptedVehicle("normal", sysid=DEFAULT_GHOST_SYSTEM_ID) as ghost:
        link = open_link(ghost.url)
        try:
            with pytest.raises(Exception) as exc:
                find_autopilot(link, timeout_s=1.5)
        finally:
            link.close()
    assert "ghost vehicle" in str(exc.value)


def test_verify_names_first_differing_item_and_field():
    from dataclasses import replace

    from protean_mav.mission.items import compare_items

    a = sample_items(5)
    b = list(a)
    b[3] = replace(b[3], y=b[3].y + 1)
    assert "item 3 differs in y (longitude degE7)" in compare_items(a, b)
    b[3] = replace(a[3], param4=0.0)  # NaN yaw became 0
    assert "item 3 differs in param4" in compare_items(a, b)
    assert compare_items(a, list(a)) is None
    assert "holds 4 items" in compare_items(a, a[:4])


def test_url_parsing_and_mavsdk_equivalents():
    from protean_mav.errors import LinkError
    from protean_mav.mavlink.link import parse_url

    assert parse_url("udpout:10.0.0.2:14550").mavsdk_url() == "udpout://10.0.0.2:14550"
    assert parse_url("udpin:0.0.0.0:14550").mavsdk_url() == "udpin://0.0.0.0:14550"
    assert parse_url("tcp:127.0.0.1:5760").mavsdk_url() == "tcpout://127.0.0.1:5760"
    ser = parse_url("/dev/ttyUSB0", baud=115200)
    assert ser.kind == "serial" and ser.mavsdk_url() == "serial:///dev/ttyUSB0:115200"
    assert parse_url("/dev/ttyUSB0").baud == 57600
    for bad in ("bogus://x", "udpout::14550", "udpin:0.0.0.0:70000", "", "serial:/dev/x:57600"):
        with pytest.raises(LinkError):
            parse_url(bad)
    with pytest.raises(LinkError, match="serial devices only"):
        parse_url("udpin:0.0.0.0:14550", baud=57600)


def test_tcp_refused_is_one_line(plan_dir):
    from upload_helpers import free_udp_port

    proc, dt = _run("upload", str(plan_dir), "--connect", f"tcp:127.0.0.1:{free_udp_port()}",
                    "--timeout", "5")
    _fails_cleanly(proc, dt, 5, "cannot open tcp:", "refused")


@pytest.mark.parametrize("behaviour, kw, timeout_s, words", [
    ("silent", {}, 4, ("no answer from", "signed MAVLink")),
    ("no_space", {"capacity": 17}, 10, ("no room for 30 items",)),
    ("drop", {"drop_after": 12}, 8, ("stopped at item 12 of 30",)),
])
def test_mavsdk_backend_failures_are_one_line(plan_dir, behaviour, kw, timeout_s, words):
    with ScriptedVehicle(behaviour, **kw) as v:
        proc, dt = _run("upload", str(plan_dir), "--connect", v.url, "--backend", "mavsdk",
                        "--timeout", str(timeout_s))
    _fails_cleanly(proc, dt, timeout_s, *words)

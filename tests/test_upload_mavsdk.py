"""`protean-mav upload` against MAVSDK in the autopilot role (MissionRawServer).

MAVSDK is the judge: every item it receives must equal the plan file's item, bit for bit
(MissionItem.key(): int32 lat/lon, float32 params and altitude, NaN-safe).
"""

from __future__ import annotations

import json

import pytest
from upload_helpers import as_key, mavsdk_autopilot, run_cli, sample_items, stderr_lines

from protean_mav.formats.qgc_plan import plan_json, read_plan
from protean_mav.formats.wpl import read_waypoints, waypoints_text
from protean_mav.mission.item_builder import fence_items_e7

HOME = (8.5456, 47.3977, 408.0)


def _fence():
    return fence_items_e7([
        (True, [(473950000, 85420000), (473950000, 85490000), (474000000, 85490000),
                (474000000, 85420000)]),
        (False, [(473970000, 85450000), (473972000, 85452000), (473970000, 85454000)]),
    ])


def _write_plan(tmp_path, n=150, fence=True):
    text = plan_json(sample_items(n), _fence() if fence else [], HOME, "rover")
    out = tmp_path / "mission"
    out.mkdir()
    (out / "mission.plan").write_text(text)
    return out, read_plan(text)


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_upload_plan_to_mavsdk_autopilot_bit_exact(tmp_path, backend):
    outdir, (items, fence, _home) = _write_plan(tmp_path, n=150)
    with mavsdk_autopilot() as ap:
        proc = run_cli("upload", str(outdir), "--connect", ap.url, "--verify",
                       "--timeout", "30", "--backend", backend)
        assert proc.returncode == 0, proc.stderr
        assert "Traceback" not in proc.stderr
        missions = ap.wait_missions(2)
    # MAVSDK's server reports the mission and the fence uploads alike.
    by_type = {plan[0].mission_type: (res, plan) for res, plan in missions if plan}
    assert sorted(by_type) == [0, 1]
    result, received = by_type[0]
    assert result == 1  # MissionRawServerResult.SUCCESS
    assert [as_key(g) for g in by_type[1][1]] == [f.key() for f in fence]
    # MAVSDK's autopilot is generic flavour: no home item inserted.
    assert len(received) == len(items) == 150
    for got, want in zip(received, items):
        assert as_key(got) == want.key(), f"item {want.seq} differs"
    assert [it.key() for it in items] == [it.key() for it in sample_items(150)]
    assert "verified" in proc.stdout
    assert f"{len(fence)} fence items" in proc.stdout
    # MissionRawServer has no @MISSION file: the upload falls back and says so
    assert "path: mission protocol (" in proc.stdout, proc.stdout


def test_upload_waypoints_file(tmp_path):
    items = sample_items(60, seed=7)
    text = waypoints_text(items, HOME)
    path = tmp_path / "route.waypoints"
    path.write_text(text)
    _home, want = read_waypoints(text)
    with mavsdk_autopilot() as ap:
        proc = run_cli("upload", str(path), "--connect", ap.url, "--timeout", "20")
        assert proc.returncode == 0, proc.stderr
        missions = ap.wait_missions(1)
    received = missions[0][1]
    assert [as_key(g) for g in received] == [w.key() for w in want]


def test_progress_quiet_off_terminal_and_status_on_stdout(tmp_path):
    outdir, _ = _write_plan(tmp_path, n=40, fence=False)
    with mavsdk_autopilot() as ap:
        proc = run_cli("upload", str(outdir), "--connect", ap.url, "--timeout", "20")
    assert proc.returncode == 0
    assert proc.stderr.strip() == ""  # no progress bar on a pipe
    assert "40 items uploaded" in proc.stdout


def test_signing_key_refused_by_mavsdk_backend(tmp_path):
    from protean_mav.mavlink.signing import create_signing_key

    outdir, _ = _write_plan(tmp_path, n=5, fence=False)
    key = tmp_path / "team.sig"
    create_signing_key(key)
    proc = run_cli("upload", str(outdir), "--connect", "udpout:127.0.0.1:9", "--backend",
                   "mavsdk", "--signing-key", str(key), "--timeout", "5")
    assert proc.returncode != 0
    lines = stderr_lines(proc)
    assert len(lines) == 1 and "cannot sign" in lines[0]
    assert key.read_text() not in proc.stdout + proc.stderr


def test_help_has_examples():
    proc = run_cli("upload", "--help")
    assert proc.returncode == 0
    assert "Examples:" in proc.stdout and "--connect" in proc.stdout


def test_start_json_format_roundtrip(tmp_path):
    from datetime import UTC, datetime

    from protean_mav.formats.mission_source import MissionSource
    from protean_mav.mavlink.autopilot import Vehicle
    from protean_mav.mavlink.control import CommandAck, StartRecord, write_start_file
    from protean_mav.mission.start_time import read_start_file

    t = 1_800_000_000.123456
    ack = CommandAck(300, 0, t)
    rec = StartRecord(datetime.fromtimestamp(t, tz=UTC), ack, ack, ack)
    src = MissionSource(str(tmp_path / "mission.plan"), str(tmp_path), (), (), None)
    path = write_start_file(src, Vehicle(1, 1, 3, 10), rec, 12)
    doc = json.loads(path.read_text())
    assert doc["format"] == "protean-mav start" and doc["first_item"] == 1
    assert doc["start_utc"].endswith("Z")
    assert read_start_file(tmp_path)[1].timestamp() == pytest.approx(t, abs=1e-6)
    assert (path.stat().st_mode & 0o777) == 0o644


def test_start_json_is_read_by_replay(tmp_path):
    """The lead's ally replay reads the start file that upload --start writes."""
    from datetime import UTC, datetime

    from protean_mav.formats.mission_source import MissionSource
    from protean_mav.mavlink.autopilot import Vehicle
    from protean_mav.mavlink.control import CommandAck, StartRecord, write_start_file
    from protean_mav.mission.start_time import read_start_file

    t = 1_800_000_123.5
    ack = CommandAck(300, 0, t)
    rec = StartRecord(datetime.fromtimestamp(t, tz=UTC), ack, ack, ack)
    src = MissionSource(str(tmp_path / "mission.plan"), str(tmp_path), (), (), None)
    path = write_start_file(src, Vehicle(1, 1, 12, 2), rec, 5)
    start, when = read_start_file(path)
    assert when.timestamp() == t
    assert datetime.fromisoformat(start.replace("Z", "+00:00")).timestamp() == t


def test_upload_over_tcp_to_mavsdk_tcpin(tmp_path):
    from mavsdk.component_type import ComponentType
    from mavsdk.mavsdk import Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer
    from upload_helpers import free_udp_port

    outdir, (items, _fence, _home) = _write_plan(tmp_path, n=80, fence=False)
    port = free_udp_port()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    assert int(sdk.add_any_connection(f"tcpin://127.0.0.1:{port}")) == 0
    server = MissionRawServer(sdk.server_component())
    got = []
    server.subscribe_incoming_mission(lambda res, plan, _ud: got.append(plan.mission_items))
    try:
        proc = run_cli("upload", str(outdir), "--connect", f"tcp:127.0.0.1:{port}",
                       "--verify", "--timeout", "20")
    finally:
        server.destroy()
        sdk.destroy()
    assert proc.returncode == 0, proc.stderr
    assert [as_key(g) for g in got[0]] == [i.key() for i in items]


def test_progress_drawn_on_a_terminal(tmp_path):
    """With stderr on a pseudo-terminal the progress line appears; stdout keeps status."""
    import os
    import pty
    import subprocess
    import sys
    import threading

    from upload_helpers import REPO

    outdir, _ = _write_plan(tmp_path, n=300, fence=False)
    with mavsdk_autopilot() as ap:
        master, slave = pty.openpty()
        chunks = []

        def drain():  # read the terminal while the child runs, so it can never block
            while True:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO once the child's side is closed and drained
                    return
                if not data:
                    return
                chunks.append(data)

        reader = threading.Thread(target=drain, daemon=True)
        reader.start()
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "protean_mav", "upload", str(outdir), "--connect",
                 ap.url, "--verify", "--timeout", "20"],
                cwd=REPO, stdout=subprocess.PIPE, stderr=slave, timeout=60, text=True)
        finally:
            os.close(slave)
            reader.join(timeout=10)
            os.close(master)
    assert proc.returncode == 0
    tty_text = b"".join(chunks).decode()
    assert "mission upload: item 300 of 300" in tty_text
    assert "mission verify: item 300 of 300" in tty_text
    assert "300 items uploaded" in proc.stdout


def _first_ftp_operation(op: str, root=None):
    """One FTP read or write of @MISSION/mission.dat to a MAVSDK vehicle (its FtpServer
    serving ``root``, if given); the FtpError it ends in, and the client."""
    import time

    from mavsdk.plugins.ftp_server.ftp_server import FtpServer

    from protean_mav.mavlink.autopilot import find_autopilot
    from protean_mav.mavlink.ftp import mission_dat
    from protean_mav.mavlink.ftp.protocol import FtpError
    from protean_mav.mavlink.ftp_transfer import FtpLink
    from protean_mav.mavlink.link import open_link

    with mavsdk_autopilot() as ap:
        files = None
        if root is not None:
            files = FtpServer(ap.mavsdk.server_component())
            files.set_root_dir(str(root))
        link = open_link(ap.url)
        try:
            vehicle = find_autopilot(link, timeout_s=10)
            ftp = FtpLink(link, vehicle, deadline=time.monotonic() + 20, session=0x5A)
            now = time.monotonic()
            path = mission_dat.PATHS[0]
            first = (ftp.client.read(path, now) if op == "read"
                     else ftp.client.write(path, b"\x00" * 600, now))
            with pytest.raises(FtpError) as refused:
                ftp.run(first)
        finally:
            link.close()
            if files is not None:
                files.destroy()
    return refused.value, ftp.client


@pytest.mark.parametrize("op", ["read", "write"])
def test_mavsdk_refuses_ftp_at_its_first_answer(op):
    """MAVSDK's FTP server (no root folder here) refuses every open with a NAK that carries
    session 0 whatever the request's (mavlink_ftp_server.cpp answers with a fresh
    PayloadHeader). That refusal ends the operation at the first answer: the client once
    dropped it as another session's and asked again for 12 timeouts (14 s an upload)."""
    from protean_mav.mavlink.ftp.protocol import ERR_FAIL

    refused, client = _first_ftp_operation(op)
    assert refused.nak == ERR_FAIL, refused
    assert "cannot" in str(refused)
    assert client.retransmissions == 0  # every request answered at its first send


@pytest.mark.parametrize("op", ["read", "write"])
def test_mavsdk_file_server_open_ends_at_its_first_answer(op, tmp_path):
    """With a root folder (FtpServer.set_root_dir) that holds @MISSION/mission.dat, MAVSDK's
    FTP server opens the file and answers with session 0, not ours. Those files are not
    ArduPilot's plans (writing one changes no mission), so the operation ends at that
    first answer; dropped as another session's, it was asked again until the FTP attempt
    gave up: an `upload --verify` of 20 items took 14.3 s instead of 1.0 s."""
    (tmp_path / "@MISSION").mkdir()
    (tmp_path / "@MISSION" / "mission.dat").write_bytes(b"\x00" * 10)
    refused, client = _first_ftp_operation(op, tmp_path)
    assert "session 0" in str(refused) and "MAVSDK" in str(refused)
    assert client.retransmissions == 0  # the first answer ended it

"""`protean-mav upload` choosing MAVLink FTP or the mission protocol, through protean-sitl.

* 10 consecutive FTP `upload --verify` runs through `--loss 0.2`, each bit-identical
  (20 and more in `bench.bench_suite_soaks lossy-uploads`)
  (checked by --verify's FTP read-back, and independently by a mission-protocol download
  afterwards);
* `protean-sitl --no-ftp`: `upload` falls back to the mission protocol and says so;
  `--via ftp` insists, and fails in one line;
* `download` writes what the vehicle holds as .plan and .waypoints, by either path;
* progress is reported in items for the FTP path too.
"""

from __future__ import annotations

import time

import pytest
from upload_helpers import Sitl, consecutive_lossy_runs, run_cli, sample_items, stderr_lines

from protean_mav.formats.qgc_plan import plan_json, read_plan
from protean_mav.formats.wpl import read_waypoints
from protean_mav.mission.item_builder import fence_items_e7

SITL_HOME = (8.545594, 47.397742, 488.0)


def _plan(tmp_path, n, fence=()):
    out = tmp_path / "m"
    out.mkdir(exist_ok=True)
    text = plan_json(sample_items(n), list(fence), SITL_HOME, "rover")
    (out / "mission.plan").write_text(text)
    items, fence_items, _home = read_plan(text)
    return out, items, fence_items


@pytest.mark.slow
def test_consecutive_lossy_ftp_uploads_bit_identical(tmp_path, capsys):
    outdir, items, _ = _plan(tmp_path, 200)
    consecutive_lossy_runs(capsys, outdir, items, seed=14, via="ftp", said="path: MAVLink FTP")


def test_no_ftp_vehicle_gets_the_mission_protocol_and_the_user_is_told(tmp_path):
    outdir, items, _ = _plan(tmp_path, 40)
    with Sitl("--no-ftp") as sitl:
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--verify",
                       "--timeout", "30")
        assert proc.returncode == 0, proc.stderr
        assert ("path: mission protocol (ArduPilot rover (system 1, component 1) does not "
                "advertise MAVLink FTP)") in proc.stdout
        assert "verified" in proc.stdout
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--via", "ftp",
                       "--timeout", "30")
        assert proc.returncode == 3
        assert stderr_lines(proc) == ["protean-mav: error: --via ftp: ArduPilot rover "
                                      "(system 1, component 1) does not advertise MAVLink FTP"]


def test_auto_takes_ftp_when_offered_and_mission_when_told(tmp_path):
    fence = fence_items_e7([(True, [(473950000, 85420000), (473950000, 85490000),
                                    (474000000, 85490000), (474000000, 85420000)])])
    outdir, items, fence_items = _plan(tmp_path, 80, fence)
    with Sitl() as sitl:
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--verify",
                       "--timeout", "30")
        assert proc.returncode == 0, proc.stderr
        assert "path: MAVLink FTP" in proc.stdout
        assert "fence: by the mission protocol" in proc.stdout
        assert "verified: the vehicle holds exactly the planned 81 items and 4 fence items" \
            in proc.stdout
        for via in ("ftp", "mission"):
            for suffix in ("plan", "waypoints"):
                out = tmp_path / f"{via}.{suffix}"
                proc = run_cli("download", "--connect", sitl.url, "-o", str(out),
                               "--via", via, "--timeout", "30")
                assert proc.returncode == 0, proc.stderr
                assert ("path: MAVLink FTP" if via == "ftp" else
                        "path: mission protocol (--via mission)") in proc.stdout
        # both paths write the same files, and they hold what was planned
        for suffix in ("plan", "waypoints"):
            assert (tmp_path / f"ftp.{suffix}").read_text() == \
                (tmp_path / f"mission.{suffix}").read_text()
        got, got_fence, home = read_plan((tmp_path / "ftp.plan").read_text())
        assert [g.key() for g in got] == [i.key() for i in items]
        assert [g.key() for g in got_fence] == [f.key() for f in fence_items]
        _home, wp = read_waypoints((tmp_path / "ftp.waypoints").read_text())
        assert [g.key() for g in wp] == [i.key() for i in items]
        assert "4 fence and 0 rally items not written" in proc.stdout


def test_download_refuses_other_suffixes_before_connecting(tmp_path):
    proc = run_cli("download", "--connect", "udpout:127.0.0.1:9", "-o",
                   str(tmp_path / "x.json"), "--timeout", "5")
    assert proc.returncode == 2
    assert stderr_lines(proc) == [f"protean-mav: error: {tmp_path / 'x.json'}: the output "
                                  "must end in .waypoints or .plan"]
    assert not (tmp_path / "x.json").exists()


def test_ftp_path_reports_progress_in_items():
    from protean_mav.mavlink.upload import PymavlinkBackend
    from protean_mav.mavlink.upload_path import ChosenPath
    from protean_mav.sitl import SitlConfig, Vehicle

    items = sample_items(300)
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=10)) as v:
        said = []
        be = ChosenPath(PymavlinkBackend(f"udpout:127.0.0.1:{v.port}",
                                         deadline=time.monotonic() + 60), "auto", said.append)
        try:
            be.connect(10)
            from protean_mav.mission.items import renumber

            items = renumber(items, 0)
            up, down = [], []
            res = be.upload(items, 0, lambda k, n: up.append((k, n)))
            back = be.download(0, lambda k, n: down.append((k, n)))
        finally:
            be.close()
    assert be.path == "ftp" and said == ["path: MAVLink FTP (ArduPilot's @MISSION/@FENCE/@RALLY "
                                         "files)"]
    assert res.count == 300 and [b.key() for b in back] == [i.key() for i in items]
    for seen in (up, down):
        assert seen[-1] == (300, 300)
        assert len(seen) > 3 and all(n == 300 for _k, n in seen), seen
        assert [k for k, _n in seen] == sorted(k for k, _n in seen)


def test_via_ftp_with_the_mavsdk_backend_is_a_one_line_error(tmp_path):
    outdir, _items, _ = _plan(tmp_path, 5)
    with Sitl() as sitl:
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--backend", "mavsdk",
                       "--via", "ftp", "--timeout", "20")
    assert proc.returncode == 3
    assert stderr_lines(proc) == ["protean-mav: error: --via ftp: the mavsdk backend has no "
                                  "MAVLink FTP client"]


def test_a_vehicle_silent_on_autopilot_version_still_gets_ftp_and_the_read_is_the_backup():
    """The advertisement and @MISSION are asked for at once: a vehicle that never answers
    AUTOPILOT_VERSION but serves the file takes FTP (it used to cost the 3 s timeout and
    then fell back to the mission protocol), and upload's backup read is that same read
    (no second FTP read of @MISSION); the fence backup came by the mission protocol."""
    from protean_mav.mavlink.upload import PymavlinkBackend
    from protean_mav.mavlink.upload_path import ChosenPath
    from protean_mav.mission.items import renumber
    from protean_mav.sitl import SitlConfig, Vehicle

    items = renumber(sample_items(40), 0)
    fence = fence_items_e7([(True, [(473950000, 85420000), (473950000, 85490000),
                                    (474000000, 85490000)])])
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=10)) as v:
        v.mission.replace_plan(0, items)
        v.mission.replace_plan(1, renumber(fence, 1))
        answer = v.telemetry.send_requested
        v.telemetry.send_requested = lambda mid: True if mid == 148 else answer(mid)
        said = []
        be = ChosenPath(PymavlinkBackend(f"udpout:127.0.0.1:{v.port}",
                                         deadline=time.monotonic() + 60), "auto", said.append,
                        read_mission_first=True)
        try:
            be.connect(10)
            requests = be.ftp.client.requests_sent
            got = be.download(0)
            got_fence = be.download(1)
            assert be.ftp.client.requests_sent == requests  # no FTP request more
            be.upload(items[:5], 0)  # the prefetched copy is dropped by a write
            assert [b.key() for b in be.download(0)] == [i.key() for i in items[:5]]
        finally:
            be.close()
    assert be.path == "ftp" and said[0].startswith("path: MAVLink FTP")
    assert [b.key() for b in got] == [i.key() for i in items]
    assert [b.key() for b in got_fence] == [f.key() for f in renumber(fence, 1)]

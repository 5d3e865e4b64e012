"""MAVLink 2 signing between `protean-mav upload --signing-key` and a signing SITL.

A vehicle that signs rejects unsigned or wrongly signed packets and, on a udpin link,
therefore never learns whom to answer: the uploader must say so in one line.
"""

from __future__ import annotations

import pytest
from upload_helpers import Sitl, run_cli, sample_items, stderr_lines

from protean_mav.formats.qgc_plan import plan_json
from protean_mav.mavlink.signing import create_signing_key

SITL_HOME = (8.545594, 47.397742, 488.0)


@pytest.fixture
def setup(tmp_path):
    out = tmp_path / "m"
    out.mkdir()
    (out / "mission.plan").write_text(plan_json(sample_items(30), [], SITL_HOME, "rover"))
    good, bad = tmp_path / "vehicle.sig", tmp_path / "other.sig"
    create_signing_key(good)
    create_signing_key(bad)
    with Sitl("--signing-key", str(good)) as sitl:
        yield out, sitl, good, bad


def _secrets(*paths):
    return [p.read_text().splitlines()[-1] for p in paths]


def test_signed_upload_succeeds(setup):
    out, sitl, good, bad = setup
    proc = run_cli("upload", str(out), "--connect", sitl.url, "--signing-key", str(good),
                   "--verify", "--timeout", "30")
    assert proc.returncode == 0, proc.stderr
    assert "verified" in proc.stdout
    assert "path: MAVLink FTP" in proc.stdout  # FTP packets are signed like the rest
    for s in _secrets(good, bad):
        assert s not in proc.stdout + proc.stderr


def test_unsigned_upload_fails_clearly(setup):
    out, sitl, _good, _bad = setup
    proc = run_cli("upload", str(out), "--connect", sitl.url, "--timeout", "4")
    lines = stderr_lines(proc)
    assert proc.returncode == 3 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert "no answer — is the vehicle expecting signed MAVLink?" in lines[0]


def test_wrong_key_fails_clearly(setup):
    out, sitl, good, bad = setup
    proc = run_cli("upload", str(out), "--connect", sitl.url, "--signing-key", str(bad),
                   "--timeout", "4")
    lines = stderr_lines(proc)
    assert proc.returncode == 3 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert "signing key" in lines[0]
    for s in _secrets(good, bad):
        assert s not in proc.stdout + proc.stderr


def test_key_file_readable_by_others_is_refused(setup, tmp_path):
    out, sitl, good, _bad = setup
    good.chmod(0o644)
    proc = run_cli("upload", str(out), "--connect", sitl.url, "--signing-key", str(good),
                   "--timeout", "4")
    lines = stderr_lines(proc)
    assert proc.returncode != 0 and len(lines) == 1 and "chmod 600" in lines[0]


def test_signed_uploader_rejects_unsigned_vehicle(tmp_path):
    out = tmp_path / "m2"
    out.mkdir()
    (out / "mission.plan").write_text(plan_json(sample_items(5), [], SITL_HOME, "rover"))
    key = tmp_path / "k.sig"
    create_signing_key(key)
    with Sitl() as sitl:  # no signing on the vehicle
        proc = run_cli("upload", str(out), "--connect", sitl.url, "--signing-key", str(key),
                       "--timeout", "3")
    lines = stderr_lines(proc)
    assert proc.returncode == 3 and len(lines) == 1
    assert "came unsigned or signed with another key" in lines[0]

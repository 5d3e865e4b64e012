"""Issue 20, live: the web command post (`serve`) and the time-keeper (`keep-time`) run from a
key encrypted under a passphrase, read from --passphrase-file as a service would, against a
protean-sitl vehicle flying the mission `upload --start` started."""

from __future__ import annotations

import json
import time

import pytest
from conftest import yard_mission
from key_helpers import age_seal_fast, files_holding, one_line_error, run_cli, secret_file
from upload_helpers import Sitl
from web_helpers import Serve

from protean_mav.formats.qgc_plan import read_plan

pytestmark = pytest.mark.slow
PASSPHRASE = "field team passphrase"


def test_command_post_and_time_keeper_run_from_an_encrypted_key(tmp_path):
    pw = secret_file(tmp_path / "pw", PASSPHRASE + "\n")
    src = tmp_path / "yard.geojson"
    src.write_text(json.dumps(yard_mission("rover", 1)))
    out = tmp_path / "o"
    run_cli("plan", src, "-o", out, "--passphrase", "--passphrase-file", pw, check=True)
    key = out / "patrol.key"
    assert key.read_bytes().startswith(b"age-encryption.org/v1\n-> scrypt ")
    # the key plan sealed is opened five times below: the same key sealed again at a low
    # scrypt work factor (about a second less each; opening plan's own seal is tested in
    # tests/test_key_encryption.py)
    from pyrage import passphrase

    key.write_bytes(age_seal_fast(passphrase.decrypt(key.read_bytes(), PASSPHRASE), PASSPHRASE))
    _i, _f, (lon, lat, alt) = read_plan((out / "mission.plan").read_text())
    with Sitl("--home", f"{lat},{lon},{alt}") as sitl:
        up = run_cli("upload", out, "--connect", sitl.url, "--start", "--timeout", "30")
        assert up.returncode == 0, up.stderr
        # the command post: the prediction comes from the encrypted key
        with Serve("--connect", sitl.url, "--key", str(out), "--passphrase-file",
                   str(pw)) as srv:
            deadline, vehicle = time.monotonic() + 30, None
            while time.monotonic() < deadline:
                doc = json.loads(srv.get("/api/state"))
                vs = [v for v in doc["vehicles"] if v["actual"] and v["predicted"]]
                if vs and vs[0]["error_m"] is not None:
                    vehicle = vs[0]
                    break
                time.sleep(0.2)
        assert vehicle is not None, srv.stderr if hasattr(srv, "stderr") else "no fix"
        assert vehicle["sysid"] == 1 and vehicle["error_m"] < 3.0, vehicle  # on time, at 1x
        # the time-keeper, as a second ground station joining the started mission
        kt = run_cli("keep-time", "--connect", sitl.url, "--key", key, "--start-file", out,
                     "--passphrase-file", pw, "--duration", "4", timeout=90)
        assert kt.returncode == 0, kt.stderr
        summary = json.loads(kt.stdout.strip().splitlines()[-1])["summary"]
        print(json.dumps({"serve_from_sealed_key": vehicle, "keep_time_summary": summary}))
        assert summary["link_losses"] == 0
        # and without the passphrase, neither starts: one line each
        bad = secret_file(tmp_path / "bad", "not the passphrase")
        one_line_error(run_cli("keep-time", "--connect", sitl.url, "--key", key,
                               "--start-file", out, "--passphrase-file", bad),
                       "wrong passphrase")
        one_line_error(run_cli("serve", "--connect", sitl.url, "--key", out, "--port", "0",
                               "--passphrase-file", bad), "wrong passphrase")
    from protean_mav.cli.key_access import KeyAccess
    from protean_mav.planning.key import open_key

    hx = open_key(key, KeyAccess(pw)).key.keyed_secret.hex()
    assert files_holding([tmp_path], hx, 0) == []

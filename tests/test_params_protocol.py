"""The parameter-protocol client (protean_mav.mavlink.params) against protean-sitl, and the
acceptance-radius policy against a PX4-flavoured vehicle."""

from __future__ import annotations

import time

import pytest
from conftest import plan_yard
from upload_helpers import ScriptedVehicle, Sitl, run_cli

from protean_mav.errors import LinkError
from protean_mav.mavlink.autopilot import find_autopilot
from protean_mav.mavlink.link import open_link
from protean_mav.mavlink.params import (
    ParamClient,
    apply_acceptance_radius,
    radius_param,
    restore_params,
)


def _client(url, **kw):
    link = open_link(url)
    vehicle = find_autopilot(link, timeout_s=10)
    return link, ParamClient(link, vehicle, deadline=time.monotonic() + 60, **kw)


def test_read_and_set_confirmed_through_a_lossy_link():
    """30 % of the datagrams lost each way: every read and set still ends confirmed. The
    retry rule is what is checked, not the 1 s a radio link waits: on loopback a try waits
    0.3 s (half the exchanges lose a datagram, so at 1 s the test waited ~20 s), and an
    answer later than that arrives while the next try is out, which the client must also
    sort out (a late PARAM_VALUE of the old value is not the set's confirmation)."""
    with Sitl("--loss", "0.3", "--seed", "5") as sitl:
        link, c = _client(sitl.url, step_timeout_s=0.3)
        try:
            assert c.read("WP_RADIUS").value == 2.0
            for k in range(1, 11):
                want = 0.1 * k
                got = c.set("WP_RADIUS", want)
                assert abs(got.value - want) < 1e-6
                assert abs(c.read("WP_RADIUS").value - want) < 1e-6
        finally:
            link.close()


def test_a_refused_value_and_an_unknown_parameter_are_errors():
    with Sitl() as sitl:
        link, c = _client(sitl.url)
        try:
            with pytest.raises(LinkError, match="kept 2"):
                c.set("WP_RADIUS", 0.01)  # below the SITL's (and ArduPilot's) range
            c.retries, c.step_timeout_s = 1, 0.3  # 8 tries (the vehicle is heard), not 8 s
            with pytest.raises(LinkError, match="no PARAM_VALUE for NO_SUCH_PARAM"):
                c.read("NO_SUCH_PARAM")
        finally:
            link.close()


def test_radius_policy_sets_records_and_restores(tmp_path):
    with Sitl("--vehicle", "copter") as sitl:
        link, c = _client(sitl.url)
        try:
            assert radius_param(c.vehicle).name == "WPNAV_RADIUS"
            said = apply_acceptance_radius(c, 0.5, tmp_path)
            assert "WPNAV_RADIUS set from 200 to 50" in said
            assert c.read("WPNAV_RADIUS").value == 50.0
            # a second upload keeps the value from before the first
            apply_acceptance_radius(c, 0.3, tmp_path)
            assert "WPNAV_RADIUS = 200" in restore_params(c, tmp_path)
            assert c.read("WPNAV_RADIUS").value == 200.0
            with pytest.raises(LinkError, match="nothing to restore"):
                restore_params(c, tmp_path)
        finally:
            link.close()


def test_px4_honours_param2_and_nothing_is_set(tmp_path):
    out, _ = plan_yard(tmp_path, laps=1)
    with ScriptedVehicle("normal", autopilot=12) as v:  # PX4
        up = run_cli("upload", str(out), "--connect", v.url)
    assert up.returncode == 0, up.stderr
    assert "honours each waypoint's acceptance radius (0.5 m); no parameter set" in up.stdout
    assert not (out / "params-restore.json").exists()

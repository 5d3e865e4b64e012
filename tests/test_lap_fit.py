"""An endless lap that cannot be flown in t_max (planning/lap_fit.py): `plan --endless`
refuses a new key whose laps overrun, the next lap starts when the late one ends and is
flown faster to end on time (the timetable stays one the vehicle flies), and `replay`
says so once per lap, as do `watch`, `serve` and `keep-time`. Key-format version 6; a
version 4 key (made before) keeps its timetable: the lap after a late one at its t_max,
and says what that means. Rover keys only: a rover's lap is a closed-form schedule (~0.05 s),
a copter's is stepped (seconds); the copter key of the issue (tests/data/
copter_close_pair.key, lap 0 154.42 s for 150 s) is flown by tests/test_patrol_copter_sitl.py,
whose patrol says so too."""

from __future__ import annotations

import hashlib
import json
import socket
from dataclasses import replace
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
from cli_helpers import run_cli_here
from click.testing import CliRunner
from late_key import late_endless_key

from protean_mav.cli import cli
from protean_mav.planning import lap_fit
from protean_mav.planning.endless import EndlessPatrol, unfit_lap
from protean_mav.planning.key import MissionKey, load_key, save_key
from protean_mav.planning.schedule import KINEMATIC_DT_S

WARNING = "lap 0 of this endless patrol cannot be flown in its t_max"


@pytest.fixture(scope="module")
def late_key() -> MissionKey:
    """Lap 0 ~2.4 s over t_max, lap 1 can make that up, lap 2 fits (tests/late_key.py)."""
    return late_endless_key()


def test_the_lap_after_a_late_one_starts_when_it_ends_and_ends_on_time(late_key):
    patrol = EndlessPatrol(late_key)
    P = patrol.period_s
    lap0, lap1, lap2 = patrol.lap(0), patrol.lap(1), patrol.lap(2)
    late = lap_fit.overrun_s(lap0, P)
    assert lap0.start_s == 0.0 and 1.0 < late < 5.0
    # near the top speed, and no speed does better (a scan of 201 speeds from 0.6 to 1 m/s:
    # 101.42 s at best, at 0.998 m/s; the lap time is not monotonic there)
    assert 0.9 < lap0.speed_mps <= patrol.limits.max_speed_mps
    # lap 1 starts where the vehicle finishes lap 0 (on main: at t_max, its first waypoint
    # due before lap 0's last), and is flown faster to end at 2 t_max
    assert lap1.start_s == lap0.end_s
    assert lap1.t_s[0] > lap0.t_s[-1]
    assert abs(lap_fit.overrun_s(lap1, P)) <= 0.5 * KINEMATIC_DT_S + 1e-9
    assert lap1.speed_mps > patrol.lap_alone(1).speed_mps
    assert lap2.start_s == 2 * P and not lap_fit.fit_notes(lap2, P)
    # the timetable over the overrun is lap 0's own flight (lap 1's track flies lap 0 in
    # full), to the few centimetres of lap 0 flown alone slowing for its last waypoint
    # (the stitched laps' bound, tests/test_endless.py)
    t = np.linspace(P - 5.0, lap0.end_s, 40)
    e0, n0, _ = lap0.track.enu_at(np.minimum(t, lap0.end_s) - lap0.track_offset_s)
    x, y = patrol.enu_at(t)
    assert np.max(np.hypot(x - e0, y - n0)) < 0.1
    # what `plan --endless` says of this key: lap 0, at the rover's top speed, and what to change
    why = unfit_lap(EndlessPatrol(late_key))
    assert why is not None and why.startswith(WARNING) and "top speed of 1 m/s" in why
    assert "--tau (now 1.2 s" in why and "--alpha (now" in why


def test_plan_endless_refuses_a_new_key_whose_laps_overrun(tmp_path):
    """Case study 1 (t_max 120 s, no speed reserve) as an endless patrol: every fresh key's
    laps take 35-60 s more than t_max at the rover's top speed (150 of 150 laps of three
    keys measured); on main `plan --endless` wrote the key, and `patrol` flew laps that
    overlap."""
    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["plan", "missions/case1_octagon.geojson", "-o", str(out),
                                   "--endless"])
    assert res.exit_code != 0
    msg = str(res.exception)
    assert "\n" not in msg and WARNING in msg and "of 120 s" in msg, msg
    assert "--tau" in msg and msg.endswith("nothing written")
    assert not (out / "patrol.key").exists() and not (out / "path.geojson").exists()


def _campus_secret(i: int) -> bytes:
    return hashlib.sha256(b"campus-%d" % i).digest()


def _draws(monkeypatch, seeds):
    """The CSPRNG's 32-byte keyed secrets, in turn from ``seeds`` (then the real ones)."""
    import protean_mav.planning.key as key_module

    real, queue = key_module.secrets.token_bytes, [_campus_secret(i) for i in seeds]
    monkeypatch.setattr(key_module.secrets, "token_bytes",
                        lambda n: queue.pop(0) if n == 32 and queue else real(n))
    return queue


def test_plan_endless_draws_a_fresh_key_again_when_its_first_laps_overrun(tmp_path,
                                                                         monkeypatch):
    """About 1 fresh key in 10 of the bundled campus patrol flies one of its first 8 laps
    in more than t_max + 0.5 s (secrets "campus-N", N < 30: 6, 21 and 22); faf2132 refused
    the mission for it, so `plan --endless` of the bundled example failed 1 run in 10.
    A fresh key is drawn again, as plan_new_key draws one whose laps need more speed."""
    queue = _draws(monkeypatch, [6, 21, 0])
    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["plan", "missions/campus_patrol.geojson", "-o", str(out),
                                   "--endless"])
    assert res.exit_code == 0, res.output
    assert queue == [] and "warning" not in res.stderr
    key = load_key(out / "patrol.key")
    assert key.keyed_secret == _campus_secret(0) and key.version == 6
    # a key given by the user is never swapped: refused (new) or kept with a warning
    import protean_mav.cli.plan as plan_cli

    monkeypatch.setattr(plan_cli, "NEW_ENDLESS_DRAWS", 2)
    _draws(monkeypatch, [6, 22])
    res = CliRunner().invoke(cli, ["plan", "missions/campus_patrol.geojson", "-o",
                                   str(tmp_path / "r"), "--endless"])
    assert res.exit_code != 0 and "so did 1 more fresh keys" in str(res.exception)
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_replay_and_plan_say_once_which_lap_overruns(tmp_path, late_key):
    key_path = tmp_path / "patrol.key"
    save_key(late_key, key_path)
    runner = CliRunner()
    for _ in range(2):  # planned, then from the schedule cache (no step tables for lap 0)
        res = runner.invoke(cli, ["replay", str(key_path), "--from", "0", "--to", "300",
                                  "--step", "10"])
        assert res.exit_code == 0, res.output
        warnings = [ln for ln in res.stderr.splitlines() if "warning" in ln]
        assert len(warnings) == 1 and WARNING in warnings[0], res.stderr
        assert "lap 1 starts" in warnings[0]
        assert len([json.loads(r) for r in res.stdout.splitlines()]) == 31
    # planned again with its key (a key planned before): kept, and said to overrun
    res = runner.invoke(cli, ["plan", "missions/case2_square.geojson", "-o", str(tmp_path),
                              "--endless", "--key", str(key_path), "--tau", "1.2",
                              "--speed-reserve", "0"])
    assert res.exit_code == 0, res.output
    assert "warning: " + WARNING in res.stderr and "kept" in res.stderr


def test_a_lap_that_cannot_make_up_its_late_start_says_so():
    class _Lap:
        lap, start_s, end_s = 3, 3 * 100.0 + 7.0, 4 * 100.0 + 2.0

    notes = lap_fit.fit_notes(_Lap(), 100.0)
    assert [n for n, _ in notes] == [2, 3]
    assert "lap 3 starts 7.00 s late" in notes[0][1]
    assert "cannot make that up: it ends 2.00 s after its t_max" in notes[1][1]
    said: list[str] = []
    watch = lap_fit.LapFitNotes(said.append)
    watch(notes)
    watch(notes)
    assert len(said) == 2


def test_a_version_4_key_starts_the_lap_after_a_late_one_at_its_t_max(late_key):
    """A key made before catch-up (version 4) keeps its timetable (byte for byte that of
    acc0b9c: tests/test_golden_endless.py): lap 1 from t_max, the vehicle still on lap 0;
    its note says so, and `plan` keeps the key's version."""
    patrol = EndlessPatrol(replace(late_key, version=4))
    P = patrol.period_s
    lap0, lap1 = patrol.lap(0), patrol.lap(1)
    assert lap_fit.overrun_s(lap0, P) > 1.0 and lap1.start_s == P
    assert not lap_fit.fit_notes(lap1, P, catch_up=False)
    [(n, text)] = lap_fit.fit_notes(lap0, P, catch_up=False)
    assert n == 0 and text.startswith(WARNING) and "format version 4" in text
    assert "starts lap 1 at its t_max all the same" in text and "flown faster" not in text


def _quiet_link() -> str:
    """A loopback UDP port nothing sends to (the OS's pick, then freed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"udpin:127.0.0.1:{s.getsockname()[1]}"


def _flight_folder(tmp_path, key: MissionKey):
    """A folder holding ``key``, started 10 s ago (the lap flown now: lap 0, late)."""
    start = datetime.now(UTC) - timedelta(seconds=10)
    out = tmp_path / f"v{key.version}"
    out.mkdir(mode=0o700)
    save_key(key.with_start(start.isoformat().replace("+00:00", "Z")), out / "patrol.key")
    return out


@pytest.mark.parametrize("command, version", [("watch", 4), ("keep-time", 6)])
def test_watch_and_keep_time_say_the_late_lap_flown_now(tmp_path, late_key, command, version):
    """Before the link opens (a link that hears nothing: 1 s of wall, no vehicle needed)."""
    out = _flight_folder(tmp_path, replace(late_key, version=version))
    res = run_cli_here(command, "--connect", _quiet_link(), "--key",
                       out / "patrol.key", "--timeout", "1")
    assert res.returncode != 0 and "heartbeat" in res.stderr, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and warnings[0].startswith("protean-mav: warning: " + WARNING)
    assert ("format version 4" in warnings[0]) == (version == 4)


def test_serve_says_the_late_lap_its_prediction_reaches(tmp_path, late_key):
    """System 1's prediction, made before any vehicle is heard (its key holds the start)."""
    out = _flight_folder(tmp_path, late_key)
    res = run_cli_here("serve", "--connect", _quiet_link(), "--key", f"1={out}", "--port", "0",
                       "--duration", "0")
    assert res.returncode == 0, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 1, res.stderr
    assert warnings[0].startswith(f"protean-mav serve: {out}: warning: {WARNING}")
    assert "lap 1 starts 2.44 s late" in warnings[0]


def test_plan_keeps_a_version_4_key_as_it_is(tmp_path, late_key):
    """Planned again with its key, a version 4 key stays version 4, the file untouched (on
    faf2132 `plan` rewrote every endless key it planned again)."""
    key_path = tmp_path / "patrol.key"
    save_key(replace(late_key, version=4), key_path)
    before = key_path.read_bytes()
    res = run_cli_here("plan", "missions/case2_square.geojson", "-o", tmp_path, "--endless",
                       "--key", key_path, "--tau", "1.2", "--speed-reserve", "0")
    assert res.returncode == 0, res.stderr
    assert key_path.read_bytes() == before and json.loads(before)["version"] == 4
    assert "warning: " + WARNING in res.stderr and "kept; a key of format version 4" in res.stderr

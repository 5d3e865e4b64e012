"""`protean-mav patrol` flies a copter (issue 17): take-off, the ring refilled behind it,
and when the patrol stops the sentinel of ``--on-exhausted loiter``: the copter loiters in
the air at its last fresh waypoint, in AUTO, never flying a slot again.

A small yard loop (tests/copter_yard.py: 50 m x 30 m, t_max 150 s: about one zig-zag item a second, so a 40-slot
ring is refilled every few seconds) on protean-sitl's copter at 4x, 40 s of patrol (the
ring's items stay in lap 0: a copter's lap is planned by stepping its kinematics, seconds
of CPU), one flight of a fixed key shared by the assertions; judged from the SITL's own
track and from a fresh link to the vehicle.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from copter_yard import ALT_M, yard_mission
from patrol_track import key_replay, read_track, replay_error, start_s, waypoint_order
from upload_helpers import REPO, Sitl, stored_mission

from protean_mav.fileio import write_atomic
from protean_mav.mavlink.autopilot import find_autopilot
from protean_mav.mavlink.link import open_link
from protean_mav.mission.mavlink_enums import MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_TAKEOFF

# Once xfail (not strict): `patrol` ended 4 of 6 runs of this module, each with a fresh key,
# with "the simulated vehicle did not finish a lap with the given limits". The cause: a
# copter's lap time is not monotonic in its cruise speed, and the per-lap speed search (a
# secant on 1/speed, planning/lap_flight.py LapFlight.solve) went through two such flights to
# a 1e-3 m/s trial whose flight could not finish (6 of 12 seeded yard keys; without sockets:
# tests/test_lap_speed.py). Fixed; 10 of 10 fresh-key runs of this module passed (2026-12-17).
# Then (clean clone, session 7) replay p95 1.41 m, growing to 2.2 m: not the load (one key
# failed the same at 1x and 4x, p95 8 m) but the patrol's law run during the take-off
# (ring_writer.PatrolRun.handle), which left the copter 2.5 % fast; where two zig-zag
# waypoints lie within each other's acceptance radius that decided between passing both
# at once, as planned, and 1.2 s lost going back. Fixed: 5 of 9 fresh keys failed before,
# 5 of 5 passed after; one of those 9 keys still failed (p95 7.85 m; 0.73 m once
# issue-copter set WPNAV_SPEED). Not a departure of the SITL from the lap's planned flight:
# both fly sim/follower.py, and at the lap's speed the SITL flew it to 0.06 m. The law asked
# +5 % for a 0.1 s lag, and on a copter's zig-zag that flips a pair of waypoints reached at
# once into one overshot and flown back to (1.3 s; faster is later there:
# bench/bench_copter_close_pair.py). The copter patrol's law now leaves lags under 0.5 s
# alone (ring_writer.COPTER_LAG_DEADBAND_S): that key 0.057 m, four others 0.022-0.051 m
# (before: 0.057-1.52 m). This module flies that key (tests/data/copter_close_pair.key), so
# every run flies the same, once failing, zig-zag.
pytestmark = pytest.mark.xdist_group("patrol_sitl")

SLOTS = 40
CLOSE_PAIR_KEY = REPO / "tests" / "data" / "copter_close_pair.key"
PATROL_S = 40.0


def cli(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "protean_mav", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s)


def wait_for_sentinel(url: str, stored, deadline_s: float = 60.0) -> tuple[int, list, int]:
    """Watch the vehicle until it flies a NAV_LOITER_UNLIM slot (the sentinel); then the
    slot, its relative altitudes (m) and custom mode over the next telemetry."""
    with open_link(url) as link:
        v = find_autopilot(link, timeout_s=10)
        end = time.monotonic() + deadline_s
        seq, alts, mode = None, [], -1
        while time.monotonic() < end and len(alts) < 20:
            msg = link.recv(end)
            if msg is None or msg.get_srcSystem() != v.system_id:
                continue
            kind = msg.get_type()
            if kind == "MISSION_CURRENT" and 0 <= msg.seq < len(stored) and \
                    stored[msg.seq].command == MAV_CMD_NAV_LOITER_UNLIM:
                seq = int(msg.seq)
            elif kind == "GLOBAL_POSITION_INT" and seq is not None:
                alts.append(msg.relative_alt / 1000.0)
            elif kind == "HEARTBEAT" and seq is not None:
                mode = int(msg.custom_mode)
    assert seq is not None, "the copter never reached the sentinel"
    return seq, alts, mode


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    work = tmp_path_factory.mktemp("copter_patrol")
    mission = work / "yard.geojson"
    mission.write_text(json.dumps(yard_mission()))
    out = work / "key"
    out.mkdir()
    # a fixed key: the flight is the same zig-zag every run (see the note above)
    write_atomic(out / "patrol.key", CLOSE_PAIR_KEY.read_bytes(), secret=True)
    proc = cli("plan", str(mission), "-o", str(out), "--endless", "--key",
               str(out / "patrol.key"))
    assert proc.returncode == 0, proc.stderr
    track = work / "track.csv"
    sitl = Sitl("--vehicle", "copter", "--capacity", str(SLOTS + 3), "--speedup", "4",
                "--track", str(track))
    try:
        run = cli("patrol", str(out), "--connect", sitl.url, "--slots", str(SLOTS),
                  "--hours", str(PATROL_S / 3600), "--on-exhausted", "loiter")
        stored = stored_mission(sitl.url) if run.returncode == 0 else []
        sentinel = wait_for_sentinel(sitl.url, stored) if stored else None
    finally:
        sitl.close()
    return out, track, run, stored, sentinel


def test_copter_takes_off_and_flies_the_ring(flown):
    out, track, run, stored, _ = flown
    assert run.returncode == 0, run.stderr
    assert f"ring of {SLOTS} slots" in run.stderr
    # this key's lap 0 takes 154.42 s of its 150 s (planning/lap_fit.py): said, once
    assert run.stderr.count("warning: lap 0 of this endless patrol cannot be flown") == 1
    s = json.loads(run.stdout.strip().splitlines()[-1])["summary"]
    assert s["items_written"] > SLOTS and not s["exhausted"], s
    # home, the take-off, the ring, the DO_JUMP back to the slot after the take-off
    assert stored[1].command == MAV_CMD_NAV_TAKEOFF and stored[1].z == pytest.approx(ALT_M)
    assert len(stored) == SLOTS + 3 and int(stored[-1].param1) == 2
    tr = read_track(track)
    t0 = start_s(out)
    alt = tr["alt_m"] - tr["alt_m"][0]
    assert alt[tr["time_s"] > t0 + 15].min() == pytest.approx(ALT_M, abs=0.5)
    replay = key_replay(out)
    order = waypoint_order(out, tr, PATROL_S, SLOTS, first_seq=2, replay=replay)
    assert order["flown"] > 20 and order["not_the_next"] == 0, order
    t, err = replay_error(out, tr, replay)
    # the take-off is not in the key's timetable: judged once the law has caught it up
    sel = (t > 15.0) & (t <= PATROL_S)
    assert sel.sum() > 100 and float(np.percentile(err[sel], 95)) <= 0.5, \
        np.percentile(err[sel], 95)


def test_copter_loiters_on_the_sentinel_when_the_patrol_stops(flown):
    _, _, run, stored, sentinel = flown
    assert run.returncode == 0, run.stderr
    seq, alts, mode = sentinel
    assert stored[seq].command == MAV_CMD_NAV_LOITER_UNLIM
    assert min(alts) == pytest.approx(ALT_M, abs=0.5)  # in the air, not landed
    assert mode == 3  # ArduCopter AUTO: the mission's loiter, not a failsafe mode

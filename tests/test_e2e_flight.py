"""End to end on the SITL: plan a bundled mission, `upload --verify --start`, fly it at
200x, then check the flown track against the plan and against ally replay from the key.

Out of the box: the mission gives no limits and no timing, so `plan` schedules by the
rover's default limits (ArduPilot's ATC_ACCEL_MAX 1 m/s^2, ATC_STR_RAT_MAX 120 deg/s, which
protean-sitl starts with); the key's schedule is the kinematic one.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import wait_mission_end
from upload_helpers import REPO, Sitl, run_cli

from protean_mav.formats.track_csv import read_sitl_track
from protean_mav.mission.frame import LocalFrame
from protean_mav.planning.key import load_key
from protean_mav.planning.key_binding import planned_from_key
from protean_mav.planning.planned import uploaded_items
from protean_mav.planning.replay import Replay
from protean_mav.planning.track_vs_plan import reference_misses, replay_error

# No ground station steers the flight: protean-sitl steps fixed-dt physics on simulated time
# and the track is on the vehicle's clock, so the track is the same at any speed-up (40x
# before 2026-12-17; tests/test_keeper_sitl.py's FREE_SPEEDUP)
SPEEDUP = 200.0


@pytest.mark.slow
def test_fly_campus_patrol_and_replay_predicts_the_track(tmp_path):
    out = tmp_path / "campus"
    plan = run_cli("plan", str(REPO / "missions" / "campus_patrol.geojson"), "-o", str(out),
                   "--laps", "1", "--json")
    assert plan.returncode == 0, plan.stderr
    info = json.loads(plan.stdout)
    assert info["timing"] == "kinematic"
    planned = planned_from_key(load_key(out / "patrol.key"))
    items = uploaded_items(planned)
    lon0, lat0 = planned.home_lonlat
    track_csv = tmp_path / "track.csv"
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(SPEEDUP), "--track",
              str(track_csv)) as sitl:
        up = run_cli("upload", str(out), "--connect", sitl.url, "--verify", "--start",
                     "--timeout", "30")
        assert up.returncode == 0, up.stderr
        wait_mission_end(sitl.port, len(items) - 1,
                          timeout_s=info["flown_duration_s"] / SPEEDUP * 3 + 30)
    # leaving the block sends SIGTERM: the SITL completes the track file
    flown = read_sitl_track(track_csv)
    frame = LocalFrame(lon0, lat0)
    x, y = frame.to_enu(flown.lon_deg, flown.lat_deg)

    # 1. Every reference waypoint reached, in order, within the acceptance radius
    # (+0.15 m: 10 Hz track samples lie ~0.1 m apart at this speed).
    radius = planned.geo.params.acceptance_radius_m
    ref = planned.lonlat[planned.plan.is_reference]
    rx, ry = frame.to_enu(ref[:, 0], ref[:, 1])
    misses = reference_misses(np.column_stack([rx, ry]), x, y, radius + 0.15)
    assert not misses, f"reference waypoints missed (index, distance m): {misses}"

    # 2. Replay from the key alone predicts the track; the clock origin is the moment the
    # SITL began to move (the start acknowledged); before it the vehicle sits at home.
    replay = Replay.from_key(load_key(out / "patrol.key"))
    err = replay_error(replay, frame, flown.t_s, flown.lat_deg, flown.lon_deg, flown.speed_mps)
    print(err)
    assert err.p95_m <= 2 * radius, f"p95 replay error {err.p95_m:.2f} m > 2 x acceptance radius"
    assert abs(err.flown_s - err.predicted_s) < 5.0

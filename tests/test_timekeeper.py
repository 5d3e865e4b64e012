"""The time-keeper's control law (protean_mav.planning.timekeeper), alone and flying offline.

The offline flights run protean_mav.sim (the SITL's own follower and kinematics) with the
disturbances of protean_mav.sim.disturbance, feeding the keeper one fix every 0.8 s of
mission time - what it gets from protean-sitl at 40x (telemetry is capped at 50 Hz of wall
time) - and applying each command as DO_CHANGE_SPEED does.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import yard_mission

from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.geojson import parse_mission
from protean_mav.planning.parameters import vehicle_limits
from protean_mav.planning.plan_mission import plan_new_mission
from protean_mav.planning.planned import uploaded_items
from protean_mav.planning.replay import Replay
from protean_mav.planning.schedule import KINEMATIC_DT_S
from protean_mav.planning.timekeeper import KeeperLimits, TimeKeeper
from protean_mav.sim.disturbance import Disturbance
from protean_mav.sim.simulate import simulate_items

# ---- the law alone ------------------------------------------------------------------------

LIM = KeeperLimits(cruise_mps=1.0, max_speed_mps=5.0)


def test_on_time_nothing_is_commanded():
    k = TimeKeeper(LIM)
    assert all(k.update(t * 0.5, 0.0) is None for t in range(100))


def test_behind_speeds_up_ahead_slows_down_within_limits():
    k = TimeKeeper(LIM)
    u = k.update(0.0, 2.0)
    assert u is not None and 1.0 < u <= LIM.ceiling_mps
    k = TimeKeeper(LIM)
    u = k.update(0.0, -2.0)
    assert u is not None and LIM.floor_mps <= u < 1.0
    k = TimeKeeper(LIM)
    assert k.update(0.0, 1e6) == LIM.ceiling_mps == 1.6
    assert TimeKeeper(LIM).update(0.0, -1e6) == LIM.floor_mps
    tight = KeeperLimits(cruise_mps=1.0, max_speed_mps=1.2)
    assert TimeKeeper(tight).update(0.0, 1e6) == 1.2  # the vehicle's top speed first


def test_commands_are_rate_limited_and_deadbanded():
    k = TimeKeeper(LIM)
    sent = [t for t in np.arange(0, 10, 0.1) if k.update(float(t), 3.0 + t) is not None]
    assert sent and all(b - a >= LIM.min_interval_s - 1e-9 for a, b in zip(sent, sent[1:]))
    k = TimeKeeper(LIM)
    k.confirmed(1.0 + LIM.deadband_mps / 2)
    assert k.update(0.0, 0.0) is None


def test_integral_removes_a_steady_lag_and_does_not_wind_up_when_clamped():
    # a vehicle that reaches 0.8 x the commanded speed: the lag grows while u < cruise / 0.8
    k = TimeKeeper(LIM)
    lag, u = 0.0, 1.0
    for step in range(4000):
        t = step * 0.1
        got = k.update(t, lag)
        if got is not None:
            k.confirmed(got)
            u = got
        lag += 0.1 * (1.0 - 0.8 * u / LIM.cruise_mps)
    assert abs(lag) < 0.05 and abs(u - 1.25) < 0.02
    k = TimeKeeper(LIM)
    for step in range(1000):
        k.update(step * 0.1, 50.0)  # hopelessly late: clamped at the ceiling all along
    assert k.integral == 0.0


def test_link_loss_holds_and_the_gap_is_not_integrated():
    k = TimeKeeper(LIM)
    k.update(0.0, 1.0)
    before = k.integral
    k.update(10.0, 1.0)  # ten seconds without a fix: link lost, nothing integrated
    assert k.integral == before
    k.update(11.0, 1.0)
    assert k.integral > before  # resumed


def test_bad_limits_refused():
    with pytest.raises(ValueError):
        KeeperLimits(cruise_mps=2.0, max_speed_mps=1.0)
    with pytest.raises(ValueError):
        KeeperLimits(cruise_mps=0.0, max_speed_mps=1.0)
    with pytest.raises(ValueError):
        KeeperLimits(cruise_mps=1.0, max_speed_mps=2.0, lag_deadband_s=-0.1)


def test_within_the_lag_deadband_the_cruise_speed_is_asked_and_the_integral_dropped():
    # the copter patrol's law (ring_writer.COPTER_LAG_DEADBAND_S): a lag inside the band
    # brings the vehicle back to the plan's speed, one outside it is acted on as before
    # (without the band's creep: test_a_lag_inside_the_dead_band_is_taken_back_slowly)
    k = TimeKeeper(replace(LIM, lag_deadband_s=0.5, creep_s=0.0))
    u = k.update(0.0, 0.8)
    assert u is not None and u > 1.0
    k.confirmed(u)
    k.update(1.0, 0.8)
    assert k.integral > 0.0
    assert k.update(2.0, 0.3) == 1.0 and k.integral == 0.0  # back to the cruise speed at once
    k.confirmed(1.0)
    assert all(k.update(3.0 + t, lag) is None for t, lag in enumerate((-0.3, 0.49, 0.0)))
    u = k.update(6.0, 0.6)
    assert u is not None and u > 1.0  # outside the band: acted on as before


# ---- flying offline ---------------------------------------------------------------------


def fly(vehicle: str, disturbance: Disturbance, keep: bool, *, fix_every_s: float = 0.8,
        drop: tuple[float, float] | None = None):
    """(p95 error after the first lap, m; commands sent; acceptance radius, m)."""
    planned = plan_new_mission(parse_mission(yard_mission(vehicle), source="test"), 0.4, 0.644)
    replay = Replay(planned)
    p = planned.geo.params
    frame = LocalFrame(*planned.home_lonlat)
    keeper = TimeKeeper(KeeperLimits(cruise_mps=planned.plan.speed_mps,
                                     max_speed_mps=p.max_speed_mps))
    state = {"next": 0.0, "sent": 0}

    def on_step(f):
        if not keep or f.t_s < state["next"]:
            return
        state["next"] = f.t_s + fix_every_s
        if drop and drop[0] <= f.t_s < drop[1]:
            return  # no telemetry: the vehicle keeps its last speed
        s = f.mover.state
        lon, lat = frame.to_lonlat(np.array([s.x]), np.array([s.y]))
        lag = replay.timetable_lag_s(float(lat[0]), float(lon[0]), f.t_s,
                                     replay.waypoint_index(f.current_seq))
        u = keeper.update(f.t_s, lag)
        if u is not None:
            f.set_speed(u)
            keeper.confirmed(u)
            state["sent"] += 1

    tr = simulate_items(uploaded_items(planned), vehicle_limits(p), KINEMATIC_DT_S, frame=frame,
                        acceptance_radius_m=p.acceptance_radius_m,
                        cruise_speed_mps=planned.plan.speed_mps, tmax_s=3 * replay.duration_s,
                        on_step=on_step, disturbance=disturbance)
    px, py = replay.enu_at(tr.t_s)
    err = np.hypot(tr.x - px, tr.y - py)
    lap2 = (tr.t_s > replay.duration_s / 2) & (tr.t_s <= replay.duration_s)
    return float(np.percentile(err[lap2], 95)), state["sent"], p.acceptance_radius_m


def test_rover_at_0_9_of_its_speed_is_held_to_the_timetable():
    without, _, radius = fly("rover", Disturbance(speed_factor=0.9), keep=False)
    with_keeper, sent, _ = fly("rover", Disturbance(speed_factor=0.9), keep=True)
    print(json.dumps({"rover_speed_factor_0.9": {"p95_without_m": without,
                                                 "p95_with_m": with_keeper, "commands": sent}}))
    assert without > 10 * radius  # it falls behind and never catches up
    assert with_keeper <= 2 * radius


def test_copter_in_wind_is_held_to_the_timetable():
    wind = dict(wind_mps=4.0, wind_from_deg=270.0, gust_mps=1.5, seed=1)
    without, _, radius = fly("copter", Disturbance(**wind), keep=False)
    with_keeper, sent, _ = fly("copter", Disturbance(**wind), keep=True)
    print(json.dumps({"copter_wind_4_270_1.5": {"p95_without_m": without,
                                                "p95_with_m": with_keeper, "commands": sent}}))
    assert without > 10 * radius
    assert with_keeper <= 2 * radius


def test_link_drop_of_10_s_mid_mission_is_recovered_within_a_lap():
    p95, _, radius = fly("rover", Disturbance(speed_factor=0.9), keep=True, drop=(60.0, 70.0))
    assert p95 <= 2 * radius


def test_disturbances_are_deterministic_under_a_seed():
    a = Disturbance(wind_mps=4, wind_from_deg=270, gust_mps=1.5, seed=7)
    b = Disturbance(wind_mps=4, wind_from_deg=270, gust_mps=1.5, seed=7)
    c = Disturbance(wind_mps=4, wind_from_deg=270, gust_mps=1.5, seed=8)
    wa, wb, wc = [], [], []
    for _ in range(500):
        for d, w in ((a, wa), (b, wb), (c, wc)):
            d.advance(0.02)
            w.append(d.wind_enu())
    assert wa == wb and wa != wc
    e, n = Disturbance(wind_mps=4, wind_from_deg=270).wind_enu()  # from the west: blows east
    assert abs(e - 4.0) < 1e-12 and abs(n) < 1e-12


def test_status_line_on_a_terminal_and_json_off_one():
    import io

    from protean_mav.mavlink.autopilot import Vehicle
    from protean_mav.mavlink.keeper_link import KeeperRun

    planned = plan_new_mission(parse_mission(yard_mission("rover", 1), source="test"), 0.4, 0.644)
    replay = Replay(planned, "2026-12-13T10:00:00Z")
    tty, pipe = io.StringIO(), io.StringIO()
    for stream, is_tty in ((tty, True), (pipe, False)):
        run = KeeperRun(None, Vehicle(1, 1, 3, 10), replay, stream=stream, tty=is_tty)
        run.lags.append((42.0, 1.25))
        run._status()
        run.lost = True
        run._status(final=True)
    lines = tty.getvalue().split("\r")[1:]
    assert len(lines) == 2 and "1.25 s behind" in lines[0] and "m/s" in lines[0]
    assert "LINK LOST" in lines[1] and lines[1].endswith("\n")
    rows = [json.loads(ln) for ln in pipe.getvalue().splitlines()]
    assert rows[0] == {"t_s": 42.0, "behind_s": 1.25, "speed_mps": round(
        planned.plan.speed_mps, 3), "link": "ok", "commands": 0}
    assert rows[1]["link"] == "lost"


def _lap_steps(limits: KeeperLimits, laps: int, step_s: float, lap_s: float = 500.0,
               fix_every_s: float = 1.0):
    """The copter patrol's drift, scripted: each lap starts ``step_s`` later than the last
    ended (a lap planned to end off t_max), and the vehicle's lag moves by (cruise - u) /
    cruise a second at the commanded speed u. (largest |lag| over the last half, commands,
    largest |u / cruise - 1| inside the band.)"""
    k = TimeKeeper(limits)
    lag, u, sent, worst, most = 0.0, limits.cruise_mps, 0, 0.0, 0.0
    n_fix = int(lap_s / fix_every_s)
    for L in range(laps):
        lag += step_s
        for j in range(n_fix):
            got = k.update((L * n_fix + j) * fix_every_s, lag)
            if got is not None:
                k.confirmed(got)
                u, sent = got, sent + 1
            if abs(lag) < limits.lag_deadband_s:
                most = max(most, abs(u / limits.cruise_mps - 1.0))
            lag += fix_every_s * (limits.cruise_mps - u) / limits.cruise_mps
            if L >= laps // 2:
                worst = max(worst, abs(lag))
    return worst, sent, most


def test_a_lag_inside_the_dead_band_is_taken_back_slowly():
    # 8 h of 500 s copter laps, each starting 0.04 s late: inside the 0.5 s band the lag was
    # never taken back, and walked to the band's edge (0.55 m at 1.1 m/s; the 2 h copter
    # soak: 0.02 -> 0.14 s); now the band's creep takes it back, by steps of a tenth of a per
    # cent, a few a lap, never a speed far from the lap's (the oscillation the band is for)
    lim = KeeperLimits(cruise_mps=1.1, max_speed_mps=4.0, lag_deadband_s=0.5)
    for step in (0.04, -0.04):
        worst, sent, most = _lap_steps(lim, 58, step)
        assert worst < 0.12, worst
        assert sent <= 4 * 58 and most < 0.01, (sent, most)
    worst, sent, _ = _lap_steps(replace(lim, creep_s=0.0), 58, 0.04)
    assert worst > 0.45 and sent <= 58  # without the creep: the walk to the band's edge
    # a lag misread by 0.07 s at a sharp turn asks nothing (a step there once cost 0.47 s);
    # one from 0.1 s is crept back to under 0.03 s, then the plan's speed exactly again
    k = TimeKeeper(lim)
    assert all(k.update(0.5 * j, lag) is None for j, lag in enumerate((0.0, 0.07, 0.0, -0.07)))
    u = k.update(3.0, 0.12)
    assert u is not None and u == pytest.approx(1.1 * (1 + 0.12 / lim.creep_s))
    k.confirmed(u)
    assert k.update(4.0, 0.09) is None  # still creeping, less than a step from it
    assert k.update(5.0, 0.02) == 1.1


def test_the_creep_is_only_inside_a_dead_band():
    # a rover's law (no band) is unchanged by it: the same commands either way
    lags = [0.03 * np.sin(0.1 * j) + 0.002 * j for j in range(300)]
    runs = []
    for creep in (0.0, 60.0):
        k = TimeKeeper(replace(LIM, creep_s=creep))
        runs.append([k.update(0.5 * j, lag) for j, lag in enumerate(lags)])
    assert runs[0] == runs[1] and runs[0][0] is None and any(u is not None for u in runs[0])

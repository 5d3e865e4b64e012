"""The endless patrol's per-lap speed (planning/lap_flight.py ``LapFlight.solve``), without
sockets: a copter's lap time is not monotonic in its cruise speed (a waypoint entered within
the acceptance radius together with the next one at one speed is overshot and flown back
to at a slightly higher one), and the unguarded secant of before went through two such
flights to a 1e-3 m/s trial, whose flight could not finish: `patrol` on a copter key then
ended with "the simulated vehicle did not finish a lap" (issue 17; 6 of 12 yard keys)."""

from __future__ import annotations

import hashlib
import json

import pytest
from copter_yard import yard_mission

from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.planning import lap_flight
from protean_mav.planning.endless import EndlessPatrol
from protean_mav.planning.key import MissionKey
from protean_mav.planning.lap_flight import LapFlight, f32
from protean_mav.planning.plan_mission import plan_new_mission
from protean_mav.sim.kinematics import COPTER, VehicleLimits
from protean_mav.sim.targets import Target


class _Flight(LapFlight):
    """A lap flight whose duration is a given function of the trial speed (the solver's
    input), recording the speeds tried."""

    def __init__(self, nominal: float, top: float, duration):
        class _P:
            limits = VehicleLimits(kind=COPTER, max_speed_mps=top)

        self.patrol = _P()  # type: ignore[assignment]
        self.speed_item = 0
        self.targets = [Target(0, 178, speed_mps=nominal)]
        self.duration = duration
        self.tried: list[float] = []

    def fly(self, speed: float):
        self.tried.append(speed)
        return None, 0.0, [self.duration(speed)]


def test_a_lap_time_that_turns_back_keeps_the_search_inside_the_vehicles_speeds():
    # The first flights of the yard key that failed (seed "0", lap 0): 1.815 m/s takes
    # 155.96 s, 1.887 m/s 152.24 s, 1.933 m/s 154.92 s (slower at a higher speed); the lap
    # takes 150 s only above 2.3 m/s; there the old secant went on to 1.85, 3.73, 1.34 m/s,
    # then to the 1e-3 m/s floor. This smoother stand-in (which the old secant solved too)
    # pins the search's bounds and its convergence past a jump.
    def duration(s: float) -> float:  # 150 s at 2.36 m/s; slower from 1.9 to 2.3 m/s
        return 310.0 / s + 18.6 + (3.0 if 1.9 < s < 2.3 else 0.0) + 6.0 * max(0.0, s - 2.6)

    f = _Flight(f32(1.8149), 4.0, duration)
    speed, _, _, due = f.solve(150.0)
    assert min(f.tried) >= f32(1.8149) / 4 and max(f.tried) <= 4.0  # never a 1e-3 m/s trial
    assert abs(due[-1] - 150.0) <= 0.5 * lap_flight.KINEMATIC_DT_S
    assert speed == pytest.approx(310.0 / (150.0 - 18.6), abs=1e-3)


def test_a_lap_no_speed_flies_in_tmax_is_flown_as_fast_as_it_goes():
    # the minimal case: a lap longer than t_max at every speed up to the top speed, its time
    # turning back above 2.5 m/s; the old secant tried 2.0, 2.21, then 1e-3 m/s
    f = _Flight(2.0, 4.0, lambda s: 165.0 + abs(s - 2.5))
    speed, _, _, due = f.solve(150.0)
    assert max(f.tried) <= 4.0 and min(f.tried) >= 0.5
    assert due[-1] == min(165.0 + abs(s - 2.5) for s in f.tried)


def test_the_copter_yard_key_that_failed_plans_its_lap(tmp_path):
    """Seed "8" of the reproduction (sha256 of b"8" as the keyed secret): lap 0's flight
    did not finish on the old code (its secant asked for 1.82, 1.93, 4.0, then 1e-3 m/s);
    it plans now, at a speed the copter has. No speed flies this lap in t_max (a scan from
    1.8 to 4 m/s: 156.2 s at best; the copter stops at each sharp turn of the zig-zag), so
    the lap overruns t_max (by 5.5 s after the scan), as the timetable says (docs/patrol.md)."""
    path = tmp_path / "yard.geojson"
    path.write_text(json.dumps(yard_mission()))
    geo = load_mission(path)
    key = MissionKey(None, None, source="keyed", keyed_secret=hashlib.sha256(b"8").digest())
    planned = plan_new_mission(geo, source=key.entropy())
    patrol = EndlessPatrol(key.bound_to(mission_document(planned.geo)).as_endless())
    lap = patrol.lap(0)
    assert 1.8 < lap.speed_mps <= 4.0
    assert patrol.period_s < lap.end_s < patrol.period_s + 10.0

"""The endless patrol's per-lap speed: lap L's kinematic flight at a trial speed, and the
search for the float32 speed (what a DO_CHANGE_SPEED carries) whose flight lasts t_max
(``LapFlight.solve``: a guarded secant on 1/speed, bisection once bracketed, a scan when
every flight falls on one side). Pure: no I/O; planning/endless.py asks it per lap."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Protocol

import numpy as np

from ..errors import InfeasibleMissionError
from ..mission.item_builder import build_mission_items
from ..mission.items import MissionItem, home_item
from ..mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED
from ..sim.closed_form import PiecewiseTrack, schedule_rover
from ..sim.copter_kernel import CopterTrack, fly_copter
from ..sim.simulate import Track, simulate_items
from ..sim.targets import targets_from_items
from .polyline import Polyline as _Polyline
from .schedule import KINEMATIC_DT_S


class LapPatrol(Protocol):
    """What a lap's flight needs of its patrol (planning/endless.py's LapPatrol)."""

    params: Any
    limits: Any
    period_s: float
    home_lonlat: Any
    home_frame: Any

#: Secant steps of the per-lap speed; each is one kinematic flight of a lap.
SPEED_ITERATIONS = 8
#: Further steps once a too-slow and a too-fast flight bracket the lap's speed (bisection).
BRACKET_ITERATIONS = 12
#: Flights of the scan that follows the secant when all its flights fell on one side.
SCAN_FLIGHTS = 6
#: The slowest trial speed is the nominal one (path length / t_max) over this: a vehicle
#: that cuts every corner by its acceptance radius flies a shorter path than the polyline,
#: so a lap may need less than the nominal speed, never a quarter of it; and its flight
#: stays well inside the horizon of ``LapFlight.fly`` (20 t_max + 600 s).
MIN_SPEED_FACTOR_INV = 4.0


def f32(v: float) -> float:
    """``v`` as MAVLink carries a float parameter (IEEE single), back as a Python float."""
    return float(np.float32(v))


def lap_items(patrol: LapPatrol, lonlat: np.ndarray, speed_mps: float) -> list[MissionItem]:
    """DO_CHANGE_SPEED at ``speed_mps`` then one NAV_WAYPOINT per point (a rover's patrol
    items, as ``build_mission_items`` makes them)."""
    p = patrol.params
    items = build_mission_items(lonlat, altitude_m=p.altitude_or_default_m, vehicle="rover",
                                speed_mps=speed_mps, acceptance_radius_m=p.acceptance_radius_m,
                                home_lonlat=patrol.home_lonlat)
    return items


class LapFlight:
    """Lap L's kinematic flight at a trial speed: from rest at home, (lap L-1's last leg,
    at the nominal speed,) the lap's DO_CHANGE_SPEED and its waypoints."""

    def __init__(self, patrol: LapPatrol, lonlat: np.ndarray, warm_lonlat, nominal: float,
                 warm_speed: float | None = None):
        self.patrol = patrol
        items: list[MissionItem] = [home_item(patrol.home_lonlat, 0.0)]
        if warm_lonlat is not None:  # at ``warm_speed`` when given, else the nominal speed
            items += lap_items(patrol, warm_lonlat, nominal if warm_speed is None else warm_speed)
        self.first_own = len(items) + 1  # item of the lap's first waypoint
        items += lap_items(patrol, lonlat, nominal)
        items = [replace(it, seq=k) for k, it in enumerate(items)]
        self.items = items
        self.targets = targets_from_items(items, patrol.home_frame)
        self.speed_item = self.first_own - 1
        self.warm_end = self.speed_item - 1 if warm_lonlat is not None else None
        self.n_own = len(lonlat)

    def fly(self, speed: float):
        tg = list(self.targets)
        tg[self.speed_item] = replace(tg[self.speed_item], speed_mps=speed)
        p = self.patrol
        nominal = tg[1].speed_mps if tg[1].command == MAV_CMD_DO_CHANGE_SPEED else speed
        horizon_s = 20.0 * p.period_s + 600.0
        max_steps = int(math.ceil(horizon_s / KINEMATIC_DT_S))
        track: PiecewiseTrack | CopterTrack | Track | None = schedule_rover(
            tg, p.limits, KINEMATIC_DT_S, acceptance_radius_m=p.params.acceptance_radius_m,
            cruise_speed_mps=nominal, max_steps=max_steps)
        if track is None:  # a copter: its follower's steps in C (the same floats)
            track = fly_copter(tg, p.limits, KINEMATIC_DT_S,
                               acceptance_radius_m=p.params.acceptance_radius_m,
                               cruise_speed_mps=nominal, max_steps=max_steps)
        if track is None:
            items = [replace(it, param2=speed) if k == self.speed_item else it
                     for k, it in enumerate(self.items)]
            track = simulate_items(items, p.limits, KINEMATIC_DT_S, frame=p.home_frame,
                                   acceptance_radius_m=p.params.acceptance_radius_m,
                                   cruise_speed_mps=nominal, tmax_s=horizon_s)
        assert track is not None
        if not track.finished:
            raise InfeasibleMissionError(
                "the simulated vehicle did not finish a lap with the given limits; check "
                "max_accel_mps2 / max_yaw_rate_dps")
        reached = {e.seq: e.t_s for e in track.events if e.how == "reached"}
        t0 = reached[self.warm_end] if self.warm_end is not None else 0.0
        due = np.array([reached[self.first_own + k] for k in range(self.n_own)])
        flown = track if isinstance(track, PiecewiseTrack) else _Polyline(
            track.t_s, track.x, track.y, track.z)
        return flown, t0, due

    def solve(self, period_s: float, *, within_s: float | None = None):
        """The float32 speed whose flight takes ``period_s`` from t0 to the last waypoint,
        to within a physics step where one exists: (speed, track, t0, due times). With
        ``within_s``, the first flight of the search that ends within ``within_s`` of
        ``period_s`` instead (the search's full answer is then at least as close: what
        ``lap_fit`` needs to know that a lap fits, for a fraction of the flights).

        A secant on u = 1/speed (a rover's lap time is nearly affine in it), kept inside
        the speeds that can do: never below the nominal speed (path length / t_max: no
        faster flight exists) nor above the vehicle's top speed, always in the direction
        the last flight's error asks, and, once one flight was too slow and another too
        fast, inside that bracket (bisected in u when the secant leaves it). A copter's
        lap time is not even monotonic in its speed: a waypoint entered within the
        acceptance radius together with the next one at one speed is overshot and flown
        back to at a slightly higher one (seconds of a lap), and an unguarded secant
        through two such flights went to the 1e-3 m/s floor, whose flight could not
        finish (the copter patrol's "did not finish a lap", issue 17)."""
        lim = self.patrol.limits.max_speed_mps
        nominal = f32(self.targets[self.speed_item].speed_mps)
        lo_u = MIN_SPEED_FACTOR_INV / min(lim, nominal)  # u = 1/speed: the slowest flown
        hi_u = 1.0 / lim
        speed = nominal
        best = None
        prev = None
        slow: float | None = None  # u of the latest flight too slow (err > 0)
        fast: float | None = None  # u of the latest flight too fast (err < 0)
        scan: list[float] | None = None
        tried = {speed}
        for k in range(SPEED_ITERATIONS + BRACKET_ITERATIONS):
            track, t0, due = self.fly(speed)
            d = float(due[-1] - t0)
            err = d - period_s
            if best is None or abs(err) < abs(best[0]):
                best = (err, speed, track, t0, due)
            if abs(err) <= 0.5 * KINEMATIC_DT_S or (within_s is not None
                                                    and abs(err) <= within_s):
                break
            u = 1.0 / speed
            if err > 0:
                slow = u
            else:
                fast = u
            bracket = slow is not None and fast is not None
            if not bracket and (scan is not None or k + 1 >= SPEED_ITERATIONS):
                if scan is None:
                    scan = self._scan(1.0 / nominal, hi_u if err > 0 else lo_u, tried)
                scan = [v for v in scan if v not in tried]
                if not scan:
                    break
                speed = scan.pop(0)
                tried.add(speed)
                continue
            if prev is not None and prev[1] != d:
                # secant on u = 1/speed: the flight's time is nearly affine in it
                u_new = u + (period_s - d) * (u - prev[0]) / (d - prev[1])
            else:
                u_new = u * period_s / d
            prev = (u, d)
            if (u_new < u) != (err > 0):  # the secant turned back: the proportional step
                u_new = u * period_s / d
            u_new = min(lo_u, max(hi_u, u_new))
            if bracket:
                assert slow is not None and fast is not None
                a, b = min(slow, fast), max(slow, fast)
                if not a < u_new < b:
                    u_new = 0.5 * (a + b)
            nxt = f32(1.0 / u_new)
            if nxt == speed and bracket:
                break
            if not bracket and nxt in tried:  # no step left on this side: the scan
                scan = self._scan(1.0 / nominal, hi_u if err > 0 else lo_u, tried)
                if not scan:
                    break
                nxt = scan.pop(0)
            speed = nxt
            tried.add(speed)
        assert best is not None
        _, speed, track, t0, due = best
        return speed, track, t0, due

    @staticmethod
    def _scan(u0: float, far: float, tried: set) -> list[float]:
        """When every flight so far fell on one side of t_max (a copter's lap time can turn
        back as its speed rises) and the secant has no step left: SCAN_FLIGHTS speeds evenly
        in u from the nominal one to the end of that side, for a flight on the other side
        (then bisected) or, failing that, the lap nearest t_max."""
        grid = [f32(1.0 / (u0 + (far - u0) * (j + 1) / SCAN_FLIGHTS)) for j in range(SCAN_FLIGHTS)]
        return [v for v in grid if v not in tried]

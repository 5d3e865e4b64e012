"""The time-keeper's control law: from how far behind the key's timetable the vehicle is,
the cruise speed to command so that it is where the key says at each waypoint's time.

Pure: fed (mission time, schedule lag) pairs, it returns the speed to command, or None when
the last command still stands. No I/O, no clock; ``protean-mav keep-time`` does the link.

The law is proportional-integral on the lag, as a factor on the planned cruise speed:

    u = cruise * (1 + lag / catch_up_s + I),   I += lag * dt / (catch_up_s * integral_s)

so a lag of ``catch_up_s`` seconds asks for twice the cruise speed, and the integral finds
the steady extra a vehicle that reaches only part of its commanded speed (battery sag) or
fights a wind needs. The command is clamped to [floor, ceiling]: at most the vehicle's
``max_speed_mps`` (the plan's speed reserve is what it can use to catch up) and at most
``1 + max_boost`` times the cruise speed (a zig-zag flown much faster than planned overshoots
its turns and loses more time than it gains: seen in protean_mav.sim, copter in wind); the
integral stops growing while the command is clamped (anti-windup). The gains were chosen by
flying the 60 x 40 m test patrol offline (tests/test_timekeeper.py) with fixes every 0.1 to
0.8 s: catch-up 2 s with up to two commands a second did best (the copter in wind: p95
0.8 m, against 1.0 m with 3 s and one a second); 2 s with one command a second once ran
away (the lag then taken from the nearest pass of the path), and a slower catch-up (10 s)
left the copter several metres off in wind. It never moves a waypoint: allies
compute positions from the key alone.

Link loss: when fixes stop, nothing is commanded and the vehicle keeps its last speed; a
gap longer than ``link_timeout_s`` is not integrated, so the law resumes where it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class KeeperLimits:
    cruise_mps: float  # the plan's cruise speed (what the mission's DO_CHANGE_SPEED set)
    max_speed_mps: float  # the vehicle's top speed
    min_speed_mps: float = 0.0  # 0: a third of the cruise speed
    catch_up_s: float = 2.0
    integral_s: float = 10.0
    max_boost: float = 0.6  # never more than (1 + max_boost) x cruise
    deadband_mps: float = 0.02  # smaller changes are not sent
    #: A lag smaller than this (s, either way) asks for the cruise speed and drops the
    #: integral. 0 for a rover; the copter patrol's (mavlink/ring_writer.py): a copter's
    #: zig-zag flight time is neither monotonic nor continuous in its speed (two waypoints
    #: reached at once at the lap's speed, one overshot and flown back to at +4.5 %:
    #: bench/bench_copter_close_pair.py), so +5 % asked for a 0.1 s lag cost seconds.
    lag_deadband_s: float = 0.0
    #: Inside a lag dead band, the lag is taken back over this many seconds (s; 0: not at
    #: all, the cruise speed), by ``creep_step_mps`` or more at a time. Without it a lag
    #: under the band was never taken back: the laps' planned ends one physics step off
    #: t_max, and a sharp turn that costs tenths of a second at once, added up from lap to
    #: lap (2 h copter soak at 8x: 0.02 -> 0.14 s, replay p95 0.022 -> 0.16 m; the band is
    #: 0.55 m at 1.1 m/s; 8 h with the creep: p95 0.032-0.093 m an hour, BENCHMARKS.md
    #: "patrol-soak"). 120 s: a 0.5 s lag asks +0.4 %, at 1.1 m/s 0.06 s a step;
    #: slow beside the seconds a copter lap's planning stalls the patrol's loop (at 8x up
    #: to a minute of the vehicle's time without a command: a shorter creep overshoots).
    creep_s: float = 120.0
    creep_step_mps: float = 0.0005
    #: The creep starts at a lag of ``creep_from_s`` and stops under ``creep_to_s`` (s):
    #: a lag read 0.07 s off at a sharp turn asked a step there, and on the copter's
    #: zig-zag a step of 0.1 % lost 0.47 s at the next turn (8 h soak at 8x, lap 13).
    creep_from_s: float = 0.1
    creep_to_s: float = 0.03
    min_interval_s: float = 0.5  # mission seconds between two commands
    link_timeout_s: float = 3.0

    def __post_init__(self):
        for name in ("cruise_mps", "max_speed_mps", "catch_up_s", "integral_s",
                     "min_interval_s", "link_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        for name in ("lag_deadband_s", "creep_s", "creep_step_mps", "creep_from_s",
                     "creep_to_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be 0 or more, got {v!r}")
        if self.cruise_mps > self.max_speed_mps:
            raise ValueError(f"cruise {self.cruise_mps:g} m/s exceeds the vehicle's "
                             f"{self.max_speed_mps:g} m/s")

    @property
    def ceiling_mps(self) -> float:
        return min(self.max_speed_mps, self.cruise_mps * (1.0 + self.max_boost))

    @property
    def floor_mps(self) -> float:
        return self.min_speed_mps if self.min_speed_mps > 0 else self.cruise_mps / 3.0


class TimeKeeper:
    def __init__(self, limits: KeeperLimits):
        self.limits = limits
        self.integral = 0.0
        self.commanded_mps = limits.cruise_mps  # what the vehicle flies now (the mission's)
        self.wanted_mps = limits.cruise_mps
        self.lag_s = 0.0
        self._t_prev: float | None = None
        self._t_cmd: float | None = None
        self._creeping = False

    def update(self, t_s: float, lag_s: float) -> float | None:
        """One fix: mission time ``t_s`` and the schedule lag there (seconds behind, negative
        ahead). Returns the new speed to command, or None to leave the last one."""
        lim = self.limits
        if not (math.isfinite(t_s) and math.isfinite(lag_s)):
            return None
        dt = 0.0 if self._t_prev is None else t_s - self._t_prev
        if dt < 0 or dt > lim.link_timeout_s:
            dt = 0.0  # a gap (link lost) or a clock step: do not integrate across it
        self._t_prev = t_s
        self.lag_s = lag_s
        deadband_mps = lim.deadband_mps
        if abs(lag_s) < lim.lag_deadband_s:  # near the plan's speed, as the lap's flight
            if abs(lag_s) >= lim.creep_from_s:
                self._creeping = True
            elif abs(lag_s) < lim.creep_to_s:
                self._creeping = False
            raw = lim.cruise_mps
            if lim.creep_s > 0:  # creeping, by steps; else back to the plan's speed exactly
                creep = lag_s / lim.creep_s if self._creeping else 0.0
                raw, deadband_mps = raw * (1.0 + creep), (lim.creep_step_mps if creep else 1e-9)
            lag_s, self.integral = 0.0, 0.0
        else:
            self._creeping = False
            raw = lim.cruise_mps * (1.0 + lag_s / lim.catch_up_s + self.integral)
        u = min(lim.ceiling_mps, max(lim.floor_mps, raw))
        clamped_up = raw > lim.ceiling_mps and lag_s > 0
        clamped_down = raw < lim.floor_mps and lag_s < 0
        if not (clamped_up or clamped_down):
            self.integral += lag_s * dt / (lim.catch_up_s * lim.integral_s)
        self.wanted_mps = u
        if self._t_cmd is not None and t_s - self._t_cmd < lim.min_interval_s:
            return None
        if abs(u - self.commanded_mps) < deadband_mps:
            return None
        self._t_cmd = t_s
        return u

    def confirmed(self, speed_mps: float) -> None:
        """The vehicle acknowledged ``speed_mps`` (COMMAND_ACK): it flies that now."""
        self.commanded_mps = speed_mps

    def speed_reset(self) -> None:
        """The vehicle dropped the commanded speed (an ArduPilot copter entering AUTO again
        flies its WPNAV_SPEED): the next update commands the law's speed again."""
        self.commanded_mps = math.nan
        self._t_cmd = None

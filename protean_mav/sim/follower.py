"""Fly a MAVLink mission with the kinematic vehicle, step by step (no network, no clock).

``MissionFollower`` is the AUTO mode of the simulated vehicle, shared by the live SITL
(``protean_mav.sitl``) and the offline ``simulate_items``: the same code path decides when a waypoint
is reached, so what the ally replay predicts is what the SITL flies.

Supported items (the rest are "ignored": marked reached at once, like an autopilot skipping
a command it does not implement):

- ``NAV_WAYPOINT`` (16): fly to x/y/z; param1 hold time (s); param2 acceptance radius (m),
  0 means the follower's default. Latitude and longitude both 0 mean "here".
- ``DO_CHANGE_SPEED`` (178): param2 is the new cruise speed (m/s); -1 or 0 keep it.
- ``NAV_TAKEOFF`` (22), copter: climb at the current position to z. A rover skips it.
- ``NAV_LAND`` (21), copter: fly to x/y if given (at the current height), then descend.
- ``NAV_RETURN_TO_LAUNCH`` (20): fly to home; a copter then lands.
- ``NAV_LOITER_UNLIM`` (17): fly to x/y (none given: here) and stay there for ever, as
  ArduPilot's ``ModeAuto::verify_loiter_unlimited`` never completes (Rover drives to the
  point with ``verify_nav_wp`` first, which reports it reached; Copter loiters there): the
  mission goes no further, the item stays current.
- ``DO_JUMP`` (177): go on at item param1, param2 times (-1: forever), as ArduPilot's
  ``AP_Mission::get_next_cmd`` (``sequence.py``). A jump is not "reached" (ArduPilot
  reports none).

DO commands run as ArduPilot runs them (``_begin``; docs/sitl.md, "When DO commands run"):
those between navigation items k and k+1 when k completes, before k+1 starts.

A copter's speed (``takeoff_drops_speed``, the DO_CHANGE_SPEED command, WPNAV_SPEED in
flight, AUTO entered again) follows ArduCopter's WPNav: ``wpnav_speed.WpnavSpeed``.

``replace_targets`` is a partial write while flying (ArduPilot's ``AP_Mission::replace_cmd``:
"replacing the current active command will have no effect until the command is
restarted"): the item being flown keeps the target it started with, and so does the next
navigation item, which the autopilot loaded when the current one started (Rover's
``ModeAuto::do_nav_wp`` hands it to the path planner with ``get_next_nav_cmd``); every
item after those is flown as now stored.

With the ArduPilot convention item 0 is home and flying starts at item 1 (``start_seq``).
Every item reached (or ignored, or skipped) is reported once, in order, as a
``ReachedEvent`` (and through ``on_reached``). Altitudes: GLOBAL frames are AMSL (home
altitude subtracted), RELATIVE_ALT and TERRAIN frames are above home (flat ground).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_JUMP,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
)
from .events import ReachedEvent
from .kinematics import COPTER, VehicleLimits, VehicleState, approach_speed, step_copter, step_rover
from .navigation import Navigator, StraightLine
from .sequence import MAX_DO_SKIPS, MissionSequence
from .targets import Target, is_nav, turn_speed
from .wpnav_speed import WpnavSpeed

LANDED_Z_M = 0.05


class Mover:
    """The vehicle body: state + limits, moved towards an aim point each step."""

    def __init__(self, limits: VehicleLimits, state: VehicleState | None = None,
                 disturbance=None):
        self.limits = limits
        self.state = state if state is not None else VehicleState()
        self.disturbance = disturbance  # sim.disturbance.Disturbance: wind, speed factor

    @property
    def is_copter(self) -> bool:
        return self.limits.kind == COPTER

    def move(self, aim_x: float, aim_y: float, aim_z: float, dist_m: float,
             end_speed_mps: float, cruise_mps: float, dt_s: float) -> None:
        """One step towards the aim point, braking so as to pass the goal (``dist_m`` away)
        at no more than ``end_speed_mps``."""
        lim = self.limits
        want = approach_speed(dist_m, end_speed_mps, cruise_mps, lim.max_accel_mps2)
        d = self.disturbance
        if d is not None:
            d.advance(dt_s)
            want = d.rover_speed(want, self.state.yaw_rad) if not self.is_copter \
                else want * d.speed_factor
        if self.is_copter:
            step_copter(self.state, lim, aim_x, aim_y, want, aim_z, dt_s)
            if d is not None:  # carried by the air
                wx, wy = d.copter_drift_enu(self.state.speed_mps)
                self.state.x += wx * dt_s
                self.state.y += wy * dt_s
        else:
            step_rover(self.state, lim, aim_x, aim_y, want, dt_s)

    def brake(self, dt_s: float, aim_z: float | None = None) -> None:
        """Slow to a stop where it is (a copter also holds or moves to ``aim_z``)."""
        s = self.state
        z = s.z if aim_z is None else aim_z
        if self.is_copter:
            step_copter(s, self.limits, s.x + s.vx * 1e-3, s.y + s.vy * 1e-3, 0.0, z, dt_s)
        else:
            step_rover(s, self.limits, s.x + s.vx * 1e-3, s.y + s.vy * 1e-3, 0.0, dt_s)


class MissionFollower(WpnavSpeed):
    """AUTO mode: fly ``targets`` in order with a ``Mover``.

    ``step(dt_s)`` advances simulated time by ``dt_s``; ``current_seq`` is the item being
    flown (-1 when finished); ``events`` lists every item reached, in order.
    """

    def __init__(
        self,
        targets: Sequence[Target],
        mover: Mover,
        *,
        home_xy: tuple[float, float] = (0.0, 0.0),
        acceptance_radius_m: float = 2.0,
        cruise_speed_mps: float | None = None,
        navigator: Navigator | None = None,
        on_reached: Callable[[ReachedEvent], None] | None = None,
        start_seq: int = 1,
        t_s: float = 0.0,
        takeoff_drops_speed: bool = False,
    ):
        if not (math.isfinite(acceptance_radius_m) and acceptance_radius_m > 0):
            raise ValueError("acceptance radius must be a positive number of metres")
        self._seq = MissionSequence(targets)
        self.mover = mover
        self.home_xy = (float(home_xy[0]), float(home_xy[1]))
        self.acceptance_radius_m = float(acceptance_radius_m)
        self._init_speed(cruise_speed_mps, takeoff_drops_speed)
        self.navigator = navigator if navigator is not None else StraightLine()
        self.on_reached = on_reached
        self.t_s = float(t_s)
        self.events: list[ReachedEvent] = []
        self._active: Target | None = None  # the item flown, as it was when it started
        self._loaded: Target | None = None  # the next navigation item, as loaded then
        self._i = -1
        self._goal: tuple[float, float, float] | None = None
        self._phase = ""
        self._hold_until = 0.0
        self.item_started_s = self.t_s
        self.finished = False
        first = min(start_seq, len(self.targets))
        if first >= len(self.targets):
            self.finished = True
        else:
            self._begin(first)

    # ---- public ------------------------------------------------------------------------
    def _top_speed_mps(self) -> float:
        return self.mover.limits.max_speed_mps

    @property
    def targets(self) -> list[Target]:
        """The stored items, as the follower flies them now."""
        return self._seq.targets

    @property
    def current_seq(self) -> int:
        return -1 if self.finished or self._active is None else self._active.seq

    @property
    def time_on_item_s(self) -> float:
        return self.t_s - self.item_started_s

    def set_current(self, seq: int) -> None:
        """Jump to item ``seq`` (MISSION_SET_CURRENT); nothing is reported for the jump."""
        if seq not in self._seq.index:
            raise IndexError(f"no mission item {seq}")
        self.finished = False
        self._begin(self._seq.index[seq])

    def replace_targets(self, targets: Sequence[Target]) -> None:
        """The stored mission changed under the flight (a partial write): go on with
        ``targets``, the item flown and the next navigation item kept as loaded (see the
        module's note); a DO_JUMP's count of runs is kept."""
        self._seq.replace(targets)
        if not self.finished and self._active is not None:
            self._i = self._seq.index.get(self._active.seq, self._i)

    @property
    def active_target(self) -> Target | None:
        """The item flown, as it was loaded when it began (None once finished)."""
        return None if self.finished else self._active

    @property
    def next_loaded_seq(self) -> int:
        """The navigation item the vehicle goes on to (loaded when the current one began);
        -1 if none."""
        return -1 if self.finished or self._loaded is None else self._loaded.seq

    def skip_current(self) -> None:
        """Give up the current item (reported as "skipped") and go on with the next."""
        if not self.finished:
            self._complete("skipped")

    def step(self, dt_s: float) -> None:
        """Advance the mission and the vehicle by ``dt_s`` of simulated time."""
        s = self.mover.state
        if self.finished:
            self.mover.brake(dt_s)
            self.t_s += dt_s
            return
        tgt = self._active
        assert self._goal is not None and tgt is not None  # set by _begin; None once finished
        gx, gy, gz = self._goal
        if self._phase == "loiter":  # NAV_LOITER_UNLIM reached: here for ever
            self.mover.brake(dt_s, gz if self.mover.is_copter else None)
            self.t_s += dt_s
            return
        if self._phase == "hold":
            self.mover.brake(dt_s, gz if self.mover.is_copter else None)
            self.t_s += dt_s
            if self.t_s >= self._hold_until:
                self._advance()
            return
        if self._phase == "descend":  # settle over the landing point while descending
            dist = math.hypot(gx - s.x, gy - s.y)
            self.mover.move(gx, gy, -1.0, dist, 0.0, self.cruise_mps, dt_s)
            self.t_s += dt_s
            if s.z <= LANDED_Z_M and abs(s.vz) < 1e-6 and s.speed_mps < 0.05:
                self._complete("reached")
            return
        pos = np.array((s.x, s.y))
        aim = self.navigator.steer(pos, np.array((gx, gy)), self.t_s)
        ax, ay = float(aim[0]), float(aim[1])
        dist = math.hypot(gx - s.x, gy - s.y)
        self.mover.move(ax, ay, gz, dist, self._end_speed, self.cruise_mps, dt_s)
        self.t_s += dt_s
        dx, dy = gx - s.x, gy - s.y
        if self.mover.is_copter:
            d2 = dx * dx + dy * dy + (gz - s.z) ** 2
        else:
            d2 = dx * dx + dy * dy
        r = self._radius
        if d2 <= r * r:
            if self._phase == "land_approach":
                self._phase = "descend"
            elif self._phase == "rtl" and self.mover.is_copter:
                self._phase = "descend"
            elif self._phase == "loiter_approach":
                self._report(tgt.seq, "reached")
                self._phase = "loiter"
            elif tgt.hold_s > 0.0:
                self._report(tgt.seq, "reached")
                self._phase = "hold"
                self._hold_until = self.t_s + tgt.hold_s
            else:
                self._complete("reached")

    # ---- internals ---------------------------------------------------------------------
    def _report(self, seq: int, how: str) -> None:
        ev = ReachedEvent(seq, self.t_s, how)
        self.events.append(ev)
        if self.on_reached is not None:
            self.on_reached(ev)

    def _complete(self, how: str) -> None:
        assert self._active is not None  # only while an item is flown
        self._report(self._active.seq, how)
        self._advance()

    def _advance(self) -> None:
        self._begin(self._i + 1, self._loaded)

    def _finish(self) -> None:
        self.finished = True
        self._goal = None
        self._active = self._loaded = None

    def _run_do(self, tgt: Target) -> str:
        """Start a DO (or condition) command: DO_CHANGE_SPEED sets the cruise speed, any
        other is ignored; how it is to be reported."""
        if tgt.command == MAV_CMD_DO_CHANGE_SPEED:
            self.set_speed(tgt.speed_mps)
            return "reached"
        return "ignored"

    def _begin(self, i: int, loaded: Target | None = None) -> None:
        """Go on from index ``i`` as ``AP_Mission::advance_current_nav_cmd`` does: follow the
        items (jumps counted) to the next navigation item and start it; of the DO commands
        on the way the first starts then, the others as ``advance_current_do_cmd`` finds
        them after it (``MissionSequence.do_chain``). Navigation
        items that need no flying complete at once. ``loaded``: the next navigation item as
        loaded earlier, flown in place of what is stored now."""
        s = self.mover.state
        while True:
            first_do: int | None = None
            how = ""
            skipped = 0
            while True:
                j = self._seq.next_cmd(i, count=True)
                if j is None:  # no next navigation item: the mission is complete (the DO
                    self._finish()  # started on the way is never verified, nor reported)
                    return
                if is_nav(self.targets[j].command):
                    break
                if first_do is None:
                    first_do = j
                    how = self._run_do(self.targets[j])
                else:  # passed over: advance_current_do_cmd may find it below
                    skipped += 1
                    if skipped > MAX_DO_SKIPS:
                        self._finish()
                        return
                i = j + 1
            if first_do is not None:
                self._report(self.targets[first_do].seq, how)
                for k in self._seq.do_chain(first_do):  # advance_current_do_cmd
                    self._report(self.targets[k].seq, self._run_do(self.targets[k]))
            i = j
            tgt = self.targets[i]
            cmd = tgt.command
            if loaded is not None:
                if loaded.seq == tgt.seq:
                    tgt, cmd = loaded, loaded.command
                loaded = None
            self._i = i
            copter = self.mover.is_copter
            if copter:
                self._wp_start(self._active, tgt)
            self._active = tgt
            self.item_started_s = self.t_s
            self._radius = tgt.radius_m if tgt.radius_m > 0 else self.acceptance_radius_m
            here_z = s.z if copter else 0.0
            z = (tgt.z if not math.isnan(tgt.z) else here_z) if copter else 0.0
            if cmd == MAV_CMD_NAV_WAYPOINT:
                gx, gy = (tgt.x, tgt.y) if tgt.has_xy else (s.x, s.y)
                self._goal, self._phase = (gx, gy, z), "goto"
            elif cmd == MAV_CMD_NAV_TAKEOFF and copter:
                self._goal, self._phase = (s.x, s.y, z), "goto"
                self._radius = max(self._radius, 0.5)
            elif cmd == MAV_CMD_NAV_LAND and copter:
                gx, gy = (tgt.x, tgt.y) if tgt.has_xy else (s.x, s.y)
                self._goal, self._phase = (gx, gy, here_z), "land_approach"
            elif cmd == MAV_CMD_NAV_LOITER_UNLIM:
                gx, gy = (tgt.x, tgt.y) if tgt.has_xy else (s.x, s.y)
                self._goal, self._phase = (gx, gy, z), "loiter_approach"
            elif cmd == MAV_CMD_NAV_RETURN_TO_LAUNCH:
                self._goal, self._phase = (*self.home_xy, here_z), "rtl"
            else:  # a navigation command not flown here (a rover's take-off, ...)
                self._report(tgt.seq, "ignored")
                i += 1
                continue
            break
        self._loaded = self._seq.next_nav(i)
        self._end_speed = self._corner_speed(i)
        self.navigator.reset(np.array((s.x, s.y)), np.array(self._goal[:2]))

    def _corner_speed(self, i: int) -> float:
        """Speed allowed when passing target ``i``: slower the sharper the turn to the next
        waypoint, zero if the vehicle has to stop there (hold, land, end of mission)."""
        tgt = self._active
        assert tgt is not None  # called by _begin once the item is chosen
        if self._phase != "goto" or tgt.hold_s > 0.0 or not tgt.has_xy:
            return 0.0
        s = self.mover.state
        j = i + 1
        while j < len(self.targets) and self.targets[j].command == MAV_CMD_DO_CHANGE_SPEED:
            j += 1
        if j < len(self.targets) and self.targets[j].command == MAV_CMD_DO_JUMP:
            nxt = self._loaded  # through the jump: where it leads
        else:
            nxt = self.targets[j] if j < len(self.targets) else None
        return turn_speed(tgt, nxt, s.x, s.y, self.cruise_mps)

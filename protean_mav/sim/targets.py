"""Mission items as the kinematic vehicle's targets: each item resolved into ENU metres
around home (``targets_from_items``), the speed allowed through a waypoint on the way to the
next (``corner_speed``, ``turn_speed``), and ArduPilot's rule that Rover and Copter keep no
per-item acceptance radius (``without_item_radius``). The follower (``follower.py``) flies
them; the closed-form schedule (``closed_form.py``) and the planner's timetable read them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..mission.items import MissionItem
from ..mission.mavlink_enums import (
    AMSL_FRAMES,
    GLOBAL_FRAMES,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_JUMP,
    MAV_CMD_NAV_WAYPOINT,
    xy_is_latlon,
)
from ..mission.mavlink_enums import is_nav as is_nav  # the follower and sequence ask here


def through_last_nav(commands: Sequence[int]) -> int:
    """How many items a mission without jumps flies: up to its last navigation item. The
    DO commands after it are started but never reported, or never run, as ArduPilot's
    ``AP_Mission::advance_current_nav_cmd`` finds no next navigation item and completes the
    mission (docs/sitl.md, "When DO commands run")."""
    n = len(commands)
    while n and not is_nav(commands[n - 1]):
        n -= 1
    return n


@dataclass(frozen=True)
class Target:
    """One mission item resolved into ENU metres (what the follower actually uses)."""

    seq: int
    command: int
    x: float = math.nan  # NaN: no position given ("here")
    y: float = math.nan
    z: float = math.nan
    radius_m: float = 0.0  # 0: follower default
    hold_s: float = 0.0
    speed_mps: float = 0.0  # DO_CHANGE_SPEED only
    jump_seq: int = 0  # DO_JUMP only: the item to go on at (0: invalid, ends the mission)
    repeat: int = 0  # DO_JUMP only: how many times (-1 forever)

    @property
    def has_xy(self) -> bool:
        return not (math.isnan(self.x) or math.isnan(self.y))


def targets_from_items(items: Sequence[MissionItem], frame,
                       home_alt_m: float = 0.0) -> list[Target]:
    """Resolve mission items to ENU targets around ``frame`` (a LocalFrame at home)."""
    return [Target(*f) for f in target_fields(items, frame, home_alt_m)]


def target_fields(items: Sequence[MissionItem], frame, home_alt_m: float = 0.0, *,
                  renumber: bool = False) -> list[tuple]:
    """``targets_from_items`` as tuples of the Target fields, in their order, without the
    objects (building 6,000 frozen dataclasses was most of the conversion of a 12 km lap);
    ``renumber``: seq is the item's index (the items as ``mission.items.renumber`` numbers
    them from 0)."""
    lat = np.array([it.x / 1e7 for it in items], dtype=float)
    lon = np.array([it.y / 1e7 for it in items], dtype=float)
    e, n = frame.to_enu(lon, lat) if len(items) else (np.zeros(0), np.zeros(0))
    out: list[tuple] = []
    for i, it in enumerate(items):
        x = y = z = math.nan
        if xy_is_latlon(it.frame, it.command) and not (it.x == 0 and it.y == 0):
            x, y = float(e[i]), float(n[i])
        if it.frame in GLOBAL_FRAMES and math.isfinite(it.z):
            z = float(it.z) - home_alt_m if it.frame in AMSL_FRAMES else float(it.z)
        radius = hold = speed = 0.0
        jump = repeat = 0
        if it.command == MAV_CMD_DO_JUMP:  # param1 target, param2 repeat count (int16)
            jump = int(it.param1) if math.isfinite(it.param1) else 0
            repeat = int(it.param2) if math.isfinite(it.param2) else 0
        elif it.command == MAV_CMD_NAV_WAYPOINT:
            hold = max(0.0, float(it.param1)) if math.isfinite(it.param1) else 0.0
            radius = max(0.0, float(it.param2)) if math.isfinite(it.param2) else 0.0
        elif it.command == MAV_CMD_DO_CHANGE_SPEED:
            speed = float(it.param2) if math.isfinite(it.param2) else 0.0
        out.append((i if renumber else it.seq, it.command, x, y, z, radius, hold, speed, jump,
                    repeat))
    return out


def without_item_radius(targets: Sequence[Target]) -> list[Target]:
    """The targets as ArduPilot Rover and Copter fly them: NAV_WAYPOINT's param2 (acceptance
    radius) is not kept (libraries/AP_Mission/AP_Mission.cpp stores it only in Plane builds),
    so every waypoint is reached within the vehicle's WP_RADIUS / WPNAV_RADIUS."""
    return [replace(t, radius_m=0.0) if t.command == MAV_CMD_NAV_WAYPOINT else t
            for t in targets]


def corner_speed(targets: Sequence[Target], i: int, x: float, y: float,
                 cruise_mps: float) -> float:
    """The speed allowed when passing waypoint ``i`` (reached from (x, y)) on the way to the
    next one (DO_CHANGE_SPEED items skipped): ``cruise_mps`` times the cosine of the turn,
    0 for a turn of 90 degrees or more, at the end, or before any other item."""
    j = i + 1
    while j < len(targets) and targets[j].command == MAV_CMD_DO_CHANGE_SPEED:
        j += 1
    return turn_speed(targets[i], targets[j] if j < len(targets) else None, x, y, cruise_mps)


def turn_speed(tgt: Target, nxt: Target | None, x: float, y: float, cruise_mps: float) -> float:
    """``corner_speed`` with the next item given: passing ``tgt`` (reached from (x, y)) on
    the way to ``nxt`` (None: the end)."""
    if nxt is None or nxt.command != MAV_CMD_NAV_WAYPOINT or not nxt.has_xy:
        return 0.0
    ax, ay = tgt.x - x, tgt.y - y
    bx, by = nxt.x - tgt.x, nxt.y - tgt.y
    na, nb = math.hypot(ax, ay), math.hypot(bx, by)
    if na < 1e-9 or nb < 1e-9:
        return 0.0
    c = (ax * bx + ay * by) / (na * nb)
    return cruise_mps * c if c > 0.0 else 0.0


def targets_from_xy(waypoints, z_m: float = 0.0) -> list[Target]:
    """Plain ENU waypoints (N, 2) or (N, 3) as NAV_WAYPOINT targets, seq 0..N-1."""
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[1] not in (2, 3):
        raise ValueError(f"waypoints must have shape (N, 2) or (N, 3), got {w.shape}")
    return [
        Target(i, MAV_CMD_NAV_WAYPOINT, float(r[0]), float(r[1]),
               float(r[2]) if w.shape[1] == 3 else float(z_m))
        for i, r in enumerate(w)
    ]

"""The endless patrol's item stream and sentinel: what the ring (patrol/ring.py) carries.

The stream is the key's endless sequence of mission items, lap after lap: lap L's
DO_CHANGE_SPEED (its cruise speed, planning/endless.py) then its waypoints. Position n of
the stream is (lap, k) counted from an *origin*: a new patrol starts at lap 0, item 0; a
resumed one at the item the vehicle flies (found from the key's timetable). Laps are
planned as the stream reaches them (EndlessPatrol keeps a few), or, given a ``planner``
(patrol/lap_worker.py), ahead of it off the patrol's loop: ``ready_end`` then says how far
the ring may write without waiting for a lap. Pure but for that planner.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from typing import Protocol

from ..mission.item_builder import build_mission_items
from ..mission.items import MissionItem
from ..mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_JUMP,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
)
from ..planning.endless import EndlessPatrol

#: What the vehicle does when the fresh path runs out (``patrol --on-exhausted``).
ON_EXHAUSTED = ("rtl", "hold", "loiter")


@dataclass(frozen=True)
class StreamPos:
    lap: int
    k: int  # 0: the lap's DO_CHANGE_SPEED; 1..: its waypoints


class LapPlanner(Protocol):
    """What plans laps off the loop (patrol/lap_worker.py's LapWorker)."""

    def ready(self, L: int) -> bool: ...

    def want(self, L: int) -> None: ...


class KeyStream:
    """Items of the key's endless patrol by stream position n >= ``origin``."""

    def __init__(self, patrol: EndlessPatrol, origin: int = 0,
                 at: StreamPos = StreamPos(0, 0), planner: LapPlanner | None = None):
        self.patrol = patrol
        self.origin = origin
        self.at = at
        self.planner = planner
        #: the first lap ``ready_end`` found not planned yet
        self.unplanned_lap: int | None = None
        self._lap_items: dict[int, list[MissionItem]] = {}
        self._lap_first: dict[int, int] = {at.lap: origin - at.k}  # n of a lap's item 0

    def lap_items(self, L: int) -> list[MissionItem]:
        items = self._lap_items.get(L)
        if items is None:
            items = self.patrol.lap_items(L)
            self._lap_items[L] = items
            for old in [k for k in self._lap_items if k < L - 2]:
                del self._lap_items[old]
        return items

    def pos(self, n: int) -> StreamPos:
        """(lap, k) of stream position n."""
        if n < self.origin:
            raise IndexError(f"stream position {n} is before the origin {self.origin}")
        L = max(k for k, first in self._lap_first.items() if first <= n)
        while n >= self._next_first(L):
            L += 1
        return StreamPos(L, n - self._lap_first[L])

    def _next_first(self, L: int) -> int:
        """Stream position of lap L + 1's item 0 (lap L's first known), recorded."""
        nxt = self._lap_first[L] + len(self.lap_items(L))
        self._lap_first[L + 1] = nxt
        return nxt

    def ready_end(self, upto: int) -> float:
        """Stream positions before this are of laps already planned (infinite without a
        planner): the ring writes no further. The planner is asked for the first lap not
        planned once it starts less than a lap (the lap before it) past ``upto``, the
        furthest position the ring may write soon: a lap is asked for about a lap's flight
        before the ring needs it."""
        if self.planner is None:
            return math.inf
        L = max(self._lap_first)
        while self.planner.ready(L):
            self._next_first(L)
            L += 1
        first = self._lap_first[L]
        prev = L - 1  # its items, if at hand (never planned again for this)
        ahead = len(self.lap_items(prev)) if prev in self._lap_items or (
            prev >= 0 and self.patrol.has_lap(prev)) else 0
        if first < upto + ahead:
            self.planner.want(L)
        self.unplanned_lap = L
        return first

    def item(self, n: int) -> MissionItem:
        p = self.pos(n)
        return self.lap_items(p.lap)[p.k]

    def is_nav(self, n: int) -> bool:
        return self.item(n).command != MAV_CMD_DO_CHANGE_SPEED

    def due_s(self, n: int) -> float:
        """Mission time the item is due: a waypoint's on the timetable; a lap's speed item
        at the lap's start."""
        p = self.pos(n)
        lap = self.patrol.lap(p.lap)
        return lap.start_s if p.k == 0 else float(lap.t_s[p.k - 1])

    def waypoint_lonlat(self, n: int) -> tuple[float, float]:
        it = self.item(n)
        return it.y / 1e7, it.x / 1e7


def first_ring_seq(vehicle) -> int:
    """The ring's first slot on ``vehicle``: after home (item 0 on ArduPilot) and, on a
    copter, the NAV_TAKEOFF the mission starts with (flown once; the DO_JUMP goes back to
    the slot after it)."""
    return (1 if vehicle.home_is_item0 else 0) + (1 if vehicle.is_copter else 0)


def takeoff_item(patrol: EndlessPatrol) -> MissionItem:
    """A copter patrol's NAV_TAKEOFF at home to the patrol altitude, as a bounded copter
    mission's (mission.item_builder)."""
    p = patrol.params
    return build_mission_items([patrol.home_lonlat], altitude_m=p.altitude_or_default_m,
                               vehicle="copter", speed_mps=1.0,
                               acceptance_radius_m=p.acceptance_radius_m,
                               home_lonlat=patrol.home_lonlat)[0]


def sentinel_factory(stream: KeyStream, action: str, home_item: MissionItem):
    """``sentinel(b)``: the two items behind fresh item b - 1. ``rtl``: return to launch,
    then loiter (a rover holds) at home for ever; ``hold`` / ``loiter``: loiter for ever at
    the last fresh waypoint (ArduPilot Rover holds its position there; a copter loiters).
    The last item never completes, so the vehicle can never run on into slots written
    after it (AP_Mission carries on with the next item when an RTL completes)."""
    if action not in ON_EXHAUSTED:
        raise ValueError(f"on-exhausted must be one of {', '.join(ON_EXHAUSTED)}")
    alt = float(stream.patrol.params.altitude_or_default_m)

    def loiter_at(x: int, y: int, radius_m: float) -> MissionItem:
        return MissionItem(seq=0, frame=MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           command=MAV_CMD_NAV_LOITER_UNLIM, param3=radius_m, x=x, y=y, z=alt)

    def sentinel(b: int) -> Sequence[MissionItem]:
        if action == "rtl":
            return (MissionItem(seq=0, frame=MAV_FRAME_MISSION,
                                command=MAV_CMD_NAV_RETURN_TO_LAUNCH),
                    loiter_at(home_item.x, home_item.y, 0.0))
        m = b - 1
        while m > stream.origin and not stream.is_nav(m):
            m -= 1
        last = stream.item(max(m, stream.origin))
        radius = 0.0 if action == "hold" else 2.0 * stream.patrol.params.acceptance_radius_m
        here = loiter_at(last.x, last.y, radius)
        return (here, replace(here))

    return sentinel


def ring_mismatch(replay, stored: Sequence[MissionItem], vehicle, now_utc=None) -> str | None:
    """None when ``stored`` (a vehicle's mission) is a ring of this endless key's items
    around the current time (what `keep-time` checks before keeping time on a patrol); else
    why not, one sentence."""
    first = first_ring_seq(vehicle)
    if len(stored) < first + 2 or stored[-1].command != MAV_CMD_DO_JUMP or \
            int(stored[-1].param1) != first:
        return "no ring closed by a DO_JUMP back to its first slot"
    patrol = replay.patrol
    t_s = replay.seconds_since_start(now_utc or datetime.now(UTC))
    L = patrol.lap_number(t_s)
    per_lap = max(1, len(patrol.lap_items(L)))
    back = len(stored) // per_lap + 2
    known = {(it.x, it.y) for lap in range(max(0, L - back), L + 2)
             for it in patrol.lap_items(lap) if it.command == MAV_CMD_NAV_WAYPOINT}
    for it in stored[first:-1]:
        if it.command == MAV_CMD_NAV_WAYPOINT and (it.x, it.y) not in known:
            return (f"its item {it.seq} is not one of this key's waypoints of laps "
                    f"{max(0, L - back)}-{L + 1}")
    return None

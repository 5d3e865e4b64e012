"""Where each part of a mission sits in its item list: the one answer to "which index is
home, where does the patrol start, how many items come before it, is there a fence".

The item builder makes the layout of a planned mission beside its items
(``item_builder.patrol_layout``); a mission read from a file or from a vehicle has a plain
one (``MissionLayout.plain``), which knows home and the count but no patrol. Every reader
asks the layout instead of working the rule out again:

* as built (and in the .plan / .waypoints files) a mission has no home item: a rover's is
  DO_CHANGE_SPEED then the waypoints; a copter's NAV_TAKEOFF, DO_CHANGE_SPEED, the
  waypoints, NAV_RETURN_TO_LAUNCH;
* ArduPilot keeps home as item 0 (``stored(home_is_item0=True)``): everything moves one
  on, a mission starts at item 1 and MISSION_CURRENT / MISSION_ITEM_REACHED count from
  there; PX4 and generic autopilots store the items as they are.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class MissionLayout:
    """Indices into one mission list (None: that part is not in it)."""

    items: int  # items in the list, home included when it is there
    home: int | None = None  # ArduPilot's item 0
    takeoff: int | None = None  # a copter's NAV_TAKEOFF
    speed: int | None = None  # the DO_CHANGE_SPEED that sets the patrol speed
    first_waypoint: int | None = None  # the first patrol waypoint (None: not planned here)
    waypoints: int = 0  # patrol waypoints, one after the other from first_waypoint
    # keyed timing (key-format version 5): the patrol waypoints (0-based, ascending) that
    # have a DO_CHANGE_SPEED item right before them; empty for every other mission
    speed_before: tuple[int, ...] = ()
    rtl: int | None = None  # a copter's closing NAV_RETURN_TO_LAUNCH
    fence_items: int = 0  # items of the fence plan (mission type FENCE, stored apart)

    @classmethod
    def plain(cls, items: int, *, home: bool = False, fence_items: int = 0) -> MissionLayout:
        """A mission from elsewhere (a file, a vehicle): ``items`` long, home at 0 when
        ``home``; nothing known of a patrol."""
        return cls(items, home=0 if home and items > 0 else None, fence_items=fence_items)

    def stored(self, home_is_item0: bool) -> MissionLayout:
        """This mission (as built: no home item) as an autopilot stores it: ArduPilot
        (``home_is_item0``) puts home in front, every other item one index later."""
        if not home_is_item0 or self.home is not None:
            return self

        def on(i: int | None) -> int | None:
            return None if i is None else i + 1

        return replace(self, items=self.items + 1, home=0, takeoff=on(self.takeoff),
                       speed=on(self.speed), first_waypoint=on(self.first_waypoint),
                       rtl=on(self.rtl))

    @property
    def first_item(self) -> int:
        """Where flying starts (MAV_CMD_MISSION_START's first item): the first after home."""
        return 0 if self.home is None else self.home + 1

    @property
    def last_item(self) -> int:
        return self.items - 1

    def waypoint_index(self, seq: int) -> int:
        """The patrol waypoint (0-based index into the planned path) that item ``seq`` is
        (a speed item between waypoints counts as the waypoint after it); negative before
        the first one, ``waypoints`` or more after the last."""
        off = seq - self._first_waypoint()
        if not self.speed_before or off < 0:
            return off
        # the first waypoint at or after item seq (waypoint_seq is strictly increasing)
        lo, hi = max(0, off - len(self.speed_before)), off
        while lo < hi:
            mid = (lo + hi) // 2
            if self.waypoint_seq(mid) >= seq:
                hi = mid
            else:
                lo = mid + 1
        return lo

    def waypoint_seq(self, index: int) -> int:
        """The item that is patrol waypoint ``index`` (0-based)."""
        return self._first_waypoint() + index + bisect_right(self.speed_before, index)

    def _first_waypoint(self) -> int:
        if self.first_waypoint is None:
            raise ValueError("a mission not planned here has no patrol waypoints")
        return self.first_waypoint

    def without_home(self, items: Sequence[T]) -> tuple[T | None, list[T]]:
        """(the home item or None, the other items) of a list laid out like this."""
        if self.home is None or not items:
            return None, list(items)
        return items[self.home], [it for i, it in enumerate(items) if i != self.home]

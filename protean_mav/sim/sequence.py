"""Which mission item comes next, as ArduPilot decides it (``libraries/AP_Mission/
AP_Mission.cpp``): DO_JUMP and the order in which DO commands run (docs/sitl.md, "When DO
commands run"). The follower (``follower.py``) asks; this module only walks the items.

- ``next_cmd``: ``get_next_cmd``. The first item at or after an index that is not a
  DO_JUMP, the jumps followed: param1 the item to go on at, param2 the repeat count (-1
  forever, ``AP_MISSION_JUMP_REPEAT_FOREVER``), runs kept per jump item, counted only when
  asked (``increment_jump_num_times_if_found``: the search for the next navigation item);
  once a jump has run its count the search goes on after it; a target of 0 or beyond the
  mission ends the mission there, and so do 64 jumps in a row (``max_loops``) and, when not
  counting, the same jump met twice.
- ``next_nav``: ``get_next_nav_cmd``, jumps followed but not counted.
- ``do_chain``: ``advance_current_do_cmd`` / ``get_next_do_cmd``: the DO commands after
  the one the navigation search started, up to the next navigation item, jumps not counted.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from ..mission.mavlink_enums import MAV_CMD_DO_JUMP
from .targets import Target, is_nav

JUMP_REPEAT_FOREVER = -1  # AP_MISSION_JUMP_REPEAT_FOREVER
MAX_JUMPS_IN_A_ROW = 64  # AP_Mission::get_next_cmd's max_loops
MAX_DO_SKIPS = 255  # AP_Mission::advance_current_nav_cmd's max_loops (DO commands passed over)


class MissionSequence:
    """The stored items (``targets``, replaceable) and every DO_JUMP's runs so far."""

    def __init__(self, targets: Sequence[Target]):
        self.jumps: dict[int, int] = {}  # DO_JUMP seq -> times it has run
        self.replace(targets)

    def replace(self, targets: Sequence[Target]) -> None:
        """New stored items (a partial write); the jumps' runs are kept."""
        self.targets = list(targets)
        self.index = {t.seq: i for i, t in enumerate(self.targets)}

    def follow_jump(self, i: int, count: bool) -> int | None:
        """Where the DO_JUMP at index ``i`` leads (an index; None: the mission ends there);
        ``count``: this pass runs the jump."""
        tgt = self.targets[i]
        if tgt.jump_seq == 0 or tgt.jump_seq not in self.index:
            return None  # an invalid target: ArduPilot finds no next command
        if tgt.repeat == JUMP_REPEAT_FOREVER:
            return self.index[tgt.jump_seq]
        run = self.jumps.get(tgt.seq, 0)
        if run < tgt.repeat:
            if count:
                self.jumps[tgt.seq] = run + 1
            return self.index[tgt.jump_seq]
        return i + 1  # run its count: on with the item after it

    def next_cmd(self, i: int, count: bool) -> int | None:
        """Index of the first item at or after index ``i`` that is not a DO_JUMP, the jumps
        on the way followed; None: no such item, the mission ends."""
        jumps = 0
        seen: set[int] = set()
        while i < len(self.targets):
            if self.targets[i].command != MAV_CMD_DO_JUMP:
                return i
            jumps += 1
            if jumps > MAX_JUMPS_IN_A_ROW or (not count and i in seen):
                return None  # max_loops, or (not counting) the same jump twice: no way out
            seen.add(i)
            j = self.follow_jump(i, count=count)
            if j is None:
                return None
            i = j
        return None

    def next_nav(self, i: int) -> Target | None:
        """The navigation item after index ``i``, jumps followed but not counted; None if
        there is none."""
        k = i + 1
        while (j := self.next_cmd(k, count=False)) is not None:
            if is_nav(self.targets[j].command):
                return self.targets[j]
            k = j + 1
        return None

    def do_chain(self, first: int) -> Iterator[int]:
        """Indices of the DO commands after the one at index ``first`` up to the next
        navigation item, each from the item after the last one found, jumps not counted.
        ArduPilot runs them one per mission update after the navigation item started
        (milliseconds); the follower runs them at once, before it is set up."""
        k = first + 1
        for _ in range(len(self.targets) + MAX_DO_SKIPS):
            j = self.next_cmd(k, count=False)
            if j is None or is_nav(self.targets[j].command):
                return
            yield j
            k = j + 1

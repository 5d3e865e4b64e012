"""How long a message loop went without handling a message: the longest wall-time gap
between two handled messages, the mission time it ended at, and how many gaps were longer
than each of a few bounds. The patrol's summary carries it (``ring_writer.PatrolRun``): a
copter lap planned inside the loop showed there as seconds (BENCHMARKS.md, "copter-lap")."""

from __future__ import annotations

#: Wall seconds the longer gaps are counted by.
BOUNDS_S = (0.1, 0.25, 0.5, 1.0, 2.0)


class LoopGaps:
    def __init__(self) -> None:
        self.last: float | None = None
        self.max_s = 0.0
        self.max_t_s = 0.0
        self.over = [0] * len(BOUNDS_S)

    def tick(self, now: float, t_s: float) -> None:
        """A message handled at wall time ``now`` (monotonic), mission time ``t_s``."""
        if self.last is not None:
            gap = now - self.last
            if gap > self.max_s:
                self.max_s, self.max_t_s = gap, t_s
            if gap > BOUNDS_S[0]:
                for k, b in enumerate(BOUNDS_S):
                    if gap > b:
                        self.over[k] += 1
        self.last = now

    def summary(self) -> dict:
        return {"loop_max_gap_s": round(self.max_s, 3), "loop_max_gap_t_s": round(self.max_t_s, 1),
                "loop_gaps_over_s": {f"{b:g}": n for b, n in zip(BOUNDS_S, self.over)}}

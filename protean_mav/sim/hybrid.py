"""The hybrid the seed paper proposes for large obstacles (end of Sec. 5.2, Conclusions):
AWG in free space, fictive temporary obstacles (FTO, ref. [35]) while the robot goes round
an obstacle.

The robot flies the AWG plan (the additional waypoints and the 2x-time drop rule of
``offline.run_offline`` are unchanged). Its navigator is TangentBug; whenever TangentBug is
in boundary-following mode -- the robot circumnavigating a real obstacle, where it would
otherwise hug the boundary along a path an adversary can foresee -- FTOs of our FTO
reconstruction (``fto.py``, docs/fto.md) appear in front of it and TangentBug steers round
them too. In free space no FTO appears.

Clocks (our design, docs/hybrid.md): FTO *onsets* are counted on a clock that runs only
while TangentBug follows a boundary, so the chaotic schedule is spent where it is needed;
an FTO's *active time* runs on mission time, so an FTO placed just before the robot leaves
the boundary still disappears on time. Because a circumnavigation lasts seconds, the
paper's 2-20 s onset interval would rarely fire; ``HYBRID_PARAMS`` uses 0.5-3 s (every
other FTO quantity as in docs/fto.md).
"""

from __future__ import annotations

from collections.abc import Callable

from .fto import FtoDraw, FtoNavigator, FtoParams
from .sensor import RangeSensor
from .tangentbug import BOUNDARY_FOLLOWING, TangentBug
from .world import World

#: FTO parameters of the hybrid: onsets every 0.5-3 s of boundary-following time.
HYBRID_PARAMS = FtoParams(interval_s=(0.5, 3.0))


class HybridNavigator(FtoNavigator):
    """TangentBug that adds FTOs only while it follows an obstacle's boundary.

    The FTO navigator with the onset clock swapped: ``events`` holds every FTO drawn
    (placed or suppressed), with ``draw.onset_s`` on the boundary-following clock, and
    ``placed_at_s`` the mission time each appeared. ``follow_time_s``: boundary-following
    time so far.
    """

    def __init__(self, inner: TangentBug, params: FtoParams | None = None):
        super().__init__(inner, params if params is not None else HYBRID_PARAMS)
        self.follow_time_s = 0.0
        self._t_prev: float | None = None

    @property
    def stats(self) -> dict:
        return {**super().stats, "follow_time_s": self.follow_time_s}

    def _onset_clock(self, t_s: float) -> float:
        # the boundary-following clock advances by the last step when the step was spent
        # following a boundary
        if self._t_prev is not None and self.inner.mode == BOUNDARY_FOLLOWING:
            self.follow_time_s += max(0.0, t_s - self._t_prev)
        self._t_prev = float(t_s)
        return self.follow_time_s

    def _end_s(self, draw: FtoDraw, t_s: float) -> float:
        return t_s + draw.duration_s  # active time on mission time, from when it appeared


def hybrid_factory(radius_m: float = 0.5, params: FtoParams | None = None, n_rays: int = 180
                   ) -> Callable[[World], HybridNavigator]:
    """A ``navigator_factory`` for ``offline.run_offline``; the last navigator built is
    kept in ``factory.built`` (for its FTO events)."""

    def make(world: World) -> HybridNavigator:
        nav = HybridNavigator(TangentBug(RangeSensor(world, radius_m=radius_m, n_rays=n_rays)),
                              params)
        make.built = nav  # type: ignore[attr-defined]
        return nav

    make.built = None  # type: ignore[attr-defined]
    return make

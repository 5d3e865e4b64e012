"""The hybrid navigator: FTOs only while TangentBug follows a boundary."""

from __future__ import annotations

import numpy as np
from cli_helpers import MISSIONS
from shapely.geometry import box

from protean_mav.paper.evaluate import fly, load_planned
from protean_mav.sim.hybrid import HYBRID_PARAMS, HybridNavigator, hybrid_factory
from protean_mav.sim.offline import run_offline
from protean_mav.sim.sensor import RangeSensor
from protean_mav.sim.tangentbug import BOUNDARY_FOLLOWING, TangentBug
from protean_mav.sim.world import World


class Recording(HybridNavigator):
    """Records TangentBug's mode at every step and every FTO onset's mission time."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.modes: list[tuple[float, str]] = []

    def steer(self, pos_xy, goal_xy, t_s):
        self.modes.append((t_s, self.inner.mode))
        return super().steer(pos_xy, goal_xy, t_s)


def test_no_fto_in_free_space_so_hybrid_is_awg():
    planned = load_planned(MISSIONS / "case2_square.geojson")
    f = fly(planned, "hybrid", world=World())
    assert f.fictive == [] and f.run.ok
    assert np.array_equal(f.run.xy, fly(planned, "awg", world=World()).run.xy)


def test_ftos_appear_only_while_following_a_boundary_and_never_enter_the_wall():
    world = World.from_polygons([box(3.0, -4.0, 3.6, 4.0)], known=False)
    navs = []

    def make(w):
        navs.append(Recording(TangentBug(RangeSensor(w, radius_m=0.5))))
        return navs[-1]

    run = run_offline([(0, 0), (7, 0)], world, make, 1.0, 0.05, reach_radius_m=0.05)
    nav = navs[0]
    assert run.ok and run.violations(world) == []
    assert nav.follow_time_s > 1.0
    placed = [t for e, t in zip(nav.events, nav.placed_at_s) if e.polygon is not None]
    assert placed, "an 8 m wall must be followed long enough for an FTO"
    mode_at = dict(nav.modes)
    for t in nav.placed_at_s:
        # the step before an onset was spent following the boundary
        before = max(tt for tt in mode_at if tt < t)
        assert mode_at[before] == BOUNDARY_FOLLOWING
    # onsets are on the boundary-following clock, with the hybrid's 0.5-3 s intervals
    gaps = np.diff([0.0] + [e.draw.onset_s for e in nav.events])
    lo, hi = HYBRID_PARAMS.interval_s
    assert (gaps >= lo - 1e-9).all() and (gaps <= hi + 1e-9).all()
    assert nav.events[-1].draw.onset_s <= nav.follow_time_s


def test_hybrid_changes_the_detour_and_is_deterministic():
    planned = load_planned(MISSIONS / "scene_large.geojson")
    a = fly(planned, "hybrid")
    b = fly(planned, "hybrid")
    awg = fly(planned, "awg")
    assert np.array_equal(a.run.xy, b.run.xy)
    assert len(a.fictive) > 5
    n = min(len(a.run.xy), len(awg.run.xy))
    assert np.abs(a.run.xy[:n] - awg.run.xy[:n]).max() > 0.5  # FTOs moved the robot


def test_factory_keeps_the_navigator():
    make = hybrid_factory(0.5)
    nav = make(World())
    assert make.built is nav and isinstance(nav, HybridNavigator)

"""The FTO baseline (our reconstruction of ref. [35]): timing within the paper's ranges,
deterministic per seed, obstacles in front of the robot, avoided -- and the mission done."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point
from tangentbug_helpers import ROUTE, assert_never_inside, paper_plan, scene

from protean_mav.errors import MissionInputError
from protean_mav.planning.key import MissionKey
from protean_mav.sim.fto import FtoDraw, FtoNavigator, FtoParams, fto_schedule, place_fto
from protean_mav.sim.offline import run_offline
from protean_mav.sim.sensor import RangeSensor
from protean_mav.sim.tangentbug import TangentBug
from protean_mav.sim.world import World

DT = 0.05


def _fto_factory(params=None, keep=None):
    def make(world):
        nav = FtoNavigator(TangentBug(RangeSensor(world)), params)
        if keep is not None:
            keep.append(nav)
        return nav

    return make


def _active_masks(events, t_s):
    """Per placed FTO: (name, polygon, active at each track time) for World.check_track."""
    return [(f"FTO {e.draw.index}", e.polygon, (t_s >= e.onset_s) & (t_s < e.end_s))
            for e in events if e.polygon is not None]


def test_schedule_respects_the_paper_ranges_and_spans_them():
    draws = fto_schedule(FtoParams(), until_s=3000.0)
    assert len(draws) > 100
    onsets = np.array([d.onset_s for d in draws])
    intervals = np.diff(np.concatenate([[0.0], onsets]))
    durations = np.array([d.duration_s for d in draws])
    assert np.allclose(intervals, [d.interval_s for d in draws])
    assert intervals.min() >= 2.0 and intervals.max() <= 20.0
    assert durations.min() >= 0.3 and durations.max() <= 2.5
    # chaotic, not stuck: the draws cover their ranges
    assert intervals.min() < 3.0 and intervals.max() > 19.0
    assert durations.min() < 0.4 and durations.max() > 2.4
    assert len({round(d.interval_s, 6) for d in draws}) == len(draws)
    for d in draws:
        assert 0.6 <= d.width_m <= 1.6 and 0.25 <= d.ahead_m <= 0.45
        assert abs(d.lateral_m) <= 0.4 * d.width_m + 1e-12
        assert abs(d.tilt_rad) <= math.radians(30) + 1e-12


def test_schedule_is_deterministic_per_seed():
    a = fto_schedule(FtoParams(), count=50)
    assert a == fto_schedule(FtoParams(), count=50)
    b = fto_schedule(FtoParams(x0=0.18, y0=0.3141592653589793), count=50)
    assert [d.onset_s for d in a] != [d.onset_s for d in b]
    # seeded from a mission key: the same key, the same FTOs; another key, others
    k1 = MissionKey(x0=0.4123456789012345, y0=0.6441234567890123)
    k2 = MissionKey(x0=0.4123456789012346, y0=0.6441234567890123)
    p1 = FtoParams.from_key(k1)
    assert fto_schedule(p1, count=20) == fto_schedule(FtoParams.from_key(k1), count=20)
    assert (p1.x0, p1.y0) != (FtoParams.from_key(k2).x0, FtoParams.from_key(k2).y0)
    assert (p1.x0, p1.y0) != (k1.x0, k1.y0)  # not the AWG stream itself


def test_bad_seeds_and_ranges_are_refused():
    with pytest.raises(MissionInputError):
        FtoParams(x0=0.5, y0=0.25)  # short periodic cat-map orbit
    with pytest.raises(ValueError):
        FtoParams(interval_s=(20.0, 2.0))


@pytest.mark.parametrize("heading_deg", [0.0, 73.0, 180.0, -120.0])
def test_an_fto_stands_in_front_of_the_robot_within_sensor_range(heading_deg):
    h = math.radians(heading_deg)
    pos = np.array((3.0, -2.0))
    for d in fto_schedule(FtoParams(), count=40):
        poly = place_fto(d, pos, h, 0.2)
        gap = poly.distance(Point(pos))
        assert d.ahead_m - 1e-6 <= gap < 0.5  # clear of the robot, seen at once
        c = np.array(poly.centroid.coords[0]) - pos
        assert c @ (math.cos(h), math.sin(h)) > 0.2  # ahead
        # the wall crosses the robot's course within the sensor's sight (lateral offset
        # at most 0.4 widths, so the course meets it)
        course = LineString([pos, pos + 3.0 * np.array((math.cos(h), math.sin(h)))])
        assert course.intersects(poly)


def test_square_patrol_with_ftos_deviates_but_reaches_every_waypoint():
    route = np.vstack([ROUTE, ROUTE[1:]])  # two laps, 80 m
    world = World()
    navs = []
    run = run_offline(route, world, _fto_factory(keep=navs), speed_mps=1.0, dt_s=DT)
    nav = navs[0]
    assert run.ok and [i for i, _ in run.reached] == list(range(len(route)))
    placed = [e for e in nav.events if e.polygon is not None]
    assert len(placed) >= 5
    assert_never_inside(world, run.xy, extra=_active_masks(nav.events, run.t_s))
    # the events follow the schedule exactly
    sched = fto_schedule(FtoParams(), until_s=run.t_s[-1])
    assert [e.draw for e in nav.events] == sched[:len(nav.events)]
    # the FTOs bent the path: without them the robot flies the square within the radius
    path = LineString(ROUTE)
    dev = np.array([path.distance(Point(p)) for p in run.xy[::4]])
    assert dev.max() > 0.3
    plain = run_offline(route, world, lambda w: TangentBug(RangeSensor(w)), 1.0, DT)
    assert max(path.distance(Point(p)) for p in plain.xy[::4]) < 0.21
    assert run.t_s[-1] > plain.t_s[-1]


@pytest.mark.parametrize("name", ["medium", "large"])
def test_ftos_among_real_obstacles(name):
    world = scene(name)
    navs = []
    run = run_offline(ROUTE, world, _fto_factory(keep=navs), 1.0, DT)
    assert run.ok
    assert_never_inside(world, run.xy, extra=_active_masks(navs[0].events, run.t_s))
    if name == "large":
        # FTOs apply while the robot goes round a real obstacle too (seed, Sec. 5.2): with
        # this seed one appears while it follows a block's boundary
        placed = [e for e in navs[0].events if e.polygon is not None]
        assert min(world.clearance(e.robot_xy)[0] for e in placed) < 0.2


def test_mixed_awg_and_fto():
    """The paper's suggestion for large obstacles: AWG waypoints plus FTOs."""
    plan = paper_plan()
    world = scene("large")
    navs = []
    run = run_offline(plan.path, world, _fto_factory(keep=navs), 1.0, DT, is_awg=plan.is_awg)
    assert run.reference_reached_in_order and not run.unreachable
    assert_never_inside(world, run.xy, extra=_active_masks(navs[0].events, run.t_s))


def test_fto_runs_are_deterministic():
    a = run_offline(ROUTE, World(), _fto_factory(), 1.0, DT)
    b = run_offline(ROUTE, World(), _fto_factory(), 1.0, DT)
    assert np.array_equal(a.xy, b.xy)
    c = run_offline(ROUTE, World(), _fto_factory(FtoParams(y0=0.3141592653589793)), 1.0, DT)
    assert not np.array_equal(a.xy, c.xy)


def test_an_fto_over_the_goal_is_not_placed():
    nav = FtoNavigator(TangentBug(RangeSensor(World())),
                       FtoParams(interval_s=(2.0, 2.0), duration_s=(1.0, 1.0)))
    pos, goal = np.array((0.0, 0.0)), np.array((0.5, 0.0))
    nav.reset(pos, goal)
    nav.steer(pos, goal, 0.0)
    nav.steer(pos + (0.01, 0), goal, 2.0)  # first onset, the goal 0.49 m ahead
    assert len(nav.events) == 1
    assert nav.events[0].polygon is None and "goal" in nav.events[0].suppressed
    assert isinstance(nav.events[0].draw, FtoDraw)

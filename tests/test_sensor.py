"""The range sensor and the obstacle world, judged by shapely."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon, box

from protean_mav.errors import MissionInputError
from protean_mav.mission.spec import LocalMission, MissionParams, NamedPolygon
from protean_mav.sim.sensor import EdgeSet, RangeSensor
from protean_mav.sim.world import Obstacle, World

CONCAVE = Polygon([(0, 0), (2, 0), (2, 2), (1.5, 2), (1.5, 0.5), (0.5, 0.5), (0.5, 2), (0, 2)])
WITH_HOLE = Polygon([(3, 0), (5, 0), (5, 2), (3, 2)], [[(3.5, 0.5), (4.5, 0.5), (4.5, 1.5),
                                                          (3.5, 1.5)]])
TRIANGLE = Polygon([(0, 3), (1.2, 3.1), (0.4, 3.9)])


def _world():
    return World.from_polygons([CONCAVE, WITH_HOLE, TRIANGLE])


def test_ranges_and_hit_points_agree_with_shapely():
    world = _world()
    sensor = RangeSensor(world, radius_m=0.5, n_rays=90)
    union = shapely.union_all(world.polygons)
    rng = np.random.default_rng(7)
    checked = hits = 0
    while checked < 60:
        p = rng.uniform((-0.6, -0.6), (5.6, 4.4))
        if union.contains(Point(p)) or union.boundary.distance(Point(p)) < 1e-6:
            continue
        checked += 1
        scan = sensor.scan(p)
        for k, a in enumerate(scan.angles):
            ray = LineString([p, p + 0.5 * np.array((math.cos(a), math.sin(a)))])
            inter = ray.intersection(union)
            if inter.is_empty:
                assert not scan.hit[k]
                assert scan.ranges_m[k] == 0.5
            else:
                hits += 1
                assert scan.hit[k]
                assert scan.ranges_m[k] == pytest.approx(Point(p).distance(inter), abs=1e-9)
                q = scan.points[k]
                assert union.boundary.distance(Point(q)) < 1e-9
    assert hits > 500  # the sample really exercised hits (inside the pocket and the hole)


def test_nothing_in_range():
    scan = RangeSensor(_world(), radius_m=0.5).scan((10.0, 10.0))
    assert not scan.any_hit
    assert np.all(scan.ranges_m == 0.5)
    assert scan.segments == []
    assert scan.nearest() == (-1, math.inf)
    assert np.isnan(scan.points).all()


def test_wall_ahead_is_one_open_segment_with_range_limited_ends():
    world = World.from_polygons([box(0.3, -2, 0.4, 2)])
    scan = RangeSensor(world, radius_m=0.5, n_rays=360).scan((0.0, 0.0))
    segs = scan.segments
    assert len(segs) == 1 and not segs[0].closed
    # wraps past ray 0 (east) in increasing angle order
    rays = segs[0].rays
    assert rays[0] > 180 and rays[-1] < 180
    assert np.all(np.diff(rays) % 360 == 1)
    # the ends are where the wall leaves the 0.5 m circle: at +-acos(0.3/0.5)
    ends = np.degrees(scan.angles[[rays[0], rays[-1]]])
    lim = math.degrees(math.acos(0.3 / 0.5))
    assert abs(ends[0] - (360 - lim)) <= 1.0 and abs(ends[1] - lim) <= 1.0
    k, r = scan.nearest()
    assert k == 0 and r == pytest.approx(0.3)


def test_two_obstacles_two_segments_and_depth_jump_splits():
    world = World.from_polygons([box(0.3, -0.1, 0.4, 0.1), box(-0.4, -0.1, -0.3, 0.1)])
    scan = RangeSensor(world, n_rays=180).scan((0.0, 0.0))
    assert len(scan.segments) == 2
    # a near post in front of a far wall: the post's edges are depth discontinuities
    world = World.from_polygons([box(0.15, -0.03, 0.2, 0.03), box(0.45, -1, 0.5, 1)])
    scan = RangeSensor(world, n_rays=360).scan((0.0, 0.0))
    assert len(scan.segments) == 3
    near = [s for s in scan.segments if np.hypot(*s.points.T).max() < 0.25]
    assert len(near) == 1


def test_ring_around_the_robot_is_one_closed_segment():
    ring = Point(0, 0).buffer(1.0).difference(Point(0, 0).buffer(0.4))
    scan = RangeSensor(World.from_polygons([ring]), n_rays=120).scan((0.0, 0.0))
    assert scan.hit.all()
    assert len(scan.segments) == 1 and scan.segments[0].closed
    assert np.allclose(scan.ranges_m, 0.4, atol=1e-3)


def test_extra_edges_are_seen_only_when_given():
    sensor = RangeSensor(World(), n_rays=72)
    extra = EdgeSet.from_polygons([box(0.2, -0.2, 0.3, 0.2)])
    assert not sensor.scan((0, 0)).any_hit
    s = sensor.scan((0, 0), extra)
    assert s.any_hit and s.nearest()[1] == pytest.approx(0.2)


@pytest.mark.parametrize("kw", [{"radius_m": 0}, {"radius_m": float("nan")}, {"n_rays": 4},
                                {"n_rays": 10.5}])
def test_bad_sensor_parameters(kw):
    with pytest.raises(ValueError):
        RangeSensor(World(), **kw)


def test_world_from_local_mission_keeps_unknown_obstacles():
    mission = LocalMission(
        name="m", route_xy=np.array([(0.0, 0.0), (5.0, 0.0)]), closed=False, danger=(),
        obstacles=(NamedPolygon("shed", box(1, 1, 2, 2)),
                   NamedPolygon("rock", box(3, -1, 4, 1), known=False)),
        boundary=None, params=MissionParams(), origin_lonlat=(0.0, 0.0), home_xy=(0.0, 0.0))
    w = World.from_local_mission(mission)
    assert [o.name for o in w.known] == ["shed"] and [o.name for o in w.unknown] == ["rock"]
    assert w.inside([(3.5, 0.0), (1.5, 1.5)]).tolist() == [True, True]
    assert w.inside([(3.5, 0.0), (1.5, 1.5)], known_only=True).tolist() == [False, True]


def test_world_refuses_bad_geometry():
    with pytest.raises(MissionInputError, match="bow"):
        World([Obstacle("bow", Polygon([(0, 0), (1, 1), (1, 0), (0, 1)]))])
    with pytest.raises(MissionInputError, match="not a polygon"):
        World([Obstacle("pole", Point(0, 0))])


def test_check_track_catches_points_and_crossing_segments():
    w = World.from_polygons([box(0, 0, 1, 1)])
    assert w.check_track(np.array([(-1, 0.5), (-0.5, 0.5), (-0.1, 2)])) == []
    # both ends outside, the segment cuts through
    bad = w.check_track(np.array([(-1, 0.5), (2, 0.5)]))
    assert [(v.index, v.kind) for v in bad] == [(0, "segment")]
    bad = w.check_track(np.array([(-1, 0.5), (0.5, 0.5), (2, 0.5)]))
    assert (1, "point") in [(v.index, v.kind) for v in bad]
    # grazing the boundary counts
    assert w.check_track(np.array([(-1, 1.0), (2, 1.0)]))
    # a temporary obstacle only counts while active
    tmp = [("fto", box(5, 0, 6, 1), np.array([False, False]))]
    assert w.check_track(np.array([(4, 0.5), (7, 0.5)]), extra=tmp) == []
    tmp = [("fto", box(5, 0, 6, 1), np.array([True, False]))]
    assert w.check_track(np.array([(4, 0.5), (7, 0.5)]), extra=tmp)[0].obstacle == "fto"
    assert w.clearance([(3, 0.5)])[0] == pytest.approx(2.0)

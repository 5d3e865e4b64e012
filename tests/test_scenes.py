"""Acceptance: in every obstacle scene the robot reaches every reference waypoint in order
and never enters an obstacle (judged by shapely on the flown track), for awg, fto, hybrid."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from cli_helpers import MISSIONS

from protean_mav.paper.evaluate import SCENES, fly, load_planned


@pytest.fixture(scope="module", params=SCENES)
def scene(request):
    return request.param, load_planned(MISSIONS / f"{request.param}.geojson")


def test_scene_files_are_the_square_at_the_sitl_home(scene):
    name, planned = scene
    route = planned.local.route_xy
    assert np.allclose(route[:4], [(1, 1), (1, 11), (11, 11), (11, 1)], atol=0.0)
    lon0, lat0 = planned.local.origin_lonlat
    assert (round(lat0, 6), round(lon0, 6)) == (47.397742, 8.545594)
    unknown = [o for o in planned.local.obstacles if not o.known]
    assert unknown, "every scene has obstacles the planner does not see"
    # the unknown ones lie across the reference route: the robot must meet them
    line = shapely.LineString(route)
    assert any(o.geometry.intersects(line) for o in unknown)


@pytest.mark.parametrize("method", ["awg", "fto", "hybrid"])
def test_every_reference_waypoint_in_order_and_no_obstacle_entered(scene, method):
    name, planned = scene
    f = fly(planned, method, name=name)
    run = f.run
    assert run.finished and run.reference_reached_in_order and not run.unreachable, (
        name, method, run.reached[-3:], run.info)
    # independent judge: shapely on every straight segment of the flown track
    track = shapely.LineString(run.xy)
    for o in f.world.obstacles:
        assert not track.intersects(o.polygon), (name, method, o.name)
    assert f.violations == []
    # the reference waypoints were really visited (within the reach radius)
    ref = f.reference
    d = np.hypot(*(run.xy[:, None, :] - ref[None, :, :]).transpose(2, 0, 1)).min(axis=0)
    assert d.max() <= 0.05 + 1e-9
    if method in ("awg", "hybrid"):
        assert run.is_awg.sum() > 50
    if method == "fto":
        assert len(f.fictive) > 0


def test_known_obstacles_filter_the_plan_and_unknown_ones_do_not():
    planned = load_planned(MISSIONS / "scene_small.geojson")
    known = [o.geometry for o in planned.local.obstacles if o.known]
    unknown = [o.geometry for o in planned.local.obstacles if not o.known]
    path = planned.plan.path
    buf = planned.local.params.safety_buffer_m
    for g in known:
        assert not shapely.contains_xy(g.buffer(buf), path[:, 0], path[:, 1]).any()
    # the planner kept additional waypoints inside unknown obstacles (the sensor meets them)
    big = load_planned(MISSIONS / "scene_large.geojson").plan
    inside = np.zeros(len(big.path), dtype=bool)
    for g in [o.geometry for o in load_planned(MISSIONS / "scene_large.geojson"
                                                 ).local.obstacles]:
        inside |= shapely.contains_xy(g, big.path[:, 0], big.path[:, 1])
    assert inside.any() and unknown

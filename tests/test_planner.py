"""Planner: eq. (9), (10), laps, danger zones (remark c), obstacles and boundary (Sec. 5.2),
alpha selection (Sec. 4, Fig. 6), and the paper's case studies."""

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon, box

from protean_mav.chaos import CatMapSource
from protean_mav.errors import InfeasibleMissionError, MissionInputError
from protean_mav.planning.metrics import plan_metrics
from protean_mav.planning.planner import ADDITIONAL, CROSSING, estimate_alpha_max, plan_local

OCTAGON = np.array([(5, 0), (0, 5), (0, 10), (5, 15), (10, 15), (15, 10), (15, 5), (10, 0), (5, 0)],
                   dtype=float)
SQUARE = np.array([(1, 1), (1, 11), (11, 11), (11, 1), (1, 1)], dtype=float)


def test_case1_speed_and_point_counts():
    plan = plan_local(OCTAGON, 120.0, 0.4, 0.644, 1.7)
    assert round(plan.v_mps, 4) == 0.4024  # eq. (9), paper Sec. 5.1
    diag = [16, 16, 16, 16]
    straight = [11, 11, 11, 11]
    assert list(plan.M_i[0::2]) == diag and list(plan.M_i[1::2]) == straight  # eq. (10)
    assert len(plan.path) == 1 + sum(plan.M_i) + 8
    assert plan.speed_mps < 1.0  # the paper's robot (1 m/s) can fly it


def test_case1_metrics_against_paper():
    """Ours pinned to 4 decimals (README's table) and compared with the paper's figure for
    the same quantity: required speed and MAA for one lap, MAE for 12 laps (L = 1440)."""
    plan = plan_local(OCTAGON, 120.0, 0.4, 0.644, 1.7, laps=12)
    m = plan_metrics(plan)
    assert m.L == 1440
    one = plan_local(OCTAGON, 120.0, 0.4, 0.644, 1.7)
    m1 = plan_metrics(one)
    assert round(one.speed_mps, 4) == 0.9464  # paper 0.9651: -1.9 %
    assert round((one.speed_mps - 0.9651) / 0.9651, 3) == -0.019
    assert round(m.mae_m, 4) == 1.0602  # paper 0.9352 (12 laps): +13 %
    assert round((m.mae_m - 0.9352) / 0.9352, 2) == 0.13
    assert round(m1.maa_rad, 4) == 0.7704  # paper 0.7815 (one lap): -1.4 %
    assert round((m1.maa_rad - 0.7815) / 0.7815, 3) == -0.014
    assert m.ra_rad[0] < -0.95 * math.pi and m.ra_rad[1] > 0.95 * math.pi  # RA = (-pi, pi]


def test_case2_metrics_against_paper():
    plan = plan_local(SQUARE, 40 / 0.4024, 0.4, 0.644, 1.3, laps=12)
    m = plan_metrics(plan)
    assert round(plan.v_mps, 4) == 0.4024
    assert m.mae_m == pytest.approx(0.7120, rel=0.01)
    assert m.maa_rad == pytest.approx(0.7854, rel=0.01)


def test_laps_carry_state_and_never_repeat():
    plan = plan_local(OCTAGON, 120.0, 0.4, 0.644, 1.7, laps=3)
    per_lap = [plan.path[(plan.lap == k) & (plan.kind == ADDITIONAL)] for k in range(3)]
    assert all(len(p) == len(per_lap[0]) for p in per_lap)
    assert not np.allclose(per_lap[0], per_lap[1]) and not np.allclose(per_lap[1], per_lap[2])
    # The first lap of a 3-lap plan is the 1-lap plan.
    one = plan_local(OCTAGON, 120.0, 0.4, 0.644, 1.7, laps=1)
    np.testing.assert_array_equal(plan.path[: len(one.path)], one.path)


def test_reference_vertices_in_order_and_times_monotonic():
    plan = plan_local(OCTAGON, 120.0, 0.4, 0.644, 1.7, laps=2)
    ref = plan.path[plan.kind != ADDITIONAL]
    expect = np.vstack([OCTAGON, OCTAGON[1:]])
    np.testing.assert_array_equal(ref, expect)
    assert np.all(np.diff(plan.t_s) > 0)
    assert plan.t_s[-1] == pytest.approx(2 * 120.0)


def test_open_route_is_flown_out_and_back():
    route = np.array([(0, 0), (10, 0), (10, 10)], float)
    plan = plan_local(route, 60.0, 0.4, 0.644, 1.0, laps=2)
    ref = plan.path[plan.kind != ADDITIONAL]
    np.testing.assert_array_equal(ref, [(0, 0), (10, 0), (10, 10), (10, 0), (0, 0)])


def test_tau_scales_point_count():
    a = plan_local(SQUARE, 100.0, 0.4, 0.644, 1.0, tau_s=1.0)
    b = plan_local(SQUARE, 100.0, 0.4, 0.644, 1.0, tau_s=2.0)
    assert all(mb == math.floor(10 / (0.4 * 2.0) - 1) for mb in b.M_i)
    assert b.is_awg.sum() < a.is_awg.sum()


def test_danger_zone_splits_route_and_confines_awg():
    zone = box(4, -5, 8, 20)  # covers the middle of the square's top and bottom legs
    plan = plan_local(SQUARE, 100.0, 0.4, 0.644, 1.0, danger=[zone])
    crossings = plan.path[plan.kind == CROSSING]
    assert len(crossings) == 4
    for c in crossings:
        assert zone.exterior.distance(Point(c)) < 1e-9
    # AWG only on legs inside the zone; safe legs straight.
    for k in range(len(plan.reference_xy) - 1):
        a, b = plan.reference_xy[k], plan.reference_xy[k + 1]
        inside = zone.contains(Point((a + b) / 2))
        assert plan.leg_in_danger[k] == inside
        n_awg = int(((plan.leg == k) & (plan.kind == ADDITIONAL)).sum())
        assert (n_awg > 0) == inside or (inside and plan.M_i[k] == 0)
    awg_pts = plan.path[plan.kind == ADDITIONAL]
    assert len(awg_pts) > 0
    assert all(zone.buffer(1.0).contains(Point(p)) for p in awg_pts)


def test_no_zone_means_danger_everywhere_and_empty_list_means_nowhere():
    everywhere = plan_local(SQUARE, 100.0, 0.4, 0.644, 1.0, danger=None)
    nowhere = plan_local(SQUARE, 100.0, 0.4, 0.644, 1.0, danger=[])
    assert everywhere.is_awg.sum() > 0 and nowhere.is_awg.sum() == 0


def _segments(path):
    return [LineString([a, b]) for a, b in zip(path[:-1], path[1:])]


def test_obstacles_drop_points_and_no_leg_cuts_them():
    obstacle = Polygon([(4, 11.3), (6, 11.3), (6, 12.5), (4, 12.5)])  # hugs the top leg
    plan = plan_local(SQUARE, 100.0, 0.4, 0.644, 2.0, laps=3,
                      obstacles=[("hut", obstacle)], safety_buffer_m=0.2)
    grown = obstacle.buffer(0.2)
    assert plan.dropped_obstacle > 0
    assert not any(grown.contains(Point(p)) for p in plan.path)
    for s in _segments(plan.path):
        assert not (s.intersects(grown) and not s.touches(grown))


def test_route_through_obstacle_is_an_error_naming_it():
    wall = box(4, 9, 6, 13)
    with pytest.raises(InfeasibleMissionError, match="'wall'"):
        plan_local(SQUARE, 100.0, 0.4, 0.644, 1.0, obstacles=[("wall", wall)])


def test_boundary_keeps_every_point_and_leg_inside():
    fence = box(0.3, 0.3, 11.7, 11.7)
    plan = plan_local(SQUARE, 100.0, 0.4, 0.644, 2.5, laps=2, boundary=fence, safety_buffer_m=0.1)
    inner = fence.buffer(-0.1)
    assert plan.dropped_boundary > 0
    assert all(inner.covers(Point(p)) for p in plan.path)
    assert all(inner.covers(s) for s in _segments(plan.path))


def test_route_outside_boundary_is_an_error():
    with pytest.raises(InfeasibleMissionError, match="outside the boundary"):
        plan_local(SQUARE, 100.0, 0.4, 0.644, 1.0, boundary=box(2, 2, 20, 20))


@pytest.mark.parametrize("kw,msg", [
    ({"alpha_m": 0.0}, "alpha"), ({"alpha_m": -1.0}, "alpha"), ({"tmax_s": 0.0}, "t_max"),
    ({"tau_s": float("nan")}, "tau"), ({"laps": 0}, "laps"), ({"x0": 0.5}, "short"),
])
def test_bad_parameters(kw, msg):
    args = {"tmax_s": 100.0, "x0": 0.4, "y0": 0.644, "alpha_m": 1.0}
    args.update(kw)
    with pytest.raises(MissionInputError, match=msg):
        plan_local(SQUARE, **args)


def test_alpha_max_estimate_brackets_the_vehicle_speed():
    amax = estimate_alpha_max(OCTAGON, 120.0, 0.4, 0.644, 1.0, sim_laps=20)
    # Fig. 6: the paper's robot (1 m/s) allows alpha = 1.7; alpha_max lies a little above.
    assert 1.7 < amax < 2.2
    below = plan_local(OCTAGON, 120.0, 0.4, 0.644, amax * 0.98, laps=20)
    above = plan_local(OCTAGON, 120.0, 0.4, 0.644, amax * 1.02, laps=20)
    assert below.speed_mps <= 1.0 < above.speed_mps


@pytest.mark.parametrize("source, closed, danger", [
    ("catmap", None, None),
    ("keyed-v2", None, [Polygon([(-1, -1), (16, -1), (16, 8), (-1, 8)])]),
    ("keyed-v3", False, None),
])
def test_alpha_max_from_the_path_geometry_is_the_old_search_over_full_replans(
        source, closed, danger):
    """Item 2 of issue 23: the required speed of a candidate alpha from the path's
    geometry (points drawn once) is a full re-plan's speed to rounding, and the bisection
    on it chooses the same alpha_max as the bisection over full re-plans did."""
    from conftest import KEYED_SECRET

    from protean_mav.chaos import KeyedSource
    from protean_mav.planning.planner import RequiredSpeed, bisect_alpha

    src = {"catmap": CatMapSource(0.4, 0.644),
           "keyed-v2": KeyedSource(KEYED_SECRET, key_version=2),
           "keyed-v3": KeyedSource(KEYED_SECRET)}[source]
    kw = dict(tau_s=1.0, closed=closed, danger=danger, source=src)
    speed = RequiredSpeed(OCTAGON, 120.0, 20, **kw)

    def replan(alpha: float) -> float:  # what every trial alpha was before
        return plan_local(OCTAGON, 120.0, None, None, alpha, 20, **kw).speed_mps

    for alpha in (0.01, 0.37, 1.7, 2.5, 11.0):
        assert speed(alpha) == pytest.approx(replan(alpha), rel=1e-13, abs=0.0)
    old = bisect_alpha(replan, 1.0)
    draws = []
    unit_points = src.unit_points
    src.unit_points = lambda *a: draws.append(1) or unit_points(*a)  # type: ignore[method-assign]
    assert estimate_alpha_max(OCTAGON, 120.0, None, None, 1.0, sim_laps=20, **kw) == old
    assert len(draws) == 1  # the points of the 20 laps drawn once, not once per trial alpha


def test_alpha_max_refuses_too_short_tmax():
    with pytest.raises(InfeasibleMissionError, match="too short"):
        estimate_alpha_max(OCTAGON, 40.0, 0.4, 0.644, 1.0)


def test_planner_equals_awg_applied_leg_after_leg():
    """The batched planner must give the same bits as the stable awg() API, leg by leg,
    with the cat-map state carried (Sec. 4 pseudocode, lines 6-13)."""
    from protean_mav.planning.awg import awg

    plan = plan_local(OCTAGON, 120.0, 0.4, 0.644, 1.7, laps=3)
    x, y = 0.4, 0.644
    expect = [OCTAGON[0]]
    for _ in range(3):
        for a, b, M in zip(OCTAGON[:-1], OCTAGON[1:], plan.M_i):
            Q, x, y = awg(a, b, int(M), x, y, plan.v_mps * 1.0, 1.7)
            expect.extend(Q)
            expect.append(b)
    assert np.asarray(expect).tobytes() == plan.path.tobytes()
    assert plan.final_state == (x, y)

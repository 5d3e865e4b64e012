"""metrics.py against values computed by hand on small polylines (the arithmetic is in the
comments), not through whole plans."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from protean_mav.planning.metrics import (
    andc,
    angle_range,
    describe_range,
    direction_changes,
    maa,
    mae,
    plan_metrics,
    points_at_fractions,
    segment_angles,
)

PI = math.pi
# (0,0) -> (1,1) -> (0,2) -> (0,3) -> (-1,3): segments (1,1), (-1,1), (0,1), (-1,0)
ZIGZAG = np.array([(0, 0), (1, 1), (0, 2), (0, 3), (-1, 3)], dtype=float)
# reference (0,0) -> (4,0), length 4; altered (0,0) -> (0,1) -> (2,1), length 1 + 2 = 3
REF = np.array([(0, 0), (4, 0)], dtype=float)
ALT = np.array([(0, 0), (0, 1), (2, 1)], dtype=float)


def test_points_at_fractions():
    # ALT at 0.25 of its 3 m: s = 0.75 m, on the first (vertical) segment: (0, 0.75);
    # at 0.5: s = 1.5 m, 0.5 m along the second: (0.5, 1)
    got = points_at_fractions(ALT, [0.0, 0.25, 0.5, 1.0])
    np.testing.assert_allclose(got, [(0, 0), (0, 0.75), (0.5, 1), (2, 1)], atol=1e-15)


def test_mae_eq11_by_hand():
    # L = 4, fractions 1/4 .. 4/4. Reference points (1,0) (2,0) (3,0) (4,0); altered points
    # at s = 0.75, 1.5, 2.25, 3 m: (0,0.75) (0.5,1) (1.25,1) (2,1). Distances:
    # hypot(1, 0.75) = 1.25, hypot(1.5, 1) = 1.8027756, hypot(1.75, 1) = 2.0155644,
    # hypot(2, 1) = 2.2360680; mean = 7.3044080 / 4 = 1.8261020
    assert mae(REF, ALT, 4) == pytest.approx(1.8261020, abs=1e-7)
    # L = 1: only the end points, (4,0) vs (2,1): sqrt(5)
    assert mae(REF, ALT, 1) == pytest.approx(math.sqrt(5), abs=1e-15)
    # a path against itself, any L: 0
    assert mae(ALT, ALT, 7) == 0.0
    with pytest.raises(ValueError):
        mae(REF, ALT, 0)


def test_segment_angles_both_readings():
    # orientation = atan(dy/dx): atan(1) = pi/4, atan(-1) = -pi/4, vertical -> pi/2,
    # atan(0/-1) = 0;  heading = atan2(dy, dx): pi/4, 3pi/4, pi/2, pi
    np.testing.assert_allclose(segment_angles(ZIGZAG, "orientation"), [PI / 4, -PI / 4, PI / 2, 0],
                               atol=1e-15)
    np.testing.assert_allclose(segment_angles(ZIGZAG, "heading"),
                               [PI / 4, 3 * PI / 4, PI / 2, PI], atol=1e-15)
    # a repeated point is a zero-length segment: dropped
    assert len(segment_angles(np.array([(0, 0), (1, 0), (1, 0), (1, 1)]), "heading")) == 2
    with pytest.raises(ValueError):
        segment_angles(ZIGZAG, "bearing")


def test_direction_changes_wrap():
    # heading turns: 3pi/4 - pi/4 = pi/2, pi/2 - 3pi/4 = -pi/4, pi - pi/2 = pi/2
    np.testing.assert_allclose(direction_changes(ZIGZAG, "heading"), [PI / 2, -PI / 4, PI / 2],
                               atol=1e-15)
    # orientation changes modulo pi into (-pi/2, pi/2]: -pi/4 - pi/4 = -pi/2 -> +pi/2;
    # pi/2 - (-pi/4) = 3pi/4 -> 3pi/4 - pi = -pi/4; 0 - pi/2 = -pi/2 -> +pi/2
    np.testing.assert_allclose(direction_changes(ZIGZAG, "orientation"),
                               [PI / 2, -PI / 4, PI / 2], atol=1e-15)


def test_maa_eq12_reads_a_reversal_two_ways():
    # ZIGZAG: (pi/2 + pi/4 + pi/2) / 3 = 5pi/12 in both readings
    assert maa(ZIGZAG, "heading") == pytest.approx(5 * PI / 12, abs=1e-15)
    assert maa(ZIGZAG, "orientation") == pytest.approx(5 * PI / 12, abs=1e-15)
    # out and back: heading turns by pi; the line's orientation does not change (0)
    back = np.array([(0, 0), (1, 0), (0, 0)], dtype=float)
    assert maa(back, "heading") == pytest.approx(PI, abs=1e-15)
    assert maa(back, "orientation") == 0.0
    assert maa(np.array([(0, 0), (1, 0)]), "heading") == 0.0  # no change at all


def test_andc_counts_turns_not_collinear_points():
    # (0,0) (1,0) (2,0) (2,1): one turn (the collinear point is none) over 4 s: 0.25 /s
    assert andc(np.array([(0, 0), (1, 0), (2, 0), (2, 1)], dtype=float), 4.0) == 0.25
    assert andc(ZIGZAG, 6.0) == 0.5  # three turns over 6 s


def test_angle_range_and_its_description():
    # heading turns of ZIGZAG: [pi/2, -pi/4, pi/2] -> RA (-pi/4, pi/2)
    lo, hi = angle_range(ZIGZAG, "heading")
    assert (lo, hi) == (pytest.approx(-PI / 4, abs=1e-15), pytest.approx(PI / 2, abs=1e-15))
    assert describe_range(lo, hi) == "[-0.25pi, +0.50pi]"
    assert describe_range(-PI, PI) == "[-1.00pi, +1.00pi]"
    assert angle_range(np.array([(0, 0), (1, 0)]), "heading") == (0.0, 0.0)


def test_plan_metrics_of_a_hand_made_plan():
    # ALT flown in 2 s against REF, 4 points per lap, 1 lap: MAE 1.8261020 (above); one
    # turn, pi/2 -> 0 (heading -pi/2; orientation -pi/2 -> +pi/2): ANDC 1 / 2 s = 0.5,
    # MAA pi/2 both ways, RA (-pi/2, -pi/2)
    plan = SimpleNamespace(reference_path=REF, path=ALT, laps=1, duration_s=2.0)
    m = plan_metrics(plan, points_per_lap=4)
    assert m.L == 4 and m.mae_m == pytest.approx(1.8261020, abs=1e-7)
    assert m.andc_per_s == 0.5
    assert m.maa_rad == pytest.approx(PI / 2, abs=1e-15)
    assert m.maa_heading_rad == pytest.approx(PI / 2, abs=1e-15)
    assert m.ra_rad == (pytest.approx(-PI / 2, abs=1e-15), pytest.approx(-PI / 2, abs=1e-15))
    assert m.as_dict()["ra"] == "[-0.50pi, -0.50pi]"

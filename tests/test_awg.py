"""AWG, eq. (3)-(7) and the pseudocode of Sec. 3.5."""

import math

import numpy as np
import pytest

from protean_mav.chaos import cat_map_orbit
from protean_mav.planning.awg import awg, leg_angle


def _eq7(p, q, M, x0, y0, v, a):
    """Eq. (7) written out once more, scalar, straight from the paper."""
    (xi, yi), (xn, yn) = p, q
    th = math.atan((yn - yi) / (xn - xi)) if xn != xi else math.copysign(math.pi / 2, yn - yi)
    vx = np.sign(xn - xi) * abs(v * math.cos(th))
    vy = np.sign(yn - yi) * abs(v * math.sin(th))
    xs, ys = cat_map_orbit(x0, y0, M)
    out = []
    for j in range(1, M + 1):
        xh, yh = xs[j - 1], ys[j - 1]
        x = a * math.cos(-th) * xh + a * math.sin(-th) * yh + xi + 0.5 * a * math.sin(th) + vx * j
        y = -a * math.sin(-th) * xh + a * math.cos(-th) * yh + yi - 0.5 * a * math.cos(th) + vy * j
        out.append((x, y))
    return np.array(out), xs[-1], ys[-1]


@pytest.mark.parametrize("p,q", [((1, 4), (5, 1)), ((0, 0), (3, 0)), ((0, 0), (0, 3)),
                                 ((0, 5), (0, -2)), ((5, 0), (0, 5)), ((10, 0), (5, 0))])
def test_matches_eq7(p, q):
    Q, xm, ym = awg(p, q, 12, 0.4, 0.644, 0.5, 2.0)
    R, xr, yr = _eq7(p, q, 12, 0.4, 0.644, 0.5, 2.0)
    assert Q.shape == (12, 2)
    np.testing.assert_allclose(Q, R, rtol=0, atol=1e-12)
    assert (xm, ym) == (xr, yr)


def test_figure5_leg_golden():
    # Fig. 5: P_i(1, 4), P_{i+1}(5, 1), alpha = 2, v = 0.5.
    Q, xm, ym = awg((1, 4), (5, 1), 8, 0.4, 0.644, 0.5, 2.0)
    assert (Q[0, 0].hex(), Q[0, 1].hex()) == ("0x1.b22d0e560418ap+0", "0x1.f95810624dd30p+1")
    assert (xm.hex(), ym.hex()) == ("0x1.4189374bc6d08p-1", "0x1.126e978d50628p-2")


def test_points_stay_within_alpha_of_drag_frame():
    # Each point lies in the alpha-square dragged along the leg: within alpha*sqrt(2)/... of
    # the drag origin and within alpha/2 of the leg line (Sec. 3.4).
    p, q, a, v = np.array([0.0, 0.0]), np.array([20.0, 5.0]), 1.5, 0.4
    M = 40
    Q, _, _ = awg(p, q, M, 0.31, 0.77, v, a)
    u = (q - p) / np.linalg.norm(q - p)
    n = np.array([-u[1], u[0]])
    off = Q - p
    lateral = off @ n
    assert np.all(np.abs(lateral) <= a / 2 + 1e-12)


def test_state_carries_to_next_leg():
    Q1, x1, y1 = awg((0, 0), (5, 0), 7, 0.4, 0.644, 0.4, 1.0)
    Q2, _, _ = awg((5, 0), (5, 5), 7, x1, y1, 0.4, 1.0)
    xs, ys = cat_map_orbit(0.4, 0.644, 14)
    assert (x1, y1) == (xs[6], ys[6])
    R2, _, _ = _eq7((5, 0), (5, 5), 7, xs[6], ys[6], 0.4, 1.0)
    np.testing.assert_allclose(Q2, R2, atol=1e-12)


def test_zero_points_returns_state_unchanged():
    Q, x, y = awg((0, 0), (1, 0), 0, 0.4, 0.644, 0.4, 1.0)
    assert Q.shape == (0, 2) and (x, y) == (0.4, 0.644)


def test_leg_angle_vertical_and_atan_branch():
    assert leg_angle(0.0, 2.0) == math.pi / 2
    assert leg_angle(0.0, -2.0) == -math.pi / 2
    # atan, not atan2: a leg towards -x has the angle of the line, not of the heading.
    assert leg_angle(-1.0, 1.0) == pytest.approx(-math.pi / 4)

"""The AWG function (Additional Waypoints Generation), paper Sec. 3.4-3.5, eq. (3)-(7).

For a leg P_i -> P_{i+1}, the cat map (1) evolves in a unit square that is scaled by alpha,
rotated by theta_i and dragged along the leg at v per sample; each sample j = 1..M_i is one
additional waypoint Q_{i,j}:

    x_j = a cos(-th) xh_j + a sin(-th) yh_j + x_i + 0.5 a sin(th) + v_ix j          (7)
    y_j = -a sin(-th) xh_j + a cos(-th) yh_j + y_i - 0.5 a cos(th) + v_iy j

with th = atan(dy/dx) (pseudocode line 3; +-pi/2 on vertical legs), and the drag components
taking their signs from the leg (lines 4-5), v_ix = sgn(dx)|v cos th|, v_iy = sgn(dy)|v sin th|.
Note that atan (not atan2) is what the paper writes: on legs running towards -x the square
is rotated by th, not th + pi, while the drag still points along the leg. We keep that.
"""

from __future__ import annotations

import math

import numpy as np

from ..chaos import cat_map_orbit


def leg_angle(dx: float, dy: float) -> float:
    """theta_i = atan(dy/dx), pseudocode line 3; sgn(dy) * pi/2 on vertical legs."""
    if dx == 0.0:
        return math.copysign(math.pi / 2.0, dy) if dy != 0.0 else 0.0
    return math.atan(dy / dx)


def _sgn(v: float) -> float:
    return (v > 0.0) - (v < 0.0)


def awg(p_i, p_next, M_i: int, x0: float, y0: float, v: float, alpha: float):
    """Additional waypoints for the leg p_i -> p_next (pseudocode of Sec. 3.5).

    ``v`` is the drag per sample, metres (the paper's speed with tau = 1 s; the planner passes
    v_mps * tau_s). ``alpha`` is the spread in metres. Returns ``(Q, xM, yM)``: Q an
    (M_i, 2) float64 array of waypoints Q_{i,1..M_i} in flying order, and the cat-map state
    after the last one, to seed the next leg.
    """
    M_i = int(M_i)
    if M_i < 0:
        raise ValueError(f"M_i must be >= 0, got {M_i}")
    Q, xM, yM = awg_legs([p_i], [p_next], [M_i], x0, y0, v, alpha)
    return Q, xM, yM


def awg_legs(starts, ends, M, x0: float, y0: float, v: float, alpha: float):
    """AWG over consecutive legs starts[k] -> ends[k] with M[k] points each, the cat-map
    state carried from leg to leg (pseudocode of Sec. 4, lines 6-13).

    Exactly ``awg`` applied leg after leg (same float operations in the same order), but
    with one cat-map loop and one vectorised affine step for the whole path instead of
    per-leg numpy overhead. Returns (Q, xM, yM) with Q of shape (sum(M), 2).
    """
    M = np.asarray(M, dtype=np.int64).reshape(-1)
    total = int(M.sum())
    if total == 0:
        return np.empty((0, 2)), float(x0), float(y0)
    xs, ys = cat_map_orbit(x0, y0, total)  # first two rows of (7)
    return awg_legs_from_points(starts, ends, M, xs, ys, v, alpha), xs[-1], ys[-1]


def leg_constants(dx: float, dy: float, v: float, alpha: float) -> tuple[float, ...]:
    """The constants of (7) for a leg with direction (dx, dy): (a cos(-th), a sin(-th),
    0.5 a sin(th), 0.5 a cos(th), v_ix, v_iy). Scalar libm calls (correctly rounded on the
    platforms we support), so that every machine gets the same bits; the adversary's
    state-recovery attack inverts (7) with these same numbers."""
    theta_i = leg_angle(dx, dy)  # line 3
    return (
        alpha * math.cos(-theta_i),
        alpha * math.sin(-theta_i),
        0.5 * alpha * math.sin(theta_i),
        0.5 * alpha * math.cos(theta_i),
        _sgn(dx) * abs(v * math.cos(theta_i)),  # line 4
        _sgn(dy) * abs(v * math.sin(theta_i)),  # line 5
    )


def awg_legs_from_points(starts, ends, M, xs, ys, v: float, alpha: float) -> np.ndarray:
    """Eq. (7) for consecutive legs starts[k] -> ends[k] with M[k] points each, the
    unit-square points (xs, ys) given in flying order (from any entropy source of
    protean_mav.chaos). Returns Q of shape (sum(M), 2)."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    M = np.asarray(M, dtype=np.int64).reshape(-1)
    total = int(M.sum())
    if total == 0:
        return np.empty((0, 2))
    n = len(M)
    a_c, a_s, off_x, off_y, v_x, v_y = (np.empty(n) for _ in range(6))
    cache: dict = {}
    for k in range(n):
        xi, yi = float(starts[k, 0]), float(starts[k, 1])
        dx, dy = float(ends[k, 0]) - xi, float(ends[k, 1]) - yi
        key = (dx, dy)
        if key not in cache:
            cache[key] = leg_constants(dx, dy, v, alpha)
        c, s, hs, hc, vx, vy = cache[key]
        a_c[k], a_s[k], v_x[k], v_y[k] = c, s, vx, vy
        off_x[k] = xi + hs
        off_y[k] = yi - hc
    xh = np.asarray(xs)
    yh = np.asarray(ys)
    leg = np.repeat(np.arange(n), M)
    first = np.repeat(np.cumsum(M) - M, M)
    j = (np.arange(total) - first + 1).astype(np.float64)
    Q = np.empty((total, 2))
    Q[:, 0] = a_c[leg] * xh + a_s[leg] * yh + off_x[leg] + v_x[leg] * j  # (7)
    Q[:, 1] = -a_s[leg] * xh + a_c[leg] * yh + off_y[leg] + v_y[leg] * j  # (7)
    return Q

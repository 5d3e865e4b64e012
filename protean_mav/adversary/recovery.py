"""The state-recovery attack on the cat-map source ("knows the method").

An observer who knows the method (Kerckhoffs; the full-knowledge opponent of Agmon, Kaminka
and Kraus, JAIR 42, 2011), the public route, alpha, v and tau, sees AWG waypoints with
Gaussian noise sigma. Eq. (7) is an affine image of the cat-map state with known constants
(``awg.leg_constants``), so each observed waypoint Q_{i,j} gives a noisy state

    s_j = R_i^T (Q_{i,j} - P_i - o_i - v_i j) / alpha^2                          (7) inverted

(R_i the rotation-and-scale of (7), o_i its half-square offset; the same atan-based theta_i
as the vehicle's, so legs where eq. (3)'s atan flips the square are inverted the way they
were built). The cat map (1) is s_{j+1} = A s_j mod 1 with A = [[1, 1], [1, 2]], so two
consecutive points determine the integer wrap k = A s_j - s_{j+1} (one of 3 x 4 candidates,
enumerated); the least-squares state that explains both observations is then pushed
through (1) to the next points, across legs and laps (the state carries on).

The observer is also granted the lap, leg and index j of what it saw: it counts the turns
since the leg's public start vertex. That is generous to the attacker, which is the safe
side for a security claim.

Pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..planning.awg import leg_constants
from ..planning.planner import ADDITIONAL, lap_forward

A = np.array([[1.0, 1.0], [1.0, 2.0]])  # eq. (1) as a matrix
#: Integer wraps of A s for s in [0, 1)^2 (with a noise margin): A s - (A s mod 1).
WRAPS = np.array([(kx, ky) for kx in range(-1, 3) for ky in range(-1, 4)], dtype=float)


@dataclass(frozen=True)
class LegFrame:
    """The public constants of eq. (7) for one flown leg."""

    c: float  # alpha cos(-theta)
    s: float  # alpha sin(-theta)
    ox: float  # x_i + 0.5 alpha sin(theta)
    oy: float  # y_i - 0.5 alpha cos(theta)
    vx: float
    vy: float
    alpha: float

    @classmethod
    def of(cls, start, end, v: float, alpha: float) -> LegFrame:
        xi, yi = float(start[0]), float(start[1])
        c, s, hs, hc, vx, vy = leg_constants(float(end[0]) - xi, float(end[1]) - yi, v, alpha)
        return cls(c, s, xi + hs, yi - hc, vx, vy, float(alpha))

    def to_unit(self, q: np.ndarray, j) -> np.ndarray:
        """(7) inverted: unit-square states of waypoints q (..., 2) with indices j (...)."""
        u = q[..., 0] - self.ox - self.vx * j
        w = q[..., 1] - self.oy - self.vy * j
        a2 = self.alpha * self.alpha
        return np.stack([(self.c * u - self.s * w) / a2, (self.s * u + self.c * w) / a2], -1)

    def to_world(self, p: np.ndarray, j) -> np.ndarray:
        """(7): waypoints of unit-square states p (..., 2) with indices j (...)."""
        x = self.c * p[..., 0] + self.s * p[..., 1] + self.ox + self.vx * j
        y = -self.s * p[..., 0] + self.c * p[..., 1] + self.oy + self.vy * j
        return np.stack([x, y], -1)


def recover_state(sa: np.ndarray, sb: np.ndarray, with_residual: bool = False):
    """The state s_b (n, 2), least-squares consistent with two noisy consecutive states
    sa ~ s_j and sb ~ s_{j+1} = A s_j mod 1, for the best of the enumerated wraps; with
    ``with_residual`` also the root of that fit's residual sum of squares (n,), in units of
    the square's side: how well the two observations agree with eq. (1)."""
    sa = np.atleast_2d(sa)
    sb = np.atleast_2d(sb)
    # For each wrap k: s minimising |sa - s|^2 + |sb + k - A s|^2, i.e.
    # (I + A^T A) s = sa + A^T (sb + k); then the residual picks k.
    N = np.eye(2) + A.T @ A
    Ninv = np.linalg.inv(N)
    target = sb[:, None, :] + WRAPS[None, :, :]  # (n, K, 2)
    rhs = sa[:, None, :] + target @ A  # A^T x as x @ A
    s = rhs @ Ninv.T  # (n, K, 2)
    res = np.sum((sa[:, None, :] - s) ** 2, -1) + np.sum((target - s @ A.T) ** 2, -1)
    best = np.argmin(res, axis=1)
    idx = np.arange(len(sa))
    s_a = s[idx, best]
    s_b = s_a @ A.T - WRAPS[best]  # s_b = A s_a - k
    if with_residual:
        return s_b, np.sqrt(res[idx, best])
    return s_b


def cat_step(s: np.ndarray) -> np.ndarray:
    """Eq. (1) on an array of states (..., 2)."""
    return np.stack([(s[..., 0] + s[..., 1]) % 1.0, (s[..., 0] + 2.0 * s[..., 1]) % 1.0], -1)


def uniform_guess_rate(alpha_m: float, radius_m: float) -> float:
    """P(|G - T| <= r) for G, T independent and uniform in the same alpha x alpha square:
    (pi r^2 a^2 - 8/3 r^3 a + r^4 / 2) / a^4 for r <= a (the classic distance distribution
    of two uniform points in a square); 1 - ... for r beyond it is not needed here."""
    a, r = float(alpha_m), float(radius_m)
    if r > a:
        raise ValueError("radius larger than the square: not covered by the closed form")
    return (np.pi * r * r * a * a - 8.0 / 3.0 * r ** 3 * a + r ** 4 / 2.0) / a ** 4


@dataclass(frozen=True)
class WindowResult:
    """The next-waypoint experiment on one plan."""

    windows: int  # triples of consecutive AWG waypoints j, j+1, j+2 on one leg
    hits: int  # predicted Q_{j+2} within radius of the true one
    uniform_hits: int  # uniform guesses in the true square that did so (Monte Carlo)
    uniform_rate: float  # the closed form of uniform_guess_rate
    errors_m: np.ndarray  # (windows,) prediction error

    @property
    def rate(self) -> float:
        return self.hits / self.windows if self.windows else float("nan")

    @property
    def uniform_mc_rate(self) -> float:
        return self.uniform_hits / self.windows if self.windows else float("nan")


def awg_triples(plan) -> np.ndarray:
    """Path indices k of plan points where k, k+1, k+2 are AWG waypoints with indices
    j, j+1, j+2 on one leg of one lap (no waypoint dropped between them)."""

    aw = plan.kind == ADDITIONAL
    k = np.arange(len(plan.path) - 2)
    ok = aw[k] & aw[k + 1] & aw[k + 2]
    for d in (1, 2):
        ok &= (plan.lap[k + d] == plan.lap[k]) & (plan.leg[k + d] == plan.leg[k])
        ok &= plan.index[k + d] == plan.index[k] + d
    return k[ok]


def flown_legs(plan) -> tuple:
    """Every leg in flying order, lap after lap: (lap, leg, M_i, LegFrame, end vertex) - the
    public structure of the plan (route, danger legs, eq. 10) an attacker can rebuild."""

    ref = plan.reference_xy
    v = plan.v_mps * plan.tau_s
    out = []
    for lap in range(plan.laps):
        fwd = lap_forward(lap, plan.closed)
        for leg in (range(len(ref) - 1) if fwd else range(len(ref) - 2, -1, -1)):
            a, b = (ref[leg], ref[leg + 1]) if fwd else (ref[leg + 1], ref[leg])
            out.append((lap, leg, int(plan.M_i[leg]), LegFrame.of(a, b, v, plan.alpha_m),
                        np.asarray(b, dtype=float)))
    return tuple(out)


def leg_frames(plan) -> dict:
    """LegFrame per (lap, leg): the public constants of (7) for every flown leg."""
    return {(lap, leg): frame for lap, leg, _m, frame, _end in flown_legs(plan)}


def next_waypoint_experiment(plan, sigma_m: float, radius_m: float, rng) -> WindowResult:
    """Every window of the plan: observe Q_{j}, Q_{j+1} with noise sigma, predict Q_{j+2}
    by state recovery, and count hits within ``radius_m``; beside it, a uniform guess in
    the true point's square (Monte Carlo of the uniform rate)."""
    k = awg_triples(plan)
    if len(k) == 0:
        return WindowResult(0, 0, 0, uniform_guess_rate(plan.alpha_m, radius_m), np.empty(0))
    frames = leg_frames(plan)
    noise = rng.normal(0.0, sigma_m, size=(len(k), 2, 2))
    guess_u = rng.random((len(k), 2))
    pred = np.empty((len(k), 2))
    unif = np.empty((len(k), 2))
    keys = list(zip(plan.lap[k].tolist(), plan.leg[k].tolist()))
    for key in set(keys):
        sel = np.array([kk == key for kk in keys])
        f = frames[key]
        kk = k[sel]
        j = plan.index[kk].astype(float)
        qa = plan.path[kk] + noise[sel, 0]
        qb = plan.path[kk + 1] + noise[sel, 1]
        sb = recover_state(f.to_unit(qa, j), f.to_unit(qb, j + 1))
        pred[sel] = f.to_world(cat_step(sb), j + 2)
        unif[sel] = f.to_world(guess_u[sel], j + 2)
    truth = plan.path[k + 2]
    err = np.hypot(*(pred - truth).T)
    uerr = np.hypot(*(unif - truth).T)
    return WindowResult(int(len(k)), int(np.count_nonzero(err <= radius_m)),
                        int(np.count_nonzero(uerr <= radius_m)),
                        uniform_guess_rate(plan.alpha_m, radius_m), err)

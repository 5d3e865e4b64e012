"""Predictors: from what the observer saw, where the vehicle will be.

One interface: ``predict(rel_t_s, obs, t0_s, horizons_s, wp_noise)`` with ``rel_t_s`` (S,)
observation times relative to t0, ``obs`` (n, S, 2) noisy positions, ``t0_s`` (n,),
``horizons_s`` (F,) and ``wp_noise`` (n, 2, 2) (the observation noise of the last two visited
waypoints, used by ``KnowsMethod`` only); returns (n, F, 2) predicted positions. Every
predictor works on all n shots at once (numpy), so 10,000 shots cost milliseconds.

- ``ConstantVelocity``: least-squares line through the last second of samples.
- ``ConstantTurnRate`` (CTRV): speed and heading from the last second, turn rate from the
  heading change against the second before; the vehicle goes on along that arc.
- ``Kalman``: a constant-velocity Kalman filter (white-acceleration process noise) over the
  whole history, then extrapolated. Written in numpy rather than with filterpy: filterpy runs
  one filter object per track, and here all shots share the same times and model, hence the
  same covariances and gains, so one gain sequence is applied to every shot at once.
- ``KnowsRoute``: the public reference route at the public route speed (eq. 9): the
  current position is projected onto the route and moved along it.
- ``KnowsMethod``: the state-recovery attack of ``recovery.py`` on the last two visited AWG
  waypoints, then the recovered cat-map orbit pushed on through (1) and (7) to the next
  waypoints, and the vehicle moved along them at its public speed. Where the target has no
  AWG waypoints to attack (reference route, FTO, random walk) or the vehicle has not yet
  passed two on the current leg, it is ``KnowsRoute``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .recovery import cat_step, recover_state


def _ls_line(rel_t: np.ndarray, obs: np.ndarray, window_s: float, t_eval: float = 0.0):
    """Least-squares position at ``t_eval`` and velocity of the samples in the last
    ``window_s`` (n, 2) each."""
    sel = rel_t >= rel_t[-1] - window_s - 1e-9
    t = rel_t[sel]
    tm = t.mean()
    dt = t - tm
    y = obs[:, sel, :]
    ym = y.mean(axis=1)
    vel = np.einsum("s,nsd->nd", dt, y - ym[:, None, :]) / np.sum(dt * dt)
    return ym + vel * (t_eval - tm), vel


class ConstantVelocity:
    name = "constant-velocity"

    def __init__(self, window_s: float = 1.0):
        self.window_s = window_s

    def predict(self, rel_t, obs, t0, horizons, wp_noise=None):
        p, v = _ls_line(rel_t, obs, self.window_s)
        return p[:, None, :] + v[:, None, :] * horizons[None, :, None]


class ConstantTurnRate:
    """CTRV: speed and heading from a least-squares line through the last ``window_s``,
    turn rate from the heading change against the ``window_s`` before; the vehicle goes on
    along that arc. (A least-squares quadratic was tried: on a circle its extrapolation was
    three times worse, and it is more sensitive to noise.)"""

    name = "ctrv"

    def __init__(self, window_s: float = 1.0):
        self.window_s = window_s

    def predict(self, rel_t, obs, t0, horizons, wp_noise=None):
        w = self.window_s
        p, v2 = _ls_line(rel_t, obs, w)
        older = rel_t <= rel_t[-1] - w + 1e-9
        _, v1 = _ls_line(rel_t[older], obs[:, older, :], w)
        h2 = np.arctan2(v2[:, 1], v2[:, 0])
        h1 = np.arctan2(v1[:, 1], v1[:, 0])
        omega = np.angle(np.exp(1j * (h2 - h1))) / w  # rad/s, wrapped
        speed = np.hypot(v2[:, 0], v2[:, 1])
        th = (h2 + omega * (w / 2.0))[:, None]  # v2 is the mean heading of the last window
        h = horizons[None, :]
        om = omega[:, None]
        small = np.abs(om) < 1e-6
        oms = np.where(small, 1.0, om)
        dx = np.where(small, speed[:, None] * h * np.cos(th),
                      speed[:, None] / oms * (np.sin(th + om * h) - np.sin(th)))
        dy = np.where(small, speed[:, None] * h * np.sin(th),
                      speed[:, None] / oms * (np.cos(th) - np.cos(th + om * h)))
        return p[:, None, :] + np.stack([dx, dy], -1)


class Kalman:
    name = "kalman"

    def __init__(self, sigma_m: float, accel_psd: float = 0.1):
        self.r = max(float(sigma_m), 1e-3) ** 2  # measurement variance
        self.q = float(accel_psd)  # white-acceleration spectral density, m^2/s^3

    def filter(self, rel_t, obs):
        """Filtered state (n, 4) [x, y, vx, vy] at the last sample."""
        n = obs.shape[0]
        x = np.zeros((n, 4))
        x[:, :2] = obs[:, 0, :]
        for k, (F, K) in enumerate(_kalman_gains(tuple(np.diff(rel_t)), self.r, self.q), 1):
            x = x @ F.T
            x = x + (obs[:, k, :] - x[:, :2]) @ K.T
        return x

    def predict(self, rel_t, obs, t0, horizons, wp_noise=None):
        x = self.filter(rel_t, obs)
        return x[:, None, :2] + x[:, None, 2:] * horizons[None, :, None]


@lru_cache(maxsize=16)
def _kalman_gains(dts: tuple, r: float, q: float) -> tuple:
    """(F, K) per step of the constant-velocity Kalman filter. Covariances and gains do not
    depend on the measurements, so every shot with the same times shares them."""
    P = np.diag([r, r, 4.0, 4.0])
    H = np.zeros((2, 4))
    H[0, 0] = H[1, 1] = 1.0
    R = np.eye(2) * r
    out = []
    for dt in dts:
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        Q1 = np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]]) * q
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = Q1
        Q[np.ix_([1, 3], [1, 3])] = Q1
        P = F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        P = (np.eye(4) - K @ H) @ P
        out.append((F, K))
    return tuple(out)


class _Polyline:
    """Arc-length parametrisation of a polyline (vectorised projection and lookup)."""

    def __init__(self, pts: np.ndarray, closed: bool):
        self.pts = np.asarray(pts, dtype=float)
        self.closed = closed
        seg = np.diff(self.pts, axis=0)
        self.seg = seg
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.s0 = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.s0[-1])

    def project(self, p: np.ndarray):
        """(arc length, unit tangent) of the nearest point for each p (n, 2)."""
        a = self.pts[:-1]
        d = self.seg
        dd = np.maximum(self.seg_len ** 2, 1e-18)
        u = np.clip(np.einsum("nkd,kd->nk", p[:, None, :] - a[None], d) / dd, 0.0, 1.0)
        q = a[None] + u[..., None] * d[None]
        dist = np.hypot(*(q - p[:, None, :]).transpose(2, 0, 1))
        k = np.argmin(dist, axis=1)
        s = self.s0[k] + u[np.arange(len(p)), k] * self.seg_len[k]
        tangent = d[k] / np.maximum(self.seg_len[k], 1e-12)[:, None]
        return s, tangent

    def at(self, s: np.ndarray) -> np.ndarray:
        s = np.mod(s, self.length) if self.closed else np.clip(s, 0.0, self.length)
        return np.stack([np.interp(s, self.s0, self.pts[:, 0]),
                         np.interp(s, self.s0, self.pts[:, 1])], -1)


class KnowsRoute:
    name = "knows-route"

    def __init__(self, route_xy: np.ndarray, closed: bool, route_speed_mps: float):
        self.route = _Polyline(route_xy, closed)
        self.speed = float(route_speed_mps)

    def predict(self, rel_t, obs, t0, horizons, wp_noise=None):
        p, v = _ls_line(rel_t, obs, 1.0)
        s, tangent = self.route.project(p)
        sign = 1.0 if self.route.closed else np.where(np.sum(v * tangent, 1) < 0, -1.0, 1.0)
        sign = np.broadcast_to(sign, s.shape)
        ss = s[:, None] + sign[:, None] * self.speed * horizons[None, :]
        return self.route.at(ss.reshape(-1)).reshape(len(s), len(horizons), 2)


class KnowsMethod:
    """The state-recovery attack (see module docstring).

    ``legs``: the flown legs in order, each (lap, leg, M_i, LegFrame, end vertex), all
    public; ``speed_mps``: the vehicle's speed along its path (public enough: the mission's
    length over its time, or measured). The cat-map orbit runs through the legs' AWG slots
    in flying order (one "stream" index per slot), so two visited AWG waypoints with
    consecutive stream indices - on one leg or on two legs with only safe legs between -
    give the state, and the slots after the vehicle's last waypoint are predicted from it.
    When the two observations fit eq. (1) worse than ``gate_m`` (the residual of the fit, in
    metres), the attacker does not trust them and aims as ``fallback`` does.
    """

    name = "knows-method"

    def __init__(self, target, legs, speed_mps: float, fallback: KnowsRoute,
                 lookahead: int = 10, gate_m: float = 0.5):
        self.t = target
        self.gate_m = float(gate_m)
        self.speed = float(speed_mps)
        self.fallback = fallback
        self.lookahead = lookahead
        # Slots in flying order: AWG slots (frame, j, stream) and leg-end vertices.
        slot_frame: list = []
        slot_j: list[int] = []
        slot_stream: list[int] = []
        slot_end: list = []
        where: dict = {}  # (lap, leg, j) -> slot; j = 0 is the leg's end vertex
        stream = 0
        for lap, leg, M, frame, end in legs:
            for j in range(1, M + 1):
                where[(lap, leg, j)] = len(slot_j)
                slot_frame.append(frame)
                slot_j.append(j)
                slot_stream.append(stream)
                slot_end.append(None)
                stream += 1
            where[(lap, leg, 0)] = len(slot_j)
            slot_frame.append(None)
            slot_j.append(0)
            slot_stream.append(-1)
            slot_end.append(np.asarray(end, dtype=float))
        self.slot_frame, self.slot_j, self.slot_end = slot_frame, slot_j, slot_end
        self.slot_stream = np.array(slot_stream, dtype=np.int64)
        n = len(target.wp_t_s)
        wp_slot = np.array([where.get((int(a), int(b), int(c)), -1) for a, b, c in
                            zip(target.wp_lap, target.wp_leg, target.wp_index)], dtype=np.int64)
        if n:
            wp_slot[0] = -1  # the route's start vertex belongs to no leg's end
        self.wp_slot = wp_slot
        # The last visited AWG waypoint at or before each waypoint, and the one before it.
        is_awg = (target.wp_index > 0) & (wp_slot >= 0)
        last = np.full(n, -1, dtype=np.int64)
        prev = np.full(n, -1, dtype=np.int64)
        a = b = -1
        for k in range(n):
            if is_awg[k]:
                a, b = b, k
            last[k], prev[k] = b, a
        self.last_awg, self.prev_awg = last, prev

        # Per-slot constants of (7) as arrays, for all shots at once.
        ns = len(slot_j)
        self.K = np.full((ns, 6), np.nan)  # c, s, ox, oy, vx, vy
        self.alpha = float(legs[0][3].alpha) if legs else 1.0
        self.end = np.full((ns, 2), np.nan)
        for k in range(ns):
            fr = slot_frame[k]
            if fr is None:
                self.end[k] = slot_end[k]
            else:
                self.K[k] = (fr.c, fr.s, fr.ox, fr.oy, fr.vx, fr.vy)
        self.J = np.array(slot_j, dtype=float)
        self.is_awg = np.array([f is not None for f in slot_frame], dtype=bool)

    def _to_unit(self, slot: np.ndarray, q: np.ndarray) -> np.ndarray:
        c, s, ox, oy, vx, vy = self.K[slot].T
        j = self.J[slot]
        u = q[:, 0] - ox - vx * j
        w = q[:, 1] - oy - vy * j
        a2 = self.alpha * self.alpha
        return np.stack([(c * u - s * w) / a2, (s * u + c * w) / a2], -1)

    def _to_world(self, slot: np.ndarray, p: np.ndarray) -> np.ndarray:
        c, s, ox, oy, vx, vy = self.K[slot].T
        j = self.J[slot]
        return np.stack([c * p[:, 0] + s * p[:, 1] + ox + vx * j,
                         -s * p[:, 0] + c * p[:, 1] + oy + vy * j], -1)

    def predict(self, rel_t, obs, t0, horizons, wp_noise):
        out = self.fallback.predict(rel_t, obs, t0, horizons)
        tg = self.t
        if len(tg.wp_t_s) < 2:
            return out
        m = np.clip(np.searchsorted(tg.wp_t_s, t0, side="right") - 1, 0, None)  # last visited
        b, a = self.last_awg[m], self.prev_awg[m]
        ok = (a >= 0) & (self.wp_slot[m] >= 0)
        ok[ok] &= self.slot_stream[self.wp_slot[b[ok]]] == self.slot_stream[self.wp_slot[a[ok]]] + 1
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            return out
        a, b, m = a[idx], b[idx], m[idx]
        sa_slot, sb_slot, sm_slot = self.wp_slot[a], self.wp_slot[b], self.wp_slot[m]
        qa = tg.wp_xy[a] + wp_noise[idx, 0]
        qb = tg.wp_xy[b] + wp_noise[idx, 1]
        s, rss = recover_state(self._to_unit(sa_slot, qa), self._to_unit(sb_slot, qb),
                               with_residual=True)
        # Observations that eq. (1) does not explain (a bad waypoint estimate, or a source
        # that is not the cat map) are not trusted: those shots keep the route prediction.
        trust = rss * self.alpha <= self.gate_m
        if not np.any(trust):
            return out
        idx, a, b, m, s = idx[trust], a[trust], b[trust], m[trust], s[trust]
        sm_slot, qb = sm_slot[trust], qb[trust]
        # b is the last AWG waypoint visited, so only leg-end vertices lie between b and m:
        # the state at b is the state before the next AWG slot.
        qm = np.where((m == b)[:, None], qb, tg.wp_xy[m] + wp_noise[idx, 1])
        n_slots = len(self.J)
        path = [qm]
        for step in range(1, self.lookahead + 1):
            slot = sm_slot + step
            beyond = slot >= n_slots
            slot = np.minimum(slot, n_slots - 1)
            awg = self.is_awg[slot] & ~beyond
            s = np.where(awg[:, None], cat_step(s), s)
            nxt = np.where(awg[:, None], self._to_world(slot, s), self.end[slot])
            nxt = np.where(beyond[:, None], path[-1], nxt)
            path.append(nxt)
        poly = np.stack(path, 1)  # (k, L, 2)
        seg = np.hypot(*np.diff(poly, axis=1).transpose(2, 0, 1))
        cum = np.concatenate([np.zeros((len(idx), 1)), np.cumsum(seg, 1)], 1)
        dist = self.speed * (t0[idx, None] + horizons[None, :] - tg.wp_t_s[m][:, None])
        # Piecewise-linear lookup of arc length ``dist`` on each shot's polyline.
        k = np.clip(np.sum(cum[:, None, :] <= dist[:, :, None], axis=2) - 1, 0, poly.shape[1] - 2)
        c0 = np.take_along_axis(cum, k, 1)
        L = np.maximum(np.take_along_axis(seg, k, 1), 1e-12)
        u = np.clip((dist - c0) / L, 0.0, 1.0)
        p0 = np.take_along_axis(poly, k[..., None], 1)
        p1 = np.take_along_axis(poly, (k + 1)[..., None], 1)
        out[idx] = p0 + u[..., None] * (p1 - p0)
        return out

"""Keyed timing (issue 21, a counter-measure): a planner option, key-format version 5.

The AWG path hides *where across* the route the vehicle is; at constant speed along it, an
adversary who knows the route still knows roughly *where along*. Keyed timing draws the
speed from the key too: the zig-zag (the segments from or to AWG waypoints) is cut into
groups of ``group`` segments, each flown at
``speed_mps * f`` with f = 1 + spread (2u - 1) and u from HMAC-SHA256 of the keyed secret,
(lap, group) - then the factors of each lap's zig-zag are scaled so that its time is
unchanged. An ally
recomputes every factor from the key, as it recomputes the points. On the vehicle it is one
DO_CHANGE_SPEED per change of speed (``items_per_lap``), so ``group`` trades items for
unpredictability.

A version 5 key (``planning.key``, ``MissionKey.timing``) selects it: ``plan_geo_mission``
calls ``timed_plan`` on its own code path after the plan is made (points, alpha and the
cruise speed are version 3's), the mission items carry the speeds
(``PlannedMission.speed_changes``), and the kinematic schedule - so replay, keep-time and
serve - flies those items as any others. Pure computation, no I/O.
"""

from __future__ import annotations

import hmac
import struct
from dataclasses import replace

import numpy as np

from ..chaos import _check_secret
from ..errors import InfeasibleMissionError
from .planner import ADDITIONAL, Plan

_DOMAIN = b"protean-mav keyed timing v1\0"


def _unit(secret: bytes, lap: int, group: int) -> float:
    """u in [0, 1): the top 53 bits of HMAC-SHA256(secret, domain | lap | group)."""
    d = hmac.digest(secret, _DOMAIN + struct.pack(">II", lap, group), "sha256")
    return (int.from_bytes(d[:8], "big") >> 11) / float(1 << 53)


#: Bisection steps of the capped rescaling (``_capped_scale``): fixed, so that every machine
#: makes the same float operations in the same order.
_CAP_STEPS = 64


def segment_speeds(plan: Plan, secret: bytes, spread: float, group: int,
                   cap: float | None = None) -> np.ndarray:
    """(K - 1,) keyed speed of every segment of ``plan.path``, each lap's time unchanged.

    ``cap`` (a factor of the plan's speed: the cruise limit / the plan's speed): no segment
    faster. Each lap's factors are then ``min(c f, cap)`` with the one c that keeps its time
    (water filling: the fast groups are clipped and the others sped up to pay for it), so a
    vehicle with little speed headroom still gets keyed speeds, their spread squeezed from
    above; None: ``c f`` (the prototype's rescaling)."""
    _check_secret(secret)
    if not (0.0 <= spread < 1.0) or group < 1:
        raise ValueError("keyed timing needs 0 <= spread < 1 and group >= 1")
    seg = np.hypot(*np.diff(plan.path, axis=0).T)
    lap = plan.lap[1:].astype(np.int64)  # a segment belongs to the lap of its end point
    # only the zig-zag (segments from or to an AWG waypoint): a safe leg, where nobody
    # shoots, keeps the plan's speed, and it may be long enough to dominate a lap's time
    zig = (plan.kind[:-1] == ADDITIONAL) | (plan.kind[1:] == ADDITIONAL)
    f = np.ones(len(seg))
    for L in np.unique(lap[zig]):
        idx = np.flatnonzero((lap == L) & zig)
        g = np.arange(len(idx)) // group
        u = np.array([_unit(secret, int(L), int(k)) for k in range(int(g[-1]) + 1)])
        fl = 1.0 + spread * (2.0 * u[g] - 1.0)
        # scale so that sum(len / (v f)) over the lap equals sum(len / v): time unchanged
        c = float(np.sum(seg[idx] / fl) / np.sum(seg[idx]))
        if cap is not None and c * float(fl.max()) > cap:
            c = _capped_scale(seg[idx], fl, cap)
            f[idx] = np.minimum(c * fl, cap)
        else:
            f[idx] = c * fl
    return plan.speed_mps * f


def _capped_scale(seg: np.ndarray, fl: np.ndarray, cap: float) -> float:
    """The c with sum(seg / min(c fl, cap)) = sum(seg) (c >= the uncapped one; the left side
    falls as c grows, to sum(seg) / cap < sum(seg) once every factor is clipped), bisected in
    a fixed number of steps; the upper end, so the lap is never slower than planned."""
    if not cap > 1.0:
        raise InfeasibleMissionError("keyed timing needs speed headroom: the plan already "
                                     "cruises at the cruise limit")
    want = float(np.sum(seg))
    lo, hi = float(np.sum(seg / fl) / want), cap / float(fl.min())
    for _ in range(_CAP_STEPS):
        mid = 0.5 * (lo + hi)
        if float(np.sum(seg / np.minimum(mid * fl, cap))) > want:
            lo = mid
        else:
            hi = mid
    return hi


def retimed(plan: Plan, speeds_mps: np.ndarray) -> Plan:
    """``plan`` with ``t_s`` from per-segment speeds (the path is unchanged)."""
    seg = np.hypot(*np.diff(plan.path, axis=0).T)
    t = np.concatenate([[0.0], np.cumsum(seg / speeds_mps)])
    return replace(plan, t_s=t)


def timed_plan(plan: Plan, source, cruise_max_mps: float | None) -> tuple[Plan, np.ndarray]:
    """(the plan retimed, its per-segment speeds) for a source with keyed timing
    (``source.timing`` = (spread, group)), the key-format version 5 recipe: no segment
    faster than the cruise limit (the vehicle's top speed less the speed reserve; None: no
    limit), by ``segment_speeds``' capped rescaling. A plan with no headroom left is an
    InfeasibleMissionError."""
    spread, group = source.timing
    cap = None if cruise_max_mps is None else cruise_max_mps / plan.speed_mps
    speeds = segment_speeds(plan, source.secret, spread, group, cap)
    if cruise_max_mps is not None:  # the cap, up to the last bit of the bisection
        speeds = np.minimum(speeds, cruise_max_mps)
    return retimed(plan, speeds), speeds


def speed_change_count(plan: Plan, speeds_mps: np.ndarray) -> int:
    """How many DO_CHANGE_SPEED items the speeds need between waypoints (one wherever a
    segment's speed differs from the one before; the first segment's against the plan's)."""
    prev = np.concatenate([[plan.speed_mps], speeds_mps[:-1]])
    return int(np.count_nonzero(speeds_mps != prev))


def items_per_lap(plan: Plan, group: int) -> float:
    """Mission items per lap as estimated before a key is drawn: one NAV_WAYPOINT per point
    and one DO_CHANGE_SPEED per group of zig-zag segments (``group`` = 0: none, today's
    plan; the plan's own speed item and a restore after the zig-zag are not counted: the
    exact count of a timed plan is ``speed_change_count``)."""
    n = len(plan.path)
    if group == 0:
        return n / plan.laps
    zig = (plan.kind[:-1] == ADDITIONAL) | (plan.kind[1:] == ADDITIONAL)
    lap = plan.lap[1:]
    extra = sum(int(np.ceil(np.count_nonzero(zig & (lap == L)) / group))
                for L in np.unique(lap[zig]))
    return (n + extra) / plan.laps

"""Plan a GeoMission (or a key's mission): the library behind ``protean-mav plan``.

``plan_geo_mission`` localises the mission, resolves t_max, selects alpha (Sec. 4) or checks
the one given against the vehicle's top speed and speed reserve, plans it and, for a
kinematic mission, flies its schedule. ``plan_new_mission`` adds what only a new plan checks
(the acceptance radius against the zig-zag's spacing); ``plan_new_key`` draws fresh keys
until one fits. A key that cannot fly a mission another key could is a
``KeyDoesNotFitError``; a mission no key can fly is an ``InfeasibleMissionError``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..chaos import NEWEST_KEY_VERSION, CatMapSource
from ..errors import InfeasibleMissionError, KeyDoesNotFitError, MissionInputError, clip
from ..mission.geojson import localize
from ..mission.limits import DEFAULT_LIMITS, Limits
from ..mission.spec import GeoMission, LocalMission, MissionParams
from . import keyed_timing
from .key import DEFAULT_SOURCE, MissionKey, new_key
from .parameters import (
    closed_route,
    cruise_limit_mps,
    resolve_new_mission,
    resolve_tmax,
    schedule_timing,
)
from .planned import PlannedMission
from .planner import (
    Plan,
    choose_alpha,
    estimate_alpha_max,
    path_point_count,
    plan_local,
    polyline_length,
)
from .schedule import kinematic_track


def plan_local_mission(local: LocalMission, tmax_s: float, source, alpha_m: float) -> Plan:
    """``plan_local`` of a localised mission with its own parameters (laps, tau, zones,
    obstacles, boundary, safety buffer), the entropy ``source`` and ``alpha_m``."""
    p = local.params
    return plan_local(
        closed_route(local),
        tmax_s,
        None,
        None,
        alpha_m,
        laps=p.laps,
        tau_s=p.tau_s,
        closed=local.closed,
        danger=local.danger if local.danger else None,
        obstacles=local.obstacles,
        boundary=local.boundary.geometry if local.boundary is not None else None,
        safety_buffer_m=p.safety_buffer_m,
        source=source,
    )


_plan = plan_local_mission


def localized_for_plan(geo: GeoMission):
    """(LocalMission, frame) of ``geo`` as the planner takes it: projected, the route
    quantised to 1 micrometre. The projection round trip leaves ~1e-10 m of noise, and
    eq. (3)'s theta = atan(dy/dx) jumps from +pi/2 to -pi/2 with the sign of a vertical
    leg's dx: a leg drawn due north must stay exactly due north."""
    local, frame = localize(geo)
    local = replace(local, route_xy=np.round(np.asarray(local.route_xy, dtype=float), 6) + 0.0)
    return local, frame


def plan_geo_mission(geo: GeoMission, x0: float | None = None, y0: float | None = None, *,
                     source=None, check=None,
                     limits: Limits | None = DEFAULT_LIMITS) -> PlannedMission:
    """Plan a GeoMission with the cat-map state (x0, y0), or with an entropy ``source`` of
    protean_mav.chaos (what ``MissionKey.entropy()`` returns). The source's
    ``key_version`` (that of its key; the newest for a bare state) picks the recipe of the
    points and of the kinematic schedule (protean_mav.planning.key). ``check(planned)``, if
    given, runs before the schedule is flown (a check that may refuse the key).

    The path points the plan (and Sec. 4's alpha_max estimate, when it runs) would compute
    are counted first and held to ``limits`` (a LimitError naming the mission); None
    trusts the mission (a key's, planned within its limits when it was made)."""

    if source is None:
        source = CatMapSource(x0, y0)

    local, frame = localized_for_plan(geo)
    p = local.params
    tmax_s = resolve_tmax(local)
    route = closed_route(local)
    v_mps = polyline_length(route) / tmax_s
    if p.max_speed_mps is not None and v_mps >= p.max_speed_mps:
        raise InfeasibleMissionError(
            f"t_max {tmax_s:g} s is too short for this vehicle: the reference route alone "
            f"needs {v_mps:.3f} m/s, its maximum is {p.max_speed_mps:g} m/s"
        )
    # The cruise speed may use only what the speed reserve leaves of the vehicle's maximum.
    cruise_max = cruise_limit_mps(p)
    danger = local.danger if local.danger else None
    per_lap = 0
    if limits is not None:  # count before any work: laps 1e9 or tau 1e-9 is a few bytes
        per_lap, total = path_point_count(route, tmax_s, p.laps, p.tau_s, closed=local.closed,
                                          danger=danger)
        limits.check("path_points", total, f"mission {clip(geo.name)}",
                     f"{per_lap:,} per lap x {p.laps:,} laps")

    def alpha_max() -> float:
        # called only when the vehicle's speed (so the cruise limit) is known
        assert p.max_speed_mps is not None and cruise_max is not None
        if limits is not None:
            sim_laps = max(20, p.laps)
            limits.check("path_points", 1 + sim_laps * per_lap, f"mission {clip(geo.name)}",
                         f"{per_lap:,} per lap x {sim_laps} laps of Sec. 4's alpha_max "
                         "estimate; give alpha_m to plan without it")
        return estimate_alpha_max(
            route, tmax_s, None, None, cruise_max, tau_s=p.tau_s,
            closed=local.closed, danger=danger, sim_laps=max(20, p.laps), source=source,
        )

    alpha_max_m = None
    if p.alpha_m is None:
        if p.max_speed_mps is None:
            raise MissionInputError("give alpha_m, or max_speed_mps so that alpha can be chosen")
        alpha_max_m = alpha_max()
        alpha_m = choose_alpha(alpha_max_m)
        if alpha_m <= 0:
            raise InfeasibleMissionError(
                f"no zig-zag fits: the largest feasible alpha is {alpha_max_m:.3f} m; "
                "allow more time per lap"
            )
        plan = _plan(local, tmax_s, source, alpha_m)
        while cruise_max is not None and plan.speed_mps > cruise_max:
            alpha_m = round(alpha_m * 0.95, 2)  # the long-path estimate was optimistic
            plan = _plan(local, tmax_s, source, alpha_m)
        selected = True
    else:
        alpha_m = float(p.alpha_m)
        if not alpha_m > 0:
            raise MissionInputError(f"alpha must be positive, got {alpha_m!r}")
        plan = _plan(local, tmax_s, source, alpha_m)
        if cruise_max is not None and plan.speed_mps > cruise_max:
            assert p.max_speed_mps is not None  # cruise_max is set only with it
            if plan.speed_mps <= p.max_speed_mps:
                _reserve_does_not_fit(plan, p, tmax_s, alpha_m, alpha_max())
            _alpha_does_not_fit(local, tmax_s, source, alpha_m, plan.speed_mps, alpha_max())
        selected = False

    speeds = None
    if getattr(source, "timing", None) is not None:  # key-format version 5: keyed timing
        plan, speeds = keyed_timing.timed_plan(plan, source, cruise_max)
    resolved = replace(p, alpha_m=alpha_m, tmax_s=tmax_s, speed_mps=None)
    geo = replace(geo, params=resolved)
    local = replace(local, params=resolved)
    lon, lat = frame.to_lonlat(plan.path[:, 0], plan.path[:, 1])
    planned = PlannedMission(
        geo=geo,
        local=local,
        frame=frame,
        plan=plan,
        lonlat=np.column_stack([lon, lat]),
        altitude_m=resolved.altitude_or_default_m,
        alpha_selected=selected,
        alpha_max_m=alpha_max_m,
        segment_speeds_mps=speeds,
    )
    if check is not None:
        check(planned)
    if schedule_timing(resolved) == "kinematic":
        version = getattr(source, "key_version", NEWEST_KEY_VERSION)
        planned = replace(planned, track=kinematic_track(planned, version))
    return planned


def _reserve_message(plan: Plan, p: MissionParams, tmax_s: float) -> str:
    cruise_max = cruise_limit_mps(p)
    assert p.max_speed_mps is not None and cruise_max is not None  # a reserve needs a top speed
    left_pct = 100.0 * (1.0 - plan.speed_mps / p.max_speed_mps)
    need_tmax_s = tmax_s * plan.speed_mps / cruise_max
    return (
        f"no speed reserve: the plan cruises at {plan.speed_mps:.3f} m/s, leaving "
        f"{left_pct:.1f} % of the vehicle's {p.max_speed_mps:g} m/s free, and the speed "
        f"reserve is {p.speed_reserve_pct:g} % (cruise at most {cruise_limit_mps(p):.3f} m/s); "
        f"allow about {need_tmax_s:.0f} s per lap, a smaller alpha, or a lower --speed-reserve"
    )


def _reserve_does_not_fit(plan: Plan, p: MissionParams, tmax_s: float, alpha_m: float,
                          alpha_max_m: float) -> None:
    """Raise the error for a plan that flies within the vehicle's top speed but not within
    the speed reserve. As in ``_alpha_does_not_fit``: when alpha_m is below Sec. 4's
    long-run alpha_max at the cruise limit, this key's path is merely longer than average
    and another key fits (KeyDoesNotFitError; about 1 fresh key in 500 on case study 2's
    one lap at alpha 1.3 m)."""
    msg = _reserve_message(plan, p, tmax_s)
    if alpha_m < alpha_max_m:
        raise KeyDoesNotFitError(
            f"{msg}; the {max(20, p.laps)}-lap estimate of Sec. 4 allows alpha "
            f"{alpha_max_m:.2f} m within the reserve (this key's path is longer than "
            "average): use another key (plan without --key draws one that fits)")
    raise InfeasibleMissionError(msg)


def plan_new_mission(geo: GeoMission, x0: float | None = None, y0: float | None = None, *,
                     source=None, limits: Limits = DEFAULT_LIMITS) -> PlannedMission:
    """Plan a mission read from a file (what `plan` runs): defaults resolved and recorded
    (``resolve_new_mission``), then the checks that only a new plan makes. The entropy is
    the cat-map state (x0, y0) or a ``source`` as for ``plan_geo_mission``."""
    return plan_geo_mission(resolve_new_mission(geo), x0, y0, source=source,
                            check=check_acceptance_radius, limits=limits)


def check_acceptance_radius(planned: PlannedMission) -> None:
    """A waypoint is reached anywhere inside the acceptance radius; when that radius is not
    small against the spacing of the zig-zag's waypoints, the vehicle turns for the next one
    before it has flown the last: the zig-zag is cut and the replay is wrong. Refuse a
    radius above half the median spacing of consecutive AWG waypoints."""
    plan = planned.plan
    awg = plan.is_awg
    pair = awg[1:] | awg[:-1]
    if not pair.any():
        return
    gaps = np.hypot(*np.diff(plan.path, axis=0).T)[pair]
    median_m = float(np.median(gaps))
    radius_m = planned.geo.params.acceptance_radius_m
    if radius_m > 0.5 * median_m:
        # KeyDoesNotFitError (an InfeasibleMissionError): the spacing is the key's, so on a
        # mission near the limit another fresh key can fit (plan_new_key draws again)
        raise KeyDoesNotFitError(
            f"acceptance radius {radius_m:g} m is too large for this zig-zag: its waypoints "
            f"are a median {median_m:.2f} m apart (10th percentile "
            f"{float(np.percentile(gaps, 10)):.2f} m), so the vehicle would cut it; use at "
            f"most {0.5 * median_m:.2f} m (half the median spacing), or a larger alpha or tau"
        )


def _alpha_does_not_fit(local: LocalMission, tmax_s: float, source,
                        alpha_m: float, speed_mps: float, alpha_max_m: float) -> None:
    """Raise the error for a given alpha this key's laps cannot fly. The message names the
    largest alpha that fits *this key and these laps* (bisected on [0, alpha_m]), so it never
    suggests an alpha that fails; when alpha_m is below Sec. 4's long-run alpha_max (eq. 8
    holds) the key's path is merely longer than average and another key fits:
    KeyDoesNotFitError."""
    p = local.params
    assert p.max_speed_mps is not None  # only called when the vehicle's speed is known
    lo, hi = 0.0, alpha_m
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        if _plan(local, tmax_s, source, mid).speed_mps <= p.max_speed_mps:
            lo = mid
        else:
            hi = mid
    head = (f"alpha {alpha_m:g} m needs {speed_mps:.3f} m/s on this key's {p.laps} lap(s) but "
            f"the vehicle's maximum is {p.max_speed_mps:g} m/s; this key fits alpha up to "
            f"{math.floor(lo * 100) / 100:.2f} m")
    if alpha_m < alpha_max_m:
        raise KeyDoesNotFitError(
            f"{head}, while the {max(20, p.laps)}-lap estimate of Sec. 4 allows "
            f"{alpha_max_m:.2f} m (this key's path is longer than average): lower alpha_m, or "
            "use another key (plan without --key draws one that fits)")
    raise InfeasibleMissionError(f"{head}; lower alpha_m or allow more time per lap")


def plan_new_key(geo: GeoMission, start_utc: str | None = None, attempts: int = 8,
                 source: str = DEFAULT_SOURCE, limits: Limits = DEFAULT_LIMITS,
                 timing: tuple[float, int] | None = None
                 ) -> tuple[PlannedMission, MissionKey]:
    """Plan ``geo`` with a fresh key of entropy ``source`` from the CSPRNG
    (``key.new_key``), drawing again while
    the key does not fit (KeyDoesNotFitError: the mission's alpha is below Sec. 4's alpha_max
    but this key's laps need more speed than the vehicle has, or than its speed reserve
    leaves; about 1 key in 30 for case study 1's one lap at alpha 1.7 m, 1 in 500 for case
    study 2's at 1.3 m), or whose zig-zag's median waypoint spacing is under
    twice the acceptance radius (``check_acceptance_radius``; about 1 keyed key in 40 on the
    bundled campus patrol at 0.8 m). Rejecting such keys tells an adversary only that the
    vehicle can fly its mission, which its top speed and t_max already say. ``attempts``
    bounds the draws (a miss has probability about 1/30 per draw on case study 1).
    ``timing`` (spread, group): keyed timing, a version 5 key (``keyed_timing``)."""
    if attempts < 1:
        raise ValueError("attempts must be >= 1")
    for k in range(attempts):
        key = new_key(source, timing).with_start(start_utc)
        try:
            return plan_new_mission(geo, source=key.entropy(), limits=limits), key
        except KeyDoesNotFitError:
            if k == attempts - 1:
                raise
    raise AssertionError("unreachable")

"""From a GeoMission (or a key) to a planned mission and its files - the library behind
``protean-mav plan`` and ``replay``.

    GeoMission --localize--> LocalMission --plan_local--> Plan --back-project--> lon/lat
        --> mission items (+ fence) --> mission.plan / mission.waypoints / path.geojson

Parameter resolution lives here (CLI over file, t_max from a speed, alpha selection) so
that the key records *resolved* parameters and replay never has to guess.

This module is longer than 400 lines because it is that one path, from a mission to its
files and key, with the parameter resolution and key binding the key depends on.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .chaos import CatMapSource
from .errors import (
    InfeasibleMissionError,
    KeyDoesNotFitError,
    KeyFileError,
    MissionInputError,
    clip,
)
from .fileio import write_many_atomic
from .formats.geojson_out import path_geojson
from .formats.qgc_plan import plan_json
from .formats.wpl import waypoints_text
from .frame import LocalFrame
from .geo import localize, parse_mission
from .item_builder import build_fence_items, build_mission_items
from .items import home_item, with_home_item
from .key import DEFAULT_SOURCE, MissionKey, mission_digest, new_key
from .limits import DEFAULT_LIMITS, Limits
from .metrics import plan_metrics
from .patrol import GeoMission, LocalMission, MissionParams
from .planner import (
    Plan,
    choose_alpha,
    estimate_alpha_max,
    path_point_count,
    plan_local,
    polyline_length,
)
from .sim.kinematics import VehicleLimits
from .sim.simulate import Track, simulate_items

OUTPUT_FILES = ("mission.plan", "mission.waypoints", "path.geojson")


@dataclass(frozen=True)
class PlannedMission:
    geo: GeoMission  # with resolved parameters
    local: LocalMission
    frame: LocalFrame
    plan: Plan
    lonlat: np.ndarray  # (K, 2) lon/lat of plan.path
    altitude_m: float
    alpha_selected: bool  # alpha was chosen by the planner (Sec. 4), not given
    alpha_max_m: float | None  # estimate, when the vehicle's max speed is known
    track: Track | None = None  # the mission flown with the vehicle's limits

    @property
    def home_lonlat(self) -> tuple[float, float]:
        return self.geo.home_lonlat or self.geo.patrol_lonlat[0]

    @property
    def waypoint_t_s(self) -> np.ndarray:
        """When each waypoint of ``plan.path`` is due on the key's schedule: the plan's
        constant-speed times, or when the kinematic track reaches it."""
        if self.track is None:
            return self.plan.t_s
        first = 3 if self.geo.params.vehicle == "copter" else 2  # home, (takeoff), speed
        reached = {e.seq: e.t_s for e in self.track.events if e.how == "reached"}
        t, last = [], 0.0
        for k in range(len(self.plan.path)):
            last = reached.get(first + k, last)
            t.append(last)
        return np.array(t)


def resolve_tmax(local: LocalMission) -> float:
    p = local.params
    route = _closed_route(local)
    if p.tmax_s is not None:
        return float(p.tmax_s)
    if p.speed_mps is not None:
        return polyline_length(route) / float(p.speed_mps)  # eq. (9) solved for t_max
    raise MissionInputError("give the mission's tmax_s (time per lap) or speed_mps")


def _closed_route(local: LocalMission) -> np.ndarray:
    r = np.asarray(local.route_xy, dtype=float)
    if local.closed and not np.array_equal(r[0], r[-1]):
        r = np.vstack([r, r[:1]])
    return r


def _plan(local: LocalMission, tmax_s: float, source, alpha_m: float) -> Plan:
    p = local.params
    return plan_local(
        _closed_route(local),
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


def plan_geo_mission(geo: GeoMission, x0: float | None = None, y0: float | None = None, *,
                     source=None, limits: Limits | None = DEFAULT_LIMITS) -> PlannedMission:
    """Plan a GeoMission with the cat-map state (x0, y0), or with an entropy ``source`` of
    protean_mav.chaos (what ``MissionKey.entropy()`` returns).

    The path points the plan (and Sec. 4's alpha_max estimate, when it runs) would compute
    are counted first and held to ``limits`` (a LimitError naming the mission); None
    trusts the mission (a key's, planned within its limits when it was made)."""

    if source is None:
        source = CatMapSource(x0, y0)

    local, frame = localize(geo)
    # Quantise the route to 1 micrometre. The projection round trip leaves ~1e-10 m of noise,
    # and eq. (3)'s theta = atan(dy/dx) jumps from +pi/2 to -pi/2 with the sign of a
    # vertical leg's dx: a leg drawn due north must stay exactly due north.
    local = replace(local, route_xy=np.round(np.asarray(local.route_xy, dtype=float), 6) + 0.0)
    p = local.params
    tmax_s = resolve_tmax(local)
    route = _closed_route(local)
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
    )
    if schedule_timing(resolved) == "kinematic":
        planned = replace(planned, track=kinematic_track(planned))
    return planned


def cruise_limit_mps(params: MissionParams) -> float | None:
    """The fastest cruise speed a plan may ask for: max_speed_mps less the speed reserve."""
    if params.max_speed_mps is None:
        return None
    return params.max_speed_mps * (1.0 - (params.speed_reserve_pct or 0.0) / 100.0)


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


def schedule_timing(params: MissionParams) -> str:
    """Which schedule a mission's parameters ask for. A mission without ``timing`` (every
    key made before it was recorded) keeps the old rule: kinematic exactly when the
    vehicle's acceleration limit is given."""
    if params.timing is not None:
        return params.timing
    return "kinematic" if params.max_accel_mps2 is not None else "constant-speed"


#: Share of the vehicle's top speed a new plan keeps in reserve unless told otherwise.
DEFAULT_SPEED_RESERVE_PCT = 15.0


def resolve_new_mission(geo: GeoMission) -> GeoMission:
    """What `plan` does to a mission before planning it: every choice the schedule depends
    on is made here and recorded in the parameters (so in the key). Right by default: with
    no timing asked for, the schedule is kinematic, and limits not given are the vehicle
    type's defaults (``VehicleLimits.default``: ArduPilot's own parameter defaults, the
    ones protean-sitl starts with)."""
    p = geo.params
    base = VehicleLimits.default(p.vehicle)
    fill: dict[str, Any] = {
        "timing": p.timing or "kinematic",
        "speed_reserve_pct": (DEFAULT_SPEED_RESERVE_PCT if p.speed_reserve_pct is None
                              else p.speed_reserve_pct),
        "max_speed_mps": p.max_speed_mps or base.max_speed_mps,
    }
    if fill["timing"] == "kinematic":
        fill["max_accel_mps2"] = p.max_accel_mps2 or base.max_accel_mps2
        if p.vehicle == "rover":
            fill["max_yaw_rate_dps"] = p.max_yaw_rate_dps or base.max_yaw_rate_dps
    return replace(geo, params=replace(p, **fill))


def plan_new_mission(geo: GeoMission, x0: float | None = None, y0: float | None = None, *,
                     source=None, limits: Limits = DEFAULT_LIMITS) -> PlannedMission:
    """Plan a mission read from a file (what `plan` runs): defaults resolved and recorded
    (``resolve_new_mission``), then the checks that only a new plan makes. The entropy is
    the cat-map state (x0, y0) or a ``source`` as for ``plan_geo_mission``."""
    planned = plan_geo_mission(resolve_new_mission(geo), x0, y0, source=source, limits=limits)
    check_acceptance_radius(planned)
    return planned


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
                 source: str = DEFAULT_SOURCE, limits: Limits = DEFAULT_LIMITS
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
    bounds the draws (a miss has probability about 1/30 per draw on case study 1)."""
    if attempts < 1:
        raise ValueError("attempts must be >= 1")
    for k in range(attempts):
        key = new_key(source).with_start(start_utc)
        try:
            return plan_new_mission(geo, source=key.entropy(), limits=limits), key
        except KeyDoesNotFitError:
            if k == attempts - 1:
                raise
    raise AssertionError("unreachable")


#: Physics step of the kinematic schedule; the SITL runs the same step.
KINEMATIC_DT_S = 0.02


def vehicle_limits(params: MissionParams):
    """The sim's VehicleLimits for a mission's limits; ones not given are the vehicle
    type's defaults."""

    base = VehicleLimits.default(params.vehicle)
    return replace(
        base,
        max_speed_mps=params.max_speed_mps or base.max_speed_mps,
        max_accel_mps2=params.max_accel_mps2 or base.max_accel_mps2,
        max_yaw_rate_dps=params.max_yaw_rate_dps or base.max_yaw_rate_dps,
    )


def uploaded_items(planned: PlannedMission) -> list:
    """The mission as an ArduPilot-flavour autopilot stores it: home as item 0."""

    items, _ = mission_items(planned)
    return with_home_item(items, home_item(planned.home_lonlat, 0.0))


def kinematic_track(planned: PlannedMission):
    """Fly the mission as uploaded with protean_mav.sim (the SITL's own code path), from
    rest at home: the schedule a real vehicle with these limits keeps."""
    p = planned.geo.params
    limits = vehicle_limits(p)
    track = simulate_items(
        uploaded_items(planned),
        limits,
        KINEMATIC_DT_S,
        frame=LocalFrame(*planned.home_lonlat),
        acceptance_radius_m=p.acceptance_radius_m,
        cruise_speed_mps=planned.plan.speed_mps,
        tmax_s=20.0 * planned.plan.duration_s + 600.0,
    )
    if not track.finished:
        raise InfeasibleMissionError(
            "the simulated vehicle did not finish the mission with the given limits; "
            "check max_accel_mps2 / max_yaw_rate_dps"
        )
    return track


def mission_document(geo: GeoMission) -> dict:
    """A normalised GeoJSON FeatureCollection of the mission; ``geo.parse_mission`` reads it
    back to the same GeoMission. This is what a key stores."""

    params = {k: v for k, v in asdict(geo.params).items() if v is not None}
    patrol = [list(c) for c in geo.patrol_lonlat]
    if geo.closed and patrol[0] != patrol[-1]:
        patrol.append(list(patrol[0]))
    props = {"role": "patrol", "name": geo.name, **params}
    if geo.frame_origin_lonlat is not None:
        props["frame_origin"] = list(geo.frame_origin_lonlat)
    if geo.home_lonlat is not None:
        props["home"] = list(geo.home_lonlat)
    features = [_feature({"type": "LineString", "coordinates": patrol}, props)]
    for z in geo.danger:
        features.append(_feature(_polygon(z.geometry), {"role": "danger", "name": z.name}))
    for ob in geo.obstacles:
        features.append(
            _feature(_polygon(ob.geometry), {"role": "obstacle", "name": ob.name, "known": ob.known})
        )
    if geo.boundary is not None:
        features.append(
            _feature(_polygon(geo.boundary.geometry), {"role": "boundary", "name": geo.boundary.name})
        )
    return {"type": "FeatureCollection", "features": features}


def _feature(geometry: dict, props: dict) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": props}


def _polygon(poly) -> dict:
    rings = [poly.exterior] + list(poly.interiors)
    return {"type": "Polygon", "coordinates": [[list(c) for c in r.coords] for r in rings]}


def bind_key(key: MissionKey, planned: PlannedMission) -> tuple[MissionKey, bool]:
    """The key bound to this mission; (key, changed). A key bound to another mission is a
    KeyFileError: one key, one mission."""
    doc = mission_document(planned.geo)
    if key.mission is None:
        return key.bound_to(doc), True
    if mission_digest(key.mission) != mission_digest(doc):
        name = (key.mission.get("features") or [{}])[0].get("properties", {}).get("name", "?")
        raise KeyFileError(
            f"this key belongs to another mission ({name!r}, or other parameters); "
            "make a new one with `protean-mav keygen` or plan without --key"
        )
    return key, False


def planned_from_key(key: MissionKey) -> PlannedMission:
    """Recompute the mission from the key alone (what an ally does)."""

    if key.mission is None:
        raise KeyFileError("this key is not bound to a mission yet; run `protean-mav plan --key`")
    try:
        geo = parse_mission(key.mission, source="key")
    except MissionInputError as exc:
        raise KeyFileError(f"the key's mission is damaged: {exc}") from None
    return plan_geo_mission(geo, source=key.entropy(), limits=None)


def render_outputs(planned: PlannedMission) -> dict[str, str]:
    """The mission files' contents, by file name (deterministic bytes)."""

    items, fence = mission_items(planned)
    home = (*planned.home_lonlat, 0.0)
    p = planned.geo.params
    return {
        "mission.plan": plan_json(items, fence, home, p.vehicle),
        "mission.waypoints": waypoints_text(items, home),
        "path.geojson": path_geojson(planned),
    }


def mission_items(planned: PlannedMission):
    """(mission items, fence items) of a planned mission."""

    p = planned.geo.params
    items = build_mission_items(
        planned.lonlat,
        altitude_m=planned.altitude_m,
        vehicle=p.vehicle,
        speed_mps=planned.plan.speed_mps,
        acceptance_radius_m=p.acceptance_radius_m,
        home_lonlat=planned.home_lonlat,
    )
    boundary = None
    if planned.geo.boundary is not None:
        boundary = list(planned.geo.boundary.geometry.exterior.coords)
    obstacles = [list(ob.geometry.exterior.coords) for ob in planned.geo.obstacles if ob.known]
    fence = build_fence_items(boundary, obstacles)
    return items, fence


def write_outputs(planned: PlannedMission, outdir: str | Path) -> list[Path]:
    """Write every mission file into ``outdir`` atomically (all or none)."""

    out = Path(outdir)
    files = {out / name: text for name, text in render_outputs(planned).items()}
    return write_many_atomic(files, secret=True)  # the future path: mode 0600


def summary(planned: PlannedMission, key: MissionKey) -> dict:
    """What `plan --json` prints: counts, lengths, speeds, alpha, metrics. No secret."""

    plan = planned.plan
    m = plan_metrics(plan)
    return {
        "mission": planned.geo.name,
        "key_fingerprint": key.fingerprint(),
        "vehicle": planned.geo.params.vehicle,
        "waypoints": int(len(plan.path)),
        "additional_waypoints": int(plan.is_awg.sum()),
        "laps": plan.laps,
        "reference_length_m": round(plan.reference_length_m, 3),
        "altered_length_m": round(plan.length_m, 3),
        "v_mps": round(plan.v_mps, 6),
        "required_speed_mps": round(plan.speed_mps, 6),
        "max_speed_mps": planned.geo.params.max_speed_mps,
        "tmax_s": plan.tmax_s,
        "duration_s": round(plan.duration_s, 3),
        "timing": "constant-speed" if planned.track is None else "kinematic",
        "speed_reserve_pct": planned.geo.params.speed_reserve_pct,
        "max_accel_mps2": planned.geo.params.max_accel_mps2,
        "max_yaw_rate_dps": planned.geo.params.max_yaw_rate_dps,
        "acceptance_radius_m": planned.geo.params.acceptance_radius_m,
        "flown_duration_s": round(float(planned.track.t_s[-1]), 3) if planned.track is not None else None,
        "source": plan.source,
        "alpha_m": plan.alpha_m,
        "alpha_selected": planned.alpha_selected,
        "alpha_max_m": None if planned.alpha_max_m is None else round(planned.alpha_max_m, 3),
        "tau_s": plan.tau_s,
        "M_i": [int(v) for v in plan.M_i],
        "dropped_for_obstacles": plan.dropped_obstacle,
        "dropped_for_boundary": plan.dropped_boundary,
        "metrics": {k: (round(v, 6) if isinstance(v, float) else v) for k, v in m.as_dict().items()},
    }


def item_count(planned: PlannedMission, home_item: bool = True) -> int:
    """Mission items the autopilot must store (ArduPilot also stores home as item 0)."""
    return len(mission_items(planned)[0]) + (1 if home_item else 0)


def fit_capacity(planned: PlannedMission, key: MissionKey, max_items: int):
    """Reduce laps until the mission fits ``max_items`` (home included). Returns
    (planned, note) with a sentence saying what was reduced, or None."""
    if max_items < 2:
        raise MissionInputError(f"--max-items must be at least 2, got {max_items}")
    n = item_count(planned)
    if n <= max_items:
        return planned, None
    laps0 = planned.geo.params.laps
    laps = laps0
    while n > max_items and laps > 1:
        # Items grow about linearly with laps: jump close, then step.
        laps = max(1, min(laps - 1, int(laps * max_items / n)))
        geo = replace(planned.geo, params=replace(planned.geo.params, laps=laps))
        planned = plan_geo_mission(geo, source=key.entropy(), limits=None)  # fewer laps
        n = item_count(planned)
    while n <= max_items and laps < laps0:  # step back up to the most laps that fit
        geo = replace(planned.geo, params=replace(planned.geo.params, laps=laps + 1))
        trial = plan_geo_mission(geo, source=key.entropy(), limits=None)  # <= laps asked
        if item_count(trial) > max_items:
            break
        planned, laps, n = trial, laps + 1, item_count(trial)
    if n > max_items:
        raise InfeasibleMissionError(
            f"even one lap needs {n} mission items and the autopilot holds {max_items}; "
            "use a larger tau or alpha, a shorter route, or split the patrol"
        )
    return planned, (
        f"reduced laps from {laps0} to {laps} so the mission fits {max_items} items "
        f"({n} used, home included)"
    )

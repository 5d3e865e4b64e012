"""Plan a fleet: N vehicles on one closed route, one fleet key, kept apart.

``plan_fleet`` derives each vehicle's key from the fleet key (protean_mav.fleet.keys),
enters the route at its phase (protean_mav.fleet.spacing), plans each vehicle's protean
mission exactly as ``plan`` plans one (planning.plan_mission.plan_new_mission: the same
checks of speed, reserve, acceptance radius), binds each key to its vehicle's mission, and
checks the separation of every pair on their schedules (protean_mav.fleet.separation).
Vehicle 0 resolves the parameters (alpha chosen below Sec. 4's alpha_max when the mission
gives none); every other vehicle flies that alpha and t_max, so the fleet is one patrol.
The fleet timetable (``fleet_timetable``: spacing.arc_timetable) then maps fleet time to
each vehicle's own schedule time so that every point of the route is passed at t_max / N
intervals; the separation check, ``FleetPlan.xy_at`` and ``fleet where`` run on it.

The minimum separation defaults to 2 x the acceptance radius + alpha: a vehicle is within
its acceptance radius of a waypoint when it turns for the next, and the zig-zag's waypoints
lie within alpha/2 of the leg on either side (eq. 7: the unit square scaled by alpha,
centred on the leg), so two vehicles on legs d apart can come d - alpha - 2 r close.

Pure: no files; the command line (protean_mav.cli.plan_fleet) writes what it returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InfeasibleMissionError, MissionInputError
from ..mission.frame import LocalFrame
from ..mission.geojson import mission_document
from ..mission.limits import DEFAULT_LIMITS, Limits
from ..mission.spec import GeoMission
from ..planning.key import MissionKey, mission_digest
from ..planning.key_binding import bind_key, key_mission
from ..planning.parameters import closed_route, vehicle_limits
from ..planning.plan_mission import localized_for_plan, plan_new_mission
from ..planning.planned import PlannedMission
from ..planning.replay import Replay
from .keys import FleetKey
from .separation import Approach, closest_approach
from .spacing import (
    Timetable,
    arc_timetable,
    equal_phases,
    route_length_m,
    time_phases,
    vehicle_missions,
)

__all__ = ["FleetPlan", "FleetVehicle", "SeparationError", "check_system_ids",
           "default_min_separation_m", "fleet_from_key", "fleet_timetable", "plan_fleet",
           "route_document", "SAMPLE_STEP_S"]

#: Sampling step of the separation check, s (the refinement makes it exact: separation.py).
SAMPLE_STEP_S = 0.25
#: How close each vehicle's schedule is brought to vehicle 0's duration, and in how many
#: re-plans at most (``_plan_lasting``).
DURATION_TOLERANCE_S = 0.5
DURATION_STEPS = 4


class SeparationError(InfeasibleMissionError):
    """Two vehicles of the fleet would come closer than the minimum separation."""


@dataclass(frozen=True)
class FleetVehicle:
    slot: int
    system_id: int
    phase: float
    offset_m: float  # arc length of its start along the route
    key: MissionKey  # bound to its mission
    planned: PlannedMission


@dataclass(frozen=True)
class FleetPlan:
    geo: GeoMission  # the fleet's route, as given
    fleet_key: FleetKey  # bound to the route and N
    vehicles: tuple[FleetVehicle, ...]
    frame: LocalFrame  # the route's ENU frame (every vehicle's plan is in it)
    route_length_m: float
    lap_s: float
    min_separation_m: float
    separation_rule: str
    approach: Approach
    v_max_mps: float
    timetable: Timetable  # fleet time -> each vehicle's own schedule time (spacing.py)

    def xy_at(self, t_s) -> np.ndarray:
        """(N, T, 2) every vehicle's position on the fleet timetable (fleet frame) at fleet
        times ``t_s``."""
        return schedules_xy([v.planned for v in self.vehicles], self.frame,
                            self.timetable)(t_s)

    def schedule_time(self, slot: int, t_s):
        """The time on vehicle ``slot``'s own schedule (its key's replay) at fleet time
        ``t_s``: what the time-keeper holds it to."""
        return self.timetable.schedule_time(slot, t_s)


def default_min_separation_m(acceptance_radius_m: float, alpha_m: float) -> tuple[float, str]:
    """(metres, the rule in words): 2 x acceptance radius + the zig-zag's spread alpha."""
    value = 2.0 * acceptance_radius_m + alpha_m
    return value, (f"2 x acceptance radius {acceptance_radius_m:g} m + zig-zag spread "
                   f"(alpha) {alpha_m:g} m")


def check_system_ids(system_ids) -> tuple[int, ...]:
    ids = tuple(int(s) for s in system_ids)
    if not ids:
        raise MissionInputError("a fleet needs at least one vehicle (--vehicles 0 plans none)")
    bad = [s for s in ids if not 1 <= s <= 255]
    if bad:
        raise MissionInputError(f"MAVLink system id {bad[0]} is out of range (1..255)")
    seen: set[int] = set()
    for s in ids:
        if s in seen:
            raise MissionInputError(f"two vehicles have system id {s}: each vehicle of a "
                                    "fleet needs its own (MAVLink routes by it)")
        seen.add(s)
    return ids


def schedules_xy(planned: list[PlannedMission], frame: LocalFrame,
                 timetable: Timetable | None = None):
    """A function t -> (N, T, 2): each mission's replay (what allies predict), in ``frame``,
    at its own schedule time (``timetable``: at the fleet timetable's)."""
    replays = [Replay(p) for p in planned]

    def xy_at(t_s) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        out = np.empty((len(replays), len(t), 2))
        for k, r in enumerate(replays):
            pos = r.positions(t if timetable is None else timetable.schedule_time(k, t))
            e, n = frame.to_enu(pos[:, 1], pos[:, 0])
            out[k, :, 0], out[k, :, 1] = e, n
        return out

    return xy_at


def plan_fleet(geo: GeoMission, fleet_key: FleetKey, system_ids, *,
               min_separation_m: float | None = None,
               limits: Limits = DEFAULT_LIMITS) -> FleetPlan:
    """The fleet of ``len(system_ids)`` vehicles on ``geo``'s route (module docstring).
    Raises MissionInputError for bad input, InfeasibleMissionError (KeyDoesNotFitError
    when another fleet key may fit) for a route the fleet cannot fly, SeparationError for
    two vehicles that would come too close; the message says where and when."""
    ids = check_system_ids(system_ids)
    n = len(ids)
    doc = route_document(geo)
    if fleet_key.mission is not None and (fleet_key.mission_digest != mission_digest(doc)
                                          or fleet_key.vehicles != n):
        raise MissionInputError(
            f"this fleet key was planned for {fleet_key.vehicles} vehicle(s) on another "
            "route or with other parameters; one fleet key serves one fleet: plan without "
            "--key for a new one")
    if min_separation_m is not None and not min_separation_m > 0:
        raise MissionInputError(f"--min-separation must be positive, got {min_separation_m:g}")
    length_m = route_length_m(geo)
    starts = vehicle_missions(geo, equal_phases(1))  # vehicle 0, from the first vertex
    p = geo.params
    if p.alpha_m is not None:  # the fit is known before any planning
        sep, rule = _separation(min_separation_m, p.acceptance_radius_m, float(p.alpha_m))
        _check_fit(n, length_m, sep, rule)
    first = plan_new_mission(starts[0].geo, source=fleet_key.vehicle_key(0).entropy(),
                             limits=limits)
    resolved = first.geo.params
    assert resolved.alpha_m is not None and resolved.tmax_s is not None
    sep, rule = _separation(min_separation_m, resolved.acceptance_radius_m,
                            float(resolved.alpha_m))
    _check_fit(n, length_m, sep, rule)
    local, frame = localized_for_plan(geo)
    lap_s = _duration_s(first) / resolved.laps  # vehicle 0's lap as flown
    xy0 = schedules_xy([first], frame)
    phases = time_phases(closed_route(local), lambda t: xy0(t)[0], lap_s, n)
    starts = vehicle_missions(geo, phases)
    planned = [first]
    for st in starts[1:]:
        vgeo = replace(st.geo, params=replace(st.geo.params, alpha_m=resolved.alpha_m,
                                              tmax_s=resolved.tmax_s, speed_mps=None))
        planned.append(_plan_lasting(vgeo, fleet_key.vehicle_key(st.slot).entropy(),
                                     _duration_s(first), limits))
    vehicles = []
    for st, pl, sysid in zip(starts, planned, ids):
        key, _ = bind_key(fleet_key.vehicle_key(st.slot), pl)
        vehicles.append(FleetVehicle(st.slot, sysid, st.phase, st.offset_m, key, pl))
    timetable = fleet_timetable(planned, frame, closed_route(local),
                                [round(st.offset_m, 3) for st in starts],  # as recorded
                                float(resolved.tmax_s))
    # on the timetable a vehicle flies its schedule up to ``cap`` times as fast
    v_max = max(vehicle_limits(pl.geo.params).max_speed_mps for pl in planned) * \
        max(1.0, timetable.speed_range()[1])
    end_s = max(float(t[-1]) for t in timetable.knots_t_s)
    approach = closest_approach(schedules_xy(planned, frame, timetable), 0.0, end_s, v_max,
                                sep, dt_s=SAMPLE_STEP_S)
    fleet = FleetPlan(geo, fleet_key.bound(doc, n), tuple(vehicles), frame, length_m,
                      float(resolved.tmax_s), sep, rule, approach, v_max, timetable)
    if not approach.keeps(sep):
        raise SeparationError(conflict_message(fleet))
    return fleet


def fleet_timetable(planned: list[PlannedMission], frame: LocalFrame, route_xy: np.ndarray,
                    offsets_m, lap_s: float) -> Timetable:
    """The fleet timetable of the vehicles' missions ``planned`` (slot order) starting at
    arc ``offsets_m`` of the closed route ``route_xy`` (spacing.arc_timetable), within the
    speed reserve of the vehicle that has least of it, each lap ``lap_s``. A pure function of the plans, so the
    command post, which re-plans each vehicle from its key, gets the planner's."""
    ratio = min(vehicle_limits(pl.geo.params).max_speed_mps / pl.plan.speed_mps
                for pl in planned)
    own = [schedules_xy([pl], frame) for pl in planned]
    return arc_timetable(route_xy, [lambda u, f=f: f(u)[0] for f in own], offsets_m,
                         [_duration_s(pl) for pl in planned], planned[0].geo.params.laps,
                         lap_s, ratio)


def _plan_lasting(geo: GeoMission, source, target_s: float, limits: Limits) -> PlannedMission:
    """``geo`` planned with its t_max adjusted so that its schedule lasts ``target_s``
    (vehicle 0's), to within DURATION_TOLERANCE_S where the kinematics allow.

    Each key's mission is flown in its own time (the vehicle turns for each waypoint within
    the acceptance radius, which cuts more of one zig-zag than of another), so vehicles of
    one fleet planned at one t_max finish seconds apart and their spacing drifts lap by
    lap (campus, 6 laps: up to 11 s). The vehicle's own t_max is the one knob that needs no
    new key recipe: it is a mission parameter its key records, so its replay is the plan's.
    A few steps of t_max <- t_max * target / duration (the schedule is nearly
    proportional to it; the zig-zag's sample count moves in steps, so the best is kept)."""
    p = geo.params
    assert p.tmax_s is not None
    best = plan_new_mission(geo, source=source, limits=limits)
    if best.track is None:  # a constant-speed schedule lasts laps x t_max already
        return best
    tmax = float(p.tmax_s)
    for _ in range(DURATION_STEPS):
        err = _duration_s(best) - target_s
        if abs(err) <= DURATION_TOLERANCE_S:
            break
        tmax = round(tmax * target_s / (target_s + err), 3)
        try:
            trial = plan_new_mission(replace(geo, params=replace(p, tmax_s=tmax)),
                                     source=source, limits=limits)
        except InfeasibleMissionError:
            break  # faster than this key may fly: keep the closest that fits
        if abs(_duration_s(trial) - target_s) < abs(err):
            best = trial
    return best


def route_document(geo: GeoMission) -> dict:
    """The route's mission document a fleet key is bound to: as given, its size left out
    (the fleet key records N itself)."""
    return mission_document(replace(geo, params=replace(geo.params, vehicles=None)))


def fleet_from_key(fleet_key: FleetKey, system_ids,
                   min_separation_m: float | None = None) -> FleetPlan:
    """The fleet re-planned from its fleet key alone (what the command post does): the
    key's route, its N vehicles with ``system_ids`` and the minimum separation it was
    planned with (both from the fleet file, which the fleet key authenticates)."""
    geo = key_mission(fleet_key.mission, "fleet key",
                      "this fleet key has planned no fleet yet: run "
                      "`protean-mav plan MISSION --vehicles N --key FLEET_KEY`")
    return plan_fleet(geo, fleet_key, system_ids, min_separation_m=min_separation_m)


def conflict_message(fleet: FleetPlan) -> str:
    a = fleet.approach
    va, vb = (fleet.vehicles[k] for k in a.pair)
    lon, lat = fleet.frame.to_lonlat(np.array([a.xy_m[0]]), np.array([a.xy_m[1]]))
    return (f"vehicles {va.system_id} and {vb.system_id} would come {a.distance_m:.2f} m apart "
            f"{a.t_s:.1f} s after the start, at {float(lat[0]):.6f}, {float(lon[0]):.6f} "
            f"(E {a.xy_m[0]:.1f} m, N {a.xy_m[1]:.1f} m of the route's frame); the minimum "
            f"separation is {fleet.min_separation_m:.2f} m ({fleet.separation_rule}): fly "
            "fewer vehicles, or a route whose parts run farther apart, or give a smaller "
            "--min-separation")


def _separation(given: float | None, radius_m: float, alpha_m: float) -> tuple[float, str]:
    if given is not None:
        return float(given), "given"
    return default_min_separation_m(radius_m, alpha_m)


def _check_fit(n: int, length_m: float, sep: float, rule: str) -> None:
    spacing = length_m / n
    if spacing < sep:
        most = max(1, math.floor(length_m / sep))
        raise MissionInputError(
            f"{n} vehicles do not fit on this route: at equal phase they are "
            f"{spacing:.1f} m of route apart, under the minimum separation {sep:.2f} m "
            f"({rule}); at most {most} fit on its {length_m:.1f} m")


def _duration_s(planned: PlannedMission) -> float:
    return float(planned.track.duration_s if planned.track is not None
                 else planned.plan.duration_s)

"""A mission's parameters resolved before it is planned (what ``plan`` and ``replay`` share).

Every choice the schedule depends on is made here - t_max from a speed (eq. 9), the speed
reserve, the vehicle's limits, the timing - and recorded in the parameters, so that the key
records *resolved* parameters and replay never has to guess.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import MissionInputError
from ..mission.spec import GeoMission, LocalMission, MissionParams
from ..sim.kinematics import VehicleLimits
from .planner import polyline_length


def resolve_tmax(local: LocalMission) -> float:
    p = local.params
    route = closed_route(local)
    if p.tmax_s is not None:
        return float(p.tmax_s)
    if p.speed_mps is not None:
        return polyline_length(route) / float(p.speed_mps)  # eq. (9) solved for t_max
    raise MissionInputError("give the mission's tmax_s (time per lap) or speed_mps")


def closed_route(local: LocalMission) -> np.ndarray:
    r = np.asarray(local.route_xy, dtype=float)
    if local.closed and not np.array_equal(r[0], r[-1]):
        r = np.vstack([r, r[:1]])
    return r


def cruise_limit_mps(params: MissionParams) -> float | None:
    """The fastest cruise speed a plan may ask for: max_speed_mps less the speed reserve."""
    if params.max_speed_mps is None:
        return None
    return params.max_speed_mps * (1.0 - (params.speed_reserve_pct or 0.0) / 100.0)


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

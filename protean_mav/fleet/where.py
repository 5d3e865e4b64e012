"""Where every vehicle of a fleet is at a mission time, from the fleet key alone (the
command post's question), before or after a vehicle drops out (protean_mav.fleet.drop).
Pure: keys in, positions out.
"""

from __future__ import annotations

from ..errors import MissionInputError
from ..planning.parameters import vehicle_limits
from ..planning.replay import Replay
from .drop import Respacing, respace
from .plan import FleetPlan

__all__ = ["fleet_positions", "fleet_respacing", "parse_drop"]


def parse_drop(text: str, system_ids: list[int]) -> tuple[int, float]:
    """``SYSID@SECONDS`` -> (slot, drop time); one sentence when it does not parse."""
    try:
        sysid_s, at_s = text.split("@")
        sysid, at = int(sysid_s), float(at_s)
    except ValueError:
        raise MissionInputError(f"--drop takes SYSID@SECONDS, e.g. 2@700, got {text!r}") from None
    if sysid not in system_ids:
        raise MissionInputError(f"--drop: no vehicle {sysid} in this fleet "
                                f"({', '.join(map(str, system_ids))})")
    return system_ids.index(sysid), at


def fleet_respacing(planned: list, lap_s: float, slot: int, drop_s: float) -> Respacing:
    """The fleet's re-spacing after ``slot`` drops at mission time ``drop_s``: the rule of
    protean_mav.fleet.drop with the fleet's speed reserve (its least top speed over cruise
    speed), what the time-keeper flies and allies replay alike. ``planned``: every
    vehicle's PlannedMission in slot order."""
    ratio = min(vehicle_limits(p.geo.params).max_speed_mps / p.plan.speed_mps for p in planned)
    return respace(len(planned), slot, drop_s, lap_s, ratio)


def fleet_positions(fleet: FleetPlan, t_s: float,
                    dropped: tuple[int, float] | None = None) -> list[dict]:
    """Per vehicle of ``fleet`` (re-planned from its fleet key: ``fleet.checks``): system
    id, lat, lon (None once dropped) and the time on its own schedule it is at (the fleet
    timetable's at ``t_s``, or at the re-spaced fleet time after a drop)."""
    rule = None
    if dropped is not None:
        rule = fleet_respacing([v.planned for v in fleet.vehicles], fleet.lap_s, *dropped)
    rows: list[dict] = []
    for v in fleet.vehicles:
        if rule is not None and v.slot == rule.dropped_slot and t_s >= rule.drop_s:
            rows.append({"system_id": v.system_id, "lat": None, "lon": None,
                         "schedule_s": None})
            continue
        fleet_t = t_s if rule is None or v.slot == rule.dropped_slot else \
            rule.schedule_time(v.slot, t_s)
        at = float(fleet.schedule_time(v.slot, fleet_t))
        lat, lon, _ = Replay(v.planned).position_at(at)
        rows.append({"system_id": v.system_id, "lat": lat, "lon": lon, "schedule_s": at})
    return rows

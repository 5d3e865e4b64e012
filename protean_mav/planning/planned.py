"""A planned mission - what planning a GeoMission returns - and the mission items it becomes.

    GeoMission --localize--> LocalMission --plan_local--> Plan --back-project--> lon/lat
        --> mission items (+ fence): ``mission_items``; as ArduPilot stores them (home as
        item 0): ``uploaded_items``
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mission.frame import LocalFrame
from ..mission.item_builder import build_fence_items, build_mission_items
from ..mission.items import home_item, with_home_item
from ..mission.spec import GeoMission, LocalMission
from ..sim.simulate import Track
from .planner import Plan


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


def uploaded_items(planned: PlannedMission) -> list:
    """The mission as an ArduPilot-flavour autopilot stores it: home as item 0."""

    items, _ = mission_items(planned)
    return with_home_item(items, home_item(planned.home_lonlat, 0.0))


def item_count(planned: PlannedMission, home_item: bool = True) -> int:
    """Mission items the autopilot must store (ArduPilot also stores home as item 0)."""
    return len(mission_items(planned)[0]) + (1 if home_item else 0)

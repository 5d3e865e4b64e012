"""A planned mission - what planning a GeoMission returns - and the mission items it becomes.

    GeoMission --localize--> LocalMission --plan_local--> Plan --back-project--> lon/lat
        --> mission items (+ fence): ``mission_items``; as ArduPilot stores them (home as
        item 0): ``uploaded_items``; where each part sits: ``PlannedMission.layout``
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..mission.frame import LocalFrame
from ..mission.item_builder import build_fence_items, build_mission_items, patrol_layout
from ..mission.items import MissionItem, home_item, with_home_item
from ..mission.layout import MissionLayout
from ..mission.spec import GeoMission, LocalMission
from ..sim.closed_form import PiecewiseTrack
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
    # the mission flown with the vehicle's limits (stepped, or per segment: key version 3)
    track: Track | PiecewiseTrack | None = None
    # keyed timing (key-format version 5): the speed of every segment of plan.path, whose
    # t_s it gives; None: the whole patrol at plan.speed_mps
    segment_speeds_mps: np.ndarray | None = None

    @property
    def speed_changes(self) -> list[tuple[int, float]]:
        """(waypoint k, speed m/s) of every DO_CHANGE_SPEED between waypoints: where the
        segment into waypoint k has another speed than the one before (keyed timing)."""
        sp = self.segment_speeds_mps
        if sp is None:
            return []
        prev = np.concatenate([[self.plan.speed_mps], sp[:-1]])
        return [(k + 1, float(sp[k])) for k in np.flatnonzero(sp != prev).tolist()]

    @property
    def home_lonlat(self) -> tuple[float, float]:
        return self.geo.home_lonlat or self.geo.patrol_lonlat[0]

    @cached_property
    def layout(self) -> MissionLayout:
        """Where home (when stored), the take-off, the speed item, the patrol waypoints and
        the closing RTL sit in this mission's items, and how many fence items it has."""
        return patrol_layout(self.geo.params.vehicle, len(self.plan.path),
                             fence_items=len(fence_items(self)),
                             speed_before=[k for k, _ in self.speed_changes])

    @property
    def waypoint_t_s(self) -> np.ndarray:
        """When each waypoint of ``plan.path`` is due on the key's schedule: the plan's
        constant-speed times, or when the kinematic track reaches it."""
        if self.track is None:
            return self.plan.t_s
        uploaded = self.layout.stored(home_is_item0=True)  # as the track flew it
        reached = {e.seq: e.t_s for e in self.track.events if e.how == "reached"}
        t, last = [], 0.0
        for k in range(len(self.plan.path)):
            last = reached.get(uploaded.waypoint_seq(k), last)
            t.append(last)
        return np.array(t)


#: The last planned mission's items, by what they are made of (``mission_items``).
_last_items: list = [None, None]


def mission_items(planned: PlannedMission) -> tuple[list[MissionItem], list[MissionItem]]:
    """(mission items, fence items) of a planned mission, laid out as ``planned.layout``.

    The kinematic schedule flies these items and the mission files are written from them:
    the last mission's items are kept (by the identity of the objects they are made of,
    which ``replace(planned, track=...)`` keeps; items are frozen, the lists are copies),
    so a 6,000-waypoint lap builds them once per `plan`, not twice."""
    made_of = (planned.geo, planned.lonlat, planned.altitude_m, planned.plan.speed_mps)
    last = _last_items[0]
    if last is not None and all(a is b for a, b in zip(last, made_of)):
        items, fence = _last_items[1]
        return list(items), list(fence)
    items, fence = _mission_items(planned)
    _last_items[:] = [made_of, (items, fence)]
    return list(items), list(fence)


def _mission_items(planned: PlannedMission) -> tuple[list[MissionItem], list[MissionItem]]:
    p = planned.geo.params
    items = build_mission_items(
        planned.lonlat,
        altitude_m=planned.altitude_m,
        vehicle=p.vehicle,
        speed_mps=planned.plan.speed_mps,
        acceptance_radius_m=p.acceptance_radius_m,
        home_lonlat=planned.home_lonlat,
        speed_changes=planned.speed_changes,
    )
    return items, fence_items(planned)


def fence_items(planned: PlannedMission) -> list[MissionItem]:
    """The geofence: the boundary included, every known obstacle excluded."""
    boundary = None
    if planned.geo.boundary is not None:
        boundary = list(planned.geo.boundary.geometry.exterior.coords)
    obstacles = [list(ob.geometry.exterior.coords) for ob in planned.geo.obstacles if ob.known]
    return build_fence_items(boundary, obstacles)


def uploaded_items(planned: PlannedMission) -> list[MissionItem]:
    """The mission as an ArduPilot-flavour autopilot stores it: home as item 0."""

    items, _ = mission_items(planned)
    return with_home_item(items, home_item(planned.home_lonlat, 0.0))


def item_count(planned: PlannedMission, home_item: bool = True) -> int:
    """Mission items the autopilot must store (ArduPilot also stores home as item 0)."""
    return planned.layout.stored(home_is_item0=home_item).items

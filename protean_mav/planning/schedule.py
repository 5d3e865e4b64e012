"""The kinematic schedule: when each waypoint is due for a vehicle with the mission's limits.

The mission as uploaded is flown from rest at home by the SITL's own follower and
kinematics (protean_mav.sim) at the SITL's physics step; the times it reaches the waypoints
are the key's timetable (``PlannedMission.waypoint_t_s``). How it is computed is part of
the key's recipe (protean_mav.planning.key):

- key-format versions 1 and 2: the follower stepped 50 times a simulated second
  (``sim.simulate_items``), as those keys always were: O(steps), about 1,000x real time;
- version 3: a rover's schedule is the same discrete system solved per segment
  (``sim.closed_form.schedule_rover``: straight runs in closed form, turns as arcs), the same
  reach steps as the stepped follower, O(phases + turning steps); a copter's (and any
  mission the closed form does not cover) is still stepped.
"""

from __future__ import annotations

import math

from ..chaos import NEWEST_KEY_VERSION
from ..errors import InfeasibleMissionError
from ..mission.frame import LocalFrame
from ..mission.items import home_item
from ..sim.closed_form import PiecewiseTrack, schedule_rover_fields
from ..sim.simulate import Track, simulate_items
from ..sim.targets import target_fields
from .parameters import vehicle_limits
from .planned import PlannedMission, mission_items, uploaded_items

#: Physics step of the kinematic schedule; the SITL runs the same step.
KINEMATIC_DT_S = 0.02


def kinematic_track(planned: PlannedMission,
                    key_version: int = NEWEST_KEY_VERSION) -> Track | PiecewiseTrack:
    """Fly the mission as uploaded from rest at home, by the recipe of ``key_version``:
    the schedule a real vehicle with these limits keeps."""
    p = planned.geo.params
    limits = vehicle_limits(p)
    frame = LocalFrame(*planned.home_lonlat)
    tmax_s = 20.0 * planned.plan.duration_s + 600.0
    track: Track | PiecewiseTrack | None = None
    if key_version >= 3:
        # the items as uploaded (``uploaded_items``: home as item 0, the rest renumbered
        # from 1), without building the renumbered copies: seq is the index
        items, _ = mission_items(planned)
        track = schedule_rover_fields(
            target_fields([home_item(planned.home_lonlat, 0.0), *items], frame, renumber=True),
            limits, KINEMATIC_DT_S,
            acceptance_radius_m=p.acceptance_radius_m, cruise_speed_mps=planned.plan.speed_mps,
            max_steps=int(math.ceil(tmax_s / KINEMATIC_DT_S)),
        )
    if track is None:
        track = simulate_items(
            uploaded_items(planned),
            limits,
            KINEMATIC_DT_S,
            frame=frame,
            acceptance_radius_m=p.acceptance_radius_m,
            cruise_speed_mps=planned.plan.speed_mps,
            tmax_s=tmax_s,
        )
    if not track.finished:
        raise InfeasibleMissionError(
            "the simulated vehicle did not finish the mission with the given limits; "
            "check max_accel_mps2 / max_yaw_rate_dps"
        )
    return track

"""The kinematic schedule: when each waypoint is due for a vehicle with the mission's limits.

The mission is flown as uploaded with ``protean_mav.sim`` (the SITL's own follower and
kinematics, at the SITL's physics step) from rest at home; the times it reaches the
waypoints are the key's timetable (``PlannedMission.waypoint_t_s``).
"""

from __future__ import annotations

from ..errors import InfeasibleMissionError
from ..mission.frame import LocalFrame
from ..sim.simulate import simulate_items
from .parameters import vehicle_limits
from .planned import PlannedMission, uploaded_items

#: Physics step of the kinematic schedule; the SITL runs the same step.
KINEMATIC_DT_S = 0.02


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

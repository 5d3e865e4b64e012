"""Simulated vehicles, pure and deterministic (no network, no clock).

- ``kinematics``: rover (unicycle) and copter (3-D point mass) with speed, acceleration and
  yaw-rate limits;
- ``follower``: the AUTO mode that flies MAVLink mission items and reports items reached;
- ``navigation``: the ``Navigator`` seam for obstacle avoidance (``StraightLine`` default);
- ``simulate``: ``simulate_items``, the offline flight the ally replay reuses.

The live SITL stand-in (``protean_mav.sitl``) runs the very same follower.
"""

from .follower import MissionFollower, Mover, ReachedEvent
from .kinematics import COPTER, ROVER, VehicleLimits, VehicleState
from .navigation import Navigator, StraightLine
from .simulate import Track, simulate_items
from .targets import Target, targets_from_items, targets_from_xy

__all__ = [
    "COPTER", "ROVER", "MissionFollower", "Mover", "Navigator", "ReachedEvent", "StraightLine",
    "Target", "Track", "VehicleLimits", "VehicleState", "simulate_items", "targets_from_items",
    "targets_from_xy",
]

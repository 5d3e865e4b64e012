"""protean-sitl's configuration: what a vehicle is started with, and its mode tables.

``SitlConfig`` holds everything ``protean-sitl``'s options set (validated in one place);
``world_navigator`` builds the obstacle-avoiding navigator of ``--world``, ``world_reference_xy``
the mission's reference points there (Sec. 4's time rule never gives them up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from protean_mav.errors import MissionInputError
from protean_mav.mavlink.firmware import FirmwareVersion, copter_loses_takeoff_speed
from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.geojson import load_mission
from protean_mav.sim.kinematics import COPTER, ROVER
from protean_mav.sim.navigation import Navigator
from protean_mav.sim.sensor import RangeSensor
from protean_mav.sim.tangentbug import TangentBug
from protean_mav.sim.world import Obstacle, World

# ArduPilot custom modes
ROVER_MODES = {"MANUAL": 0, "HOLD": 4, "AUTO": 10, "RTL": 11, "GUIDED": 15}
COPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "RTL": 6, "LAND": 9}


@dataclass
class SitlConfig:
    connect: str = "udpin:127.0.0.1:14560"
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)  # lat, lon, alt AMSL
    vehicle: str = ROVER
    speedup: float = 1.0  # simulated seconds per wall second; 0 = as fast as possible
    physics_hz: float = 50.0
    telemetry_hz: float = 10.0  # position/attitude streams
    capacity: int = 1000  # items per plan (mission, fence, rally)
    sysid: int = 1
    compid: int = 1
    track_path: str | None = None
    signing_key: bytes | None = None
    loss: float = 0.0
    latency_ms: float = 0.0
    duplicate: float = 0.0
    baud: int = 0
    seed: int = 0
    navigator: Navigator | None = None
    # --world: the route's reference points (ENU, around home); every other waypoint is an
    # additional one, given up when late (sim.late_rule, the paper's Sec. 4). None: no rule.
    reference_xy: np.ndarray | None = None
    disturbance: object | None = None  # protean_mav.sim.disturbance.Disturbance
    ftp: bool = True  # serve @MISSION/@FENCE/@RALLY over MAVLink FTP (--no-ftp: False)
    #: --copter-version: the ArduCopter release modelled and reported (AUTOPILOT_VERSION);
    #: None: 4.5's behaviour, reported as protean-sitl's own version
    copter_version: str | None = None

    @property
    def firmware(self) -> FirmwareVersion | None:
        """The --copter-version as a FirmwareVersion, or None."""
        return None if self.copter_version is None else FirmwareVersion.parse(self.copter_version)

    @property
    def takeoff_drops_speed(self) -> bool:
        """ArduCopter 4.2-4.4: the DO_CHANGE_SPEED after NAV_TAKEOFF is lost (follower.py)."""
        fw = self.firmware
        return fw is not None and copter_loses_takeoff_speed(fw)

    def validate(self) -> None:
        if self.vehicle not in (ROVER, COPTER):
            raise MissionInputError(f"--vehicle must be rover or copter, got {self.vehicle!r}")
        lat, lon, alt = self.home
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
            raise MissionInputError(f"--home {lat},{lon},{alt} is not a valid LAT,LON,ALT")
        if not (math.isfinite(self.speedup) and self.speedup >= 0):
            raise MissionInputError("--speedup must be >= 0 (0 runs as fast as possible)")
        if not (self.physics_hz > 0 and self.telemetry_hz > 0):
            raise MissionInputError("physics and telemetry rates must be positive")
        if not 1 <= self.capacity <= 65535:
            raise MissionInputError("--capacity must be between 1 and 65535 items")
        if not (1 <= self.sysid <= 255 and 0 <= self.compid <= 255):
            raise MissionInputError("--sysid must be between 1 and 255")
        if self.copter_version is not None:
            if self.vehicle != COPTER:
                raise MissionInputError("--copter-version needs --vehicle copter")
            try:
                FirmwareVersion.parse(self.copter_version)
            except ValueError as exc:
                raise MissionInputError(f"--copter-version: {exc}") from None



def _world_mission(mission_path, frame: LocalFrame):
    geo = load_mission(mission_path)
    if not geo.obstacles:
        raise MissionInputError(f"--world {mission_path}: the mission has no obstacle")

    def enu(lonlat):
        return np.column_stack(frame.to_enu(lonlat[:, 0], lonlat[:, 1]))

    return geo, enu


def world_reference_xy(mission_path, frame: LocalFrame) -> np.ndarray:
    """``--world``: the reference points of the mission file's route in the SITL's ``frame``
    (ENU metres): its vertices and the points where it crosses a danger zone's border (the
    planner splits the route there, ``planning.planner``); the key does not move them."""
    geo, enu = _world_mission(mission_path, frame)
    route = shapely.LineString(enu(np.asarray(geo.patrol_lonlat, dtype=float)))
    pts = [np.asarray(route.coords, dtype=float)[:, :2]]
    for zone in geo.danger:
        cut = route.intersection(shapely.transform(zone.geometry, enu).boundary)
        pts.extend(np.asarray(g.coords, dtype=float)[:, :2] for g in getattr(cut, "geoms", [cut])
                   if not g.is_empty)
    return np.vstack(pts)


def world_navigator(mission_path, frame: LocalFrame, sensor_range_m: float = 0.5):
    """``--world``: TangentBug with a ``sensor_range_m`` range sensor against every obstacle
    (known and unknown) of a mission file, projected into the SITL's local ``frame``."""
    geo, enu = _world_mission(mission_path, frame)
    world = World(Obstacle(o.name, shapely.transform(o.geometry, enu), o.known)
                  for o in geo.obstacles)
    try:
        return TangentBug(RangeSensor(world, radius_m=sensor_range_m))
    except ValueError as exc:  # a sensor range TangentBug cannot work with
        raise MissionInputError(f"--sensor-range-m {sensor_range_m:g}: {exc}") from None


"""What the vehicle is right now (``VehicleState``) and what it was built as (``VehicleSetup``).

One ``VehicleState`` per vehicle, created by ``Vehicle`` and handed to every service. Each
attribute has one owner - the one service that writes it (``owner`` in its field metadata:
the module name under ``protean_mav.sitl``); every other service only reads it.
tests/test_architecture.py checks the code against the declared owners, so a second writer
fails the suite instead of racing the first.

    attribute          owner       meaning
    sim_t, steps       flight      simulated seconds since boot, physics steps taken
    armed, custom_mode flight      arming state and the ArduPilot custom flight mode
    mission_current    mission     the mission item being flown (MISSION_CURRENT.seq)
    mission_state      mission     MissionState (MISSION_CURRENT.mission_state)
    utc_at_boot_s      clock       host UTC when the loop started (the simulated GPS clock)

The body the physics moves (``body``: a ``protean_mav.sim`` Mover, limits and kinematic
state) is flight control's; the mission follower steers that same body in AUTO, as the
offline ``simulate_items`` does, so both fly the same code.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import IntEnum

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mission.frame import LocalFrame
from protean_mav.sim.follower import Mover
from protean_mav.sim.kinematics import COPTER, ROVER

from .config import COPTER_MODES, ROVER_MODES, SitlConfig


class MissionState(IntEnum):
    """MAVLink's MISSION_STATE (common.xml), as MISSION_CURRENT reports it."""

    UNKNOWN = M.MISSION_STATE_UNKNOWN
    NO_MISSION = M.MISSION_STATE_NO_MISSION
    NOT_STARTED = M.MISSION_STATE_NOT_STARTED
    ACTIVE = M.MISSION_STATE_ACTIVE
    PAUSED = M.MISSION_STATE_PAUSED
    COMPLETE = M.MISSION_STATE_COMPLETE


def _owned(owner: str, default):
    return field(default=default, metadata={"owner": owner})


@dataclass
class VehicleState:
    """The vehicle's changing state; each attribute written by its ``owner`` service only."""

    body: Mover = field(metadata={"owner": "vehicle"})  # assigned once; moved by the physics
    custom_mode: int = _owned("flight", 0)
    sim_t: float = _owned("flight", 0.0)
    steps: int = _owned("flight", 0)
    armed: bool = _owned("flight", False)
    mission_current: int = _owned("mission", 0)
    mission_state: MissionState = _owned("mission", MissionState.NO_MISSION)
    utc_at_boot_s: float | None = _owned("clock", None)


def owners() -> dict[str, str]:
    """attribute -> the module (under protean_mav.sitl) of the service that writes it."""
    return {f.name: f.metadata["owner"] for f in fields(VehicleState)}


@dataclass(frozen=True)
class VehicleSetup:
    """What the vehicle was built as; fixed for its life (read by every service)."""

    config: SitlConfig
    kind: str  # ROVER or COPTER
    modes: dict[str, int]  # mode name -> ArduPilot custom mode
    mode_names: dict[int, str]
    home_lat: float
    home_lon: float
    home_alt: float  # metres AMSL
    frame: LocalFrame  # ENU metres around home
    dt_s: float  # one physics step, simulated seconds

    @classmethod
    def of(cls, config: SitlConfig) -> VehicleSetup:
        modes = COPTER_MODES if config.vehicle == COPTER else ROVER_MODES
        lat, lon, alt = (float(v) for v in config.home)
        return cls(config, config.vehicle, modes, {v: k for k, v in modes.items()},
                   lat, lon, alt, LocalFrame(lon, lat), 1.0 / config.physics_hz)

    @property
    def is_copter(self) -> bool:
        return self.kind == COPTER

    @property
    def initial_mode(self) -> int:
        return self.modes["HOLD" if self.kind == ROVER else "STABILIZE"]

    def mode_name(self, custom_mode: int) -> str:
        return self.mode_names.get(custom_mode, "")

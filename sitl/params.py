"""The SITL's parameter set: a few real ArduPilot-named parameters that drive the simulation.

Every parameter is a REAL32 (MAV_PARAM_TYPE_REAL32); changing one changes the simulated
vehicle at once (limits, acceptance radius, cruise speed). Names and units follow ArduPilot:
Rover speaks metres, Copter's WPNAV_* speak centimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protean_mav.sim.kinematics import VehicleLimits

# The limits' defaults are ArduPilot's (VehicleLimits.default cites the sources), the same
# the planner assumes for a mission that gives none.
_ROVER = VehicleLimits.default("rover")
_COPTER = VehicleLimits.default("copter")

MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    lo: float
    hi: float
    doc: str


ROVER_PARAMS = (
    ParamSpec("WP_RADIUS", 2.0, 0.05, 100.0, "waypoint acceptance radius (m)"),
    ParamSpec("WP_SPEED", 5.0, 0.1, 50.0, "cruise speed in AUTO (m/s)"),
    ParamSpec("SIM_SPEED_MAX", 5.0, 0.1, 50.0, "vehicle's top speed (m/s)"),
    ParamSpec("ATC_ACCEL_MAX", _ROVER.max_accel_mps2, 0.05, 50.0,
              "max acceleration and braking (m/s/s)"),
    ParamSpec("ATC_STR_RAT_MAX", _ROVER.max_yaw_rate_dps, 1.0, 1000.0, "max yaw rate (deg/s)"),
)

COPTER_PARAMS = (
    ParamSpec("WPNAV_RADIUS", 200.0, 5.0, 10000.0, "waypoint acceptance radius (cm)"),
    ParamSpec("WPNAV_SPEED", 1000.0, 10.0, 5000.0, "cruise speed in AUTO (cm/s)"),
    ParamSpec("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "max climb rate (cm/s)"),
    ParamSpec("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "max descent rate (cm/s)"),
    ParamSpec("WPNAV_ACCEL", 100.0 * _COPTER.max_accel_mps2, 50.0, 1000.0,
              "max horizontal acceleration (cm/s/s)"),
    ParamSpec("WPNAV_ACCEL_Z", 200.0, 50.0, 1000.0, "max vertical acceleration (cm/s/s)"),
    ParamSpec("SIM_SPEED_MAX", _COPTER.max_speed_mps, 0.1, 50.0, "vehicle's top speed (m/s)"),
)

COMMON_PARAMS = (
    ParamSpec("SYSID_THISMAV", 1.0, 1.0, 255.0, "MAVLink system id (read at start)"),
    ParamSpec("SIM_SPEEDUP", 1.0, 0.0, 1000.0, "simulated time per wall time (read only)"),
)


class ParamTable:
    """Ordered name -> value, with bounds; ``set`` returns whether the value was taken."""

    def __init__(self, specs):
        self.specs = list(specs)
        self._index = {s.name: i for i, s in enumerate(self.specs)}
        self.values = {s.name: float(s.default) for s in self.specs}
        self.readonly = {"SIM_SPEEDUP", "SYSID_THISMAV"}

    def __len__(self) -> int:
        return len(self.specs)

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self._index[name]

    def name_at(self, i: int) -> str | None:
        return self.specs[i].name if 0 <= i < len(self.specs) else None

    def set(self, name: str, value: float, *, force: bool = False) -> bool:
        if name not in self._index or (name in self.readonly and not force):
            return False
        spec = self.specs[self._index[name]]
        if not math.isfinite(value) or not spec.lo <= value <= spec.hi:
            return False
        self.values[name] = float(value)
        return True


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


class ParamsRoom:
    """The parameter protocol (PARAM_REQUEST_LIST / _READ, PARAM_SET -> PARAM_VALUE) over
    ``self.params``; a change takes effect at once. One part of ``SitlVehicle``."""

    def _send_param(self, name: str) -> None:
        self.mav.param_value_send(name.encode("ascii"), self.params[name],
                                  MAV_PARAM_TYPE_REAL32, len(self.params),
                                  self.params.index(name))

    def _h_param_request_list(self, msg) -> None:
        if self._for_me(msg):
            for spec in self.params.specs:
                self._send_param(spec.name)

    def _h_param_request_read(self, msg) -> None:
        if not self._for_me(msg):
            return
        if msg.param_index >= 0:
            name = self.params.name_at(msg.param_index)
        else:
            name = _param_name(msg.param_id)
        if name is not None and name in self.params:
            self._send_param(name)

    def _h_param_set(self, msg) -> None:
        if not self._for_me(msg):
            return
        name = _param_name(msg.param_id)
        if name not in self.params:
            self._statustext(4, f"Unknown parameter {name[:30]}")
            return
        if self.params.set(name, float(msg.param_value)):
            self.mover.limits = self._limits()
            for f in (self.follower, self.mode_follower):
                if f is not None:
                    f.acceptance_radius_m = self.acceptance_radius_m
                    f.set_speed(self.cruise_mps)
        self._send_param(name)  # the value now in force (unchanged if refused)

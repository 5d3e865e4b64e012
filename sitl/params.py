"""The SITL's parameter set: a few real ArduPilot-named parameters that drive the simulation.

Every parameter is a REAL32 (MAV_PARAM_TYPE_REAL32); changing one changes the simulated
vehicle at once (limits, acceptance radius, cruise speed). Names and units follow ArduPilot:
Rover speaks metres, Copter's WPNAV_* speak centimetres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.sim.kinematics import COPTER, ROVER, VehicleLimits

from .outbox import SEVERITY_WARNING, ForMe, Send, say

# The limits' defaults are ArduPilot's (VehicleLimits.default cites the sources), the same
# the planner assumes for a mission that gives none.
_ROVER = VehicleLimits.default("rover")
_COPTER = VehicleLimits.default("copter")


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
    ParamSpec("RTL_SPEED", 0.0, 0.0, 2000.0, "RTL's speed (cm/s); 0: WPNAV_SPEED"),
)

COMMON_PARAMS = (
    ParamSpec("SYSID_THISMAV", 1.0, 1.0, 255.0, "MAVLink system id (read at start)"),
    ParamSpec("SIM_SPEEDUP", 1.0, 0.0, 1000.0, "simulated time per wall time (read only)"),
)


def param_table(kind: str) -> ParamTable:
    """A vehicle's parameters, with their defaults."""
    return ParamTable((COPTER_PARAMS if kind == COPTER else ROVER_PARAMS) + COMMON_PARAMS)


class ParamTable:
    """Ordered name -> value, with bounds; ``set`` returns whether the value was taken."""

    def __init__(self, specs) -> None:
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


class ParamService:
    """The parameter protocol (PARAM_REQUEST_LIST / _READ, PARAM_SET -> PARAM_VALUE) over
    its ``table``. A value a ground station sets takes effect at once: ``on_changed`` (flight
    control's) is called after every accepted PARAM_SET."""

    def __init__(self, table: ParamTable, *, send: Send, for_me: ForMe,
                 on_changed: Callable[[], None] | None = None):
        self.table = table
        self._send = send
        self._for_me = for_me
        self.on_changed = on_changed

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        return {"PARAM_REQUEST_LIST": self._request_list,
                "PARAM_REQUEST_READ": self._request_read,
                "PARAM_SET": self._set}

    def _send_param(self, name: str) -> None:
        t = self.table
        self._send(M.MAVLink_param_value_message(name.encode("ascii"), t[name],
                                                 M.MAV_PARAM_TYPE_REAL32, len(t),
                                                 t.index(name)))

    def _request_list(self, msg) -> None:
        if self._for_me(msg):
            for spec in self.table.specs:
                self._send_param(spec.name)

    def _request_read(self, msg) -> None:
        if not self._for_me(msg):
            return
        name: str | None
        if msg.param_index >= 0:
            name = self.table.name_at(msg.param_index)
        else:
            name = _param_name(msg.param_id)
        if name is not None and name in self.table:
            self._send_param(name)

    def _set(self, msg) -> None:
        if not self._for_me(msg):
            return
        name = _param_name(msg.param_id)
        if name not in self.table:
            say(self._send, SEVERITY_WARNING, f"Unknown parameter {name[:30]}")
            return
        if self.table.set(name, float(msg.param_value)) and self.on_changed is not None:
            self.on_changed()
        self._send_param(name)  # the value now in force (unchanged if refused)


# -- what the parameters mean for the flight (read by flight control and the mission) --------
def vehicle_limits(table: ParamTable, kind: str) -> VehicleLimits:
    """The body's limits from the parameters now in force."""
    p = table
    if kind == COPTER:
        return VehicleLimits(
            kind=COPTER, max_speed_mps=p["SIM_SPEED_MAX"],
            max_accel_mps2=p["WPNAV_ACCEL"] / 100.0,
            max_climb_mps=p["WPNAV_SPEED_UP"] / 100.0,
            max_descent_mps=p["WPNAV_SPEED_DN"] / 100.0,
            max_vert_accel_mps2=p["WPNAV_ACCEL_Z"] / 100.0,
        )
    return VehicleLimits(kind=ROVER, max_speed_mps=p["SIM_SPEED_MAX"],
                         max_accel_mps2=p["ATC_ACCEL_MAX"],
                         max_yaw_rate_dps=p["ATC_STR_RAT_MAX"])


def acceptance_radius_m(table: ParamTable, kind: str) -> float:
    """WPNAV_RADIUS (cm) on a copter, WP_RADIUS (m) on a rover."""
    return table["WPNAV_RADIUS"] / 100.0 if kind == COPTER else table["WP_RADIUS"]


def cruise_mps(table: ParamTable, kind: str) -> float:
    """WPNAV_SPEED (cm/s) on a copter, WP_SPEED (m/s) on a rover."""
    return table["WPNAV_SPEED"] / 100.0 if kind == COPTER else table["WP_SPEED"]


def rtl_mps(table: ParamTable, kind: str) -> float:
    """A copter's RTL speed: RTL_SPEED (cm/s), 0 meaning WPNAV_SPEED (ArduCopter's
    ``ModeRTL::init``: ``wp_and_spline_init(g.rtl_speed_cms)``); a rover's cruise speed."""
    if kind == COPTER and table["RTL_SPEED"] > 0:
        return table["RTL_SPEED"] / 100.0
    return cruise_mps(table, kind)

"""The vehicle's GPS clock: what SYSTEM_TIME says.

ArduPilot keeps the GPS time in its RTC; under its SITL that time is the host's UTC when the
simulation began plus simulated time since boot (``libraries/SITL/SIM_GPS.cpp``,
``simulation_timeval``), so it runs ``speedup`` times as fast as the host's clock. This
service does the same: it owns ``VehicleState.utc_at_boot_s`` (set once, when the loop
starts) and builds SYSTEM_TIME from it and the simulated time (flight control's). Telemetry
sends it on its stream and on request (MAV_CMD_REQUEST_MESSAGE), as every other message.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from .state import VehicleState


class GpsClock:
    """The simulated GPS time of one vehicle."""

    def __init__(self, state: VehicleState, *, utc: Callable[[], float] = time.time):
        self.state = state
        self._utc = utc  # the host's UTC (UNIX s)

    def start(self) -> None:
        """The loop starts: GPS time counts from the host's UTC now, less the simulated
        time already flown (a vehicle run again keeps its clock)."""
        st = self.state
        if st.utc_at_boot_s is None:
            st.utc_at_boot_s = self._utc() - st.sim_t

    def utc_s(self) -> float | None:
        """The simulated GPS time (UNIX s); None before the loop started (no GPS fix yet)."""
        st = self.state
        return None if st.utc_at_boot_s is None else st.utc_at_boot_s + st.sim_t

    def system_time_message(self) -> Any:
        """SYSTEM_TIME: GPS time in microseconds (0 before it is known, as MAVLink says for
        a vehicle without one) and the time since boot."""
        utc = self.utc_s()
        st = self.state
        return M.MAVLink_system_time_message(0 if utc is None else int(round(utc * 1e6)),
                                             int(st.sim_t * 1000) & 0xFFFFFFFF)

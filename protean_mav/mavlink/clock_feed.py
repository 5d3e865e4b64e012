"""The vehicle's clock on a link: what feeds ``protean_mav.planning.vehicle_clock.VehicleClock``.

Every message of the vehicle that carries ``time_boot_ms`` (and SYSTEM_TIME's GPS time) goes
to the clock with the ground station's receive time. Without waiting for anything it asks
the vehicle once for SYSTEM_TIME (MAV_CMD_REQUEST_MESSAGE; ArduPilot also streams it in its
EXTRA3 group) and for ``SIM_SPEEDUP`` (PARAM_REQUEST_READ; a simulator's clock rate), each
re-asked twice ``RETRY_S`` apart; a vehicle that never answers the parameter is taken to run
at real time (rate 1). Used by ``watch``, ``serve``'s readers and ``keep-time``.

``ground_clock`` is the ground station's clock (``time.time``); tests give a wrong one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as M

from ..planning.vehicle_clock import VehicleClock

RATE_PARAM = "SIM_SPEEDUP"
RETRY_S = 0.5  # ground-station seconds between two requests
TRIES = 3


class ClockFeed:
    def __init__(self, mav, system_id: int, component_id: int, clock: VehicleClock, *,
                 ground_clock: Callable[[], float] = time.time, on_note=None):
        self.mav = mav  # pymavlink's MAVLink object of the link (``link.mav``); None: no link
        self.system_id, self.component_id = system_id, component_id
        self.clock = clock
        self.ground_clock = ground_clock
        self.on_note = on_note  # f(line): the skew report, once
        self._param_tries = 0 if clock.rate is None else TRIES
        self._time_tries = 0
        self._heard_time = False
        self._next_s = 0.0

    def poll(self) -> None:
        """Send the requests that are due (call from the link loop; never blocks)."""
        now = time.monotonic()
        if self.mav is None or now < self._next_s:
            return
        self._next_s = now + RETRY_S
        if self._param_tries < TRIES:
            self._param_tries += 1
            self.mav.param_request_read_send(self.system_id, self.component_id,
                                             RATE_PARAM.encode(), -1)
        elif self.clock.rate is None:
            self.clock.set_rate(1.0)  # no SIM_SPEEDUP: a vehicle on real time
        if not self._heard_time and self._time_tries < TRIES:
            self._time_tries += 1
            self.mav.command_long_send(self.system_id, self.component_id,
                                       M.MAV_CMD_REQUEST_MESSAGE, 0,
                                       M.MAVLINK_MSG_ID_SYSTEM_TIME, 0, 0, 0, 0, 0, 0)
        self._note()

    def feed(self, msg) -> None:
        """One message from the link (any sender: others are ignored)."""
        if msg.get_srcSystem() != self.system_id:
            return
        kind = msg.get_type()
        if kind == "PARAM_VALUE":
            name = msg.param_id
            name = name.decode("ascii", "replace") if isinstance(name, bytes) else name
            if name.rstrip("\x00") == RATE_PARAM:
                self.clock.set_rate(float(msg.param_value))
                self._param_tries = TRIES
            return
        if kind == "SYSTEM_TIME":
            self._heard_time = True
        self.clock.observe_message(msg, self.ground_clock())
        self._note()

    def _note(self) -> None:
        line = self.clock.skew_report()
        if line is not None and self.on_note is not None:
            self.on_note(line)


class StartStamps:
    """Link listener for ``upload --start``: the vehicle's stamps around the moment its
    mission began, in the order the messages arrived (a reader may get a datagram's
    messages after they were parsed, so this is decided here, not by the reader).

    That moment is the first of: a MISSION_CURRENT saying the mission is active (after the
    AUTO mode was acknowledged: protean-sitl starts a mission when armed in AUTO, a command
    before MISSION_START, and says so), or the acceptance of MISSION_START (a vehicle that
    waits for it, as ArduPilot Copter does: ArduCopter/GCS_Mavlink.cpp, MAV_CMD_MISSION_START)."""

    def __init__(self, system_id: int):
        self.system_id = system_id
        self.last_boot_ms: int | None = None
        self.gps_offset_ms: int | None = None
        self.before_ms: int | None = None
        self.after_ms: int | None = None
        self.mode_acked = False
        self.started = False
        self.started_by: str | None = None  # what marked the start
        self.heard_time = False  # a SYSTEM_TIME (with or without GPS time) came

    @property
    def done(self) -> bool:
        return self.started and self.after_ms is not None

    def _mark(self, by: str) -> None:
        self.started, self.started_by, self.before_ms = True, by, self.last_boot_ms

    def __call__(self, msg) -> None:
        if msg.get_srcSystem() != self.system_id:
            return
        kind = msg.get_type()
        if kind == "COMMAND_ACK" and msg.result == M.MAV_RESULT_ACCEPTED:
            if msg.command == M.MAV_CMD_DO_SET_MODE:
                self.mode_acked = True
            elif msg.command == M.MAV_CMD_MISSION_START and not self.started:
                self._mark("MISSION_START acknowledged")
            return
        if kind == "MISSION_CURRENT":
            if self.mode_acked and not self.started and \
                    getattr(msg, "mission_state", 0) == M.MISSION_STATE_ACTIVE:
                self._mark("mission active (MISSION_CURRENT)")
            return
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is None:
            return
        if kind == "SYSTEM_TIME":
            self.heard_time = True
            if msg.time_unix_usec:
                self.gps_offset_ms = int(msg.time_unix_usec) // 1000 - int(boot_ms)
        if self.started and self.after_ms is None:
            self.after_ms = int(boot_ms)
        elif not self.started:
            self.last_boot_ms = int(boot_ms)

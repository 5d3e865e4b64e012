"""Commands: COMMAND_LONG / COMMAND_INT (arm, mode, mission start, take-off, speed, reposition,
message requests and intervals), each answered with a COMMAND_ACK the way ArduPilot
answers it.

The command service routes; the services do: flight control arms, switches modes and
flies targets, the mission service moves the current item, telemetry sends and paces
messages. It owns only its counters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from .flight import FORCE_DISARM, FlightControl
from .mission import MissionService
from .outbox import ForMe, Send
from .telemetry import Telemetry


class CommandService:
    """COMMAND_LONG / COMMAND_INT for one vehicle."""

    def __init__(self, flight: FlightControl, mission: MissionService, telemetry: Telemetry,
                 *, send: Send, for_me: ForMe):
        self.flight = flight
        self.mission = mission
        self.telemetry = telemetry
        self._send = send
        self._for_me = for_me
        self.counters = {"commands": 0, "unsupported_commands": 0}

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        return {"COMMAND_LONG": self._h_command_long, "COMMAND_INT": self._h_command_int}

    def _h_command_long(self, msg) -> None:
        if not self._for_me(msg):
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(msg, msg.command, p, None)

    def _h_command_int(self, msg) -> None:
        if not self._for_me(msg):
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        self._command(msg, msg.command, p, msg.frame)

    def _command(self, msg, cmd: int, p: Sequence[float], frame: int | None) -> None:
        self.counters["commands"] += 1
        r = self._result(cmd, p, frame)
        if r == M.MAV_RESULT_UNSUPPORTED:
            self.counters["unsupported_commands"] += 1
        self._send(M.MAVLink_command_ack_message(cmd, r, 0, 0, msg.get_srcSystem(),
                                                 msg.get_srcComponent()))

    def _result(self, cmd: int, p: Sequence[float], frame: int | None) -> int:
        A, D, U = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
        flight, modes = self.flight, self.flight.setup.modes
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                flight.arm()
                return A
            if flight.airborne and int(p[1]) != FORCE_DISARM:
                return D
            flight.disarm("commanded")
            return A
        if cmd == M.MAV_CMD_DO_SET_MODE:
            return A if flight.set_mode(int(p[1])) else D
        if cmd == M.MAV_CMD_MISSION_START:
            n = len(self.mission.mission)
            # ArduPilot refuses a first or last item (GCS_MAVLink_Copter/Rover/Plane.cpp:
            # "first-item/last item not supported"; NaN is not zero either)
            if not (p[0] == 0.0 and p[1] == 0.0) or n < 2:
                return D
            # AUTO starts the mission from its current item (item 1 after an upload) and a
            # mission already running goes on where it is: ArduPilot restarts none
            # (ArduCopter/GCS_Mavlink.cpp, handle_MAV_CMD_MISSION_START, start_or_resume only
            # when the mission is not MISSION_RUNNING; Rover's set_mode to the mode it is in
            # does nothing). A rover armed in AUTO is running before upload --start's
            # MISSION_START arrives; moving it back to the first item made it fly that gap
            # twice (at 40x a 0.1 s wall gap: flown 209 s of a 199 s timetable, median 10 m).
            flight.set_mode(modes["AUTO"])
            return A
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            return flight.takeoff(p[6])
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:  # param1 speed type, param2 m/s
            return flight.change_speed(p[0], p[1])
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = int(p[0]) if math.isfinite(p[0]) else -1
            return A if self.mission.set_current(seq) else D
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return A if flight.set_mode(modes["RTL"]) else D
        if cmd == M.MAV_CMD_NAV_LAND and flight.setup.is_copter:
            return A if flight.set_mode(modes["LAND"]) else D
        if cmd == M.MAV_CMD_DO_REPOSITION:
            return flight.reposition(p, frame)
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            return A if self.telemetry.send_requested(mid) else D
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.telemetry.send_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            return A
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self.telemetry.send_message(M.MAVLINK_MSG_ID_HOME_POSITION)
            return A
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.telemetry.set_interval(int(p[0]) if math.isfinite(p[0]) else -1, p[1])
        return U

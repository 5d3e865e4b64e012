"""Start a mission: mode AUTO, arm, MAV_CMD_MISSION_START, each confirmed by COMMAND_ACK.

Commands follow mavlink.io "Command Protocol": COMMAND_LONG is re-sent with an increasing
``confirmation`` field until a COMMAND_ACK for that command arrives; MAV_RESULT_IN_PROGRESS
extends the wait, TEMPORARILY_REJECTED is retried a few times, DENIED / UNSUPPORTED /
FAILED end with a sentence. The moment the vehicle acknowledges MISSION_START is the
mission's start time that ally replay (``protean_mav.planning.replay``) needs; a vehicle that
starts its mission when armed in AUTO (protean-sitl does) says so with
MISSION_CURRENT a command earlier (``clock_feed.StartStamps``). The start is taken on the
vehicle's clock (``vehicle_clock.vehicle_start``: its stamps just before and after that
moment, and its GPS time from SYSTEM_TIME), so that a command round trip on a busy ground
station, multiplied by a simulator's speed-up, cannot shift the timetable; the ground
station's clock at the acknowledgement is recorded beside it.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import LinkError
from ..fileio import write_atomic
from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_CMD_NAV_TAKEOFF, NAV_COMMANDS_WITH_POSITION
from ..mission.start_time import (
    START_FILE_FORMAT,
    START_FILE_NAME,
    START_UTC,
    START_VEHICLE_BOOT,
    START_VEHICLE_GPS,
    MissionStart,
    iso_utc,
)
from ..planning.vehicle_clock import vehicle_start
from .autopilot import Vehicle
from .clock_feed import StartStamps
from .link import Link

MAV_CMD_DO_SET_MODE = M.MAV_CMD_DO_SET_MODE
MAV_CMD_MISSION_START = M.MAV_CMD_MISSION_START
MAV_CMD_COMPONENT_ARM_DISARM = M.MAV_CMD_COMPONENT_ARM_DISARM

MAV_RESULT_ACCEPTED = M.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = M.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = M.MAV_RESULT_FAILED
MAV_RESULT_IN_PROGRESS = M.MAV_RESULT_IN_PROGRESS

_RESULT_WORDS = {
    MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected it",
    MAV_RESULT_DENIED: "denied it",
    MAV_RESULT_UNSUPPORTED: "does not support it",
    MAV_RESULT_FAILED: "tried and failed",
}


@dataclass(frozen=True)
class CommandAck:
    command: int
    result: int
    at_unix_s: float  # wall-clock time the ACK was received


#: Re-sends of a command before "no COMMAND_ACK". One try is an exchange (the command up,
#: its ACK down): at 30 % loss each way 51 % of them fail, and with 5 re-sends one command
#: in 57 lost all six: the MISSION_START of `patrol --slots 10` at 30 % loss (BENCHMARKS.md
#: "patrol-radio"), after the vehicle had taken it and was flying the ring; the patrol
#: ended without start.json, so nothing could resume it. 0.51^11: 6 in 10,000. A start's
#: commands are safe to repeat (mode, arm, MISSION_START: ArduPilot restarts no mission
#: already running; see ``_result`` in sitl/commands.py).
COMMAND_RETRIES = 10


def command_long(
    link: Link,
    vehicle: Vehicle,
    command: int,
    params: Sequence[float],
    *,
    what: str,
    deadline: float,
    step_timeout_s: float = 1.0,
    retries: int = COMMAND_RETRIES,
    stamped: bool = False,
) -> CommandAck:
    """Send COMMAND_LONG until acknowledged; LinkError with a sentence unless ACCEPTED.
    ``stamped``: each send is framed by two requests for SYSTEM_TIME, so that the vehicle
    stamps its clock right before and right after it handles the command (it answers in
    order; ``clock_feed.StartStamps`` reads the two stamps)."""
    p = list(params) + [0.0] * (7 - len(params))
    confirmation = 0
    rejected = 0
    while True:
        if confirmation > retries:
            raise LinkError(f"{what}: no COMMAND_ACK from {vehicle.describe()} after "
                            f"{retries + 1} tries")
        if time.monotonic() >= deadline:
            raise LinkError(f"{what}: timed out waiting for the vehicle's COMMAND_ACK")
        if stamped:
            _request_system_time(link, vehicle)
        link.mav.command_long_send(vehicle.system_id, vehicle.component_id, command,
                                   confirmation, *p)
        if stamped:
            _request_system_time(link, vehicle)
        step_deadline = min(deadline, time.monotonic() + step_timeout_s)
        ack = None
        while ack is None:
            msg = link.recv(step_deadline)
            if msg is None:
                break
            if (msg.get_type() == "COMMAND_ACK" and msg.command == command
                    and msg.get_srcSystem() == vehicle.system_id
                    and getattr(msg, "target_system", 0) in (0, link.source_system)):
                if msg.result == MAV_RESULT_IN_PROGRESS:
                    step_deadline = min(deadline, time.monotonic() + 5 * step_timeout_s)
                    continue
                ack = msg
        if ack is None:
            confirmation += 1
            continue
        if ack.result == MAV_RESULT_ACCEPTED:
            return CommandAck(command, ack.result, time.time())
        if ack.result == MAV_RESULT_TEMPORARILY_REJECTED and rejected < 3:
            rejected += 1
            # The vehicle asked us to try again; give it a moment via the ack timeout.
            wait_until = min(deadline, time.monotonic() + 0.5)
            while link.recv(wait_until) is not None:
                pass
            continue
        words = _RESULT_WORDS.get(ack.result, f"answered with MAV_RESULT {ack.result}")
        raise LinkError(f"{what}: {vehicle.describe()} {words}")


def _request_system_time(link: Link, vehicle: Vehicle) -> None:
    """MAV_CMD_REQUEST_MESSAGE(SYSTEM_TIME), not awaited (its COMMAND_ACK is ignored)."""
    link.request_message(vehicle.system_id, vehicle.component_id, M.MAVLINK_MSG_ID_SYSTEM_TIME)


def set_mode_auto(link: Link, vehicle: Vehicle, *, deadline: float) -> CommandAck:
    base, main, sub = vehicle.auto_mode()
    return command_long(link, vehicle, MAV_CMD_DO_SET_MODE, [base, main, sub],
                        what="switching to AUTO mode", deadline=deadline)


def arm(link: Link, vehicle: Vehicle, *, deadline: float, stamped: bool = False
        ) -> CommandAck:
    return command_long(link, vehicle, MAV_CMD_COMPONENT_ARM_DISARM, [1.0],
                        what="arming", deadline=deadline, stamped=stamped)


def mission_start(
    link: Link, vehicle: Vehicle, *, first_item: int, last_item: int, deadline: float,
    stamped: bool = False,
) -> CommandAck:
    return command_long(link, vehicle, MAV_CMD_MISSION_START,
                        [float(first_item), float(last_item)],
                        what="starting the mission", deadline=deadline, stamped=stamped)


def takeoff(link: Link, vehicle: Vehicle, *, altitude_m: float, deadline: float) -> CommandAck:
    """MAV_CMD_NAV_TAKEOFF as a command (GUIDED flights; missions carry their own)."""
    nan = float("nan")
    return command_long(link, vehicle, MAV_CMD_NAV_TAKEOFF,
                        [0.0, 0.0, 0.0, nan, nan, nan, float(altitude_m)],
                        what="taking off", deadline=deadline)


def check_startable(items: Sequence[MissionItem], vehicle: Vehicle) -> None:
    """Refuse to start a copter mission whose first position item is not NAV_TAKEOFF."""
    if not items:
        raise LinkError("the mission is empty; nothing to start")
    if vehicle.is_copter:
        start = vehicle.layout_of(len(items)).first_item
        nav = [it for it in items[start:] if it.command in NAV_COMMANDS_WITH_POSITION]
        if not nav or nav[0].command != MAV_CMD_NAV_TAKEOFF:
            raise LinkError(
                f"{vehicle.describe()}: the mission does not begin with NAV_TAKEOFF; "
                f"refusing to arm and start a copter (plan it with --vehicle copter)"
            )


STAMP_WAIT_S = 2.0  # how long to wait after the start for the vehicle's next stamps


@dataclass(frozen=True)
class StartRecord:
    started_utc: datetime  # the ground station's clock when MISSION_START was acknowledged
    mode_ack: CommandAck
    arm_ack: CommandAck
    start_ack: CommandAck
    vehicle_start: MissionStart | None = None  # the same moment on the vehicle's clock

    @property
    def start(self) -> MissionStart:
        """The start on the vehicle's clock when known, else the ground station's UTC."""
        return self.vehicle_start or MissionStart(self.started_utc, START_UTC)

    @property
    def started_iso(self) -> str:
        return self.start.iso


def start_mission(
    link: Link, vehicle: Vehicle, items: Sequence[MissionItem], *, deadline: float,
    log=None,
) -> StartRecord:
    """AUTO → arm → MISSION_START; the start time is when MISSION_START was acknowledged,
    on the vehicle's clock when it stamps its telemetry (``StartRecord.vehicle_start``)."""
    check_startable(items, vehicle)
    layout = vehicle.layout_of(len(items))
    stamps = StartStamps(vehicle.system_id)
    link.listeners.append(stamps)
    try:
        # arming (in AUTO) or MISSION_START starts the mission: both are stamped
        mode_ack = set_mode_auto(link, vehicle, deadline=deadline)
        if log:
            log("mode AUTO acknowledged")
        arm_ack = arm(link, vehicle, deadline=deadline, stamped=True)
        if log:
            log("armed")
        # ArduPilot (Copter, Rover, Plane: GCS_MAVLink_*.cpp, MAV_CMD_MISSION_START) refuses
        # any first or last item but 0 ("first-item/last item not supported") and starts
        # the mission from its current item, which an upload leaves at the first one; PX4
        # takes the first item to fly (Commander.cpp, VEHICLE_CMD_MISSION_START)
        first, last = ((0, 0) if vehicle.is_ardupilot
                       else (layout.first_item, layout.last_item))
        start_ack = mission_start(link, vehicle, first_item=first, last_item=last,
                                  deadline=deadline, stamped=True)
        until = min(deadline, time.monotonic() + STAMP_WAIT_S)
        while not (stamps.done and stamps.heard_time) and link.recv(until) is not None:
            pass
    finally:
        link.listeners.remove(stamps)
    started = datetime.fromtimestamp(start_ack.at_unix_s, tz=UTC)
    on_vehicle = vehicle_start(stamps.before_ms, stamps.after_ms, stamps.gps_offset_ms, started)
    return StartRecord(
        started_utc=started, mode_ack=mode_ack, arm_ack=arm_ack, start_ack=start_ack,
        vehicle_start=on_vehicle if on_vehicle.clock != START_UTC else None,
    )




_CLOCK_WORDS = {
    START_UTC: "ground station UTC",
    START_VEHICLE_GPS: "the vehicle's GPS time (SYSTEM_TIME; its boot clock in start_time_boot_ms)",
    START_VEHICLE_BOOT: "the vehicle's boot clock (start_time_boot_ms; start_utc is the ground "
                    "station's UTC)",
}


def write_start_file(source, vehicle: Vehicle, record: StartRecord, n_items: int):
    """Write OUTDIR/start.json (not secret) atomically; returns its path.

    The key file is never touched: ally replay reads ``start_utc`` from here.
    """


    start = record.start
    doc = {
        "format": START_FILE_FORMAT,
        "version": 2,
        "start_utc": start.iso,
        "start_unix_s": round(start.unix_s, 6),
        "start_clock": start.clock,
        "clock": _CLOCK_WORDS[start.clock] + (
            " when the vehicle acknowledged MAV_CMD_MISSION_START" if start.clock == START_UTC
            else " when the mission started (the vehicle said it active or acknowledged "
                 "MAV_CMD_MISSION_START)"),
        **({} if start.boot_ms is None else {"start_time_boot_ms": start.boot_ms}),
        "ground_station_utc": iso_utc(record.started_utc),
        "mission_file": Path(source.path).name,
        "mission_items": n_items,
        "first_item": vehicle.layout_of(n_items).first_item,
        "vehicle": {
            "system_id": vehicle.system_id,
            "component_id": vehicle.component_id,
            "autopilot": vehicle.flavour,
            "type": vehicle.type_name,
        },
    }
    path = Path(source.outdir) / START_FILE_NAME
    write_atomic(path, json.dumps(doc, indent=2) + "\n")
    return path

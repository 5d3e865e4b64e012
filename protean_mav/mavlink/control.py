"""Start a mission: mode AUTO, arm, MAV_CMD_MISSION_START, each confirmed by COMMAND_ACK.

Commands follow mavlink.io "Command Protocol": COMMAND_LONG is re-sent with an increasing
``confirmation`` field until a COMMAND_ACK for that command arrives; MAV_RESULT_IN_PROGRESS
extends the wait, TEMPORARILY_REJECTED is retried a few times, DENIED / UNSUPPORTED /
FAILED end with a sentence. The moment the vehicle acknowledges MISSION_START is the
mission's start time that ally replay (``protean_mav.planning.replay``) needs.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from ..errors import LinkError
from ..fileio import write_atomic
from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_CMD_NAV_TAKEOFF, NAV_COMMANDS_WITH_POSITION
from ..mission.start_time import START_FILE_FORMAT, START_FILE_NAME
from .autopilot import Vehicle
from .link import Link

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_NAV_TAKEOFF_CMD = MAV_CMD_NAV_TAKEOFF
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5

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


def command_long(
    link: Link,
    vehicle: Vehicle,
    command: int,
    params: Sequence[float],
    *,
    what: str,
    deadline: float,
    step_timeout_s: float = 1.0,
    retries: int = 5,
) -> CommandAck:
    """Send COMMAND_LONG until acknowledged; LinkError with a sentence unless ACCEPTED."""
    p = list(params) + [0.0] * (7 - len(params))
    confirmation = 0
    rejected = 0
    while True:
        if confirmation > retries:
            raise LinkError(f"{what}: no COMMAND_ACK from {vehicle.describe()} after "
                            f"{retries + 1} tries")
        if time.monotonic() >= deadline:
            raise LinkError(f"{what}: timed out waiting for the vehicle's COMMAND_ACK")
        link.mav.command_long_send(vehicle.system_id, vehicle.component_id, command,
                                   confirmation, *p)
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


def set_mode_auto(link: Link, vehicle: Vehicle, *, deadline: float) -> CommandAck:
    base, main, sub = vehicle.auto_mode()
    return command_long(link, vehicle, MAV_CMD_DO_SET_MODE, [base, main, sub],
                        what="switching to AUTO mode", deadline=deadline)


def arm(link: Link, vehicle: Vehicle, *, deadline: float) -> CommandAck:
    return command_long(link, vehicle, MAV_CMD_COMPONENT_ARM_DISARM, [1.0],
                        what="arming", deadline=deadline)


def mission_start(
    link: Link, vehicle: Vehicle, *, first_item: int, last_item: int, deadline: float
) -> CommandAck:
    return command_long(link, vehicle, MAV_CMD_MISSION_START,
                        [float(first_item), float(last_item)],
                        what="starting the mission", deadline=deadline)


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
        start = 1 if vehicle.home_is_item0 else 0
        nav = [it for it in items[start:] if it.command in NAV_COMMANDS_WITH_POSITION]
        if not nav or nav[0].command != MAV_CMD_NAV_TAKEOFF:
            raise LinkError(
                f"{vehicle.describe()}: the mission does not begin with NAV_TAKEOFF; "
                f"refusing to arm and start a copter (plan it with --vehicle copter)"
            )


@dataclass(frozen=True)
class StartRecord:
    started_utc: datetime
    mode_ack: CommandAck
    arm_ack: CommandAck
    start_ack: CommandAck

    @property
    def started_iso(self) -> str:
        return self.started_utc.isoformat(timespec="microseconds").replace("+00:00", "Z")


def start_mission(
    link: Link, vehicle: Vehicle, items: Sequence[MissionItem], *, deadline: float,
    log=None,
) -> StartRecord:
    """AUTO → arm → MISSION_START; the start time is when MISSION_START was acknowledged."""
    check_startable(items, vehicle)
    first = 1 if vehicle.home_is_item0 else 0
    mode_ack = set_mode_auto(link, vehicle, deadline=deadline)
    if log:
        log("mode AUTO acknowledged")
    arm_ack = arm(link, vehicle, deadline=deadline)
    if log:
        log("armed")
    start_ack = mission_start(link, vehicle, first_item=first, last_item=len(items) - 1,
                              deadline=deadline)
    return StartRecord(
        started_utc=datetime.fromtimestamp(start_ack.at_unix_s, tz=UTC),
        mode_ack=mode_ack, arm_ack=arm_ack, start_ack=start_ack,
    )




def write_start_file(source, vehicle: Vehicle, record: StartRecord, n_items: int):
    """Write OUTDIR/start.json (not secret) atomically; returns its path.

    The key file is never touched: ally replay reads ``start_utc`` from here.
    """


    doc = {
        "format": START_FILE_FORMAT,
        "version": 1,
        "start_utc": record.started_iso,
        "start_unix_s": round(record.start_ack.at_unix_s, 6),
        "clock": "ground station UTC when the vehicle acknowledged MAV_CMD_MISSION_START",
        "mission_file": Path(source.path).name,
        "mission_items": n_items,
        "first_item": 1 if vehicle.home_is_item0 else 0,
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

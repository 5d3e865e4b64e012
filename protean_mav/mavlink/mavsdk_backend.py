"""The ``--backend mavsdk`` uploader: MAVSDK's MissionRaw client (ground-station role).

Same interface and messages as ``upload.PymavlinkBackend``: connect → upload (mission,
fence) with progress → download for verify → start (Action.arm, MissionRaw.start_mission).
MAVSDK runs its own mission-transfer state machine (timeouts, retries); we wait on its
asynchronous callbacks against our own deadline and cancel the transfer when it passes.

Limits, said plainly: MAVSDK's Python API offers no MAVLink 2 signing, so this backend
refuses ``--signing-key``; and MAVSDK reports NO_SPACE as TOO_MANY_MISSION_ITEMS without
the vehicle's capacity, which this backend cannot probe (the pymavlink backend can).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from typing import Any

from mavsdk.component_type import ComponentType
from mavsdk.logging import log_subscribe
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.action.action import Action, ActionResult
from mavsdk.plugins.mission_raw.mission_raw import MissionItem as MI
from mavsdk.plugins.mission_raw.mission_raw import MissionPlan, MissionRaw, MissionRawResult

from ..errors import LinkError
from ..mission.items import MissionItem, compare_items
from ..mission.mavlink_enums import MAV_MISSION_TYPE_FENCE, TYPE_NAMES
from .autopilot import (
    GHOST_SYSTEM_IDS,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_GENERIC,
    MAV_AUTOPILOT_PX4,
    Vehicle,
)
from .control import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_MISSION_START,
    MAV_RESULT_ACCEPTED,
    CommandAck,
    StartRecord,
    check_startable,
)
from .link import parse_url
from .mission_protocol.client import Progress, UploadResult


class _MavsdkTimeout(Exception):
    """MAVSDK's transfer timed out (retried by the caller while the vehicle is heard)."""


_MAV_TYPE = {"FIXED_WING": 1, "MULTICOPTER": 2, "ROVER": 10, "SUBMARINE": 12}


def _sentence(result, what: str, vehicle: Vehicle | None, n: int) -> str:
    name = getattr(result, "name", str(result))
    who = vehicle.describe() if vehicle else "the vehicle"
    return {
        "TIMEOUT": f"{what}: no answer from {who} (MAVSDK timed out)"
                   f" — is the vehicle expecting signed MAVLink?",
        "TOO_MANY_MISSION_ITEMS": f"{what} failed: the vehicle has no room for {n} items "
                                  f"(MAVSDK does not say how many fit; "
                                  f"--backend pymavlink asks the vehicle)",
        "BUSY": f"{what} failed: the vehicle (or MAVSDK) is busy with another transfer",
        "DENIED": f"{what} failed: the vehicle refused it (MAV_MISSION_DENIED)",
        "UNSUPPORTED": f"{what} failed: the vehicle does not support a command or frame in it",
        "INVALID_ARGUMENT": f"{what} failed: the vehicle found an invalid parameter",
        "PROTOCOL_ERROR": f"{what} failed: mission protocol error (MAVSDK)",
        "INVALID_SEQUENCE": f"{what} failed: the vehicle received items out of sequence",
        "TRANSFER_CANCELLED": f"{what} cancelled",
        "NO_SYSTEM": f"{what}: the vehicle disappeared from the link",
        "CURRENT_INVALID": f"{what} failed: MAVSDK wants exactly one item marked current",
        "MISSION_TYPE_NOT_CONSISTENT": f"{what} failed: items of mixed mission types",
        "INT_MESSAGES_NOT_SUPPORTED": f"{what} failed: the vehicle does not speak "
                                      f"MISSION_ITEM_INT",
    }.get(name, f"{what} failed: MAVSDK result {name}")


class MavsdkBackend:
    """MAVSDK MissionRaw as the mission client; interface of ``PymavlinkBackend``."""

    name = "mavsdk"

    def __init__(self, url: str, *, baud: int | None = None, signing_key: bytes | None = None,
                 deadline: float, target_system: int | None = None):
        if signing_key is not None:
            raise LinkError("the mavsdk backend cannot sign MAVLink (MAVSDK's Python API has "
                            "no signing); use --backend pymavlink with --signing-key")

        log_subscribe(lambda *a: True)  # MAVSDK logs to stdout; keep our output clean
        self.endpoint = parse_url(url, baud)
        self.deadline = deadline
        self.target_system = target_system
        self.mavsdk = Mavsdk(
            Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        res = self.mavsdk.add_any_connection(self.endpoint.mavsdk_url())
        if int(res) != 0:  # ConnectionResult.SUCCESS
            self.mavsdk.destroy()
            raise LinkError(f"cannot open {self.endpoint}: MAVSDK {getattr(res, 'name', res)}")
        self.system: Any = None  # mavsdk.System (MAVSDK ships no type stubs)
        self.vehicle: Vehicle | None = None
        self.mission_raw: Any = None  # mavsdk MissionRaw plugin

    def _vehicle(self) -> Vehicle:
        if self.vehicle is None:
            raise LinkError("not connected to a vehicle (connect first)")
        return self.vehicle

    # -- discovery -----------------------------------------------------------------------
    def connect(self, heartbeat_timeout_s: float) -> Vehicle:

        until = min(self.deadline, time.monotonic() + heartbeat_timeout_s)
        first_seen: dict[int, float] = {}
        while time.monotonic() < until:
            for system in self.mavsdk.get_systems():
                sysid = system.get_system_id()
                if sysid in GHOST_SYSTEM_IDS or not system.has_autopilot():
                    continue
                if self.target_system is not None and sysid != self.target_system:
                    continue
                # MAVSDK lists a system as soon as any of its messages arrives and calls it
                # GENERIC until its heartbeat (1 Hz) has been parsed. The flavour decides
                # whether home is item 0, so give the heartbeat 1.5 s to arrive.
                first_seen.setdefault(sysid, time.monotonic())
                settled = time.monotonic() - first_seen[sysid] > 1.5
                if system.autopilot_type().name in ("UNKNOWN", "GENERIC") and not settled:
                    continue
                self.system = system
                break
            if self.system is not None:
                break
            time.sleep(0.02)  # MAVSDK offers no blocking "next system" call with a filter
        if self.system is None:
            raise LinkError(
                f"no heartbeat from an autopilot on {self.endpoint} within "
                f"{heartbeat_timeout_s:g} s; no answer — is the vehicle on, the address "
                f"right, and is it expecting signed MAVLink?")
        ap = self.system.autopilot_type().name
        vt = self.system.vehicle_type().name
        comps = self.system.component_ids() or [1]
        self.vehicle = Vehicle(
            system_id=self.system.get_system_id(),
            component_id=1 if 1 in comps else comps[0],
            autopilot={"ARDUPILOT": MAV_AUTOPILOT_ARDUPILOTMEGA, "PX4": MAV_AUTOPILOT_PX4}
            .get(ap, MAV_AUTOPILOT_GENERIC),
            vehicle_type=_MAV_TYPE.get(vt, 0),
        )
        self.mission_raw = MissionRaw(self.system)
        return self.vehicle

    # -- helpers -------------------------------------------------------------------------
    def _wait(self, start_async, what: str, cancel=None):
        """Run an async MAVSDK call; returns its callback args; LinkError at the deadline."""
        done = threading.Event()
        box: list = []

        def cb(*args):
            box.append(args)
            done.set()

        start_async(cb)
        if not done.wait(max(0.0, self.deadline - time.monotonic())):
            if cancel:
                cancel()
            who = self.vehicle.describe() if self.vehicle else "the vehicle"
            raise LinkError(f"{what}: no answer from {who} before the timeout (--timeout) — "
                            "is the vehicle expecting signed MAVLink?")
        return box[0]

    @staticmethod
    def _to_mavsdk(items):

        # MAVSDK refuses a plan in which no item (or more than one) is marked current
        # (CURRENT_INVALID); autopilots ignore the flag on upload, so mark item 0 when the
        # file marks none. ``current`` is not part of MissionItem.key().
        mark_first = sum(1 for it in items if it.current) != 1
        return [MI(it.seq, it.frame, it.command,
                   (1 if i == 0 else 0) if mark_first else it.current, it.autocontinue,
                   it.param1, it.param2, it.param3, it.param4, int(it.x), int(it.y),
                   float(it.z), it.mission_type) for i, it in enumerate(items)]

    @staticmethod
    def _from_mavsdk(m) -> MissionItem:
        return MissionItem(seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                           autocontinue=m.autocontinue, param1=m.param1, param2=m.param2,
                           param3=m.param3, param4=m.param4, x=m.x, y=m.y, z=m.z,
                           mission_type=m.mission_type)

    # -- transfer ------------------------------------------------------------------------
    def upload(self, items: Sequence[MissionItem], mission_type: int,
               progress: Progress | None = None) -> UploadResult:
        """Upload; MAVSDK's transfer gives up after a few silent steps (seen at 20 % loss),
        so a TIMEOUT while the vehicle is still heard is retried whole, up to 3 times."""
        t0 = time.monotonic()
        for attempt in range(4):
            try:
                res = self._upload_once(items, mission_type, progress)
                return UploadResult(res.count, time.monotonic() - t0, attempt)
            except _MavsdkTimeout as exc:
                if attempt == 3 or not self.system.is_connected():
                    raise LinkError(str(exc) + (f" (after {attempt + 1} attempts)"
                                                if attempt else "")) from None
        raise AssertionError("unreachable")

    def _upload_once(self, items, mission_type, progress=None) -> UploadResult:

        n = len(items)
        what = f"{TYPE_NAMES.get(mission_type, 'mission')} upload"
        raw = self._to_mavsdk(items)
        t0 = time.monotonic()
        mr = self.mission_raw
        if mission_type == MAV_MISSION_TYPE_FENCE:
            (result, _ud) = self._wait(lambda cb: mr.upload_geofence_async(raw, cb), what)
        else:
            done = threading.Event()
            box: list = []

            reached = [0]

            def cb(result, data, _ud):
                if result == MissionRawResult.NEXT:
                    p = data.progress
                    if p == p:  # not NaN
                        reached[0] = min(n, round(p * n))
                        if progress:
                            progress(reached[0], n)
                    return
                box.append(result)
                done.set()

            mr.upload_mission_with_progress_async(MissionPlan(raw), cb)
            if not done.wait(max(0.0, self.deadline - time.monotonic())):
                mr.cancel_mission_upload()
                if reached[0]:
                    raise LinkError(f"{what} stopped at item {reached[0]} of {n}: the "
                                    f"timeout ran out (link lost?); upload again")
                raise LinkError(f"{what}: no answer from {self._vehicle().describe()} before "
                                f"the timeout — is the vehicle expecting signed MAVLink?")
            result = box[0]
            if result == MissionRawResult.TIMEOUT and 0 < reached[0] < n:
                raise LinkError(f"{what} stopped at item {reached[0]} of {n}: the vehicle "
                                f"stopped answering (link lost?); upload again")
        if result == MissionRawResult.TIMEOUT:
            raise _MavsdkTimeout(_sentence(result, what, self.vehicle, n))
        if result != MissionRawResult.SUCCESS:
            raise LinkError(_sentence(result, what, self.vehicle, n))
        if progress:
            progress(n, n)
        return UploadResult(n, time.monotonic() - t0, 0)

    def download(self, mission_type: int, progress: Progress | None = None
                 ) -> list[MissionItem]:
        for attempt in range(4):
            try:
                return self._download_once(mission_type, progress)
            except _MavsdkTimeout as exc:
                if attempt == 3 or not self.system.is_connected():
                    raise LinkError(str(exc)) from None
        raise AssertionError("unreachable")

    def _download_once(self, mission_type, progress=None) -> list[MissionItem]:

        what = f"{TYPE_NAMES.get(mission_type, 'mission')} download"
        mr = self.mission_raw
        if mission_type == MAV_MISSION_TYPE_FENCE:
            result, data, _ud = self._wait(mr.download_geofence_async, what)
        else:
            result, data, _ud = self._wait(mr.download_mission_async, what,
                                           cancel=mr.cancel_mission_download)
        if result == MissionRawResult.TIMEOUT:
            raise _MavsdkTimeout(_sentence(result, what, self.vehicle, 0))
        if result != MissionRawResult.SUCCESS:
            raise LinkError(_sentence(result, what, self.vehicle, 0))
        items = [self._from_mavsdk(m) for m in data]
        if progress:
            progress(len(items), len(items))
        return items

    def start(self, items: Sequence[MissionItem], log: Callable[[str], None] | None = None
              ) -> StartRecord:

        check_startable(items, self._vehicle())
        action = Action(self.system)
        result, _ud = self._wait(action.arm_async, "arming")
        if result != ActionResult.SUCCESS:
            raise LinkError(f"arming: {self._vehicle().describe()} answered {result.name}")
        arm_ack = CommandAck(MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED, time.time())
        if log:
            log("armed")
        result, _ud = self._wait(self.mission_raw.start_mission_async, "starting the mission")
        if result != MissionRawResult.SUCCESS:
            raise LinkError(_sentence(result, "starting the mission", self.vehicle, 0))
        start_ack = CommandAck(MAV_CMD_MISSION_START, MAV_RESULT_ACCEPTED, time.time())
        return StartRecord(datetime.fromtimestamp(start_ack.at_unix_s, tz=UTC),
                           mode_ack=start_ack, arm_ack=arm_ack, start_ack=start_ack)

    def close(self) -> None:
        try:
            self.mavsdk.destroy()
        except Exception:  # noqa: BLE001 - teardown of a dead link must not raise
            pass


__all__ = ["MavsdkBackend", "compare_items"]

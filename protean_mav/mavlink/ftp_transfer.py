"""Missions over MAVLink FTP on a real link: the FtpClient state machine driven over a
pymavlink ``Link``, ArduPilot's @MISSION/@FENCE/@RALLY files, and the capability check.

``FtpLink`` moves payloads: our requests go out as FILE_TRANSFER_PROTOCOL to the vehicle,
the vehicle's answers addressed to us go into the client. Everything else on the link
(heartbeats, telemetry) is read and dropped, but it tells us the vehicle is still there.
"""

from __future__ import annotations

import errno
import time
from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import LinkError
from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_MISSION_TYPE_MISSION
from .autopilot import Vehicle
from .ftp import mission_dat as mf
from .ftp.client import FtpClient, FtpError
from .ftp.protocol import ERR_FILE_NOT_FOUND
from .link import Link


class FtpAdvert:
    """Does the vehicle advertise MAVLink FTP? MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION
    (asked again every 0.25 s: a lossy radio loses some asks and answers) and its
    MAV_PROTOCOL_CAPABILITY_FTP bit, driven beside other traffic on the same link
    (``poll``/``feed``), so the question costs no round trip of its own.

    ``verdict`` is None while unknown, then True or False: False when the answer lacks the
    bit or the vehicle refuses the request (COMMAND_ACK not accepted); ``expired`` once
    ``timeout_s`` passed without an answer. An answer to the first ask is a round-trip
    sample (Karn's rule), kept in ``rtt``."""

    def __init__(self, link: Link, vehicle: Vehicle, now: float, *, timeout_s: float = 3.0,
                 timer=None):
        self.link, self.vehicle = link, vehicle
        self.timer = timer  # a RoundTripTimer that takes the round-trip sample too
        self.end = now + timeout_s
        self.verdict: bool | None = None
        self.rtt: list[float] = []
        self._next_ask = now
        self._first_ask: float | None = None
        self._asks = 0

    def expired(self, now: float) -> bool:
        return self.verdict is None and now >= self.end

    def stop(self, heard_ftp: bool, now: float) -> bool:
        """Give up an FTP request made meanwhile? Yes when no FTP answer came and the
        vehicle said it has no FTP, or said nothing in ``timeout_s``."""
        return not heard_ftp and (self.verdict is False or self.expired(now))

    def wait(self, deadline: float) -> bool | None:
        """Ask until the verdict, ``timeout_s`` or ``deadline``; the verdict (None: none)."""
        now = time.monotonic()
        while self.verdict is None and not self.expired(now) and now < deadline:
            self.poll(now)
            due = self.next_due
            msg = self.link.recv(min(deadline, due if due is not None else now))
            now = time.monotonic()
            if msg is not None:
                self.feed(msg, now)
        return self.verdict

    @property
    def next_due(self) -> float | None:
        return None if self.verdict is not None else min(self._next_ask, self.end)

    def poll(self, now: float) -> None:
        if self.verdict is None and self._next_ask <= now < self.end:
            self.link.request_message(self.vehicle.system_id, self.vehicle.component_id,
                                      M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            self._first_ask = now if self._first_ask is None else self._first_ask
            self._asks += 1
            self._next_ask = now + 0.25

    def feed(self, msg, now: float) -> None:
        if self.verdict is not None or msg.get_srcSystem() != self.vehicle.system_id:
            return
        t = msg.get_type()
        if t == "AUTOPILOT_VERSION":
            if self._asks == 1 and self._first_ask is not None:
                self.rtt.append(now - self._first_ask)
                if self.timer is not None:
                    self.timer.sample(now - self._first_ask)
            self.verdict = bool(msg.capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP)
        elif (t == "COMMAND_ACK" and msg.command == M.MAV_CMD_REQUEST_MESSAGE
                and msg.result not in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS)
                and getattr(msg, "target_system", 0) in (0, self.link.source_system)):
            self.verdict = False


def advertises_ftp(link: Link, vehicle: Vehicle, *, deadline: float,
                   timeout_s: float = 3.0, rtt: list | None = None) -> bool:
    """``FtpAdvert`` on its own: True/False, False also when nothing comes within
    ``timeout_s``; the first ask's round trip is appended to ``rtt`` if given."""
    adv = FtpAdvert(link, vehicle, time.monotonic(), timeout_s=timeout_s)
    verdict = adv.wait(deadline)
    if rtt is not None:
        rtt.extend(adv.rtt)
    return bool(verdict)


class FtpLink:
    """One FtpClient over one link to one vehicle, bounded by ``deadline``."""

    def __init__(self, link: Link, vehicle: Vehicle, *, deadline: float, **client_kw):
        self.link = link
        self.vehicle = vehicle
        self.deadline = deadline
        self.client = FtpClient(**client_kw)

    def _send(self, payloads) -> None:
        for raw in payloads:
            self.link.mav.file_transfer_protocol_send(
                0, self.vehicle.system_id, self.vehicle.component_id, list(raw))

    def _for_us(self, msg) -> bool:
        return (msg.get_type() == "FILE_TRANSFER_PROTOCOL"
                and msg.get_srcSystem() == self.vehicle.system_id
                and msg.target_system in (0, self.link.source_system)
                and msg.target_component in (0, self.link.source_component))

    def run(self, first, progress=None, beside=None):
        """Drive the started operation to its end; its result, or LinkError.

        ``beside`` (optional) is driven on the same link meanwhile: every other message goes
        to its ``feed(msg, now)``, its ``poll(now)`` is called and its ``next_due`` kept;
        when its ``stop(heard, now)`` (``heard``: any FTP answer came) is true the operation
        is abandoned and None returned."""
        c = self.client
        heard = False
        self._send(first)
        while not c.done:
            now = time.monotonic()
            if now >= self.deadline:
                raise LinkError(f"FTP {c.path or 'reset'}: no result before the timeout")
            if beside is not None:
                if beside.stop(heard, now):
                    return None
                beside.poll(now)
            nt = c.next_timeout
            wait_until = min(self.deadline, nt if nt is not None else now + 0.1)
            if beside is not None and beside.next_due is not None:
                wait_until = min(wait_until, beside.next_due)
            msg = self.link.recv(wait_until)
            now = time.monotonic()
            if msg is not None:
                if self._for_us(msg):
                    heard = True
                    self._send(c.feed(bytes(msg.payload), now))
                    if progress is not None:
                        progress(*c.progress)
                elif beside is not None:
                    beside.feed(msg, now)
            self._send(c.poll(now))
        if c.error is not None:
            raise c.error
        return c.result

    def read(self, path: str, progress=None) -> bytes:
        return self.run(self.client.read(path, time.monotonic()), progress)

    def write(self, path: str, data: bytes, progress=None) -> None:
        self.run(self.client.write(path, data, time.monotonic()), progress)

    def has_file(self, path: str) -> bool:
        """Does ``path`` open read-only? (False on NAK FileNotFound; other NAKs raise.)"""
        try:
            self.run(self.client.probe(path, time.monotonic()))
            return True
        except FtpError as exc:
            if exc.nak == ERR_FILE_NOT_FOUND:
                return False
            raise


def _items_progress(progress):
    """Bytes of a mission file -> (item k, of N) for a TransferProgress."""
    if progress is None:
        return None

    def bytes_to_items(done: int, total: int | None, n: list = [None]):  # noqa: B006
        if total is not None:
            n[0] = max(0, (total - mf.HEADER.size) // mf.ITEM_LEN)
        k = max(0, (done - mf.HEADER.size) // mf.ITEM_LEN)
        progress(k, n[0] if n[0] is not None else max(k, 1))
    return bytes_to_items


def read_plan(ftp: FtpLink, mission_type: int, progress=None) -> list[MissionItem]:
    """Download the vehicle's mission (fence, rally) file and decode it."""
    path = mf.PATHS[mission_type]
    try:
        raw = ftp.read(path, _read_progress(ftp, progress))
    except FtpError as exc:
        raise LinkError(str(exc)) from None
    return decode_plan(raw, mission_type, progress)


def decode_plan(raw: bytes, mission_type: int, progress=None) -> list[MissionItem]:
    """The items of a mission (fence, rally) file read from the vehicle; LinkError if the
    file is not one."""
    try:
        f = mf.decode(raw, expect_type=mission_type)
    except mf.MissionFileError as exc:
        raise LinkError(f"{mf.PATHS[mission_type]} from the vehicle: {exc}") from None
    items = [replace(it, mission_type=mission_type) for it in f.items]
    if progress is not None:
        progress(len(items), len(items))
    return items


def _read_progress(ftp: FtpLink, progress):
    """During a read the file's size is unknown until its end; its header names the count."""
    if progress is None:
        return None

    def on_bytes(done: int, _total):
        head = ftp.client.head
        if len(head) < mf.HEADER.size:
            return  # the count is not known yet
        n = mf.HEADER.unpack_from(head)[4]
        progress(min(n, max(0, (done - mf.HEADER.size) // mf.ITEM_LEN)), n)
    return on_bytes


class NoSpaceError(LinkError):
    """The vehicle ran out of room for the mission file (FailErrno ENOSPC)."""


def write_mission(ftp: FtpLink, items, progress=None) -> None:
    """Write the mission file; the vehicle's verdict on closing it decides (LinkError)."""
    items = list(items)
    raw = mf.encode(items, MAV_MISSION_TYPE_MISSION)
    try:
        ftp.write(mf.PATHS[MAV_MISSION_TYPE_MISSION], raw, _items_progress(progress))
    except FtpError as exc:
        if exc.errno == errno.ENOSPC:
            raise NoSpaceError(f"mission upload failed: the vehicle has no room for {len(items)} "
                            f"items (MAVLink FTP: {exc})") from None
        raise LinkError(f"mission upload failed: {exc}") from None

"""The vehicle's MAVLink FTP service: ArduPilot's three virtual mission files, nothing else.

``@MISSION/mission.dat``, ``@FENCE/fence.dat`` and ``@RALLY/rally.dat`` are served as
ArduPilot's ``libraries/AP_Filesystem/AP_Filesystem_Mission.cpp`` serves them (the file
layout is ``protean_mav.mavlink.ftp.mission_dat``); the FTP protocol itself is
``protean_mav.mavlink.ftp.server`` (ArduPilot's ``GCS_FTP.cpp``). There is no real file
system behind it: every other path is NAK FileNotFound, so nothing on the host's disk can
be reached. The replies travel on the vehicle's link, so its faults (loss, latency, baud,
duplicates) apply to FTP as to everything else.

As in ArduPilot:

* a read is a snapshot of the plan when the file is opened; its size in the OpenFileRO
  answer is a fixed 1 MiB (``AP_Filesystem_Mission::stat``), the end is found by reading;
* an upload is collected in memory and applied when the session is closed
  (TerminateSession): the header's count must match the bytes written, no item may be all
  zero, every item must be one the mission protocol would accept; then the mission is
  replaced (or, with option NO_CLEAR, patched from ``start``) exactly as a
  mission-protocol upload replaces it (current item reset to 0, AUTO restarted). A refused
  file is NAK FailErrno with EINVAL and leaves the stored mission untouched;
* one upload at a time;
* requests wait in a queue of 5 for one worker, as in ``GCS_FTP.h`` and
  ``GCS_FTP::handle_file_transfer_protocol`` / ``GCS_FTP::worker``: the sixth is dropped
  without a word, a BurstReadFile holds the worker until the burst ends
  (``protean_mav.mavlink.ftp.server.RequestQueue``, which names the source lines).

Where we differ: ArduPilot's ``finish_upload`` applies any uploaded file to the *mission*,
whatever its name, so a write to fence.dat would overwrite the mission; here writes to
``@FENCE``/``@RALLY`` are refused (NAK FileProtected) and fences go by the mission
protocol. Bursts are paced to a third of the ``--baud`` bandwidth as ArduPilot paces them
on links without flow control (``burst_delay_ms``).
"""

from __future__ import annotations

import errno
import struct
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mavlink.ftp import mission_dat as mf
from protean_mav.mavlink.ftp import protocol as P
from protean_mav.mavlink.ftp.server import FileSystem, FsError, FtpServer, RequestQueue
from protean_mav.mavlink.mission_protocol.constants import MAV_MISSION_ACCEPTED
from protean_mav.mission.items import MissionItem
from protean_mav.mission.mavlink_enums import MAV_MISSION_TYPE_MISSION

from .mission import MissionService, check_item
from .outbox import SEVERITY_INFO, ForMe, Now, Send, say

STAT_SIZE = 1024 * 1024  # what AP_Filesystem_Mission::stat reports for every file
FRAME_BYTES = 12 + P.PAYLOAD_LEN  # a MAVLink 2 FILE_TRANSFER_PROTOCOL frame, unsigned


class _Upload:
    def __init__(self, mission_type: int):
        self.mission_type = mission_type
        self.buf = bytearray()
        self.closed = False


class MissionFiles(FileSystem):
    """The three virtual files over the mission service's plans."""

    def __init__(self, mission: MissionService, send: Send):
        self.mission = mission
        self._send = send
        self.writing: _Upload | None = None

    def _type(self, path: str) -> int:
        t = mf.type_of_path(path)
        if t is None:
            raise FsError(P.ERR_FILE_NOT_FOUND)
        return t

    def stat_size(self, path: str) -> int:
        self._type(path)
        return STAT_SIZE

    def open_read(self, path: str) -> bytes:
        t = self._type(path)
        return mf.encode(self.mission.plans[t], t)

    def open_write(self, path: str, create: bool) -> object:
        t = self._type(path)
        if t != MAV_MISSION_TYPE_MISSION:
            raise FsError(P.ERR_FILE_PROTECTED)
        if self.writing is not None and not self.writing.closed:
            raise FsError(P.ERR_FAIL)  # only one upload at a time
        self.writing = _Upload(t)
        return self.writing

    def write(self, handle: object, offset: int, data: bytes) -> None:
        assert isinstance(handle, _Upload)  # what open_write handed out
        limit = mf.HEADER.size + self.mission.store.capacity * mf.ITEM_LEN
        if offset + len(data) > limit:
            raise FsError(P.ERR_FAIL_ERRNO, errno.ENOSPC)
        buf = handle.buf
        if len(buf) < offset + len(data):
            buf.extend(bytes(offset + len(data) - len(buf)))
        buf[offset:offset + len(data)] = data

    def close_write(self, handle: object) -> None:
        assert isinstance(handle, _Upload)
        handle.closed = True
        items = self._parse(bytes(handle.buf))
        if items is None:
            raise FsError(P.ERR_FAIL_ERRNO, errno.EINVAL)
        self.mission.replace_plan(handle.mission_type, items)
        say(self._send, SEVERITY_INFO, f"Received {len(items)} mission items by FTP")

    def _parse(self, raw: bytes) -> list[MissionItem] | None:
        """The mission after this upload, or None to refuse it (finish_upload's checks)."""
        if len(raw) < mf.HEADER.size:
            return None
        magic, _mtype, options, start, count = mf.HEADER.unpack_from(raw)
        n = (len(raw) - mf.HEADER.size) // mf.ITEM_LEN  # trailing odd bytes are ignored
        if magic != mf.MAGIC or n != count:
            return None
        body = raw[mf.HEADER.size:mf.HEADER.size + n * mf.ITEM_LEN]
        chunks = [body[i * mf.ITEM_LEN:(i + 1) * mf.ITEM_LEN] for i in range(n)]
        if any(not any(c) for c in chunks):
            return None  # the client did not fill the whole file
        new = [mf.decode_item(c) for c in chunks]
        plan = [] if not options & mf.OPTION_NO_CLEAR else list(self.mission.mission)
        for i, it in enumerate(new):
            idx = start + i
            if idx > len(plan):
                return None
            it = replace(it, seq=idx, mission_type=MAV_MISSION_TYPE_MISSION)
            if check_item(it, MAV_MISSION_TYPE_MISSION) != MAV_MISSION_ACCEPTED:
                return None
            if idx == len(plan):
                plan.append(it)
            else:
                plan[idx] = it
        if len(plan) > self.mission.store.capacity:
            return None
        return plan


class FtpService:
    """MAVLink FTP on the vehicle's link: the FtpServer over ``MissionFiles`` (``server`` is
    None with ``--no-ftp``: every request is then NAK UnknownCommand)."""

    def __init__(self, mission: MissionService, *, enabled: bool, baud: int, send: Send,
                 for_me: ForMe, now: Now):
        self._send = send
        self._for_me = for_me
        self._now = now
        interval = 3.0 * FRAME_BYTES * 10.0 / baud if baud else 0.0
        self.server = FtpServer(MissionFiles(mission, send), burst_interval_s=interval) \
            if enabled else None
        self.counters = {"ftp_naks": 0, "ftp_queue_drops": 0}
        # ArduPilot's 5-deep request queue and worker in front of the server
        self.queue = RequestQueue(self.server) if self.server is not None else None

    @property
    def queue_depth(self) -> int | None:
        """None: every request served as it comes (no queue, no drops; the fuzz tests)."""
        return self.queue.depth if self.queue is not None else None

    @queue_depth.setter
    def queue_depth(self, depth: int | None) -> None:
        if self.queue is not None:
            self.queue.depth = depth

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        return {"FILE_TRANSFER_PROTOCOL": self._h_file_transfer_protocol}

    def _h_file_transfer_protocol(self, msg) -> None:
        if not self._for_me(msg):
            return
        if self.queue is None:
            self._unknown_command(msg)
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        self._reply(self.queue.feed(bytes(msg.payload), peer, self._now()))
        self.counters["ftp_queue_drops"] = self.queue.drops

    def poll(self, now: float) -> None:
        """The worker: the burst it is sending, then the queued requests in order."""
        if self.queue is not None:
            self._reply(self.queue.poll(now))

    def next_due(self) -> float | None:
        return self.queue.next_due() if self.queue is not None else None

    def _reply(self, replies) -> None:
        for (sysid, compid), raw in replies:
            self._send(M.MAVLink_file_transfer_protocol_message(0, sysid, compid, list(raw)))

    def _unknown_command(self, msg) -> None:
        """--no-ftp: every request is NAK UnknownCommand, so clients fall back quickly."""
        req = bytes(msg.payload)
        seq, session, opcode = struct.unpack_from("<HBB", req + bytes(4))
        nak = P.Payload((seq + 1) & 0xFFFF, session, P.OP_NAK, 1, opcode, 0, 0,
                        bytes([P.ERR_UNKNOWN_COMMAND]))
        self.counters["ftp_naks"] += 1
        self._reply([((msg.get_srcSystem(), msg.get_srcComponent()), nak.pack())])

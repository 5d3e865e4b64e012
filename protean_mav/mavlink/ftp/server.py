"""A MAVLink FTP server as a sans-IO state machine, over a small file-system interface.

Its behaviour follows ArduPilot's ``libraries/GCS_MAVLink/GCS_FTP.cpp`` (the server our
SITL stands in for), which differs from the MAVLink guide in a few places:

* the session id is the client's: a request on an unknown session claims one of the
  ``MAX_SESSIONS`` (5) session slots (``GCS_FTP.h``: ``Session
  sessions[AP_MAVLINK_FTP_MAX_SESSIONS]``, 5; ``GCS_FTP::worker``), the one idle longest,
  if it is idle (closed, or silent for ``SESSION_BUSY_S``); else NAK NoSessionsAvailable,
  built in the worker's one reply buffer, so the last reply is no longer there for a
  re-request (and a buffer holding that NAK is never sent again as one);
  ReadFile/WriteFile on a session without an open file are NAK FileNotFound;
* a request whose seq is one below the last reply sent to the same client and session
  is a re-request: the last reply goes out again, nothing is executed twice;
* replies carry ``seq + 1``; burst replies count on from there, one per packet;
* BurstReadFile streams up to 2,000 packets, paced so a burst uses a third of a slow
  link's bandwidth (``burst_interval_s``, ArduPilot's ``burst_delay_ms``); a short packet
  or NAK EndOfFile ends it;
* OpenFileRO while a file is open on the session: NAK Fail (after 3 s idle the old file is
  closed first); CreateFile/OpenFileWO likewise; TruncateFile, Rename, Remove*,
  CreateDirectory, CalcFileCRC32 and unknown opcodes: NAK Fail unless the file system
  implements them (ours implement TruncateFile only where a test needs it);
* TerminateSession closes the file; a file system may refuse the close (ArduPilot's
  mission files parse an upload there) and the answer is NAK FailErrno with the errno;
* a session idle for ``SESSION_KILL_S`` is closed.

Requests are executed as they are fed; fed directly, a new request from the burst's client
ends the burst. ArduPilot's request queue in front of it (5 deep, one worker, requests
dropped when it is full, a burst holding the worker to its end) is ``RequestQueue``: the
SITL (``sitl/ftp.py``) and the in-memory tests serve through it.

``feed(raw, peer, now)`` takes one payload (251 bytes) from ``peer`` and returns the
replies ``[(peer, payload bytes), ...]`` to send now; ``poll(now)`` returns burst packets
that are due. Nothing here can raise on hostile input.
"""

from __future__ import annotations

import errno as _errno
import struct
from collections import deque
from dataclasses import dataclass, field

from . import protocol as P

MAX_SESSIONS = 5  # GCS_FTP.h: AP_MAVLINK_FTP_MAX_SESSIONS
SESSION_BUSY_S = 3.0  # ArduPilot FTP_SESSION_TIMEOUT
SESSION_KILL_S = 20.0  # ArduPilot FTP_SESSION_KILL_TIMEOUT
BURST_PACKETS = 2000  # ArduPilot's transfer_size
MAX_PER_POLL = 64  # burst packets released by one poll() when the link is not paced
QUEUE_DEPTH = 5  # GCS_FTP.h: ObjectBuffer<Transaction> requests{AP_MAVLINK_FTP_MAX_SESSIONS}
WORKER_SLEEP_S = 0.002  # GCS_FTP::worker: delay(2) while the queue is empty


class FsError(Exception):
    """A file-system failure: ``code`` is a MAV_FTP_ERR, ``errno`` optional."""

    def __init__(self, code: int, errno: int | None = None):
        super().__init__(code, errno)
        self.code = code
        self.errno = errno


class FileSystem:
    """What the server needs from a file system. Override what you serve."""

    def stat_size(self, path: str) -> int:
        raise FsError(P.ERR_FILE_NOT_FOUND)

    def open_read(self, path: str) -> bytes:
        """The file's bytes, fixed for the time it stays open."""
        raise FsError(P.ERR_FILE_NOT_FOUND)

    def open_write(self, path: str, create: bool) -> object:
        """A handle for writes; ``create`` truncates (CreateFile)."""
        raise FsError(P.ERR_FILE_NOT_FOUND)

    def write(self, handle: object, offset: int, data: bytes) -> None:
        raise FsError(P.ERR_FAIL)

    def close_write(self, handle: object) -> None:
        """Finish a written file (may refuse it: FsError)."""

    def truncate(self, path: str, size: int) -> None:
        raise FsError(P.ERR_FAIL)


@dataclass
class _Session:
    peer: tuple
    session_id: int
    mode: str | None = None  # "read" / "write" / None
    data: bytes = b""
    handle: object = None
    last_send: float = 0.0  # 0: idle (ArduPilot's last_send_ms == 0)

    @property
    def is_open(self) -> bool:
        return self.mode is not None


@dataclass
class _Burst:
    peer: tuple
    session: _Session
    replies: deque = field(default_factory=deque)
    next_at: float = 0.0


class FtpServer:
    def __init__(self, fs: FileSystem, *, burst_interval_s: float = 0.0,
                 max_sessions: int = MAX_SESSIONS):
        self.fs = fs
        self.burst_interval_s = burst_interval_s
        self.sessions: list[_Session | None] = [None] * max_sessions
        self._last: tuple[tuple, P.Payload] | None = None  # (peer, last reply sent)
        self._burst: _Burst | None = None
        self.counters = {"requests": 0, "naks": 0, "rerequests": 0, "bad": 0}

    # -- entry points --------------------------------------------------------------------
    def feed(self, raw, peer: tuple, now: float) -> list[tuple[tuple, bytes]]:
        raw = bytes(raw)
        if len(raw) < P.PAYLOAD_LEN:
            raw = raw + bytes(P.PAYLOAD_LEN - len(raw))  # MAVLink 2 trims trailing zeros
        raw = raw[:P.PAYLOAD_LEN]
        self.counters["requests"] += 1
        seq, sid, opcode, size, _req, _burst, _pad, offset = P.HEADER.unpack_from(raw)
        data = raw[P.HEADER_LEN:]
        self._expire(now)
        if opcode in (P.OP_ACK, P.OP_NAK):
            return []  # ArduPilot eats these
        if self._burst is not None and self._burst.peer == peer:
            self._burst = None  # the client asked for something else: the burst is over
        if opcode == P.OP_RESET_SESSIONS:
            for i, s in enumerate(self.sessions):
                if s is not None and s.peer == peer:
                    self._close(s)
                    self.sessions[i] = None
            return self._send(peer, P.Payload(seq + 1, sid, P.OP_ACK, 0, opcode), now, None)
        session = self._session(peer, sid, now)
        if session is None:
            nak = self._nak(seq, sid, opcode, P.ERR_NO_SESSIONS_AVAILABLE)
            self._last = (peer, nak)  # ArduPilot's one reply buffer: the last reply is gone
            return [(peer, nak.pack())]
        last = self._last
        if (last is not None and last[0] == peer and last[1].session == sid
                and (seq + 1) & 0xFFFF == last[1].seq
                and last[1].data[:1] != bytes([P.ERR_NO_SESSIONS_AVAILABLE])):
            # (ArduPilot tests the buffer's data[0], whatever the reply: a NAK
            # NoSessionsAvailable, or data whose first byte happens to be 5, is not re-sent)
            self.counters["rerequests"] += 1
            session.last_send = now or 1e-9
            return [(peer, last[1].pack())]
        reply = self._handle(session, seq, sid, opcode, size, offset, data, peer, now)
        if reply is None:
            return self._drain(now)
        return self._send(peer, reply, now, session)

    def poll(self, now: float) -> list[tuple[tuple, bytes]]:
        self._expire(now)
        return self._drain(now)

    @property
    def busy(self) -> bool:
        """A burst is still streaming."""
        return self._burst is not None

    def next_due(self) -> float | None:
        """When ``poll`` has the next reply of a burst to send (None: nothing pending)."""
        return self._burst.next_at if self._burst is not None else None

    # -- sessions ------------------------------------------------------------------------
    def _session(self, peer, sid: int, now: float) -> _Session | None:
        for s in self.sessions:
            if s is not None and s.peer == peer and s.session_id == sid:
                return s
        idx = None
        for i, s in enumerate(self.sessions):
            if s is None:
                idx = i
                break
        if idx is None:  # every slot taken: the one idle longest, if idle long enough
            taken = [x for x in self.sessions if x is not None]
            old = min(taken, key=lambda x: x.last_send)
            idx = self.sessions.index(old)
            if old.last_send != 0 and now - old.last_send < SESSION_BUSY_S:
                return None
            self._close(old)
        s = _Session(peer, sid)
        self.sessions[idx] = s
        return s

    def _expire(self, now: float) -> None:
        for s in self.sessions:
            if s is not None and s.last_send and now - s.last_send > SESSION_KILL_S:
                self._close(s)

    def _close(self, s: _Session) -> FsError | None:
        err = None
        if s.mode == "write":
            try:
                self.fs.close_write(s.handle)
            except FsError as exc:
                err = exc
        s.mode, s.data, s.handle, s.last_send = None, b"", None, 0.0
        if self._burst is not None and self._burst.session is s:
            self._burst = None
        return err

    # -- replies -------------------------------------------------------------------------
    def _nak(self, seq, sid, opcode, code, errno=None, offset=0) -> P.Payload:
        self.counters["naks"] += 1
        data = bytes([code]) if errno is None else bytes([code, errno & 0xFF])
        return P.Payload((seq + 1) & 0xFFFF, sid, P.OP_NAK, len(data), opcode, 0, offset, data)

    def _fs_nak(self, seq, sid, opcode, exc: FsError, offset=0) -> P.Payload:
        return self._nak(seq, sid, opcode, exc.code, exc.errno, offset)

    def _send(self, peer, reply: P.Payload, now, session) -> list[tuple[tuple, bytes]]:
        self._last = (peer, reply)
        if session is not None:
            session.last_send = now or 1e-9  # 0 means idle
            if reply.req_opcode == P.OP_TERMINATE_SESSION:
                session.last_send = 0.0
        return [(peer, reply.pack())]

    def _drain(self, now: float) -> list[tuple[tuple, bytes]]:
        b = self._burst
        out: list[tuple[tuple, bytes]] = []
        while b is not None and b.replies and now >= b.next_at and len(out) < MAX_PER_POLL:
            reply = b.replies.popleft()
            out.append((b.peer, reply.pack()))
            self._last = (b.peer, reply)
            b.session.last_send = now or 1e-9
            if self.burst_interval_s:
                b.next_at = max(b.next_at + self.burst_interval_s, now - self.burst_interval_s)
        if b is not None and not b.replies:
            self._burst = None
        return out

    # -- one request ---------------------------------------------------------------------
    @staticmethod
    def _path(size: int, data: bytes) -> str | None:
        """The request's path, with ArduPilot's check_name_len rule; None if malformed."""
        if size == 0 or size > P.DATA_LEN:
            return None
        n = data.find(b"\0")
        n = len(data) if n < 0 else n
        if not (n == size or (size - n == 1 and data[-1] == 0)):
            return None
        return data[:n].decode("utf-8", "replace")

    def _handle(self, s: _Session, seq, sid, op, size, offset, data, peer, now):
        ack = P.Payload((seq + 1) & 0xFFFF, sid, P.OP_ACK, 0, op)
        if size > P.DATA_LEN:
            self.counters["bad"] += 1
            return self._nak(seq, sid, op, P.ERR_INVALID_DATA_SIZE)
        if op == P.OP_NONE:
            return ack
        if op == P.OP_TERMINATE_SESSION:
            err = self._close(s)
            return ack if err is None else self._fs_nak(seq, sid, op, err)
        if op in (P.OP_OPEN_FILE_RO, P.OP_CREATE_FILE, P.OP_OPEN_FILE_WO):
            if op == P.OP_OPEN_FILE_RO and s.is_open and now - s.last_send > SESSION_BUSY_S:
                self._close(s)  # the client lost our answer to its open long ago
            if s.is_open:
                return self._nak(seq, sid, op, P.ERR_FAIL)
            path = self._path(size, data)
            if path is None:
                return self._nak(seq, sid, op, P.ERR_INVALID_DATA_SIZE)
            try:
                if op == P.OP_OPEN_FILE_RO:
                    st_size = self.fs.stat_size(path)
                    s.data = bytes(self.fs.open_read(path))
                    s.mode = "read"
                    return P.Payload(ack.seq, sid, P.OP_ACK, 4, op, 0, 0,
                                     struct.pack("<I", st_size & 0xFFFFFFFF))
                s.handle = self.fs.open_write(path, create=op == P.OP_CREATE_FILE)
                s.mode = "write"
                return ack
            except FsError as exc:
                return self._fs_nak(seq, sid, op, exc)
        if op in (P.OP_READ_FILE, P.OP_BURST_READ_FILE):
            if not s.is_open:
                return self._nak(seq, sid, op, P.ERR_FILE_NOT_FOUND)
            if s.mode != "read":
                return self._nak(seq, sid, op, P.ERR_FAIL)
            if op == P.OP_READ_FILE:
                chunk = s.data[offset:offset + min(P.DATA_LEN, size)]
                if not chunk:
                    return self._nak(seq, sid, op, P.ERR_EOF, offset=0)
                return P.Payload(ack.seq, sid, P.OP_ACK, len(chunk), op, 0, offset, chunk)
            self._start_burst(s, seq, sid, size, offset, peer, now)
            return None
        if op == P.OP_WRITE_FILE:
            if not s.is_open:
                return self._nak(seq, sid, op, P.ERR_FILE_NOT_FOUND)
            if s.mode != "write":
                return self._nak(seq, sid, op, P.ERR_FAIL)
            try:
                self.fs.write(s.handle, offset, data[:size])
            except FsError as exc:
                return self._fs_nak(seq, sid, op, exc)
            return P.Payload(ack.seq, sid, P.OP_ACK, 0, op, 0, offset)
        if op == P.OP_TRUNCATE_FILE:
            path = self._path(size, data)
            if path is None:
                return self._nak(seq, sid, op, P.ERR_INVALID_DATA_SIZE)
            try:
                self.fs.truncate(path, offset)
            except FsError as exc:
                return self._fs_nak(seq, sid, op, exc)
            return ack
        if op in (P.OP_LIST_DIRECTORY, P.OP_REMOVE_FILE, P.OP_CREATE_DIRECTORY,
                  P.OP_REMOVE_DIRECTORY, P.OP_RENAME, P.OP_CALC_FILE_CRC32):
            if op != P.OP_RENAME and self._path(size, data) is None:
                return self._nak(seq, sid, op, P.ERR_INVALID_DATA_SIZE)
            if op == P.OP_LIST_DIRECTORY:
                return self._nak(seq, sid, op, P.ERR_FAIL_ERRNO, _errno.ENOTDIR, offset=offset)
            return self._nak(seq, sid, op, P.ERR_FAIL)
        return self._nak(seq, sid, op, P.ERR_FAIL)  # unknown opcode: ArduPilot says Fail

    def _start_burst(self, s: _Session, seq, sid, size, offset, peer, now) -> None:
        """Queue a burst the way ArduPilot's loop builds it (offsets, EOF, seq numbers)."""
        max_read = size if size else P.DATA_LEN
        replies: deque = deque()
        rseq = (seq + 1) & 0xFFFF
        reply_offset = offset
        for i in range(BURST_PACKETS):
            pos = offset + i * max_read
            chunk = s.data[pos:pos + max_read]
            if not chunk:
                replies.append(P.Payload(rseq, sid, P.OP_NAK, 1, P.OP_BURST_READ_FILE, 0,
                                         reply_offset, bytes([P.ERR_EOF])))
                self.counters["naks"] += 1
                break
            reply_offset = pos
            last = len(chunk) < max_read or i == BURST_PACKETS - 1
            replies.append(P.Payload(rseq, sid, P.OP_ACK, len(chunk), P.OP_BURST_READ_FILE,
                                     1 if last else 0, pos, chunk))
            if len(chunk) < max_read:
                reply_offset += len(chunk)  # the NAK that follows names the end
            rseq = (rseq + 1) & 0xFFFF
        self._burst = _Burst(peer, s, replies, now)


class RequestQueue:
    """ArduPilot's FTP request queue and its one worker in front of an ``FtpServer``.

    ``GCS_FTP::handle_file_transfer_protocol`` pushes each request into
    ``ObjectBuffer<Transaction> requests{AP_MAVLINK_FTP_MAX_SESSIONS}`` (5) and *drops* it
    when the queue is full, with no NAK ("we're treating it like lost data"); the worker
    (``GCS_FTP::worker``) pops them in order, sleeping 2 ms (``delay(2)``) whenever the queue
    is empty, so requests that arrive together wait together; a BurstReadFile holds the
    worker until the burst ends (``handle_request`` loops over its packets), so what arrives
    meanwhile waits behind it, never cuts it short. ``depth=None`` serves every request as it
    comes (no queue, no drops). The same ``feed``/``poll``/``next_due`` as the server:
    ``feed`` only queues (the answers come from ``poll``); ``drops`` counts the requests lost
    to a full queue."""

    def __init__(self, server: FtpServer, *, depth: int | None = QUEUE_DEPTH,
                 worker_sleep_s: float = WORKER_SLEEP_S):
        self.server = server
        self.depth = depth
        self.worker_sleep_s = worker_sleep_s
        self.drops = 0
        self._queue: deque[tuple[tuple, bytes]] = deque()  # (peer, payload) for the worker
        self._wake_at: float | None = None  # when the idle worker looks at the queue again

    def feed(self, raw, peer: tuple, now: float) -> list[tuple[tuple, bytes]]:
        if self.depth is None:
            return self.server.feed(raw, peer, now)
        if len(self._queue) >= self.depth:
            self.drops += 1  # ArduPilot drops it: no answer at all
            return []
        self._queue.append((peer, bytes(raw)))
        if self._wake_at is None and not self.server.busy:
            self._wake_at = now + self.worker_sleep_s
        return []

    def poll(self, now: float) -> list[tuple[tuple, bytes]]:
        """The worker: the burst it is sending, then the queued requests in order."""
        server = self.server
        out: list[tuple[tuple, bytes]] = []
        if server.busy:
            out += server.poll(now)
            if server.busy:
                return out
            self._wake_at = now if self._queue else None  # burst over: on to the queue
        if self._wake_at is None or now < self._wake_at:
            return out
        while self._queue and not server.busy:
            peer, raw = self._queue.popleft()
            out += server.feed(raw, peer, now)
        self._wake_at = None  # queue empty, or a burst holds the worker (its end wakes it)
        return out

    def next_due(self) -> float | None:
        due = [t for t in (self.server.next_due(), self._wake_at) if t is not None]
        return min(due) if due else None

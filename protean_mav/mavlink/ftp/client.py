"""A MAVLink FTP client as a sans-IO state machine: read, write, truncate, reset.

One operation at a time. The driver starts it (``read``, ``write``, ``truncate``,
``reset``), sends what comes back, hands every FILE_TRANSFER_PROTOCOL payload from the
vehicle to ``feed(raw, now)`` and calls ``poll(now)`` when ``next_timeout`` passes; each
returns the payloads to send. ``done`` is set when the operation ends, with ``result``
(the file's bytes for a read) or ``error`` (an FtpError, one sentence).

How it talks (MAVLink guide ``en/services/ftp.md``; MAVSDK's ``mavlink_ftp_client.cpp``
and MAVProxy's ``mavproxy_ftp.py`` as the clients to be compatible with):

* every request has a new seq number; an answer must carry that seq + 1 and name the
  request's opcode (``req_opcode``), else it is stale and ignored;
* each operation uses a fresh session id, the first one random (ArduPilot keeps the
  client's id, so a session an earlier run left open is not reused); when the
  client's first open or create is refused as busy at its first try (NAK Fail or
  NoSessionsAvailable: a session an earlier run left open), ResetSessions closes it and
  the step is asked again (one round trip on demand, not before every run);
* on silence the request is sent again unchanged (same seq), so a server that lost only
  its answer re-sends that answer; a bounded number of consecutive silences of the vehicle
  (``retries`` timeouts in a row with no answer to any request in flight) ends the
  operation with an error, as does a NAK. With several writes in flight, one whose answers
  keep getting lost while the others are answered is not a silence: the vehicle is there;
  nor are answers to one of our last operations' sessions (a read may end while a burst it
  asked again still streams: ArduPilot's worker serves what we ask next after it);
* reads: OpenFileRO with BurstReadFile right behind it (ArduPilot serves its request
  queue in order, so the burst finds the file open: one round trip less); data is placed
  by offset, so duplicates and late packets of an earlier burst do no harm; gaps left by
  loss are filled with ReadFile; the end of file is a short packet, or NAK EndOfFile to a
  ReadFile (the size in OpenFileRO's answer is ignored: ArduPilot reports 1 MiB for its
  mission files). A burst asked again waits in the vehicle's queue behind the one still
  streaming, so the packets of every burst of the read are the vehicle's answers (their
  data kept, the stall timer restarted), and a stall is a silence of the whole stream,
  counted as any other. Once every byte is here the read is done: its TerminateSession
  goes out and its answer is not waited for (the next operation takes a new session); a probe
  sends its TerminateSession right behind the OpenFileRO and ends at the open's answer;
* writes: CreateFile, WriteFile blocks of 239 bytes, then TerminateSession, whose answer
  is the verdict (ArduPilot parses a mission there). ArduPilot queues at most
  ``QUEUE_DEPTH`` (5) FTP requests and drops the rest without a word
  (``GCS_FTP::handle_file_transfer_protocol``), so up to 5 writes are in flight at any
  time, and up to ``window`` only while no more than 5 were sent in the last
  ``QUEUE_DRAIN_S`` (on a slow link the answers come back spaced by its air time, and so
  do the writes they release: they never arrive together). The server answers in order:
  an answer to a later write while an earlier one waits means the earlier one was dropped
  or its answer lost; it is sent again at once, and from then on at most 5 are in flight;
* a NAK Fail to a *repeated* open or create means the first one arrived and the file is
  open (ArduPilot re-executes a request when its one-deep reply cache moved on).

The module is longer than 400 lines because it is one state machine: every operation's
steps share the table of requests in flight, the round-trip timer and the silence count,
as the mission protocol's client does; split, one protocol's transitions would be read
across files.
"""

from __future__ import annotations

import os
from collections import deque
from dataclasses import dataclass

from ..mission_protocol.timer import RoundTripTimer
from . import protocol as P
from .protocol import FtpError

BURST_PACKETS = 2000  # most answers one BurstReadFile may get (ArduPilot's transfer_size)
QUEUE_DEPTH = 5  # FTP requests ArduPilot queues (GCS_FTP.h: ObjectBuffer ... requests{5})
QUEUE_DRAIN_S = 0.02  # more than QUEUE_DEPTH in flight only if no more were sent in this time
READ_WINDOW = QUEUE_DEPTH  # ReadFile requests in flight filling gaps
NO_SESSION_WAIT_S = 3.0  # after NAK NoSessionsAvailable (ArduPilot frees idle sessions at 3 s)
_OPENS = (P.OP_OPEN_FILE_RO, P.OP_OPEN_FILE_WO, P.OP_CREATE_FILE)
_DOING = {"reset": "ResetSessions", "open": "opening", "create": "creating", "burst": "reading",
          "read": "reading", "write": "writing", "terminate": "closing", "truncate": "truncating"}


@dataclass
class _Pending:
    payload: P.Payload
    sent_at: float
    tries: int = 0  # re-sends so far
    order: int = 0  # when it was (last) sent, counted in requests sent
    ahead: int = 0  # writes in flight before it when it was (last) sent


class FtpClient:
    def __init__(self, *, session: int | None = None, seq: int = 0, window: int = 8,
                 retries: int = 12,
                 burst_size: int = P.DATA_LEN, min_timeout_s: float = 0.05,
                 max_timeout_s: float = 2.0, initial_timeout_s: float = 1.0,
                 reset_first: bool = True):
        # a random first session id: a session an earlier run (process) left open, its
        # close lost on the radio, is not this run's (ArduPilot frees it after 3 s idle)
        self._session_next = (os.urandom(1)[0] if session is None else session) & 0xFF
        self._seq = seq & 0xFFFF
        self.window = max(1, window)
        self.retries = retries
        self.burst_size = max(1, min(P.DATA_LEN, burst_size))
        # the mission protocol's round-trip timer (RFC 6298, Karn's rule: only answers to
        # a first try are samples), one rule for both protocols
        self.timer = RoundTripTimer(floor_s=min_timeout_s, ceiling_s=max_timeout_s,
                                    initial_s=initial_timeout_s)
        # ResetSessions on demand: when the client's first open or create is refused as
        # busy (a session an earlier run left open), not as a round trip before every run
        self._may_reset = reset_first
        self._reset_pending = False
        self.retransmissions = 0
        self.most_in_flight = 0  # the most writes in flight at once (last write)
        self.done = True
        self.result: bytes | None = None
        self.error: FtpError | None = None
        self._op: str | None = None
        self._pending: dict[int, _Pending] = {}  # seq -> request waiting for its answer
        self._silences = 0  # timeouts in a row with no answer from the vehicle
        self._ack_gap_s = 0.0
        self._sent = 0  # requests sent so far (``_Pending.order``)
        self._piped: _Pending | None = None  # sent right behind the open, not yet its turn
        self._unclosed: bytes | None = None  # a read's close whose answer was not waited for
        self._earlier: deque[int] = deque(maxlen=8)  # session ids of the last operations
        self.session = -1  # this operation's session id (-1: none yet)

    # -- starting an operation -------------------------------------------------------------
    def read(self, path: str, now: float) -> list[bytes]:
        """Download ``path``; ``result`` is its bytes."""
        self._begin("read", path, now)
        self._chunks: dict[int, bytes] = {}
        self._end: int | None = None
        self._burst_got = 0  # data packets of the current burst
        self._last_burst_packet = now
        self._burst_gap_s = 0.0
        return self._first(now)

    def write(self, path: str, data: bytes, now: float, *, create: bool = True) -> list[bytes]:
        """Write ``data`` to ``path``: CreateFile (create or truncate), or with
        ``create=False`` OpenFileWO (an existing file, written over from offset 0). The
        server's verdict on the closed file decides success."""
        self._begin("write", path, now)
        self._create = create
        self._data = bytes(data)
        self._blocks = list(range(0, len(self._data), P.DATA_LEN)) or []
        self._acked: set[int] = set()
        self._next_block = 0
        self._write_times: list[float] = []  # when writes went out (the last QUEUE_DEPTH)
        self._capped = False  # a write was dropped: no more than QUEUE_DEPTH in flight
        self.most_in_flight = 0
        self._ack_gap_s = 0.0  # time between answers to writes in flight (moving average)
        self._last_ack: float | None = None
        return self._first(now)

    def probe(self, path: str, now: float) -> list[bytes]:
        """Open ``path`` read-only and close it: ``result`` is the size it reported."""
        self._begin("probe", path, now)
        return self._first(now)

    def truncate(self, path: str, size: int, now: float) -> list[bytes]:
        self._begin("truncate", path, now)
        self._size = size
        return self._first(now)

    def reset(self, now: float) -> list[bytes]:
        """ResetSessions: the server closes every session of this client."""
        self._begin("reset", "", now)
        self._reset_pending = True
        return self._first(now)

    def _begin(self, op: str, path: str, now: float) -> None:
        if not self.done:
            raise RuntimeError("an FTP operation is already running")
        if op != "reset":
            P.path_data(path)  # FtpFormatError now, not after the first round trip
        self._op, self.path = op, path
        self.done, self.result, self.error = False, None, None
        self._pending.clear()
        self._piped = None
        self._silences = 0  # timeouts in a row with no answer from the vehicle
        if self.session >= 0:
            self._earlier.append(self.session)
        self.session = self._session_next
        self._session_next = (self._session_next + 1) & 0xFF
        self._step = ""

    def _first(self, now: float) -> list[bytes]:
        if self._unclosed is not None:  # the last read's close once more, ahead of this
            again, self._unclosed = [self._unclosed], None  # (its answer is not looked at)
            return again + self._first(now)
        if self._reset_pending:
            self._reset_pending = False
            return self._request("reset", P.OP_RESET_SESSIONS, now)
        return self._after_reset(now)

    def _busy_reset(self, p: _Pending, r: P.Payload, now: float) -> list[bytes] | None:
        """The first open/create of this client refused at its first try as busy (Fail,
        NoSessionsAvailable: a session of an earlier run that never closed it is held, or
        all five are): ResetSessions, then the same step again. None when not that case."""
        if not (self._may_reset and p.tries == 0 and r.nak_code in (
                P.ERR_FAIL, P.ERR_NO_SESSIONS_AVAILABLE)):
            return None
        self._may_reset = False
        return self._request("reset", P.OP_RESET_SESSIONS, now)

    def _after_reset(self, now: float) -> list[bytes]:
        if self._op == "reset":
            return self._finish(None)
        path = P.path_data(self.path)
        if self._op in ("read", "probe"):
            out = self._request("open", P.OP_OPEN_FILE_RO, now, data=path)
            if self._op == "read":
                return out + self._pipe("burst", P.OP_BURST_READ_FILE, now,
                                        size=self.burst_size)
            return out + self._pipe("terminate", P.OP_TERMINATE_SESSION, now)
        if self._op == "write":
            op = P.OP_CREATE_FILE if self._create else P.OP_OPEN_FILE_WO
            return self._request("create", op, now, data=path)
        return self._request("truncate", P.OP_TRUNCATE_FILE, now, data=path, offset=self._size)

    # -- progress --------------------------------------------------------------------------
    @property
    def progress(self) -> tuple[int, int | None]:
        """(bytes done, bytes in all or None while unknown)."""
        if self._op == "read" and not self.done:
            return sum(len(c) for c in self._chunks.values()), self._end
        if self._op == "write" and not self.done:
            done = sum(min(P.DATA_LEN, len(self._data) - o) for o in self._acked)
            return done, len(self._data)
        if self._op == "write" and self.error is None:
            return len(self._data), len(self._data)
        n = len(self.result) if isinstance(self.result, bytes) else 0
        return n, n

    @property
    def requests_sent(self) -> int:
        """Requests sent so far, re-sends included."""
        return self._sent

    @property
    def head(self) -> bytes:
        """The first bytes of a file being read (its header, once it has arrived)."""
        return self._chunks.get(0, b"") if self._op == "read" else b""

    @property
    def next_timeout(self) -> float | None:
        """When ``poll`` has something to do (None: nothing pending)."""
        if self.done or not self._pending:
            return None
        if self._step == "burst":
            return self._last_burst_packet + self._burst_timeout()
        due = min(self._due(p) for p in self._pending.values())
        wake = self._write_wake()
        return due if wake is None else min(due, wake)

    def _write_wake(self) -> float | None:
        """When the next write beyond QUEUE_DEPTH may go (None: not waiting for that)."""
        if (self._step != "write" or self._capped or self._next_block >= len(self._blocks)
                or len(self._pending) >= self.window or len(self._write_times) < QUEUE_DEPTH):
            return None
        return self._write_times[-QUEUE_DEPTH] + QUEUE_DRAIN_S

    def _due(self, p: _Pending) -> float:
        """When ``p`` is late: the round-trip timeout, plus, for a write, the time the
        vehicle takes to answer the writes sent before it (it answers in order, one
        every ``_ack_gap_s``), so a window's last write is not given up on the timeout of
        its first one (each needless re-send costs the radio one more answer). At most
        twice the timeout: on a lossy link the gaps are the losses', not the pace's."""
        rto = self.timer.rto_s
        return p.sent_at + rto + min(rto, p.ahead * self._ack_gap_s)

    def _burst_timeout(self) -> float:
        return max(self.timer.rto_s, 4.0 * self._burst_gap_s)

    # -- sending ---------------------------------------------------------------------------
    def _request(self, step: str, opcode: int, now: float, *, data: bytes = b"",
                 offset: int = 0, size: int | None = None, keep: bool = False) -> list[bytes]:
        self._step = step
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        sid = 0 if opcode == P.OP_RESET_SESSIONS else self.session
        req = P.request(seq, sid, opcode, offset=offset, data=data, size=size)
        if step not in ("write", "read") and not keep:
            self._pending.clear()
            self._piped = None
        self._sent += 1
        self._pending[seq] = _Pending(req, now, order=self._sent)
        if step == "burst":
            self._last_burst_packet = now
            # leave the burst's answer numbers behind, so that late packets of this burst
            # never pass for answers to a later request
            self._seq = (seq + BURST_PACKETS + 1) & 0xFFFF
        return [req.pack()]

    def _pipe(self, step: str, opcode: int, now: float, **kw) -> list[bytes]:
        """Send the next step's request right behind the current one (the server takes
        them in order); the step stays where it is until the current one is answered."""
        here = self._step
        out = self._request(step, opcode, now, keep=True, **kw)
        self._step = here
        self._piped = next(p for p in self._pending.values() if p.order == self._sent)
        return out

    def _take_piped(self, now: float) -> None:
        """The open was answered (or its burst came): the pipelined burst is the step now."""
        self._pending = {k: v for k, v in self._pending.items() if v is self._piped}
        self._piped = None
        self._step = "burst"
        self._burst_got = 0
        self._last_burst_packet = now

    def _finish(self, result) -> list[bytes]:
        self.done, self.result = True, result
        self._pending.clear()
        return []

    def _fail(self, text: str, nak: int | None = None, errno: int | None = None) -> list[bytes]:
        self.done, self.error = True, FtpError(text, nak, errno)
        self._pending.clear()
        return []

    # -- time ------------------------------------------------------------------------------
    def poll(self, now: float) -> list[bytes]:
        if self.done or not self._pending:
            return []
        if self._step == "burst":
            if now < self._last_burst_packet + self._burst_timeout():
                return []
            self._silences += 1  # nothing of any burst of this read for a burst timeout
            if self._silences > self.retries:
                return self._silence()
            self.retransmissions += 1
            self.timer.backoff()  # a silent vehicle is asked less and less often
            # the stream stopped: ask again from the first missing byte
            return self._next_read(now, stalled=True)
        out = []
        for p in self._pending.values():
            if now >= self._due(p):
                out += self._resend(p, now)
        if out:
            # One timeout of a request in flight: a silence of the vehicle, unless something
            # else it had in flight was answered since the last one (``feed`` resets the
            # count). For one request at a time that is its own tries.
            self._silences += 1
            if self._silences > self.retries:
                return self._silence()
            self.timer.backoff()  # two silences at the same timeout, then doubling
        wake = self._write_wake()
        if wake is not None and now >= wake:
            out += self._send_writes(now)  # the last QUEUE_DEPTH writes left long enough ago
        return out

    def _resend(self, p: _Pending, now: float) -> list[bytes]:
        p.tries += 1
        self.retransmissions += 1
        p.sent_at = now
        self._sent += 1
        p.order = self._sent
        if p.payload.opcode == P.OP_WRITE_FILE:
            self._write_times.append(now)
            p.ahead = sum(1 for q in self._pending.values() if q.order < p.order)
        return [p.payload.pack()]

    def _silence(self) -> list[bytes]:
        if self._op == "read" and self._step == "terminate":
            return self._finish(self._assembled())  # all data is here; the server times out
        if self._op == "probe" and self._step == "terminate":
            return self._finish(self._size)
        what = _DOING.get(self._step, self._step)
        return self._fail(f"FTP {what} {self.path or 'sessions'}: no answer from the vehicle "
                          f"after {self.retries + 1} tries (link lost?)")

    # -- answers ---------------------------------------------------------------------------
    def feed(self, raw, now: float) -> list[bytes]:
        if self.done:
            return []
        try:
            r = P.Payload.unpack(raw)
        except P.FtpFormatError:
            return []  # not a payload we can read: as if lost
        if r.opcode not in (P.OP_ACK, P.OP_NAK):
            return []
        if (r.session != self.session and r.session in self._earlier
                and r.req_opcode != P.OP_RESET_SESSIONS):
            # An answer to an earlier operation of ours (a burst asked again streams the
            # whole file, after that read was done): the vehicle is there, its one worker
            # still busy with it, and what we ask now waits in its queue behind it.
            self._silences = 0
            if self._step == "burst":
                self._last_burst_packet = now
            return []
        piped = self._piped
        if (self._step == "open" and piped is not None and r.session == self.session
                and r.req_opcode == piped.payload.opcode
                and (r.seq - 1 - piped.payload.seq) & 0xFFFF < BURST_PACKETS):
            # The request behind the open was answered before the open was: the open's
            # answer was lost, or the open itself. Data (or the end of the file) means the
            # file opened; anything else is forgotten, and asked again after the open.
            if r.req_opcode == P.OP_BURST_READ_FILE and (
                    r.opcode == P.OP_ACK or r.nak_code == P.ERR_EOF):
                self._silences = 0
                self.timer.new_step()
                self._take_piped(now)
            else:
                self._pending.pop(piped.payload.seq, None)
                self._piped = None
                return []
        if self._step in ("burst", "read") and r.session == self.session and r.req_opcode in (
                P.OP_BURST_READ_FILE, P.OP_READ_FILE):
            return self._read_answer(r, now)
        p = self._pending.get((r.seq - 1) & 0xFFFF)
        if p is None or p.payload.opcode != r.req_opcode:
            return []  # stale or foreign answer
        if (r.req_opcode != P.OP_RESET_SESSIONS and r.session != self.session
                and not (r.session == 0 and r.req_opcode in _OPENS)):
            # but an answer to an open from MAVSDK's server, which answers with session 0
            # whatever ours (mavlink_ftp_server.cpp: a fresh PayloadHeader; ArduPilot keeps
            # ours): dropped, it was asked again 12 times (14 s an upload)
            return []
        if r.session != self.session and r.opcode == P.OP_ACK and r.req_opcode in _OPENS:
            # MAVSDK's server opened the file but names no session of ours: a server with
            # files of its own (FtpServer.set_root_dir), not ArduPilot's @MISSION, @FENCE and
            # @RALLY, whose writes change the plans; a file written there changes nothing
            return self._fail(f"the vehicle's FTP server answered opening {self.path} with "
                              f"session 0, not ours ({self.session}): MAVSDK's file server "
                              f"(its files are not ArduPilot's mission files)")
        if p.tries == 0:
            self.timer.sample(now - p.sent_at)
        else:
            self.timer.new_step()  # answered: the back-off does not carry over
        self._silences = 0
        del self._pending[(r.seq - 1) & 0xFFFF]
        return self._answer(p, r, now)

    @staticmethod
    def _errno(r: P.Payload) -> int | None:
        return r.data[1] if r.nak_code == P.ERR_FAIL_ERRNO and len(r.data) > 1 else None

    def _nak_text(self, r: P.Payload) -> str:
        return P.nak_sentence(r.nak_code, self._errno(r))

    def _answer(self, p: _Pending, r: P.Payload, now: float) -> list[bytes]:
        nak = r.opcode == P.OP_NAK
        step = self._step
        if step in ("open", "create"):
            if nak:
                again = self._busy_reset(p, r, now)
                if again is not None:
                    return again
            else:
                self._may_reset = False  # the vehicle had room: no reset from here on
        if nak and r.nak_code == P.ERR_NO_SESSIONS_AVAILABLE and p.tries < self.retries:
            # another client holds every session: ask again later (MAVSDK waits 3 s too)
            p.tries += 1
            p.sent_at = now + NO_SESSION_WAIT_S - self.timer.rto_s
            self._pending[p.payload.seq] = p
            return []
        if step == "reset":
            if nak:  # a server without ResetSessions: carry on regardless
                pass
            return self._after_reset(now)
        if step in ("open", "create"):
            if nak and not (r.nak_code == P.ERR_FAIL and p.tries > 0):
                what = "open" if step == "open" else "create"
                return self._fail(f"the vehicle cannot {what} {self.path} over FTP: "
                                  f"{self._nak_text(r)}", r.nak_code)
            if step == "open" and self._op == "probe":
                self._size = int.from_bytes(r.data[:4], "little") if r.size >= 4 and not nak else 0
                if self._piped is not None:
                    return self._finish(self._size)  # its TerminateSession is on its way
                return self._request("terminate", P.OP_TERMINATE_SESSION, now)
            if step == "open":
                if self._piped is not None:
                    self._take_piped(now)  # the burst is on its way already
                    return []
                return self._burst(now, 0)
            return self._send_writes(now)
        if step == "write":
            if nak:
                return self._fail(f"the vehicle refused a write to {self.path} at byte "
                                  f"{p.payload.offset}: {self._nak_text(r)}", r.nak_code,
                                  self._errno(r))
            self._acked.add(p.payload.offset)
            if self._last_ack is not None and len(self._pending) > 0:
                gap = now - self._last_ack  # answers back to back: the vehicle's pace
                self._ack_gap_s = gap if not self._ack_gap_s else (
                    0.8 * self._ack_gap_s + 0.2 * gap)
            self._last_ack = now
            # answered in order: a write sent before this one and still waiting was dropped
            # (a full queue, loss) or its answer lost; again now, not after a timeout
            # (only an answer to a first send tells its place in the order: Karn's rule)
            out = []
            for q in list(self._pending.values()) if p.tries == 0 else []:
                if q.order < p.order and q.payload.opcode == P.OP_WRITE_FILE:
                    self._capped = True
                    out += self._resend(q, now)
            return out + self._send_writes(now)
        if step == "terminate":
            if nak and self._op == "write":
                return self._fail(f"the vehicle rejected {self.path} when it was closed: "
                                  f"{self._nak_text(r)}", r.nak_code, self._errno(r))
            if self._op == "probe":
                return self._finish(self._size)
            return self._finish(self._assembled() if self._op == "read" else None)
        if step == "truncate":
            if nak:
                return self._fail(f"the vehicle cannot truncate {self.path}: "
                                  f"{self._nak_text(r)}", r.nak_code)
            return self._finish(None)
        return []

    # -- writing ---------------------------------------------------------------------------
    def _send_writes(self, now: float) -> list[bytes]:
        if len(self._acked) == len(self._blocks):
            return self._request("terminate", P.OP_TERMINATE_SESSION, now)
        out = []
        self._step = "write"
        while self._next_block < len(self._blocks) and self._may_write(now):
            off = self._blocks[self._next_block]
            self._next_block += 1
            self._write_times.append(now)
            ahead = len(self._pending)
            out += self._request("write", P.OP_WRITE_FILE, now, offset=off,
                                 data=self._data[off:off + P.DATA_LEN])
            self._pending[(self._seq - 1) & 0xFFFF].ahead = ahead
        self.most_in_flight = max(self.most_in_flight, len(self._pending))
        return out

    def _may_write(self, now: float) -> bool:
        """Room for one more write: fewer than QUEUE_DEPTH in flight, or fewer than
        ``window`` while fewer than QUEUE_DEPTH went out in the last QUEUE_DRAIN_S (so no
        more than QUEUE_DEPTH can reach the vehicle's queue at once)."""
        n = len(self._pending)
        if n < min(QUEUE_DEPTH, self.window):
            return True
        if self._capped or n >= self.window:
            return False
        del self._write_times[:-QUEUE_DEPTH]
        # (the same sum as _write_wake's, so that at its time this is true)
        return sum(1 for t in self._write_times if t + QUEUE_DRAIN_S > now) < QUEUE_DEPTH

    # -- reading ---------------------------------------------------------------------------
    def _contiguous(self) -> int:
        end = 0
        while end in self._chunks and self._chunks[end]:
            end += len(self._chunks[end])
        return end

    def _assembled(self) -> bytes:
        return b"".join(self._chunks[o] for o in sorted(self._chunks))[: self._end]

    def _read_answer(self, r: P.Payload, now: float) -> list[bytes]:
        if r.req_opcode == P.OP_READ_FILE:
            return self._readfile_answer(r, now)
        data = r.opcode == P.OP_ACK and r.size > 0
        if data:
            self._chunks.setdefault(r.offset, r.data)  # placed by offset: late ones too
            if r.size < self.burst_size:  # a short packet is the file's end
                self._end = r.offset + r.size if self._end is None else min(
                    self._end, r.offset + r.size)
        # the vehicle answered (the session is this read's alone): the silences end here
        self._silences = 0
        p = next(iter(self._pending.values()), None)
        # a burst's answers count on from the request's seq + 1, one per packet
        if (self._step != "burst" or p is None
                or (r.seq - 1 - p.payload.seq) & 0xFFFF >= BURST_PACKETS):
            # A packet of an earlier burst of this read, one the client gave up on: its
            # data is kept, and the vehicle is not silent but busy. ArduPilot's worker
            # finishes a burst before it serves what is queued behind it (the burst asked
            # again, the ReadFile of the gaps), so the stall timer waits on: asked again
            # on every timeout, bursts of the whole file would pile up in the queue, each
            # served after the one before, never the one waited for.
            if data and self._step == "burst":
                self._burst_packet(now)
            return self._fill(now) if data and self._complete() else []
        if r.opcode == P.OP_ACK:
            if r.size == 0:
                return []
            self._burst_packet(now)
            self._burst_got += 1
            if not r.burst_complete and not self._complete():
                return []  # (the gaps an earlier burst left may be filled before its end)
            return self._next_read(now)
        if r.nak_code == P.ERR_EOF:
            return self._next_read(now)  # the burst reached the end (found by ReadFile)
        return self._fail(f"the vehicle stopped the read of {self.path}: {self._nak_text(r)}",
                          r.nak_code)

    def _burst_packet(self, now: float) -> None:
        """A data packet of a burst: the stream's pace, and the stall timer starts again."""
        self.timer.new_step()  # data flows: a back-off from a stall is over
        gap = now - self._last_burst_packet
        g = self._burst_gap_s
        self._burst_gap_s = 0.8 * g + 0.2 * gap if g else gap
        self._last_burst_packet = now

    def _complete(self) -> bool:
        """Every byte of the file is here (its end is known and no gap is left)."""
        return self._end is not None and not self._missing()

    def _readfile_answer(self, r: P.Payload, now: float) -> list[bytes]:
        key = (r.seq - 1) & 0xFFFF
        p = self._pending.get(key)
        if self._step != "read" or p is None or p.payload.opcode != P.OP_READ_FILE:
            if r.opcode == P.OP_ACK and r.size:
                self._chunks.setdefault(r.offset, r.data)  # a late answer: data is data
            return []
        del self._pending[key]
        self._silences = 0
        if p.tries == 0:
            self.timer.sample(now - p.sent_at)
        else:
            self.timer.new_step()
        off = p.payload.offset
        if r.opcode == P.OP_ACK:
            if r.size:
                self._chunks.setdefault(off, r.data)
            if r.size < p.payload.size:
                self._end = off + r.size if self._end is None else min(self._end, off + r.size)
        elif r.nak_code == P.ERR_EOF:
            self._end = off if self._end is None else min(self._end, off)
        else:
            return self._fail(f"the vehicle stopped the read of {self.path}: "
                              f"{self._nak_text(r)}", r.nak_code)
        return self._fill(now)

    def _burst(self, now: float, offset: int) -> list[bytes]:
        self._burst_got = 0  # data packets of this burst so far
        return self._request("burst", P.OP_BURST_READ_FILE, now, offset=offset,
                             size=self.burst_size)

    def _next_read(self, now: float, stalled: bool = False) -> list[bytes]:
        """The burst ended (its last packet) or stalled (silence). A burst that brought
        nothing is asked again; otherwise what is missing - the gaps left by loss, and the
        rest of the file while its end is unknown - is asked for with several ReadFile in
        flight at once, each re-sent on its own timeout (a lossy link pays about one round
        trip per round of losses, not one per lost packet)."""
        if stalled and self._burst_got == 0:
            return self._burst(now, self._contiguous())
        self._pending.clear()
        self._step = "read"
        return self._fill(now)

    def _missing(self) -> list[tuple[int, int]]:
        """(offset, size) of ReadFile requests for the bytes not held: every gap below the
        highest byte held (or the end), in blocks, then the next block after it while the
        end is unknown."""
        out = []
        pos = 0
        for off in sorted(self._chunks):
            if self._end is not None and pos >= self._end:
                break
            while pos < off:
                size = min(P.DATA_LEN, off - pos)
                out.append((pos, size))
                pos += size
            pos = max(pos, off + len(self._chunks[off]))
        if self._end is None:
            out.append((pos, P.DATA_LEN))
        else:
            while pos < self._end:
                size = min(P.DATA_LEN, self._end - pos)
                out.append((pos, size))
                pos += size
        return out

    def _fill(self, now: float) -> list[bytes]:
        missing = self._missing()
        if not missing:
            out = self._request("terminate", P.OP_TERMINATE_SESSION, now)
            self._finish(self._assembled())  # the answer to the close is not waited for
            self._unclosed = out[0]
            return out
        asked = {p.payload.offset for p in self._pending.values()}
        out = []
        for off, size in missing:
            if len(self._pending) >= READ_WINDOW:
                break
            if off not in asked:
                out += self._request("read", P.OP_READ_FILE, now, offset=off, size=size)
        return out

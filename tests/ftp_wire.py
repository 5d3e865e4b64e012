"""The in-memory FTP wire of the FTP tests and the seed sweep (bench/bench_ftp_sweep.py): one
FtpClient and one FtpServer (or ArduPilot's request queue in front of it) joined by a link
with latency and scripted faults, on a fake clock. No sockets."""

from __future__ import annotations

import heapq

from protean_mav.mavlink.ftp import protocol as P
from protean_mav.mavlink.ftp.server import FileSystem, FsError, RequestQueue

PEER = (255, 190)


class MemFs(FileSystem):
    """Files in a dict; a write replaces the file on close; ``reject`` refuses closes."""

    def __init__(self, files=None, reject=False):
        self.files = dict(files or {})
        self.reject = reject
        self.closed_writes = 0

    def stat_size(self, path):
        if path not in self.files:
            raise FsError(P.ERR_FILE_NOT_FOUND)
        return len(self.files[path])

    def open_read(self, path):
        self.stat_size(path)
        return self.files[path]

    def open_write(self, path, create):
        if not create and path not in self.files:
            raise FsError(P.ERR_FILE_NOT_FOUND)
        return [path, bytearray(b"" if create else self.files[path])]

    def write(self, handle, offset, data):
        buf = handle[1]
        if len(buf) < offset + len(data):
            buf.extend(bytes(offset + len(data) - len(buf)))
        buf[offset:offset + len(data)] = data

    def close_write(self, handle):
        self.closed_writes += 1
        if self.reject:
            raise FsError(P.ERR_FAIL_ERRNO, 22)
        self.files[handle[0]] = bytes(handle[1])

    def truncate(self, path, size):
        if path not in self.files:
            raise FsError(P.ERR_FILE_NOT_FOUND)
        self.files[path] = self.files[path][:size]


class Wire:
    """Client <-> server with a one-way latency; ``fault(direction, n, payload)`` returns
    the payloads to deliver instead (``[]`` drops, two copies duplicate)."""

    def __init__(self, client, server, *, latency_s=0.02, fault=None):
        self.c, self.s = client, server
        self.latency_s = latency_s
        self.fault = fault
        self.now = 0.0
        self.q: list = []
        self.k = 0
        self.sent = {"up": 0, "down": 0}
        self.log: list[tuple[str, P.Payload]] = []

    def put(self, direction, payloads):
        for raw in payloads:
            n = self.sent[direction]
            self.sent[direction] += 1
            self.log.append((direction, P.Payload.unpack(raw)))
            copies = self.fault(direction, n, raw) if self.fault else [raw]
            for c in copies:
                self.k += 1
                heapq.heappush(self.q, (self.now + self.latency_s, self.k, direction, c))

    def server_due(self):
        return self.now + 0.001 if self.s.busy else None

    def run(self, first, limit_s=120.0):
        self.put("up", first)
        while not self.c.done:
            times = [t for t in (self.q[0][0] if self.q else None, self.c.next_timeout,
                                 self.server_due()) if t is not None]
            if not times:
                break
            self.now = max(self.now, min(times))
            assert self.now < limit_s, "the client hangs"
            self.put("down", [raw for _p, raw in self.s.poll(self.now)])
            while self.q and self.q[0][0] <= self.now:
                _, _, d, raw = heapq.heappop(self.q)
                if d == "up":
                    self.put("down", [r for _p, r in self.s.feed(raw, PEER, self.now)])
                else:
                    self.put("up", self.c.feed(raw, self.now))
            self.put("up", self.c.poll(self.now))
        return self.c


class QueuedWire(Wire):
    """A Wire to ArduPilot's request queue (5 deep, one worker, a burst holds it) in front of
    the server, its bursts paced as on a radio (``burst_interval_s``)."""

    def __init__(self, client, server, **kw):
        super().__init__(client, RequestQueue(server), **kw)

    def server_due(self):
        return self.s.next_due()

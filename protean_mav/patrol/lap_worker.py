"""The endless patrol's laps planned off its message loop: a worker plans lap L + 1 while
lap L flies, and hands it to the loop's timetable (``EndlessPatrol.adopt``), so the loop
never stops draining the link for a lap it does not need yet (a copter lap stepped in
Python took 4-8 s of CPU in the loop, 16-21 s of wall time under load: BENCHMARKS.md,
"Copter lap planning").

The worker plans with a timetable of its own (``EndlessPatrol`` of the same key): a lap is
a pure function of the key and its number, so the lap it hands over has the bits the loop
would have planned (tests/test_lap_worker.py). Two kinds:

- ``process`` (the default): a child process (multiprocessing, ``spawn``: no fork of a
  process that may hold threads) fed lap numbers through a pipe; the lap comes back as its
  arrays (``Lap.arrays``, the schedule cache's form). It does not compete with the loop
  for the interpreter lock, and it runs at a lower priority (``CHILD_NICE``). It ignores
  SIGINT (the terminal's Ctrl-C reaches the whole process group; the patrol stops it) and
  ends when the pipe closes, so a patrol killed with SIGKILL leaves no worker behind.
- ``thread``: a daemon thread in the patrol's process (no start-up cost; its Python
  bytecode shares the interpreter lock with the loop: it gets a turn every
  ``sys.getswitchinterval()``, 5 ms).

A lap the worker could not plan (an error) is left to the loop, which plans it when it needs
it and raises the error it always raised. The worker writes nothing: stopping it at any
moment loses a lap in memory, no file.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import threading
from collections.abc import Callable
from typing import Any

from ..planning.endless import EndlessPatrol
from ..planning.endless_laps import Lap

WORKER_KINDS = ("process", "thread")

#: The child's niceness over the patrol's: on a busy machine the loop gets the CPU first
#: (the lap it plans is due a lap's flight later).
CHILD_NICE = 5

#: Seconds ``close`` waits for the worker to end: a process is terminated (SIGTERM, then
#: SIGKILL after this long), a daemon thread mid-lap is left to end with the patrol.
CLOSE_WAIT_S = 2.0


def _plan_in_child(conn, key, cache: bool) -> None:
    """The ``process`` worker: lap numbers in, (L, arrays or None, error text) out, until
    the pipe closes or None comes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the patrol stops it, not the terminal
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # (blocked from its start)
    os.nice(CHILD_NICE)
    patrol = EndlessPatrol(key, cache=cache)
    while True:
        try:
            L = conn.recv()
        except (EOFError, OSError):
            return
        if L is None:
            return
        try:
            conn.send((L, patrol.lap(L).arrays(), None))
        except (EOFError, OSError, BrokenPipeError):
            return
        except Exception as exc:  # noqa: BLE001 - the loop plans it again and says why
            try:
                conn.send((L, None, f"{type(exc).__name__}: {exc}"))
            except (EOFError, OSError):
                return


class LapWorker:
    """Plans the laps ``want`` asks for, one at a time, in the order asked; ``poll`` hands
    the finished ones to ``patrol`` (the loop's timetable). Not thread-safe: the loop alone
    calls it."""

    def __init__(self, patrol: EndlessPatrol, kind: str = "process", *,
                 on_error: Callable[[int, str], None] | None = None):
        if kind not in WORKER_KINDS:
            raise ValueError(f"lap worker kind must be one of {', '.join(WORKER_KINDS)}")
        self.patrol = patrol
        self.kind = kind
        self.on_error = on_error
        self.pending: set[int] = set()  # asked, not yet handed over
        self.failed: set[int] = set()  # the worker could not plan them: the loop will
        self.planned = 0  # laps handed over
        self._closed = False
        self._proc: Any = None
        self._conn: Any = None
        self._thread: threading.Thread | None = None
        self._requests: queue.Queue = queue.Queue()
        self._results: queue.Queue = queue.Queue()
        if kind == "process":
            ctx = multiprocessing.get_context("spawn")
            self._conn, child = ctx.Pipe()
            self._proc = ctx.Process(target=_plan_in_child, name="protean-mav-laps",
                                     args=(child, patrol.key, patrol.uses_cache), daemon=True)
            # a Ctrl-C while the child imports would print its traceback: it starts with
            # SIGINT blocked (the mask survives exec) and ignores it from then on
            old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            try:
                self._proc.start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
            child.close()
        else:
            own = EndlessPatrol(patrol.key, cache=patrol.uses_cache)
            self._thread = threading.Thread(target=self._plan_in_thread, args=(own,),
                                            name="protean-mav-laps", daemon=True)
            self._thread.start()

    def _plan_in_thread(self, own: EndlessPatrol) -> None:
        while True:
            L = self._requests.get()
            if L is None:
                return
            try:
                self._results.put((L, own.lap(L), None))
            except Exception as exc:  # noqa: BLE001 - the loop plans it again and says why
                self._results.put((L, None, f"{type(exc).__name__}: {exc}"))

    # ---- the loop's side -------------------------------------------------------------
    def ready(self, L: int) -> bool:
        """Lap L is in the loop's timetable (planned, or handed over), or the worker gave
        it up (then the loop plans it when it needs it)."""
        self.poll()
        return self.patrol.has_lap(L) or L in self.failed

    def want(self, L: int) -> None:
        """Plan lap L in the background, unless it is ready or asked for already."""
        if self._closed or L in self.pending or self.ready(L):
            return
        self.pending.add(L)
        if self._proc is not None:
            try:
                if self._conn is None:
                    raise BrokenPipeError
                self._conn.send(L)
            except (OSError, BrokenPipeError):  # the worker died: the loop plans it
                self._give_up(L, "the lap worker ended")
        elif self._thread is not None and self._thread.is_alive():
            self._requests.put(L)
        else:
            self._give_up(L, "the lap worker ended")

    def poll(self) -> int:
        """Hand the laps the worker finished to the timetable; how many."""
        got = 0
        while True:
            item = self._next_result()
            if item is None:
                return got
            L, lap, error = item
            self.pending.discard(L)
            if lap is None:
                self._give_up(L, error or "no lap")
                continue
            if not isinstance(lap, Lap):
                lap = Lap.from_arrays(lap)
            self.patrol.adopt(lap)
            self.planned += 1
            got += 1

    def wait(self, timeout_s: float) -> int:
        """Block until the worker hands over a lap (or ``timeout_s`` passes), then ``poll``:
        for a caller that cannot go on without a lap (a resume's start, a test)."""
        got = self.poll()
        if got or not self.pending:
            return got
        item = self._next_result(timeout_s)
        if item is not None:
            self._put_back = item
        return self.poll()

    _put_back: Any = None

    def _next_result(self, timeout_s: float = 0.0):
        if self._put_back is not None:
            item, self._put_back = self._put_back, None
            return item
        if self._conn is not None:
            try:
                if not self._conn.poll(timeout_s):
                    return None
                return self._conn.recv()
            except (EOFError, OSError):
                for L in sorted(self.pending):
                    self._give_up(L, "the lap worker ended")
                self.pending.clear()
                self._conn = None
                return None
        try:
            return self._results.get(timeout=timeout_s) if timeout_s > 0 else \
                self._results.get_nowait()
        except queue.Empty:
            return None

    def _give_up(self, L: int, why: str) -> None:
        self.pending.discard(L)
        self.failed.add(L)
        if self.on_error is not None:
            self.on_error(L, why)

    def close(self) -> None:
        """Stop the worker: a lap in the making is dropped (it wrote nothing)."""
        if self._closed:
            return
        self._closed = True
        if self._proc is not None:  # it writes nothing: ended where it is
            self._proc.terminate()
            self._proc.join(CLOSE_WAIT_S)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(CLOSE_WAIT_S)
            if self._conn is not None:
                self._conn.close()
        elif self._thread is not None:
            self._requests.put(None)
            self._thread.join(CLOSE_WAIT_S)

    @property
    def alive(self) -> bool:
        if self._proc is not None:
            return bool(self._proc.is_alive())
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> LapWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

"""One interface for running many independent tasks: ``executor.map(fn, shared, tasks)`` (``LocalExecutor``, ``DaskExecutor``).

``fn(shared, task)`` must be a pure function (a task's random numbers come from the task,
never from the worker), so every executor returns the same list, in task order:

- ``LocalExecutor(workers)``: a local process pool (``concurrent.futures``); ``shared`` is
  sent once to each worker process by the pool initializer, not with every task;
  ``workers=1`` runs in this process.
- ``DaskExecutor(address)``: a running dask.distributed cluster (``pip install
  'protean-mav[dask]'``); ``shared`` is scattered to the workers once.

``on_done(done, total)`` is called as tasks finish (progress on a terminal).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from urllib.parse import urlsplit

from ..errors import ProteanError

_SHARED = None


def _init_worker(shared) -> None:
    global _SHARED
    _SHARED = shared


def _call(fn, task):
    return fn(_SHARED, task)


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class LocalExecutor:
    def __init__(self, workers: int | None = None):
        if workers is not None and workers < 1:
            raise ProteanError(f"--workers must be at least 1, got {workers}")
        self.workers = workers or default_workers()

    def describe(self) -> str:
        return f"local pool of {self.workers} process(es)"

    def map(self, fn: Callable, shared, tasks: Sequence,
            on_done: Callable[[int, int], None] | None = None) -> list:
        total = len(tasks)
        if self.workers == 1 or total <= 1:
            here: list = []
            for k, t in enumerate(tasks):
                here.append(fn(shared, t))
                if on_done:
                    on_done(k + 1, total)
            return here

        # fork shares the parent's imported modules; fall back to spawn where unavailable
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        out: list = [None] * total
        with ProcessPoolExecutor(min(self.workers, total), mp_context=ctx,
                                 initializer=_init_worker, initargs=(shared,)) as pool:
            futs = {pool.submit(_call, fn, t): k for k, t in enumerate(tasks)}
            for done, fut in enumerate(as_completed(futs), 1):
                out[futs[fut]] = fut.result()
                if on_done:
                    on_done(done, total)
        return out


class DaskExecutor:
    def __init__(self, address: str, timeout_s: float = 5.0):
        try:
            from distributed import Client
        except ImportError:
            raise ProteanError(
                "--scheduler needs dask.distributed: pip install 'protean-mav[dask]'"
            ) from None
        if not isinstance(address, str) or "://" not in address:
            raise ProteanError(f"scheduler address {address!r} is not like tcp://HOST:PORT")
        _probe(address, timeout_s)
        try:
            self.client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ProteanError(f"cannot reach the Dask scheduler at {address}: "
                               f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                               ) from None
        self.address = address

    def describe(self) -> str:
        n = len(self.client.scheduler_info().get("workers", {}))
        return f"Dask cluster at {self.address} ({n} worker(s))"

    def close(self) -> None:
        self.client.close()

    def map(self, fn: Callable, shared, tasks: Sequence,
            on_done: Callable[[int, int], None] | None = None) -> list:
        shared_f = self.client.scatter(shared, broadcast=True)
        futs = [self.client.submit(fn, shared_f, t, pure=False) for t in tasks]
        out: list = []
        for fut in futs:  # in task order; the cluster runs them all meanwhile
            out.append(fut.result())
            if on_done:
                on_done(len(out), len(tasks))
        return out


def _probe(address: str, timeout_s: float) -> None:
    """Fail fast, in one sentence, when nothing listens at a tcp:// address (the Dask client
    would retry until its timeout and then raise a long error)."""

    u = urlsplit(address)
    if u.scheme != "tcp":
        return  # tls://, ucx://...: leave it to dask
    try:
        host, port = u.hostname, u.port
    except ValueError:
        host = port = None
    if not host or not port:
        raise ProteanError(f"scheduler address {address!r} is not like tcp://HOST:PORT")
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        raise ProteanError(f"cannot reach the Dask scheduler at {address}: "
                           f"{exc.strerror or type(exc).__name__}") from None


def make_executor(scheduler: str | None, workers: int | None):
    return DaskExecutor(scheduler) if scheduler else LocalExecutor(workers)

"""The endless patrol's laps planned off its loop (patrol/lap_worker.py): the laps a worker
hands over are the laps the loop would plan, bit for bit; the ring keeps deciding its
writes while a slow lap is planned, writes nothing of a lap not planned yet, and says so;
stopping the worker (or killing the patrol) leaves no process behind."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from copter_yard import yard_mission

from protean_mav.mavlink.ring_writer import PatrolRun
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.mission.items import home_item
from protean_mav.patrol.lap_worker import LapWorker
from protean_mav.patrol.ring import Ring, RingLayout
from protean_mav.patrol.stream import KeyStream, sentinel_factory
from protean_mav.planning.endless import EndlessPatrol
from protean_mav.planning.key import MissionKey
from protean_mav.planning.plan_mission import plan_new_mission
from protean_mav.sim import copter_kernel

REPO = Path(__file__).resolve().parents[1]


def yard_key_of(folder: Path, seed: bytes, tmax_s: float = 150.0) -> MissionKey:
    """An endless copter key of the yard loop (~1 item a second of t_max)."""
    doc = yard_mission()
    doc["features"][0]["properties"]["tmax_s"] = tmax_s
    path = folder / "yard.geojson"
    path.write_text(json.dumps(doc))
    geo = load_mission(path)
    key = MissionKey(None, None, source="keyed", keyed_secret=hashlib.sha256(seed).digest())
    planned = plan_new_mission(geo, source=key.entropy())
    return key.bound_to(mission_document(planned.geo)).as_endless()


@pytest.fixture(scope="module")
def yard_key(tmp_path_factory):
    """tests/test_lap_speed.py's seed "8": its lap 0 overruns t_max, so lap 1 starts late
    (the carry from lap to lap is planned by the worker too)."""
    return yard_key_of(tmp_path_factory.mktemp("lapworker"), b"8")


def same_lap(a, b) -> bool:
    x, y = a.arrays(), b.arrays()
    return sorted(x) == sorted(y) and all(
        x[k].dtype == y[k].dtype and x[k].shape == y[k].shape and x[k].tobytes() == y[k].tobytes()
        for k in x)


@pytest.mark.parametrize("kind", ["process", "thread"])
def test_the_worker_hands_over_the_laps_the_loop_would_plan(yard_key, kind):
    loop = EndlessPatrol(yard_key)
    with LapWorker(loop, kind) as worker:
        for L in (0, 1, 2):
            worker.want(L)
        while worker.pending:
            worker.wait(60.0)
        assert worker.planned == 3 and not worker.failed
    alone = EndlessPatrol(yard_key)
    for L in (0, 1, 2):
        assert loop.has_lap(L)
        assert same_lap(loop.lap(L), alone.lap(L)), L


def test_the_ring_goes_on_deciding_while_a_slow_lap_is_planned(tmp_path, monkeypatch):
    # The slow lap: the copter's follower stepped in Python (a machine where the compiled
    # kernel was not built), 0.7 s of CPU for lap 1 of this key (t_max 75 s, 76 items a lap),
    # planned by a thread worker.
    key = yard_key_of(tmp_path, b"11", tmax_s=75.0)
    patrol = EndlessPatrol(key)
    patrol.lap(0)  # the first upload's lap, planned before the loop as `patrol` does
    kernel = copter_kernel._kernel
    monkeypatch.setattr(copter_kernel, "_kernel", None)
    with LapWorker(patrol, "thread") as worker:
        stream = KeyStream(patrol, planner=worker)
        n0 = len(patrol.lap_items(0))
        layout = RingLayout(1, n0 + 2)  # the first upload: lap 0 and the sentinel
        ring, _ = Ring.start(layout, stream,
                             sentinel_factory(stream, "loiter", home_item(patrol.home_lonlat, 0.0)))
        assert ring.written == n0 and not patrol.has_lap(1)
        ring.observe(layout.seq_of(n0 - 40))  # the vehicle flew most of lap 0: room for lap 1
        assert ring.next_write(0.0) is None  # lap 1 is not planned: nothing to write yet
        assert ring.held_back and stream.unplanned_lap == 1 and 1 in worker.pending
        turns = 0
        while 1 in worker.pending:  # the loop's turns (each waits 50 ms, as on the link)
            assert ring.next_write(0.0) is None
            assert not patrol.has_lap(1)  # the loop did not plan it itself
            turns += 1
            worker.wait(0.05)
        assert turns >= 2  # the loop was never stopped by lap 1's planning
        w = ring.next_write(0.0)  # lap 1 is planned now: the refill writes into it
        assert w is not None and not ring.held_back and ring.prepared_to > n0
        assert [it.x for it in w.items[:3]] == [stream.item(w.first_n + k).x for k in range(3)]
    monkeypatch.setattr(copter_kernel, "_kernel", kernel)  # (the same bits, sooner)
    assert same_lap(patrol.lap(1), EndlessPatrol(key).lap(1))


def test_a_refill_held_back_by_a_lap_is_said_once_as_the_lead_runs_low(capsys):
    class _Stream:
        unplanned_lap = 7

    class _Ring:
        held_back = True
        low_lead_s = 60.0
        stream = _Stream()
        lead = 100.0

        def lead_s(self, t_s):
            return self.lead

    run = PatrolRun.__new__(PatrolRun)
    run.ring, run.t_s = _Ring(), 0.0
    run._say_waiting()
    assert capsys.readouterr().err == ""  # lead enough: nothing to say yet
    run.ring.lead = 41.0
    run._say_waiting()
    run._say_waiting()
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["protean-mav patrol: lap 7 is not planned yet (its planning takes longer "
                   "than the vehicle flies): the ring waits for it with 41 s of fresh path "
                   "left"]
    assert run.lap_waits == 1


def test_stopping_the_worker_while_it_works_leaves_no_process(yard_key):
    worker = LapWorker(EndlessPatrol(yard_key), "process")
    for L in range(6):
        worker.want(L)
    pid = worker._proc.pid
    worker.close()  # at once: the child is importing or planning, and writes nothing
    assert not worker.alive
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_a_worker_that_died_leaves_its_laps_to_the_loop(yard_key):
    said = []
    worker = LapWorker(EndlessPatrol(yard_key), "process",
                       on_error=lambda L, why: said.append((L, why)))
    fd = os.pidfd_open(worker._proc.pid)
    try:
        os.kill(worker._proc.pid, signal.SIGKILL)
        assert select.select([fd], [], [], 60.0)[0]
    finally:
        os.close(fd)
    worker.want(3)
    assert worker.ready(3) and 3 in worker.failed and not worker.pending
    assert said == [(3, "the lap worker ended")]
    worker.close()


@pytest.mark.parametrize("how", ["SIGKILL", "Ctrl-C"])
def test_a_patrol_stopped_or_killed_leaves_no_worker(yard_key, how):
    # A process with a worker planning a lap: SIGKILL (no cleanup runs: the worker sees the
    # pipe close), or Ctrl-C (SIGINT to the whole process group, as a terminal sends it:
    # the worker ignores it, the patrol's KeyboardInterrupt stops it; no traceback).
    code = ("import pickle, sys, time\n"
            "from protean_mav.patrol.lap_worker import LapWorker\n"
            "from protean_mav.planning.endless import EndlessPatrol\n"
            "w = LapWorker(EndlessPatrol(pickle.loads(sys.stdin.buffer.read())), 'process')\n"
            "try:\n"
            "    w.want(0); w.wait(120.0)\n"
            "    print(w._proc.pid, flush=True)\n"
            "    w.want(1)\n"
            "    time.sleep(600)\n"
            "except KeyboardInterrupt:\n"
            "    print('stopped', flush=True)\n"
            "finally:\n"
            "    w.close()\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO,
                            start_new_session=True)
    assert proc.stdin is not None and proc.stdout is not None and proc.stderr is not None
    proc.stdin.write(pickle.dumps(yard_key))
    proc.stdin.close()
    child = int(proc.stdout.readline())
    fd = os.pidfd_open(child)
    try:
        if how == "SIGKILL":
            proc.kill()
        else:
            os.killpg(proc.pid, signal.SIGINT)
        proc.wait(30)
        ready, _, _ = select.select([fd], [], [], 60.0)  # readable when the worker ends
        assert ready, "the worker outlived the patrol by a minute"
    finally:
        os.close(fd)
    out, err = proc.stdout.read().decode(), proc.stderr.read().decode()
    proc.stdout.close()
    proc.stderr.close()
    if how == "Ctrl-C":
        assert out.strip() == "stopped" and proc.returncode == 0
        assert "Traceback" not in err, err

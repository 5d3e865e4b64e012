"""Benchmark: `patrol` SIGKILLed at the worst moments, then resumed (issue 17).

Two runs, each a fresh key (`plan --endless`, campus patrol), protean-sitl rover
`--capacity 60` at a speed-up, and the real `protean-mav patrol --laps N`, its link to the
vehicle through a UDP relay in this process that reads every frame each way and SIGKILLs
the patrol at the moment asked:

- **mid-write**: in the middle of a refill's prepare: after MISSION_WRITE_PARTIAL_LIST of
  four or more slots, as soon as its second MISSION_ITEM_INT has been passed on (two items
  stored, the rest never sent, no MISSION_ACK);
- **wrap**: as the vehicle takes the ring's DO_JUMP: MISSION_CURRENT goes from the ring's
  last slot to its first.

Then at once `patrol --resume --laps N` (straight to the vehicle), and when it ends the
vehicle is left to fly its fresh path and the sentinel (`--on-exhausted hold`, both
processes: a NAV_LOITER_UNLIM at the last fresh waypoint, so that the end is seen without
the way home). Judged from the SITL's own track (bench/patrol_runs.py, as
bench_patrol_acceptance): every waypoint flown, before and after the kill and up to the
last fresh one, the key's next, none twice, none skipped; the replay p95 over the N laps;
and at the end the vehicle still, on the last fresh waypoint.

``--vehicle copter``: the same campus loop flown by a copter (bench/patrol_runs.py
``COPTER_CAMPUS``): home, the take-off, slots 2..58, the DO_JUMP; the wrap is
MISSION_CURRENT 58 -> 2; killed and resumed in the air.

Run: `python -m bench.bench_patrol_kill [--laps 2] [--speedup 10] [--only mid-write,wrap]
[--vehicle copter]`
(about 3 minutes a run at the defaults: the
resume takes ~9 s of wall time to start on a loaded 2-core machine, and must come within
the lead, ~60 s of the vehicle's time at a refill in a zig-zag: 20x was too fast for it). Prints the results as Markdown; exit 1 when a
check fails.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as M

from bench import patrol_runs as pr
from bench.bench_patrol_acceptance import (
    CAPACITY,
    Checks,
    Patrol,
    judge_flight,
    machine,
    period_s,
    pr_home,
    ring_slots,
    say,
    sitl,
)


class KillingRelay:
    """A UDP relay between the patrol (``url``) and the SITL (``port``) that SIGKILLs the
    patrol at the first moment ``mode`` names, and from then on passes nothing more from
    it (a new patrol talks to the SITL directly)."""

    def __init__(self, sitl_port: int, mode: str, first_seq: int, jump_seq: int):
        self.mode, self.first, self.last = mode, first_seq, jump_seq - 1
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(("127.0.0.1", sitl_port))
        self.up = M.MAVLink(None)
        self.up.robust_parsing = True
        self.down = M.MAVLink(None)
        self.down.robust_parsing = True
        self.peer = None
        self.pid: int | None = None
        self.killed: dict | None = None
        self.write: tuple[int, int] | None = None  # the prepare in flight: start, end
        self.sent_items: list[int] = []
        self.current: int | None = None
        self._stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.front.getsockname()[1]}"

    def close(self) -> None:
        self._stop = True
        self.thread.join(5)
        self.front.close()
        self.back.close()

    def _kill(self, why: dict) -> None:
        if self.pid is not None and self.killed is None:
            os.kill(self.pid, signal.SIGKILL)
            self.killed = {**why, "wall": time.monotonic()}

    def _uplink(self, data: bytes) -> None:
        """Follow the prepare in flight (a partial write of four slots or more)."""
        for m in self.up.parse_buffer(data) or []:
            t = m.get_type()
            if t == "MISSION_WRITE_PARTIAL_LIST" and m.end_index - m.start_index >= 3:
                self.write, self.sent_items = (m.start_index, m.end_index), []
            elif t == "MISSION_ITEM_INT" and self.write and \
                    self.write[0] <= m.seq <= self.write[1] and m.seq not in self.sent_items:
                self.sent_items.append(m.seq)

    def _downlink(self, data: bytes) -> None:
        for m in self.down.parse_buffer(data) or []:
            if m.get_type() == "MISSION_CURRENT":
                seq = int(m.seq)
                if self.mode == "wrap" and self.current == self.last and seq == self.first:
                    self._kill({"moment": f"MISSION_CURRENT {self.last} -> {seq} (the DO_JUMP "
                                          "taken)"})
                self.current = seq

    def _run(self) -> None:
        while not self._stop:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.1)
            for s in ready:
                data, addr = s.recvfrom(65536)
                if s is self.front:
                    if self.killed is not None:
                        continue  # the old patrol is dead; nothing more from it
                    self.peer = addr
                    self._uplink(data)
                    self.back.send(data)
                    w = self.write
                    if self.mode == "mid-write" and w and self.sent_items[-1:] == [w[0] + 1]:
                        self._kill({"moment": f"MISSION_WRITE_PARTIAL_LIST {w[0]}..{w[1]}, "
                                              f"items {w[0]}..{w[0] + 1} sent, "
                                              f"{w[1] - w[0] - 1} never"})
                else:
                    self._downlink(data)
                    if self.peer is not None and self.killed is None:
                        self.front.sendto(data, self.peer)


HOLD = ("--on-exhausted", "hold")


class _Unsaid(Checks):
    """judge_flight's checks, kept without a progress line: this bench reports two."""

    def check(self, run: str, what: str, ok: bool, detail: str = "") -> bool:
        self.rows.append((run, what, bool(ok), detail))
        return bool(ok)


def run_killed(checks: Checks, work: Path, mode: str, laps: int, speedup: float,
               vehicle: str = "rover") -> dict:
    from protean_mav.mission.frame import LocalFrame

    fl = pr.flown(vehicle)
    name = f"kill-{mode}" if vehicle == "rover" else f"kill-{mode}-{vehicle}"
    outdir = fl.plan(work / f"{name}-key")
    per = period_s(outdir)
    s, track, _ = sitl(work, name, "--vehicle", fl.vehicle, "--capacity", str(CAPACITY),
                       "--speedup", str(speedup))
    # rover: home 0, slots 1..58, jump 59; copter: home 0, take-off 1, slots 2..58, jump 59
    relay = KillingRelay(s.port, mode, fl.first_seq, CAPACITY - 1)
    res: dict = {"mode": mode, "vehicle": vehicle}
    try:
        say(f"{name}: patrol --laps {laps} through the relay; SIGKILL at the {mode} moment")
        p = Patrol(work, name, outdir, relay.url, "--laps", str(laps), *HOLD)
        relay.pid = p.proc.pid
        deadline = time.monotonic() + laps * per / speedup + 120
        while relay.killed is None and p.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        p.proc.wait(30)
        rows = p.rows()
        killed = relay.killed
        checks.check(name, f"SIGKILLed at the {mode} moment", killed is not None,
                     (killed or {}).get("moment", p.stderr()[-300:]))
        if killed is None:
            return res
        last = rows[-1] if rows else {}
        res.update(moment=killed["moment"], t_kill_s=last.get("t_s"),
                   lead_at_kill_s=last.get("lead_s"))
        say(f"{name}: killed ({killed['moment']}) near t {last.get('t_s')} s, lead "
            f"{last.get('lead_s')} s; patrol --resume --laps {laps} at once")
        q = Patrol(work, f"{name}-resumed", outdir, s.url, "--resume", "--laps", str(laps),
                   *HOLD)
        rc = q.follow(name, int(last.get("lap", 0)), laps * per)
        err = q.stderr()
        checks.check(name, "patrol --resume resumed (no new upload) and ran its laps",
                     rc == 0 and "resumed: the vehicle flies slot" in err
                     and "patrol started at" not in err,
                     err.strip().splitlines()[0] if err else f"rc {rc}")
        res["resumed"] = err.strip().splitlines()[0] if err else ""
        qrows = q.rows()
        lead_end = qrows[-1]["lead_s"] if qrows else 0.0
        say(f"{name}: left alone after --laps (lead {lead_end} s): the fresh path, the hold")
        time.sleep((lead_end + 40.0) / speedup)
        res["t_end_s"] = (qrows[-1]["t_s"] if qrows else laps * per) + lead_end
    finally:
        relay.close()
        s.close()
    slots = ring_slots(p.stderr()) or CAPACITY - fl.first_seq - 1
    # judged as the acceptance runs are; of their checks, this bench keeps the order and
    # the replay (the 0.6 m share and the lead are the acceptance runs' own)
    judged = _Unsaid()
    res.update(judge_flight(judged, name, outdir, track, laps * per, slots, [q.summary()],
                            p95_from_s=fl.judged_from_s, first_seq=fl.first_seq))
    checks.check(name, judged.rows[1][1], judged.rows[1][2], judged.rows[1][3])
    tr = pr.read_track(track)
    order = pr.waypoint_order(outdir, tr, res.get("t_end_s", laps * per) + 5.0, slots,
                              first_seq=fl.first_seq)
    checks.check(name, "every waypoint flown, to the last fresh one, the key's next, none "
                 "twice", order["flown"] > 0 and order["not_the_next"] == 0,
                 f"{order['in_order']} of {order['flown']} in order, "
                 f"{order['an_earlier_one']} repeats, first wrong {order['first_wrong']}")
    res.update(flown_all=order["flown"], in_order_all=order["in_order"],
               repeats_all=order["an_earlier_one"])
    frame = LocalFrame(*pr_home(outdir))
    x, y = frame.to_enu(tr["lon_deg"], tr["lat_deg"])
    tail = tr["time_s"] >= tr["time_s"][-1] - 20.0
    still = float(np.hypot(np.ptp(x[tail]), np.ptp(y[tail])))
    held = tr["current_item"][tail]
    checks.check(name, "then the sentinel holds: still, on one slot",
                 still <= 0.5 and np.ptp(held) == 0,
                 f"moved {still:.2f} m in its last 20 s, on slot(s) {sorted(set(held.tolist()))}")
    res.update(still_m=round(still, 2), held_slot=int(held[-1]))
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_patrol_kill",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--laps", type=int, default=1)
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--only", default="mid-write,wrap")
    ap.add_argument("--vehicle", choices=("rover", "copter"), default="rover",
                    help="the campus patrol flown by a rover, or by a copter (take-off, then "
                         "the ring: slots 2..58; the replay judged after the first 15 s)")
    ap.add_argument("--work", type=Path, default=None, help="keep the runs' files here")
    a = ap.parse_args(argv)
    checks = Checks()
    load0 = pr.load_str()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        work = a.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for mode in a.only.split(","):
            results.append(run_killed(checks, work, mode, a.laps, a.speedup, a.vehicle))
    print(f"\nMachine: {machine()}; `python -m bench.bench_patrol_kill --laps {a.laps} "
          f"--speedup {a.speedup:g} --vehicle {a.vehicle}`; load average {load0} at the start, {pr.load_str()} at "
          f"the end; {len(checks.rows) - len(checks.failed)} of {len(checks.rows)} checks "
          "passed.\n")
    print("| killed at | t s (lead s) at the kill | resumed | waypoints flown / in order / "
          "repeats | replay p95 m | min lead s (resumed) | to the last fresh one: flown / in order / repeats; the end |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        if "waypoints_flown" not in r:
            continue
        print(f"| {r['moment']} | {r['t_kill_s']} ({r['lead_at_kill_s']}) | `{r['resumed']}` | "
              f"{r['waypoints_flown']} / {r['in_order']} / {r['an_earlier_one']} | "
              f"{r['p95_m']} | {r['min_lead_s']} | {r['flown_all']} / {r['in_order_all']} / "
              f"{r['repeats_all']}; then on slot {r['held_slot']}, moved {r['still_m']} m in "
              "its last 20 s |")
    if checks.failed:
        print("\nFailed checks:")
        for run, what, _, detail in checks.failed:
            print(f"- {run}: {what} ({detail})")
    return 1 if checks.failed else 0


if __name__ == "__main__":
    sys.exit(main())

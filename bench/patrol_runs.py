"""One `protean-mav patrol` run against a `protean-sitl` process, measured from outside:
the helpers bench/bench_patrol_radio.py and bench/bench_patrol_soak.py share.

A run is two processes this module starts and watches: ``python -m protean_mav.sitl``
(udpin on an ephemeral loopback port, ``--track`` and ``--stats-file``) and the real
``python -m protean_mav patrol OUTDIR --connect ...``. While the patrol runs, its RSS
(/proc/PID/status VmRSS) is sampled; its CPU time comes from ``os.wait4``'s rusage when it
exits. The SITL's counters (bytes on the air by message type each way, through its radio
model) are snapshotted with SIGUSR1 when the patrol says the patrol started, and written
again when the SITL stops, so the refills' bytes are told apart from the first upload's.

Judged from the SITL's own files, not from what the patrol says of itself:

- **replay error**: the track's positions (vehicle boot time) against the key's timetable
  (``Replay.enu_at``) from start.json's ``start_time_boot_ms``, p95 per hour of patrol;
- **waypoints in order, none twice**: each time the track's current slot changes, the
  vehicle has just reached the item in the slot it left; the slots are flown in ring
  order, so that item is the key's next (the stream, lap after lap), and the vehicle must
  be at its waypoint within the acceptance radius plus a margin. An old item left in a
  slot (a repeat) would have put it elsewhere (``waypoint_order``).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from patrol_track import (  # noqa: E402,F401
    key_replay,
    read_track,
    replay_error,
    start_s,
    waypoint_order,
)

MISSION = ROOT / "missions" / "campus_patrol.geojson"
#: Refill traffic: the mission-protocol messages of a partial write, each way (MISSION_CURRENT
#: and MISSION_ITEM_REACHED are telemetry the vehicle streams anyway).
REFILL_UP = ("MISSION_WRITE_PARTIAL_LIST", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK")
REFILL_DOWN = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")


def plan_endless(outdir: Path, mission: Path = MISSION) -> Path:
    subprocess.run([sys.executable, "-m", "protean_mav", "plan", str(mission), "-o",
                    str(outdir), "--endless"], cwd=ROOT, check=True, capture_output=True)
    return outdir


#: The campus loop flown by a copter: at 10 m, the yard copter's 4 m/s ceiling. Not the
#: copter tests' yard loop (tests/copter_yard.py, t_max 150 s): some of its laps cannot be
#: flown in t_max (a fresh key's laps 2 and 3 planned 15.1 s and 9.7 s over, docs/patrol.md),
#: and a late lap shows in the replay error whatever the ring does; the campus laps of
#: 500 s fit (4 of 4 within 0.04 s of t_max, ~1.1 m/s, 90 items).
COPTER_CAMPUS = {"vehicle": "copter", "altitude_m": 10.0, "max_speed_mps": 4.0}


@dataclass(frozen=True)
class Flown:
    """What one vehicle kind's patrol runs need: its mission (a fresh key each run), the
    SITL's ``--vehicle`` and the ring's place in the mission (``patrol/stream.py``
    ``first_ring_seq``): home, on a copter the take-off, the ring, the DO_JUMP."""

    vehicle: str
    mission: dict | None  # a GeoJSON written next to the key; None: missions/campus
    first_seq: int
    #: Mission time before which the replay error is not judged: a copter's take-off is
    #: not in the key's timetable (lap 0 starts at the MISSION_START, the copter climbs
    #: first and the law catches it up on the first legs; tests/test_patrol_copter_sitl.py
    #: judges from 15 s too).
    judged_from_s: float = 0.0
    on_exhausted: str = "rtl"

    def plan(self, outdir: Path) -> Path:
        if self.mission is None:
            return plan_endless(outdir)
        path = outdir.parent / f"{outdir.name}-{self.vehicle}.geojson"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.mission))
        return plan_endless(outdir, path)

    def capacity(self, slots: int) -> int:
        return self.first_seq + slots + 1


def flown(vehicle: str) -> Flown:
    """The campus patrol, flown by a rover or by a copter (``COPTER_CAMPUS``)."""
    if vehicle == "rover":
        return Flown("rover", None, 1)
    doc = json.loads(MISSION.read_text())
    for f in doc["features"]:
        if f["properties"].get("role") == "patrol":
            f["properties"].update(COPTER_CAMPUS)
    return Flown("copter", doc, 2, judged_from_s=15.0, on_exhausted="loiter")


@dataclass
class RunResult:
    args: dict
    returncode: int
    stderr: str
    summary: dict | None
    wall_s: float
    patrol_cpu_s: float
    patrol_maxrss_kb: int
    sitl_cpu_s: float
    rss_kb: list[tuple[float, float, int]] = field(default_factory=list)  # wall, t_s, kB
    patrol_t_s: float = 0.0  # the patrol's last progress line: mission time it ran to
    stats_start: dict | None = None
    stats_end: dict | None = None
    track: Path | None = None
    outdir: Path | None = None


def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _last_t_s(path: Path) -> float:
    """t_s of the patrol's last JSON progress line (0 before the first)."""
    try:
        with path.open("rb") as fh:
            fh.seek(max(0, path.stat().st_size - 600))
            lines = fh.read().decode(errors="replace").strip().splitlines()
    except OSError:
        return 0.0
    for line in reversed(lines):
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if "t_s" in row:
            return float(row["t_s"])
    return 0.0


def _wait4(proc: subprocess.Popen, block: bool):
    pid, status, ru = os.wait4(proc.pid, 0 if block else os.WNOHANG)
    if pid == 0:
        return None
    proc.returncode = os.waitstatus_to_exitcode(status)
    return ru


def run(outdir: Path, work: Path, *, sitl_args: list[str], patrol_args: list[str],
        sample_s: float = 2.0, timeout_s: float = 3600.0, log=None) -> RunResult:
    """Start the SITL and the patrol, sample the patrol's RSS until it ends, stop the SITL."""
    work.mkdir(parents=True, exist_ok=True)
    track, stats = work / "track.csv", work / "sitl_stats.json"
    sitl = subprocess.Popen([sys.executable, "-m", "protean_mav.sitl", "--connect",
                             "udpin:127.0.0.1:0", "--track", str(track), "--stats-file",
                             str(stats), *sitl_args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert sitl.stdout is not None
    banner = sitl.stdout.readline()
    if not banner.startswith("listening on "):
        sitl.kill()
        raise SystemExit(f"protean-sitl did not start: {banner!r} {sitl.stderr.read()}")
    port = int(banner.rsplit(":", 1)[1])
    out_path, err_path = work / "patrol.out", work / "patrol.err"
    t0 = time.monotonic()
    with out_path.open("w") as out, err_path.open("w") as err:
        patrol = subprocess.Popen([sys.executable, "-m", "protean_mav", "patrol", str(outdir),
                                   "--connect", f"udpout:127.0.0.1:{port}", *patrol_args],
                                  cwd=ROOT, stdout=out, stderr=err)
    rss: list[tuple[float, float, int]] = []
    stats_start = None
    ru = None
    next_sample = time.monotonic()
    try:
        while ru is None:
            now = time.monotonic()
            if now - t0 > timeout_s:
                patrol.send_signal(signal.SIGTERM)
            if stats_start is None and "patrol started at" in err_path.read_text():
                sitl.send_signal(signal.SIGUSR1)
                for _ in range(100):  # the snapshot is written by the SITL's main thread
                    time.sleep(0.05)
                    if stats.exists():
                        break
                stats_start = json.loads(stats.read_text()) if stats.exists() else {}
            if now >= next_sample:
                kb = _rss_kb(patrol.pid)
                if kb is not None:
                    rss.append((now - t0, _last_t_s(out_path), kb))
                    if log and len(rss) % 30 == 0:
                        log(f"  wall {now - t0:6.0f} s  patrol t {rss[-1][1]:8.0f} s  "
                            f"RSS {kb / 1024:.1f} MB")
                next_sample = now + sample_s
            ru = _wait4(patrol, block=False)
            if ru is None:
                select.select([], [], [], 0.2)
    finally:
        if ru is None:
            patrol.kill()
            ru = _wait4(patrol, block=True)
        wall = time.monotonic() - t0
        sitl.send_signal(signal.SIGTERM)
        sru = _wait4(sitl, block=True)
    lines = out_path.read_text().strip().splitlines()
    summary = None
    if lines:
        try:
            summary = json.loads(lines[-1]).get("summary")
        except ValueError:
            summary = None
    return RunResult(args={"sitl": sitl_args, "patrol": patrol_args},
                     returncode=patrol.returncode, stderr=err_path.read_text(),
                     summary=summary, wall_s=wall,
                     patrol_cpu_s=ru.ru_utime + ru.ru_stime, patrol_maxrss_kb=ru.ru_maxrss,
                     sitl_cpu_s=(sru.ru_utime + sru.ru_stime) if sru else float("nan"),
                     rss_kb=rss, patrol_t_s=_last_t_s(out_path), stats_start=stats_start,
                     stats_end=json.loads(stats.read_text()) if stats.exists() else None,
                     track=track if track.exists() else None, outdir=outdir)


# ---- judging the flight: tests/patrol_track.py (read_track, start_s, replay_error,
# waypoint_order), shared with the copter SITL test


def p95_by_hour(t: np.ndarray, err: np.ndarray, until_s: float) -> list[tuple[int, float, int]]:
    """(hour, p95 m, samples) for each hour of patrol (the last one may be partial)."""
    out = []
    for h in range(int(np.ceil(until_s / 3600.0))):
        sel = (t >= 3600.0 * h) & (t < min(3600.0 * (h + 1), until_s))
        if sel.any():
            out.append((h, float(np.percentile(err[sel], 95)), int(sel.sum())))
    return out


def air_between(start: dict, end: dict, key: str, names=None) -> dict[str, tuple[int, int]]:
    """(frames, bytes) on the air by message type between two SITL snapshots: ``key``
    ``rx_air`` is ground to vehicle (as the vehicle's radio received them, lost ones
    included), ``tx_air`` vehicle to ground (what its radio sent, lost ones included)."""
    a, b = start.get(key, {}), end.get(key, {})
    out = {}
    for n in (names if names is not None else b):
        f = b.get(n, [0, 0])[0] - a.get(n, [0, 0])[0]
        size = b.get(n, [0, 0])[1] - a.get(n, [0, 0])[1]
        if f or size:
            out[n] = (f, size)
    return out


def refill_air(start: dict, end: dict) -> dict[str, dict[str, tuple[int, int]]]:
    """The refill messages' (frames, bytes) each way (``up``, ``down``)."""
    return {"up": air_between(start, end, "rx_air", REFILL_UP),
            "down": air_between(start, end, "tx_air", REFILL_DOWN)}


def rss_growth_mb(rss: list[tuple[float, float, int]], warm_s: float) -> tuple[float, float,
                                                                             float]:
    """RSS after ``warm_s`` of patrol time (imports, first laps planned), at the end, and
    the largest growth over the first, in MB."""
    after = [kb for _, t, kb in rss if t >= warm_s] or [kb for _, _, kb in rss]
    return after[0] / 1024, after[-1] / 1024, (max(after) - after[0]) / 1024


def load_str() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.1f} / {b:.1f} / {c:.1f}"

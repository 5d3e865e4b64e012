"""Benchmark: issue 17's acceptance runs of the endless patrol, as a new user runs them.

Every run plans the bundled campus patrol with `protean-mav plan --endless` (a fresh key),
starts `protean-sitl --capacity 60` (a rover, ephemeral loopback port, its own --track) and
the real `protean-mav patrol` command, then judges the flight from the SITL's own track
(bench/patrol_runs.py: every waypoint flown is the key's next, in order, none twice; the
replay error against the key's timetable), never from what the patrol says of itself.

1. clean: `patrol --laps N` on a vehicle asked for its capacity (the ring is sized by the
   NO_SPACE probe: 58 slots expected). Waypoints flown vs the key, repeats, replay p95 over
   the N laps (<= 0.5 m), zig-zag (AWG) waypoints passed within 0.6 m (>= 98 %), the least
   lead (>= 30 s), refills written again (0).
2. kill: SIGKILL `patrol` in lap 3 at a moment of long lead. (a) `patrol --resume` with
   another mission's key at once: refused, nothing written; then nobody restarts it: the
   vehicle flies its fresh path, then the sentinel's RTL (home, then holding), no slot
   flown twice; `patrol --resume` then refuses (the vehicle no longer patrols). (b) on a
   second vehicle, killed the same way: `patrol --resume --laps N` at once carries on:
   laps 4..N as in 1 (at --resume-speedup: the resume takes seconds of wall time to start).
3. lossy: as 1 through protean-sitl's radio model losing 20 % of the datagrams each way,
   the whole run: no write lost (every waypoint flown is the key's), none twice, lead >= 30 s.
4. bad input, each one line on stderr, a non-zero exit and nothing written to the vehicle
   (its mission read back unchanged, or no mission received): MAVSDK's MissionRawServer as
   the autopilot (no partial write), a vehicle storing 10 items (less than a ring's
   smallest: the item flown, the one loaded next, two sentinel blocks and a commit),
   a bounded mission's key, `--hours 0`.

Prints one progress line per step (elapsed wall time first), the results as a Markdown
block for BENCHMARKS.md, and exits 1 when any check fails.

Run: `python -m bench.bench_patrol_acceptance` (about 45 minutes at the default speed-ups,
10x, the lossy run 5x); `--laps 2 --only clean` for a short look.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np

from bench import patrol_runs as pr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from upload_helpers import MavsdkAutopilot, Sitl, sample_items, stored_mission  # noqa: E402

CAPACITY = 60
P95_MAX_M = 0.5
ZIGZAG_WITHIN_M = 0.6
ZIGZAG_SHARE = 0.98
MIN_LEAD_S = 30.0
#: The mission messages that change what a vehicle stores.
WRITES = ("MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST", "MISSION_ITEM_INT", "MISSION_ITEM",
          "MISSION_CLEAR_ALL")

T0 = time.monotonic()


def say(text: str) -> None:
    print(f"[{time.monotonic() - T0:7.1f} s] {text}", flush=True)


class Checks:
    def __init__(self):
        self.rows: list[tuple[str, str, bool, str]] = []

    def check(self, run: str, what: str, ok: bool, detail: str = "") -> bool:
        self.rows.append((run, what, bool(ok), detail))
        say(f"  {'ok  ' if ok else 'FAIL'} {run}: {what}{' - ' + detail if detail else ''}")
        return bool(ok)

    @property
    def failed(self) -> list:
        return [r for r in self.rows if not r[2]]


# ---- processes ---------------------------------------------------------------------------
def patrol_cmd(outdir: Path, url: str, *args: str) -> list[str]:
    return [sys.executable, "-m", "protean_mav", "patrol", str(outdir), "--connect", url,
            "--timeout", "60", *args]


def run_patrol(outdir: Path, url: str, *args: str, timeout_s: float = 600.0):
    return subprocess.run(patrol_cmd(outdir, url, *args), cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout_s)


class Patrol:
    """`protean-mav patrol` in the background, its JSON progress lines read as they come."""

    def __init__(self, work: Path, name: str, outdir: Path, url: str, *args: str):
        self.out, self.err = work / f"{name}.out", work / f"{name}.err"
        with self.out.open("w") as o, self.err.open("w") as e:
            self.proc = subprocess.Popen(patrol_cmd(outdir, url, *args), cwd=ROOT, stdout=o,
                                         stderr=e)

    def rows(self) -> list[dict]:
        out = []
        for line in self.out.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if "t_s" in row:
                out.append(row)
        return out

    def wait_for(self, pred, timeout_s: float) -> dict | None:
        """The first progress row for which ``pred`` holds (None: the patrol ended first)."""
        deadline = time.monotonic() + timeout_s
        seen = 0
        while time.monotonic() < deadline:
            rows = self.rows()
            for row in rows[seen:]:
                if pred(row):
                    return row
            seen = len(rows)
            if self.proc.poll() is not None:
                return None
            time.sleep(0.1)
        return None

    def kill_in_lap_3(self, lead_s: float, timeout_s: float) -> dict | None:
        """SIGKILL at the first progress row of lap 3 (index 2) with ``lead_s`` of fresh
        path or more: that row (None: the patrol ended first)."""
        row = self.wait_for(lambda r: r["lap"] == 2 and r["lead_s"] >= lead_s, timeout_s)
        self.proc.kill()
        self.proc.wait(30)
        return row

    def follow(self, name: str, lap: int, timeout_s: float) -> int:
        """Say each new lap (after index ``lap``) until the patrol ends; its exit code."""
        while self.proc.poll() is None:
            row = self.wait_for(lambda r, lap=lap: r["lap"] > lap, timeout_s)
            if row is None:
                break
            lap = row["lap"]
            say(f"{name}: lap {lap + 1} (t {row['t_s']:.0f} s, lead {row['lead_s']} s, "
                f"written {row['items_written']})")
        return self.wait(120)

    def wait(self, timeout_s: float) -> int:
        return self.proc.wait(timeout=timeout_s)

    def summary(self) -> dict | None:
        for line in reversed(self.out.read_text().splitlines()):
            if line.startswith('{"summary"'):
                return json.loads(line)["summary"]
        return None

    def stderr(self) -> str:
        return self.err.read_text()


def sitl(work: Path, name: str, *args: str) -> tuple[Sitl, Path, Path]:
    track, stats = work / f"{name}-track.csv", work / f"{name}-stats.json"
    return (Sitl("--track", str(track), "--stats-file", str(stats), *args), track, stats)


def writes_received(sitl_proc: Sitl, stats: Path) -> dict[str, int]:
    """Frames of WRITES the vehicle has received so far (its SIGUSR1 snapshot)."""
    before = stats.stat().st_mtime_ns if stats.exists() else None
    sitl_proc.proc.send_signal(signal.SIGUSR1)
    for _ in range(100):
        time.sleep(0.05)
        if stats.exists() and stats.stat().st_mtime_ns != before:
            break
    rx = json.loads(stats.read_text()).get("rx_air", {})
    return {n: rx.get(n, [0, 0])[0] for n in WRITES}


def one_line_refusal(proc) -> tuple[bool, str]:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    return proc.returncode != 0 and len(lines) == 1, (lines[-1] if lines else "(no stderr)")


# ---- judging -----------------------------------------------------------------------------
def closest(px: np.ndarray, py: np.ndarray, wx: float, wy: float) -> float:
    """Closest approach of the polyline (px, py) to (wx, wy)."""
    ax, ay = px[:-1], py[:-1]
    dx, dy = px[1:] - ax, py[1:] - ay
    dd = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.clip(np.where(dd > 0, ((wx - ax) * dx + (wy - ay) * dy) / dd, 0.0), 0.0, 1.0)
    return float(np.hypot(ax + u * dx - wx, ay + u * dy - wy).min())


def zigzag_within(outdir: Path, tr: dict, until_s: float) -> tuple[int, int, int]:
    """(AWG waypoints of the laps up to ``until_s``, how many the track passed within
    ZIGZAG_WITHIN_M, how many the key's own timetable passes within it), the closest
    approach taken on the track's segments near each one's due time (the timetable's at
    20 ms steps): a rover turns for the next waypoint once within its acceptance radius."""
    from protean_mav.mission.frame import LocalFrame
    from protean_mav.planning.key import load_key
    from protean_mav.planning.planner import ADDITIONAL
    from protean_mav.planning.replay import Replay

    patrol = Replay.from_key(load_key(outdir / "patrol.key")).patrol
    frame = LocalFrame(*patrol.home_lonlat)
    t = tr["time_s"] - pr.start_s(outdir)
    x, y = frame.to_enu(tr["lon_deg"], tr["lat_deg"])
    total = near = planned = 0
    for L in range(int(np.ceil(until_s / patrol.period_s))):
        lap = patrol.lap(L)
        wx, wy = frame.to_enu(lap.lonlat[:, 0], lap.lonlat[:, 1])
        for k in np.flatnonzero(lap.kind == ADDITIONAL):
            if lap.t_s[k] > until_s:
                continue
            total += 1
            sel = np.flatnonzero(np.abs(t - lap.t_s[k]) <= 10.0)
            if sel.size >= 2:
                near += int(closest(x[sel], y[sel], wx[k], wy[k]) <= ZIGZAG_WITHIN_M)
            ts = np.arange(lap.t_s[k] - 10.0, lap.t_s[k] + 10.0, 0.02)
            qx, qy = patrol.enu_at(ts)
            planned += int(closest(np.asarray(qx), np.asarray(qy), wx[k], wy[k])
                           <= ZIGZAG_WITHIN_M)
    return total, near, planned


def judge_flight(checks: Checks, run: str, outdir: Path, track: Path, until_s: float,
                 slots: int, summaries: list[dict | None], *, p95_from_s: float = 0.0,
                 first_seq: int = 1) -> dict:
    tr = pr.read_track(track)
    order = pr.waypoint_order(outdir, tr, until_s, slots, first_seq=first_seq)
    t, err = pr.replay_error(outdir, tr)
    sel = (t >= p95_from_s) & (t <= until_s)
    p95 = float(np.percentile(err[sel], 95)) if sel.any() else float("nan")
    total, near, planned = zigzag_within(outdir, tr, until_s)
    leads = [s.get("min_lead_s") for s in summaries if s]
    rewritten = sum(int(s.get("write_failures", 0)) for s in summaries if s)
    texts = [x for s in summaries if s for x in s.get("write_failure_texts", [])]
    res = {"waypoints_flown": order["flown"], "in_order": order["in_order"],
           "not_the_next": order["not_the_next"], "an_earlier_one": order["an_earlier_one"],
           "p95_m": round(p95, 3), "zigzag": total, "zigzag_within": near,
           "zigzag_timetable_within": planned,
           "min_lead_s": min((x for x in leads if x is not None), default=None),
           "rewritten": rewritten, "write_failure_texts": texts[-3:],
           "items_written": sum(int(s.get("items_written", 0)) for s in summaries if s)}
    checks.check(run, "every waypoint flown is the key's next, none twice",
                 order["flown"] > 0 and order["not_the_next"] == 0,
                 f"{order['in_order']} of {order['flown']} in order, "
                 f"{order['an_earlier_one']} repeats, first wrong {order['first_wrong']}")
    checks.check(run, f"replay p95 <= {P95_MAX_M} m", p95 <= P95_MAX_M,
                 f"p95 {p95:.3f} m over {int(sel.sum())} track samples")
    share = near / total if total else 0.0
    checks.check(run, f">= {ZIGZAG_SHARE:.0%} of zig-zag waypoints within {ZIGZAG_WITHIN_M} m",
                 share >= ZIGZAG_SHARE, f"{near} of {total} ({100 * share:.2f} %); the key's "
                 f"timetable itself passes {planned} of them within {ZIGZAG_WITHIN_M} m")
    checks.check(run, f"lead never below {MIN_LEAD_S:.0f} s",
                 res["min_lead_s"] is not None and res["min_lead_s"] >= MIN_LEAD_S,
                 f"min lead {res['min_lead_s']} s")
    checks.check(run, "no refill written again", rewritten == 0,
                 f"{rewritten} rewritten {texts[-3:]}")
    return res


def laps_flown(outdir: Path, until_s: float) -> float:
    from protean_mav.planning.key import load_key
    from protean_mav.planning.replay import Replay

    return until_s / Replay.from_key(load_key(outdir / "patrol.key")).patrol.period_s


PLAN_ARGS: list[str] = []


def plan_endless(outdir: Path) -> Path:
    """`protean-mav plan missions/campus_patrol.geojson -o OUTDIR --endless` (a fresh key)."""
    subprocess.run([sys.executable, "-m", "protean_mav", "plan", str(pr.MISSION), "-o",
                    str(outdir), "--endless", *PLAN_ARGS], cwd=ROOT, check=True,
                   capture_output=True)
    return outdir


def period_s(outdir: Path) -> float:
    from protean_mav.planning.key import load_key
    from protean_mav.planning.replay import Replay

    return Replay.from_key(load_key(outdir / "patrol.key")).patrol.period_s


def ring_slots(stderr: str) -> int | None:
    for line in stderr.splitlines():
        if "ring of " in line and "slots" in line:
            return int(line.split("ring of ")[1].split()[0])
    return None


# ---- the runs ----------------------------------------------------------------------------
def run_clean(checks: Checks, work: Path, laps: int, speedup: float, *, name="clean",
              loss: float = 0.0) -> dict:
    outdir = plan_endless(work / f"{name}-key")
    per = period_s(outdir)
    extra = ["--loss", str(loss), "--seed", "17"] if loss else []
    say(f"{name}: protean-sitl --capacity {CAPACITY} --speedup {speedup:g}"
        + (f" --loss {loss:g}" if loss else "") + f"; patrol --laps {laps} "
        f"({laps * per:.0f} s of patrol, ~{laps * per / speedup / 60:.1f} min)")
    s, track, _ = sitl(work, name, "--capacity", str(CAPACITY), "--speedup", str(speedup),
                       *extra)
    try:
        p = Patrol(work, name, outdir, s.url, "--laps", str(laps))
        rc = p.follow(name, -1, laps * per)
    finally:
        s.close()
    err = p.stderr()
    slots = ring_slots(err) or 0
    summ = p.summary() or {}
    checks.check(name, "patrol exits 0 after its laps, never out of fresh path",
                 rc == 0 and summ.get("exhausted") is False,
                 f"rc {rc}, exhausted {summ.get('exhausted')}, last t "
                 f"{(p.rows() or [{}])[-1].get('t_s')} s")
    checks.check(name, f"ring sized by asking the vehicle: {CAPACITY - 2} slots",
                 slots == CAPACITY - 2, err.splitlines()[0] if err else "")
    res = judge_flight(checks, name, outdir, track, laps * per, slots or CAPACITY - 2,
                       [p.summary()])
    res.update(laps=laps, speedup=speedup, loss=loss, slots=slots)
    return res


def killed_in_lap_3(checks: Checks, work: Path, name: str, outdir: Path, laps: int,
                    speedup: float, lead_s: float):
    """A SITL and `patrol --laps`, SIGKILLed in lap 3 with ``lead_s`` of lead or more:
    (sitl, track, stats, patrol, its last progress row); row None (the SITL closed) when
    the patrol ended first."""
    s, track, stats = sitl(work, name, "--capacity", str(CAPACITY), "--speedup", str(speedup))
    p = Patrol(work, name, outdir, s.url, "--laps", str(laps))
    row = p.kill_in_lap_3(lead_s, 4 * period_s(outdir) / speedup + 120)
    if row is None:
        s.close()
        checks.check(name, "killed in lap 3", False, p.stderr()[-300:])
    return s, track, stats, p, row


def run_kill_exhaust(checks: Checks, work: Path, laps: int, speedup: float) -> dict:
    """2a: killed in lap 3, nobody restarts it."""
    from protean_mav.mission.frame import LocalFrame

    name = "kill-a"
    outdir = plan_endless(work / f"{name}-key")
    other = plan_endless(work / f"{name}-other-key")
    say(f"{name}: patrol --laps {laps}, SIGKILL in lap 3 at a lead >= 120 s, another key's "
        "--resume, then left alone")
    s, track, stats, p, row = killed_in_lap_3(checks, work, name, outdir, laps, speedup, 120.0)
    if row is None:
        return {}
    try:
        t_kill, killed_wall = row["t_s"], time.monotonic()
        say(f"{name}: SIGKILL at t {t_kill:.0f} s (lap 3), lead {row['lead_s']} s")
        # another patrol's folder: its key, and a start record (here this vehicle's own)
        (other / "start.json").write_text((outdir / "start.json").read_text())
        before = writes_received(s, stats)
        wrong = run_patrol(other, s.url, "--resume")
        writes = writes_received(s, stats)
        wrong_ok, wrong_line = one_line_refusal(wrong)
        checks.check(name, "--resume with another mission's key: one line, non-zero", wrong_ok,
                     wrong_line)
        checks.check(name, "... and nothing written", writes == before,
                     f"writes received before {before}, after {writes}")
        say(f"{name}: waiting for the fresh path, the RTL and the hold")
        # the lead, the way home (campus: <= 400 m at ~1.1 m/s) and a minute holding there
        time.sleep(max(0.0, (row["lead_s"] + 420.0) / speedup
                       - (time.monotonic() - killed_wall)))
        before = writes_received(s, stats)
        after = run_patrol(outdir, s.url, "--resume")
        writes = writes_received(s, stats)
    finally:
        s.close()
    ok, line = one_line_refusal(after)
    checks.check(name, "patrol --resume on the exhausted vehicle: one line, non-zero", ok, line)
    checks.check(name, "the refused --resume wrote nothing", writes == before,
                 f"writes received before {before}, after {writes}")
    slots = ring_slots(p.stderr()) or CAPACITY - 2
    tr = pr.read_track(track)
    # up to the last fresh waypoint (due at the kill + its lead); the slot after it is the
    # sentinel's RTL, which the vehicle leaves at home, not at a waypoint of the key's
    order = pr.waypoint_order(outdir, tr, t_kill + row["lead_s"] + 5.0, slots)
    checks.check(name, "every waypoint flown (before and after the kill) the key's next, "
                 "none twice", order["flown"] > 0 and order["not_the_next"] == 0,
                 f"{order['in_order']} of {order['flown']} in order, "
                 f"{order['an_earlier_one']} repeats")
    t, e = pr.replay_error(outdir, tr)
    off = (t > t_kill) & (e > 5.0)
    left_s = float(t[off][0]) if off.any() else float("nan")
    frame = LocalFrame(*pr_home(outdir))
    x, y = frame.to_enu(tr["lon_deg"], tr["lat_deg"])
    home_d = float(np.hypot(x[-1], y[-1]))
    tail = tr["time_s"] >= tr["time_s"][-1] - 30.0
    still = float(np.hypot(np.ptp(x[tail]), np.ptp(y[tail])))
    checks.check(name, "after the kill it flew its fresh path (on the timetable until the lead "
                 "ran out)", left_s - t_kill >= 0.8 * row["lead_s"],
                 f"left the timetable {left_s - t_kill:.0f} s after the kill; lead was "
                 f"{row['lead_s']} s")
    checks.check(name, "then the sentinel's RTL: home, and holding there",
                 home_d <= 3.0 and still <= 0.5,
                 f"{home_d:.2f} m from home at the end, moved {still:.2f} m in its last 30 s")
    return {"t_kill_s": t_kill, "lead_at_kill_s": row["lead_s"],
            "off_timetable_after_s": round(left_s - t_kill, 1), "home_m": round(home_d, 2),
            "flown": order["flown"], "not_the_next": order["not_the_next"],
            "repeats": order["an_earlier_one"], "refusal": line, "wrong_key": wrong_line}


def pr_home(outdir: Path) -> tuple[float, float]:
    from protean_mav.planning.key import load_key
    from protean_mav.planning.replay import Replay

    return Replay.from_key(load_key(outdir / "patrol.key")).patrol.home_lonlat


def run_kill_resume(checks: Checks, work: Path, laps: int, speedup: float) -> dict:
    """2b: killed in lap 3; this key's --resume at once: laps 4.. ."""
    name = "kill-b"
    outdir = plan_endless(work / f"{name}-key")
    per = period_s(outdir)
    say(f"{name}: patrol --laps {laps}, SIGKILL in lap 3 at a lead >= 200 s, then at once "
        f"patrol --resume --laps {laps}")
    s, track, _, p, row = killed_in_lap_3(checks, work, name, outdir, laps, speedup, 200.0)
    if row is None:
        return {}
    try:
        say(f"{name}: SIGKILL at t {row['t_s']:.0f} s (lap 3), lead {row['lead_s']} s")
        q = Patrol(work, f"{name}-resumed", outdir, s.url, "--resume", "--laps", str(laps))
        rc = q.follow(name, 2, laps * per)
    finally:
        s.close()
    err = q.stderr()
    checks.check(name, "patrol --resume resumed (no new upload) and ran to the end",
                 rc == 0 and "resumed: the vehicle flies slot" in err
                 and "patrol started at" not in err, err.strip().splitlines()[0] if err else "")
    res = judge_flight(checks, name, outdir, track, laps * per, ring_slots(p.stderr()) or 58,
                       [p.summary(), q.summary()])
    res.update(t_kill_s=row["t_s"], lead_at_kill_s=row["lead_s"])
    return res


def run_bad_input(checks: Checks, work: Path) -> dict:
    name = "bad"
    outdir = plan_endless(work / f"{name}-key")
    bounded = work / f"{name}-bounded"
    subprocess.run([sys.executable, "-m", "protean_mav", "plan", str(pr.MISSION), "-o",
                    str(bounded)], cwd=ROOT, check=True, capture_output=True)
    res = {}
    say(f"{name}: MAVSDK MissionRawServer as the autopilot")
    ap = MavsdkAutopilot()
    try:
        t0 = time.monotonic()
        proc = run_patrol(outdir, ap.url, "--laps", "1", timeout_s=120)
        took = time.monotonic() - t0
        ok, line = one_line_refusal(proc)
        checks.check(name, "MissionRawServer (no partial write): one line, non-zero",
                     ok and "partial" in line, f"{line} ({took:.1f} s)")
        checks.check(name, "... and no mission reached it", ap.missions == [],
                     f"{len(ap.missions)} missions received")
        res["mavsdk"] = line
    finally:
        ap.close()
    say(f"{name}: protean-sitl --capacity 10, a bounded key, --hours 0")
    s, _, stats = sitl(work, name, "--capacity", "10")
    try:
        held = upload_sample(s.url)  # a vehicle holding a mission of its own
        before = writes_received(s, stats)
        for what, key, args, word in (
                ("a vehicle storing 10 items", outdir, ("--laps", "1"), "fewer than"),
                ("a bounded mission's key", bounded, ("--laps", "1"), "bounded"),
                ("--hours 0", outdir, ("--hours", "0"), "--hours")):
            proc = run_patrol(key, s.url, *args, timeout_s=120)
            ok, line = one_line_refusal(proc)
            checks.check(name, f"{what}: one line, non-zero", ok and word in line, line)
            res[what] = line
        writes = writes_received(s, stats)
        now_held = [it.key() for it in stored_mission(s.url)]
    finally:
        s.close()
    checks.check(name, "the 10-item vehicle's mission read back unchanged", now_held == held,
                 f"{len(held)} items before, {len(now_held)} after")
    # what a vehicle too small sees: the probe (its last item written again as it is) and
    # MISSION_COUNTs it refuses (NO_SPACE); its mission is unchanged
    changed = {k: writes[k] - before[k] for k in WRITES if writes[k] != before[k]}
    res["writes_seen"] = changed
    return res


def upload_sample(url: str) -> list:
    """Upload 6 items (ArduPilot's home at 0 and 5 waypoints) with our own client; what the
    vehicle then holds, read back."""
    from protean_mav.mavlink.autopilot import find_autopilot
    from protean_mav.mavlink.link import open_link
    from protean_mav.mavlink.mission_client import MissionClient

    with open_link(url) as link:
        v = find_autopilot(link, timeout_s=30)
        MissionClient(link, v, deadline=time.monotonic() + 60).upload(sample_items(6))
    return [it.key() for it in stored_mission(url)]


def machine() -> str:
    return (f"{platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_patrol_acceptance",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--laps", type=int, default=10)
    ap.add_argument("--speedup", type=float, default=10.0,
                    help="SITL speed-up of the clean and kill runs (20x ran dry in lap 7 "
                         "once at load 7 on 2 cores)")
    ap.add_argument("--lossy-speedup", type=float, default=5.0,
                    help="SITL speed-up of the lossy run (each loss costs a re-send timeout "
                         "of wall time: at 10x the campus zig-zags were flown at 8.2 items "
                         "a wall second and refilled at 7.0 through 20 %% loss, and the ring "
                         "drained in each)")
    ap.add_argument("--resume-speedup", type=float, default=10.0,
                    help="SITL speed-up of the kill-and-resume run (a --resume under load "
                         "takes ~10 s of wall time to start: 200 s of lead at 20x)")
    ap.add_argument("--loss", type=float, default=0.2)
    ap.add_argument("--only", default="clean,kill-a,kill-b,lossy,bad",
                    help="comma-separated runs (clean, kill-a, kill-b, lossy, bad)")
    ap.add_argument("--work", type=Path, default=None, help="keep the runs' files here")
    ap.add_argument("--acceptance-radius", type=float, default=None,
                    help="plan with this waypoint radius, m (default: the mission's, 0.8)")
    a = ap.parse_args(argv)
    runs = a.only.split(",")
    global PLAN_ARGS
    PLAN_ARGS = [] if a.acceptance_radius is None else ["--acceptance-radius",
                                                        str(a.acceptance_radius)]
    checks = Checks()
    results = {}
    load0 = pr.load_str()
    with tempfile.TemporaryDirectory() as tmp:
        work = a.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        if "bad" in runs:
            results["bad"] = run_bad_input(checks, work)
        if "kill-a" in runs:
            results["kill-a"] = run_kill_exhaust(checks, work, a.laps, a.speedup)
        if "kill-b" in runs:
            results["kill-b"] = run_kill_resume(checks, work, a.laps, a.resume_speedup)
        if "clean" in runs:
            results["clean"] = run_clean(checks, work, a.laps, a.speedup)
        if "lossy" in runs:
            results["lossy"] = run_clean(checks, work, a.laps, a.lossy_speedup, name="lossy",
                                         loss=a.loss)
    load1 = pr.load_str()
    report(results, checks, a, load0, load1)
    return 1 if checks.failed else 0


def report(results: dict, checks: Checks, a, load0: str, load1: str) -> None:
    print(f"\n### Endless patrol: acceptance runs ({date.today().isoformat()})\n")
    print(f"Machine: {machine()}; `python -m bench.bench_patrol_acceptance --laps {a.laps} "
          f"--speedup {a.speedup:g} --resume-speedup {a.resume_speedup:g} --lossy-speedup "
          f"{a.lossy_speedup:g}"
          + (f" --acceptance-radius {a.acceptance_radius:g}" if a.acceptance_radius else "")
          + "`; campus patrol "
          f"(`plan --endless`, a fresh key per run), protean-sitl rover `--capacity "
          f"{CAPACITY}`; load average (1/5/15 min) {load0} at the start, {load1} at the "
          f"end; {len(checks.rows) - len(checks.failed)} of {len(checks.rows)} checks "
          "passed.\n")
    print("| run | laps | speed-up | waypoints flown / in order / repeats | replay p95 m | "
          "zig-zag within 0.6 m | min lead s | items written | rewritten |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in ("clean", "kill-b", "lossy"):
        r = results.get(name)
        if not r:
            continue
        zz = (f"{r['zigzag_within']} / {r['zigzag']} "
              f"({100 * r['zigzag_within'] / max(1, r['zigzag']):.2f} %; timetable "
              f"{r['zigzag_timetable_within']})")
        sp = {"lossy": a.lossy_speedup, "kill-b": a.resume_speedup}.get(name, a.speedup)
        print(f"| {name} | {a.laps} | {sp:g}x | {r['waypoints_flown']} / {r['in_order']} / "
              f"{r['an_earlier_one']} | {r['p95_m']} | {zz} | {r['min_lead_s']} | "
              f"{r['items_written']} | {r['rewritten']} |")
    k = results.get("kill-a")
    if k:
        print(f"\nkill-a: SIGKILL at t {k['t_kill_s']:.0f} s (lap 3, lead {k['lead_at_kill_s']}"
              f" s): on the timetable for {k['off_timetable_after_s']} s more, then RTL, "
              f"{k['home_m']} m from home at the end; {k['flown']} waypoints flown, "
              f"{k['not_the_next']} not the key's next; another key's `--resume` right after "
              f"the kill: {k['wrong_key']!r}; `--resume` at the end: {k['refusal']!r}")
    kb = results.get("kill-b")
    if kb:
        print(f"\nkill-b: SIGKILL at t {kb['t_kill_s']:.0f} s (lap 3, lead "
              f"{kb['lead_at_kill_s']} s); `--resume --laps` carried on (row above: all laps, "
              "both processes).")
    b = results.get("bad")
    if b:
        print("\nBad input (one line each, non-zero exit, nothing written):")
        for what, line in b.items():
            if what != "writes_seen":
                print(f"- {what}: `{line}`")
        print(f"- mission messages the 10-item vehicle received (the probe's rewrite of its "
              f"own last item, MISSION_COUNTs it refused): {b['writes_seen']}")
    if checks.failed:
        print("\nFailed checks:")
        for run, what, _, detail in checks.failed:
            print(f"- {run}: {what} ({detail})")


if __name__ == "__main__":
    sys.exit(main())

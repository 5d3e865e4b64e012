"""MAVLink FTP against the fastest peer, and read-back on a lossy radio (issue 23, item 5).

1. Upload: one plan of home + 330 items (331 in all) through ``protean-sitl --latency-ms
   50 --baud 57600`` (a fresh vehicle per run, empty mission), each contestant timed as a
   user waits for it, from process start to done:
   * ``protean-mav upload DIR --via ftp`` of this tree and of the baseline revision
     (default ``main``, unpacked with ``git archive`` and byte-compiled), to its exit;
     also this tree with ``--no-set-params`` (without the WP_RADIUS read and set);
   * MAVProxy ``--cmd "module load ftp; wp ftpload FILE.waypoints"`` until it prints
     "Sent waypoint of length 331": MAVProxy prints it when the last block is acknowledged,
     before its TerminateSession (the vehicle's verdict on the file) is answered
     (``mavproxy_ftp.py``: ``send_more_writes`` -> ``put_finished``); ours ends after
     that verdict, and after the WP_RADIUS check (read, set) unless ``--no-set-params``.
     The installed MAVProxy (1.8.74: pyproject.toml keeps it below 1.8.75, which requires
     vtk and opencv) runs with ``set param_ftp 0``: its parameter module downloads the
     parameters by FTP one second after it hears the vehicle, and its FTP module's
     ``cmd_get`` starts with ``terminate_session()``, which fails the put in progress
     ("Failed to send waypoints"), on every run through this radio, where the put takes
     longer than that second (without the radio model it ends first:
     tests/test_ftp_mavproxy.py). 1.8.75 rewrote the FTP module (queued transfers,
     sessions of their own) and needs no such setting: ``--mavproxy DIR`` adds a MAVProxy
     installed in DIR (``pip install --no-deps --target DIR MAVProxy==1.8.75``; its FTP and
     wp modules run headless without vtk or opencv).
   Contestants alternate within each repeat. Target: ours <= MAVProxy.
2. Read-back: the vehicle holds 300 items; ``FtpLink.read`` + decode of @MISSION, timed
   alone (in a process of each tree: link, heartbeat, then the read), at 0 % and 10 % loss
   each way (``--seed`` 1..N), 50 ms and 57,600 baud. Target: 10 % loss <= 2x loss-free.

Usage: ``python -m bench.bench_ftp_peers [--repeats 5] [--seeds 5] [--baseline main]
[--mavproxy DIR] [--write]`` (``--write`` replaces this benchmark's section of BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from datetime import UTC, datetime
from pathlib import Path

os.environ["MAVLINK20"] = "1"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from conftest import stop  # noqa: E402
from upload_helpers import Sitl, sample_items  # noqa: E402

from bench import cpu_model, write_section  # noqa: E402
from bench.bench_field import compile_bytecode, unpack  # noqa: E402
from protean_mav.formats.qgc_plan import plan_json  # noqa: E402
from protean_mav.formats.wpl import waypoints_text  # noqa: E402
from protean_mav.mission.items import renumber  # noqa: E402

BEGIN = "<!-- section: ftp-peers (bench/bench_ftp_peers.py, protean_mav/mavlink/ftp/) -->"
END = "<!-- end section: ftp-peers -->"
LATENCY_MS, BAUD = 50, 57600
HOME = (8.545594, 47.397742, 488.0)
UPLOAD_ITEMS, READ_ITEMS = 330, 300

READ_PROBE = textwrap.dedent('''
    import json, os, sys, time
    os.environ["MAVLINK20"] = "1"
    from protean_mav.mavlink.autopilot import find_autopilot
    from protean_mav.mavlink.ftp_transfer import FtpLink, read_plan
    from protean_mav.mavlink.link import open_link
    link = open_link(sys.argv[1])
    vehicle = find_autopilot(link, timeout_s=20)
    ftp = FtpLink(link, vehicle, deadline=time.monotonic() + 600)
    t0 = time.perf_counter()
    items = read_plan(ftp, 0)
    took = time.perf_counter() - t0
    print(json.dumps({"s": took, "items": len(items),
                      "resent": ftp.client.retransmissions}))
''')


def _mavproxy(home: Path | None = None) -> str:
    exe = (home / "bin" / "mavproxy.py") if home else Path(sys.executable).with_name("mavproxy.py")
    if not exe.exists():
        raise SystemExit(f"{exe} is not installed")
    return str(exe)


def time_ours(tree: Path, outdir: Path, url: str, *extra: str) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.pop("MAVLINK20", None)  # the tool selects MAVLink 2 itself
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "protean_mav", "upload", str(outdir),
                           "--connect", url, "--via", "ftp", "--no-signing-warning",
                           "--timeout", "120", *extra],
                          env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    took = time.perf_counter() - t0
    if proc.returncode != 0 or f"done: {UPLOAD_ITEMS + 1} mission items" not in proc.stdout:
        raise SystemExit(f"protean-mav upload ({tree}) failed: {proc.stdout}{proc.stderr}")
    return took


def time_mavproxy(wpfile: Path, url: str, workdir: Path, home: Path | None = None) -> float:
    """One `wp ftpload` of the installed MAVProxy (``home`` None: with ``set param_ftp 0``,
    the module docstring says why) or of the one installed in ``home``."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    setting = "set param_ftp 0; "
    if home is not None:
        env["PYTHONPATH"] = str(home)
        setting = ""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, _mavproxy(home), f"--master={url}",
                             "--target-system=1", "--target-component=1", "--daemon",
                             "--non-interactive",
                             f"--cmd=module load ftp; {setting}wp ftpload {wpfile}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=workdir, env=env)
    took = None
    log = []
    assert proc.stdout is not None
    for line in proc.stdout:
        log.append(line)
        if f"Sent waypoint of length {UPLOAD_ITEMS + 1}" in line:
            took = time.perf_counter() - t0
            break
        if "Failed to send" in line or time.perf_counter() - t0 > 120:
            break
    stop(proc)
    if took is None:
        raise SystemExit("MAVProxy wp ftpload did not finish:\n" + "".join(log[-30:]))
    return took


def mavproxy_version(home: Path | None = None) -> str:
    env = dict(os.environ, PYTHONPATH=str(home)) if home else None
    code = ("from importlib.metadata import version; import MAVProxy, os; "
            "print(version('MAVProxy'))") if home is None else (
            "import MAVProxy, os, glob; d = os.path.dirname(os.path.dirname(MAVProxy.__file__)); "
            "print(glob.glob(os.path.join(d, 'mavproxy-*.dist-info'))[0].split('-')[1]"
            ".replace('.dist', ''))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    return out.stdout.strip() or "?"


def bench_upload(trees: dict[str, Path], repeats: int, work: Path,
                 mavproxy: Path | None = None) -> dict[str, list[float]]:
    items = sample_items(UPLOAD_ITEMS)
    outdir = work / "mission"
    outdir.mkdir()
    (outdir / "mission.plan").write_text(plan_json(items, [], HOME, "rover"))
    wpfile = work / "mission.waypoints"
    wpfile.write_text(waypoints_text(items, HOME))
    times: dict[str, list[float]] = {}
    contestants = [(f"protean-mav upload --via ftp, {name}", tree, ()) for name, tree in
                   trees.items()]
    contestants.append(("protean-mav upload --via ftp --no-set-params, this tree",
                        trees["this tree"], ("--no-set-params",)))
    peers: list[tuple[str, None, tuple]] = [
        (f"MAVProxy {mavproxy_version()} wp ftpload (set param_ftp 0)", None, ())]
    if mavproxy is not None:
        peers.append((f"MAVProxy {mavproxy_version(mavproxy)} wp ftpload", None,
                      (str(mavproxy),)))
    for k in range(repeats):
        order = contestants + peers
        for name, tree, extra in order[k % len(order):] + order[:k % len(order)]:
            with Sitl("--latency-ms", str(LATENCY_MS), "--baud", str(BAUD)) as sitl:
                took = (time_mavproxy(wpfile, sitl.url, work,
                                      Path(extra[0]) if extra else None) if tree is None
                        else time_ours(tree, outdir, sitl.url, *extra))
            times.setdefault(name, []).append(took)
            print(f"upload {k + 1}/{repeats} {name}: {took:.2f} s", flush=True)
    return times


def bench_readback(trees: dict[str, Path], seeds: int, work: Path) -> dict:
    from protean_mav.mavlink.ftp.client import FtpClient  # noqa: F401 (this tree importable)
    from protean_mav.sitl import SitlConfig, Vehicle

    probe = work / "read_probe.py"
    probe.write_text(READ_PROBE)
    plan = renumber(sample_items(READ_ITEMS), 0)
    out: dict = {}
    runs = [(0.0, s) for s in range(1, 4)] + [(0.1, s) for s in range(1, seeds + 1)]
    for loss, seed in runs:
        for name, tree in trees.items():
            cfg = SitlConfig(connect="udpin:127.0.0.1:0", speedup=1, latency_ms=LATENCY_MS,
                             baud=BAUD, loss=loss, seed=seed)
            with Vehicle(cfg) as v:
                v.mission.replace_plan(0, plan)
                env = dict(os.environ, PYTHONPATH=str(tree))
                proc = subprocess.run([sys.executable, str(probe),
                                       f"udpout:127.0.0.1:{v.port}"], env=env,
                                      capture_output=True, text=True, timeout=900)
            if proc.returncode != 0:  # a failure is a result: counted, the run goes on
                why = proc.stderr.strip().splitlines()[-1:] or ["?"]
                out.setdefault(name, {}).setdefault(loss, []).append(
                    {"s": None, "resent": 0, "failed": why[0]})
                print(f"read-back {name}, loss {loss:.0%}, seed {seed}: FAILED {why[0]}",
                      flush=True)
                continue
            r = json.loads(proc.stdout)
            if r["items"] != READ_ITEMS:
                raise SystemExit(f"read-back ({name}) returned {r['items']} items")
            out.setdefault(name, {}).setdefault(loss, []).append(r)
            print(f"read-back {name}, loss {loss:.0%}, seed {seed}: {r['s']:.2f} s "
                  f"({r['resent']} re-sent)", flush=True)
    return out


def _fmt(xs: list[float]) -> str:
    return f"{min(xs):.2f} / {statistics.median(xs):.2f} / {max(xs):.2f}"


def render(args, up: dict, rb: dict, load0, load1, started: str) -> str:
    lines = [BEGIN, "",
             f"### MAVLink FTP: upload against MAVProxy, read-back at 10 % loss "
             f"({datetime.now(UTC):%Y-%m-%d})", "",
             f"Machine: {platform.machine()}, {cpu_model()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; `python -m bench.bench_ftp_peers --repeats "
             f"{args.repeats} --seeds {args.seeds} --baseline {args.baseline}"
             + (f" --mavproxy {args.mavproxy}" if args.mavproxy else "") + "` (started "
             f"{started} UTC); load average {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f} at "
             f"the start, {load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f} at the end (the "
             "machine is shared). Baseline = `" + args.baseline + "` from `git archive`, "
             "byte-compiled, in the same run.", "",
             f"Upload of home + {UPLOAD_ITEMS} items through `protean-sitl --latency-ms "
             f"{LATENCY_MS} --baud {BAUD}` (fresh vehicle each run), process start to done, "
             f"{args.repeats} runs each, alternating:", "",
             "| contestant | best / median / worst s |", "|---|---|"]
    for name, xs in up.items():
        lines.append(f"| {name} | {_fmt(xs)} |")
    lines += ["", f"Read-back of {READ_ITEMS} items (`FtpLink.read` + decode, timed alone), "
              f"{LATENCY_MS} ms each way, {BAUD} baud:", "",
              "| tree | loss | runs | best / median / worst s | re-sent (median) | "
              "median / loss-free median |", "|---|---|---|---|---|---|"]
    for name, by_loss in rb.items():
        ok0 = [r["s"] for r in by_loss[0.0] if r["s"] is not None]
        base = statistics.median(ok0) if ok0 else float("nan")
        for loss, runs in by_loss.items():
            xs = [r["s"] for r in runs if r["s"] is not None]
            failed = len(runs) - len(xs)
            n = f"{len(runs)}" + (f" ({failed} failed)" if failed else "")
            lines.append(f"| {name} | {loss:.0%} | {n} | {_fmt(xs) if xs else '-'} | "
                         f"{statistics.median(r['resent'] for r in runs):.0f} | "
                         + (f"{statistics.median(xs) / base:.2f}x |" if xs else "- |"))
    for name, by_loss in rb.items():
        for loss, runs in by_loss.items():
            for r in runs:
                if r["s"] is None:
                    lines.append(f"\n{name}, {loss:.0%}: failed: `{r['failed']}`")
    lines += ["", END]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=5, help="lossy read-back runs per tree")
    ap.add_argument("--baseline", default="main", help="git revision of today's code")
    ap.add_argument("--mavproxy", type=Path, help="also time the MAVProxy installed in DIR "
                    "(pip install --no-deps --target DIR MAVProxy==1.8.75)")
    ap.add_argument("--skip-upload", action="store_true")
    ap.add_argument("--skip-readback", action="store_true")
    ap.add_argument("--write", action="store_true", help="update BENCHMARKS.md")
    args = ap.parse_args(argv)
    started = f"{datetime.now(UTC):%H:%M}"
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        base = work / "baseline"
        base.mkdir()
        compile_bytecode(ROOT)
        trees = {"this tree": ROOT, args.baseline: unpack(args.baseline, base)}
        up = {} if args.skip_upload else bench_upload(trees, args.repeats, work,
                                                     args.mavproxy)
        rb = {} if args.skip_readback else bench_readback(trees, args.seeds, work)
    text = render(args, up, rb, load0, os.getloadavg(), started)
    print(text)
    if args.write:
        write_section(BEGIN, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

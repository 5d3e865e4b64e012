"""Mission-protocol read-back through a slow radio: ours against MAVProxy and MAVSDK.

One ``protean-sitl``-equivalent vehicle per run (``Vehicle`` in process, ``--latency-ms 50
--baud 57600``, telemetry at its defaults) holding home + 300 items (301); each contestant
reads the mission back by the mission protocol, in a process of its own, timed from the
request to the last item:

* ``MissionClient.download`` of this tree and of the baseline revision (default ``main``,
  unpacked with ``git archive`` and byte-compiled), after link and heartbeat;
* MAVProxy's ``wp list`` (``--cmd "set param_ftp 0; wp list"``), from its "Requesting 301
  waypoints" (MISSION_COUNT received) to "Saved waypoints to" (the last item);
* MAVSDK's ``MissionRaw.download_mission`` (through ``mavsdk_backend.MavsdkBackend``),
  after discovery.

The vehicle's link counts what went over the air (``LinkStats.tx_air`` / ``rx_air``):
MISSION_ITEM_INT sent and requests received, so a re-sent request shows. Contestants
alternate within each repeat. Target: ours within 1.1x of the best peer, or at the bound.

Usage: ``python -m bench.bench_readback [--repeats 3] [--baseline main] [--write]``
(``--write`` replaces this benchmark's section of BENCHMARKS.md).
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
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402
from upload_helpers import sample_items  # noqa: E402

from bench import cpu_model, write_section  # noqa: E402
from bench.bench_field import compile_bytecode, unpack  # noqa: E402
from bench.bench_ftp_peers import _mavproxy as mavproxy_exe  # noqa: E402
from protean_mav.mission.items import renumber  # noqa: E402
from protean_mav.sitl import SitlConfig, Vehicle  # noqa: E402

BEGIN = "<!-- section: readback (bench/bench_readback.py, protean_mav/mavlink/mission_protocol/) -->"
END = "<!-- end section: readback -->"
LATENCY_MS, BAUD = 50, 57600
ITEMS = 301  # home + 300
TRANSFER = {"MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_COUNT", "MISSION_ACK"}

OURS = textwrap.dedent('''
    import json, os, sys, time
    os.environ["MAVLINK20"] = "1"
    from protean_mav.mavlink.autopilot import find_autopilot
    from protean_mav.mavlink.link import open_link
    from protean_mav.mavlink.mission_client import MissionClient
    link = open_link(sys.argv[1])
    vehicle = find_autopilot(link, timeout_s=20)
    client = MissionClient(link, vehicle, deadline=time.monotonic() + 600)
    t0 = time.perf_counter()
    items = client.download()
    print(json.dumps({"s": time.perf_counter() - t0, "items": len(items),
                      "resent": client.retransmissions}))
''')

MAVSDK = textwrap.dedent('''
    import json, sys, time
    from protean_mav.mavlink.mavsdk_backend import MavsdkBackend
    backend = MavsdkBackend(sys.argv[1], deadline=time.monotonic() + 600)
    backend.connect(20)
    t0 = time.perf_counter()
    items = backend.download(0)
    print(json.dumps({"s": time.perf_counter() - t0, "items": len(items)}))
    backend.close()
''')


def frame_bytes(msg) -> int:
    return len(msg.pack(M.MAVLink(None, srcSystem=1, srcComponent=1)))


def bound(telemetry_bps: float) -> dict:
    """Bytes per item each way and the link's bounds for ``ITEMS`` items."""
    item = frame_bytes(M.MAVLink_mission_item_int_message(
        255, 190, 1, 3, 16, 0, 1, 0.0, 1.234, 0.0, float("nan"), 473977000, 85456000, 0.0, 0))
    request = frame_bytes(M.MAVLink_mission_request_int_message(1, 1, 1, 0))
    air = lambda n: n * 10.0 / BAUD  # noqa: E731 - 10 bits a byte on the radio
    rtt = 2 * LATENCY_MS / 1000 + air(item) + air(request)
    free_bps = BAUD / 10.0 - telemetry_bps  # what telemetry leaves of the downlink
    return {"item_bytes": item, "request_bytes": request, "rtt_s": rtt,
            "one_by_one_s": (ITEMS + 1) * rtt,
            "window5_s": rtt + ITEMS / 5 * rtt,
            "bandwidth_s": rtt + ITEMS * item / free_bps, "telemetry_bps": telemetry_bps}


def _probe(script: Path, url: str, tree: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, str(script), url], env=env, capture_output=True,
                          text=True, timeout=900, cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        return {"s": None, "failed": (proc.stderr.strip().splitlines() or ["?"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _mavproxy(url: str, work: Path) -> dict:
    proc = subprocess.Popen([sys.executable, mavproxy_exe(), f"--master={url}",
                             "--target-system=1", "--target-component=1", "--daemon",
                             "--non-interactive", "--cmd=set param_ftp 0; wp list"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=work, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    t0 = time.perf_counter()
    asked = done = None
    log = []
    assert proc.stdout is not None
    for line in proc.stdout:
        log.append(line)
        if f"Requesting {ITEMS} waypoints" in line:
            asked = time.perf_counter()
        if "Saved waypoints to" in line:
            done = time.perf_counter()
            break
        if time.perf_counter() - t0 > 300:
            break
    stop(proc)
    if asked is None or done is None:
        return {"s": None, "failed": "".join(log[-5:]).strip()}
    return {"s": done - asked, "items": ITEMS}


def run(trees: dict[str, Path], repeats: int, work: Path) -> tuple[dict, float]:
    (work / "ours.py").write_text(OURS)
    (work / "mavsdk_probe.py").write_text(MAVSDK)
    plan = renumber(sample_items(ITEMS), 0)
    contestants = [(f"protean-mav MissionClient.download, {name}", tree)
                   for name, tree in trees.items()]
    contestants += [("MAVProxy wp list", None), ("MAVSDK MissionRaw.download_mission", None)]
    out: dict = {}
    tel = []
    for k in range(repeats):
        order = contestants[k % len(contestants):] + contestants[:k % len(contestants)]
        for name, tree in order:
            cfg = SitlConfig(connect="udpin:127.0.0.1:0", speedup=1, latency_ms=LATENCY_MS,
                             baud=BAUD)
            with Vehicle(cfg) as v:
                v.mission.replace_plan(0, plan)
                url = f"udpout:127.0.0.1:{v.port}"
                t0 = time.monotonic()
                if tree is not None:
                    r = _probe(work / "ours.py", url, tree)
                elif name.startswith("MAVProxy"):
                    r = _mavproxy(url, work)
                else:
                    r = _probe(work / "mavsdk_probe.py", url, ROOT)
                took = time.monotonic() - t0
                st = v.stats()
            r["sent"] = st["tx_air"].get("MISSION_ITEM_INT", [0, 0])[0]
            r["asked"] = sum(st["rx_air"].get(t, [0])[0]
                             for t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"))
            mission = sum(b for n, (_f, b) in st["tx_air"].items() if n in TRANSFER)
            telemetry = sum(b for _f, b in st["tx_air"].values()) - mission
            tel.append(telemetry / took)
            out.setdefault(name, []).append(r)
            state = f"{r['s']:.2f} s" if r["s"] is not None else f"FAILED {r['failed']}"
            print(f"{k + 1}/{repeats} {name}: {state}, {r['sent']} items sent, "
                  f"{r['asked']} requests", flush=True)
    return out, statistics.median(tel)


def render(args, res: dict, b: dict, load0, load1, started: str) -> str:
    lines = [BEGIN, "",
             f"### Mission-protocol read-back: ours against MAVProxy and MAVSDK "
             f"({datetime.now(UTC):%Y-%m-%d})", "",
             f"Machine: {platform.machine()}, {cpu_model()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; `python -m bench.bench_readback --repeats "
             f"{args.repeats} --baseline {args.baseline}` (started {started} UTC); load "
             f"average {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f} at the start, "
             f"{load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f} at the end (the machine is "
             "shared). Baseline = `" + args.baseline + "` from `git archive`, in the same run.",
             "",
             f"Home + 300 items ({ITEMS}) read back by the mission protocol from a fresh "
             f"protean-sitl (`--latency-ms {LATENCY_MS} --baud {BAUD}`, telemetry at its "
             f"defaults) per run, request to last item, {args.repeats} runs each, "
             "alternating; items sent and requests received as the vehicle's link counted "
             "them (median):", "",
             "| contestant | best / median / worst s | items sent | requests |",
             "|---|---|---|---|"]
    for name, runs in res.items():
        xs = [r["s"] for r in runs if r["s"] is not None]
        failed = len(runs) - len(xs)
        cell = (f"{min(xs):.2f} / {statistics.median(xs):.2f} / {max(xs):.2f}" if xs else "-")
        if failed:
            cell += f" ({failed} failed)"
        lines.append(f"| {name} | {cell} | {statistics.median(r['sent'] for r in runs):.0f} | "
                     f"{statistics.median(r['asked'] for r in runs):.0f} |")
    lines += ["",
              f"The bound: a MISSION_ITEM_INT is {b['item_bytes']} bytes on the air, a "
              f"MISSION_REQUEST_INT {b['request_bytes']} ({b['item_bytes'] * 10 / BAUD * 1000:.1f}"
              f" and {b['request_bytes'] * 10 / BAUD * 1000:.1f} ms at {BAUD} baud, 10 bits a "
              f"byte); a round trip is 2 x {LATENCY_MS} ms + both, {b['rtt_s'] * 1000:.1f} ms. "
              f"One item at a time: ({ITEMS} + 1) round trips = **{b['one_by_one_s']:.1f} s**. "
              f"Five in flight: **{b['window5_s']:.1f} s**. The downlink itself: telemetry "
              f"took {b['telemetry_bps']:.0f} of {BAUD // 10} bytes/s, so {ITEMS} items need "
              f"at least **{b['bandwidth_s']:.1f} s**.", ""]
    for name, runs in res.items():
        for r in runs:
            if r["s"] is None:
                lines.append(f"{name}: failed: `{r['failed']}`")
    lines += [END]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", default="main", help="git revision to compare with")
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
        res, telemetry_bps = run(trees, args.repeats, work)
    text = render(args, res, bound(telemetry_bps), load0, os.getloadavg(), started)
    print(text)
    if args.write:
        write_section(BEGIN, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

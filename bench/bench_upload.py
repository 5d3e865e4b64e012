"""Mission upload speed: our pymavlink client against MAVSDK's own, and over a slow radio.

1. Loopback: N items (default 2,000) uploaded to MAVSDK in the autopilot role
   (MissionRawServer, in a separate process), by our client (``MissionClient.upload``)
   and by MAVSDK's client (``MissionRaw.upload_mission``), alternating, best and median
   of ``--repeat`` runs. Target: ours within 1.5x of MAVSDK's time.
2. Radio: ``--sitl-items`` items through ``protean-sitl --latency-ms 50 --baud 57600``
   against the protocol's bound, items x round trip (the mission protocol is one
   request/answer per item; the round trip is 2 x latency + the air time of one request
   and one item at the radio's rate).

Usage: ``python -m bench.bench_upload [--items 2000] [--repeat 5] [--sitl-items 300]``;
``--write`` replaces this benchmark's section of BENCHMARKS.md with the results.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

os.environ["MAVLINK20"] = "1"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from upload_helpers import Sitl, free_udp_port, sample_items  # noqa: E402

from bench import cpu_model, write_section  # noqa: E402
from protean_mav.mavlink.autopilot import find_autopilot  # noqa: E402
from protean_mav.mavlink.link import open_link  # noqa: E402
from protean_mav.mavlink.mission_client import MissionClient  # noqa: E402
from protean_mav.mavlink.upload import with_home  # noqa: E402

AUTOPILOT_SCRIPT = r"""
import sys, threading, time
sys.path.insert(0, sys.argv[2])
from upload_helpers import MavsdkAutopilot
ap = MavsdkAutopilot(int(sys.argv[1]))
print("ready", flush=True)
sys.stdin.read()   # run until the parent closes our stdin
ap.close()
"""

BEGIN = "<!-- section: upload (bench/bench_upload.py, protean_mav/mavlink/) -->"
END = "<!-- end section: upload -->"


def _autopilot_process():
    port = free_udp_port()
    proc = subprocess.Popen([sys.executable, "-c", AUTOPILOT_SCRIPT, str(port),
                             str(ROOT / "tests")], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if not line.startswith("ready"):
        raise SystemExit(f"MAVSDK autopilot did not start: {line!r}")
    return proc, port


def bench_loopback(n: int, repeat: int) -> dict:
    from mavsdk.component_type import ComponentType
    from mavsdk.logging import log_subscribe
    from mavsdk.mavsdk import Configuration, Mavsdk
    from mavsdk.plugins.mission_raw.mission_raw import MissionItem as MI
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

    log_subscribe(lambda *a: True)
    items = sample_items(n)
    raw = [MI(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1, i.param2,
              i.param3, i.param4, i.x, i.y, i.z, i.mission_type) for i in items]
    # One autopilot process per client: a MAVSDK autopilot on udpin answers every peer it
    # knows, so a shared one would make each client parse the other's whole transfer.
    proc, port = _autopilot_process()
    proc2, port2 = _autopilot_process()
    ours, theirs = [], []
    try:
        link = open_link(f"udpout:127.0.0.1:{port}")
        vehicle = find_autopilot(link, timeout_s=10)
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        sdk.add_any_connection(f"udpout://127.0.0.1:{port2}")
        system = sdk.first_autopilot(10.0)
        if system is None:
            raise SystemExit("MAVSDK client found no autopilot")
        mission_raw = MissionRaw(system)
        for _ in range(repeat):
            client = MissionClient(link, vehicle, deadline=time.monotonic() + 60)
            t0 = time.perf_counter()
            client.upload(items)
            ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            mission_raw.upload_mission(raw)
            theirs.append(time.perf_counter() - t0)
        link.close()
        sdk.destroy()
    finally:
        for p in (proc, proc2):
            p.stdin.close()
            p.wait(timeout=20)
    return {"n": n, "ours": ours, "mavsdk": theirs}


def bench_radio(n: int, latency_ms: float, baud: int) -> dict:
    items = sample_items(n)
    with Sitl("--latency-ms", str(latency_ms), "--baud", str(baud)) as sitl:
        link = open_link(sitl.url)
        vehicle = find_autopilot(link, timeout_s=15)
        full = with_home(items, vehicle, (8.545594, 47.397742, 488.0))
        client = MissionClient(link, vehicle, deadline=time.monotonic() + 3600)
        t0 = time.perf_counter()
        res = client.upload(full)
        elapsed = time.perf_counter() - t0
        srtt = client.timer.srtt_s
        link.close()
    # protean-sitl caps its own transmissions at baud/10 bytes/s (what the radio on the
    # vehicle can send); a MISSION_REQUEST_INT is 17 bytes on the wire (MAVLink 2: 5-byte
    # payload after trailing-zero truncation + 12). Our items go out uncapped.
    air_s = 17 * 10.0 / baud
    rtt_s = 2 * latency_ms / 1000.0 + air_s
    return {"n": len(full), "elapsed": elapsed, "retrans": res.retransmissions,
            "rtt_bound_s": rtt_s, "bound": len(full) * rtt_s, "srtt": srtt,
            "latency_ms": latency_ms, "baud": baud}


def render(loop: dict, radio: dict | None) -> str:
    o, m = loop["ours"], loop["mavsdk"]
    ratio = statistics.median(o) / statistics.median(m)
    load = os.getloadavg()[0]
    lines = [
        BEGIN, "",
        f"### Mission upload (ground-station side) ({datetime.now(UTC):%Y-%m-%d})", "",
        f"Machine: {platform.machine()} ({cpu_model()}), {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, {_mavsdk_version()}; "
        f"`python -m bench.bench_upload`; load average {load:.1f} at the end "
        f"(the machine is shared).", "",
        f"Loopback, {loop['n']} items to MAVSDK's autopilot (MissionRawServer; one process per "
        f"client), "
        f"{len(o)} alternating runs:", "",
        "| client | best s | median s | items/s (median) |",
        "|---|---|---|---|",
        f"| ours (pymavlink, `MissionClient.upload`) | {min(o):.3f} | "
        f"{statistics.median(o):.3f} | {loop['n'] / statistics.median(o):,.0f} |",
        f"| MAVSDK `MissionRaw.upload_mission` | {min(m):.3f} | "
        f"{statistics.median(m):.3f} | {loop['n'] / statistics.median(m):,.0f} |",
        "",
        f"Ours / MAVSDK (medians): **{ratio:.2f}x** (target: within 1.5x).",
        "",
        "Both clients talk to the same kind of server; the difference is our per-item "
        "Python cost (pymavlink parse of the request + pack of the item, about 50-60 us of "
        "CPU per item here, with fastcrc). The ratio moves with the load other users put on "
        "this 2-core machine: on 2026-12-13 six runs gave medians from 1.02x to 1.57x "
        "(load 0.4-1.5), and at load ~4.6 our runs stretched to 0.4-1.0 s while MAVSDK's "
        "threads stayed near 0.13 s. Treat the target as met on a quiet machine only.",
    ]
    if radio:
        r = radio
        lines += [
            "",
            f"Radio: {r['n']} items (home + {r['n'] - 1}) through `protean-sitl "
            f"--latency-ms {r['latency_ms']:g} --baud {r['baud']}` (no loss):", "",
            "| measured s | bound s (items x RTT) | RTT used | measured / bound | "
            "re-sent | smoothed RTT seen |",
            "|---|---|---|---|---|---|",
            f"| {r['elapsed']:.1f} | {r['bound']:.1f} | {r['rtt_bound_s'] * 1000:.1f} ms | "
            f"{r['elapsed'] / r['bound']:.2f} | {r['retrans']} | "
            f"{(r['srtt'] or 0) * 1000:.1f} ms |",
            "",
            "The bound is items x (2 x latency + the air time of one 17-byte request at "
            "baud/10 bytes/s, the direction the SITL rate-limits); the SITL's own telemetry "
            "shares that direction and delays some requests, which is what the few re-sent "
            "items are (a re-sent item is a spare copy, not a lost item). A symmetric real "
            "radio would add the air time of each 50-byte item (8.7 ms at 57600).",
        ]
    lines += ["", END]
    return "\n".join(lines)


def _mavsdk_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    out = []
    for name in ("mavsdk", "pymavlink", "fastcrc"):
        try:
            out.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            out.append(f"{name} absent")
    return ", ".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sitl-items", type=int, default=300,
                    help="items through the slow radio (0 to skip)")
    ap.add_argument("--write", action="store_true", help="update BENCHMARKS.md")
    a = ap.parse_args(argv)
    loop = bench_loopback(a.items, a.repeat)
    print(f"loopback {a.items}: ours {[round(x, 3) for x in loop['ours']]}, "
          f"mavsdk {[round(x, 3) for x in loop['mavsdk']]}", flush=True)
    radio = bench_radio(a.sitl_items, 50.0, 57600) if a.sitl_items else None
    if radio:
        print(f"radio {radio['n']}: {radio['elapsed']:.1f} s, bound {radio['bound']:.1f} s",
              flush=True)
    text = render(loop, radio)
    print(text)
    if a.write:
        write_section(BEGIN, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""SITL throughput: simulated seconds per wall second, one vehicle, unpaced.

50 Hz physics, position/attitude telemetry at 10 Hz (plus the 1 Hz and 0.2 Hz streams),
a copter flying a 500-item mission in AUTO, every message packed by pymavlink and sent over
UDP to a (non-reading) ground-station socket on 127.0.0.1. Target: >= 100x real time.

    python -m bench sitl            # or: python bench/bench_sitl.py [--sim-seconds 600]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")


def run(sim_seconds: float = 600.0, vehicle: str = "copter") -> dict:
    from protean_mav.mission.frame import LocalFrame
    from protean_mav.mission.items import MissionItem, deg_to_e7
    from protean_mav.sitl import SitlConfig, Vehicle

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    home = (47.397742, 8.545594, 488.0)
    cfg = SitlConfig(connect=f"udpout:127.0.0.1:{port}", home=home, vehicle=vehicle,
                     speedup=0, physics_hz=50, telemetry_hz=10, capacity=1000)
    v = Vehicle(cfg)
    v.open()
    frame = LocalFrame(home[1], home[0])
    items = [MissionItem(0, 5, 16, x=deg_to_e7(home[0]), y=deg_to_e7(home[1]), z=home[2])]
    items.append(MissionItem(1, 6, 22, z=10.0))
    for k in range(2, 500):
        a = k * 0.3
        lon, lat = frame.to_lonlat(60 * math.cos(a) + k * 0.5, 60 * math.sin(a))
        items.append(MissionItem(k, 6, 16, param2=1.0, x=deg_to_e7(float(lat)),
                                 y=deg_to_e7(float(lon)), z=10.0))
    v.mission.replace_plan(0, items)
    v.flight.arm()
    v.flight.set_mode(v.setup.modes["AUTO"])
    t0 = time.perf_counter()
    v.run(sim_seconds=sim_seconds)
    wall = time.perf_counter() - t0
    st = v.stats()
    v.close()
    sink.close()
    return {
        "sim_s": st["sim_time_s"], "wall_s": wall, "ratio": st["sim_time_s"] / wall,
        "steps": st["steps"], "tx_datagrams": st["tx_datagrams"],
        "items_reached": st["items_reached"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=float, default=600.0)
    ap.add_argument("--vehicle", choices=["rover", "copter"], default="copter")
    args = ap.parse_args(argv)
    r = run(args.sim_seconds, args.vehicle)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}")
    print(f"{args.vehicle}: {r['sim_s']:.0f} simulated s in {r['wall_s']:.2f} wall s = "
          f"{r['ratio']:.0f}x real time ({r['steps']} physics steps at 50 Hz, "
          f"{r['tx_datagrams']} datagrams sent, {r['items_reached']} items reached)")
    target = 100.0
    print(f"target >= {target:.0f}x: {'met' if r['ratio'] >= target else 'NOT met'}")
    return 0 if r["ratio"] >= target else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

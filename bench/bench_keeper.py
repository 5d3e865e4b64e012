"""The time-keeper: CPU cost per telemetry message, and its schedule error over 10 laps.

1. CPU: real MAVLink 2 GLOBAL_POSITION_INT messages (packed and parsed by pymavlink) of an
   offline flight of the 60 x 40 m yard patrol are fed to ``KeeperRun.handle`` - lag from
   the key's timetable, the control law, and the DO_CHANGE_SPEED it sends (into a sink).
2. protean-sitl at 10x flies the 10-lap yard patrol (rover, --speed-factor 0.9; copter,
   --wind 4,270,1.5) started by ``upload --start --keep-time``; the flown track (10 Hz)
   against ally replay from the key gives the position error; keep-time's own summary gives
   the schedule error in seconds at every fix (all of them, and after the first lap).

    python -m bench keeper            # or: python bench/bench_keeper.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))


def cpu_per_message(n_laps: int = 2) -> dict:
    from pymavlink.dialects.v20 import ardupilotmega as mav2
    from test_timekeeper import yard_mission

    from protean_mav.mavlink.autopilot import Vehicle
    from protean_mav.mavlink.keeper_link import KeeperRun
    from protean_mav.mission.frame import LocalFrame
    from protean_mav.mission.geojson import parse_mission
    from protean_mav.mission.start_time import START_VEHICLE_BOOT, MissionStart, parse_utc
    from protean_mav.planning.parameters import vehicle_limits
    from protean_mav.planning.plan_mission import plan_new_mission
    from protean_mav.planning.planned import uploaded_items
    from protean_mav.planning.replay import Replay
    from protean_mav.planning.schedule import KINEMATIC_DT_S
    from protean_mav.sim.disturbance import Disturbance
    from protean_mav.sim.simulate import simulate_items

    planned = plan_new_mission(parse_mission(yard_mission("rover", n_laps), source="bench"),
                               0.4, 0.644)
    p = planned.geo.params
    frame = LocalFrame(*planned.home_lonlat)
    tr = simulate_items(uploaded_items(planned), vehicle_limits(p), KINEMATIC_DT_S, frame=frame,
                        acceptance_radius_m=p.acceptance_radius_m,
                        cruise_speed_mps=planned.plan.speed_mps, record_every=5,
                        disturbance=Disturbance(speed_factor=0.9))
    lon, lat = frame.to_lonlat(tr.x, tr.y)
    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    dec = mav2.MAVLink(None)
    msgs = []
    for k in range(len(tr.t_s)):
        m = mav2.MAVLink_global_position_int_message(
            int(tr.t_s[k] * 1000), int(round(lat[k] * 1e7)), int(round(lon[k] * 1e7)), 0, 0,
            0, 0, 0, 0)
        msgs.append(dec.decode(bytearray(m.pack(enc))))

    class Sink:  # the keeper's commands go nowhere, counted
        packets = 0

        def write(self, buf):
            Sink.packets += 1

    class NullLink:
        mav = mav2.MAVLink(Sink(), srcSystem=255, srcComponent=190)

    # the start on the vehicle's boot clock at 0 ms, as upload --start records it
    start = MissionStart(parse_utc("2026-01-01T00:00:00Z"), START_VEHICLE_BOOT, boot_ms=0)
    run = KeeperRun(NullLink(), Vehicle(1, 1, 3, 10), Replay(planned, start),
                    stream=open(os.devnull, "w"), tty=False)
    t0 = time.process_time()
    for m in msgs:
        run.handle(m)
    cpu = time.process_time() - t0
    return {"messages": len(msgs), "cpu_s": round(cpu, 3),
            "us_per_message": round(1e6 * cpu / len(msgs), 1),
            "commands_sent": Sink.packets}


def sitl_flight(vehicle: str, disturbance: list[str], laps: int, speedup: float) -> dict:
    from test_timekeeper import yard_mission
    from upload_helpers import Sitl

    from protean_mav.formats.track_csv import read_sitl_track
    from protean_mav.mission.frame import LocalFrame
    from protean_mav.planning.key import load_key
    from protean_mav.planning.key_binding import planned_from_key
    from protean_mav.planning.replay import Replay
    from protean_mav.planning.track_vs_plan import replay_error

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = tmp / "yard.geojson"
        src.write_text(json.dumps(yard_mission(vehicle, laps)))
        out = tmp / "o"
        subprocess.run([sys.executable, "-m", "protean_mav", "plan", str(src), "-o", str(out)],
                       check=True, capture_output=True)
        planned = planned_from_key(load_key(out / "patrol.key"))
        lon0, lat0 = planned.home_lonlat
        csv = tmp / "track.csv"
        t0 = time.monotonic()
        with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(speedup), "--track", str(csv),
                  "--vehicle", vehicle, "--capacity", "5000", *disturbance) as sitl:
            up = subprocess.run(
                [sys.executable, "-m", "protean_mav", "upload", str(out), "--connect", sitl.url,
                 "--start", "--keep-time", "--timeout", "120"],
                capture_output=True, text=True)
        wall = time.monotonic() - t0
        if up.returncode:
            raise SystemExit(up.stderr)
        summary = json.loads(up.stdout.strip().splitlines()[-1])["summary"]
        flown = read_sitl_track(csv)
        replay = Replay(planned)
        frame = LocalFrame(lon0, lat0)
        lap_s = replay.duration_s / laps
        err = replay_error(replay, frame, flown.t_s, flown.lat_deg, flown.lon_deg,
                           flown.speed_mps, from_s=lap_s, alt_m=flown.alt_m)
    return {"vehicle": vehicle, "disturbance": " ".join(disturbance), "laps": laps,
            "speedup": speedup, "wall_s": round(wall, 1),
            "acceptance_radius_m": planned.geo.params.acceptance_radius_m,
            "position_error_after_lap1_m": {"median": round(err.median_m, 3),
                                            "p95": round(err.p95_m, 3),
                                            "max": round(err.max_m, 3)},
            "keeper_summary": summary}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 laps instead of 10")
    ap.add_argument("--speedup", type=float, default=10.0)
    a = ap.parse_args(argv)
    laps = 2 if a.quick else 10
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, load average {os.getloadavg()[0]:.1f}", flush=True)
    print(json.dumps({"cpu": cpu_per_message()}), flush=True)
    for vehicle, dist in (("rover", ["--speed-factor", "0.9"]),
                          ("copter", ["--wind", "4,270,1.5", "--seed", "1"])):
        print(json.dumps({"sitl": sitl_flight(vehicle, dist, laps, a.speedup)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

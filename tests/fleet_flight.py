"""A fleet flown in protean-sitl instances, and what the issue measures on the flown tracks
(issue 19's acceptance): shared by tests/test_fleet_sitl.py (a short route, high speed-up)
and bench/bench_fleet_sitl.py (the campus patrol, full length).

One SITL per vehicle (``--sysid``, its own home); the vehicles listed in ``shared`` sit
behind one UDP port (``Channel``: one radio channel that every vehicle hears, each taking
only what is addressed to its system id, as protean-sitl and ArduPilot do), the others on
their own link. ``upload FLEET --only ORDER --start`` starts them one after another in
``ORDER``; ``keep-time --fleet`` holds them; the vehicle ``drop`` is stopped (its link goes
silent) once the fleet's timetable reaches ``drop_at_laps`` laps, and keep-time drops it
after ``--drop-after``.
"""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from upload_helpers import REPO, Sitl, run_cli

from protean_mav.fleet.checks import check_fleet_folder, planned_fleet
from protean_mav.fleet.coverage import measure
from protean_mav.fleet.records import read_start
from protean_mav.fleet.where import fleet_clock, fleet_respacing
from protean_mav.formats.track_csv import read_sitl_track
from protean_mav.planning.replay import Replay

SENSOR_RANGE_M = 5.0


class Channel(threading.Thread):
    """One UDP port for the ground station, relaying every datagram to every vehicle behind
    it and every vehicle's datagram to every ground-station address heard in the last 5 s."""

    def __init__(self, vehicle_ports: list[int]):
        super().__init__(daemon=True)
        self.gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs.bind(("127.0.0.1", 0))
        self.port = self.gcs.getsockname()[1]
        self.vehicles = []
        for p in vehicle_ports:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.connect(("127.0.0.1", p))
            self.vehicles.append(s)
        self.peers: dict[tuple, float] = {}
        self.stop = threading.Event()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                self._turn()
            except Exception as exc:  # noqa: BLE001 - a relay keeps relaying; say why
                sys.stderr.write(f"channel: {exc!r}\n")

    def _turn(self) -> None:
        ready, _, _ = select.select([self.gcs, *self.vehicles], [], [], 0.1)
        now = time.monotonic()
        for s in ready:
            try:
                data, addr = s.recvfrom(65535)
            except OSError:
                self._gone(s)
                continue
            if s is self.gcs:
                self.peers[addr] = now
                for v in list(self.vehicles):
                    try:
                        v.send(data)
                    except OSError:
                        self._gone(v)
                continue
            for peer, heard in list(self.peers.items()):
                if now - heard < 5.0:
                    try:
                        self.gcs.sendto(data, peer)
                    except OSError:
                        pass  # a ground station gone

    def _gone(self, s) -> None:
        """A vehicle's SITL stopped (ICMP port unreachable on its socket): relay to it no
        more (sending on kept every turn busy with its errors, and its neighbours
        starved)."""
        if s in self.vehicles:
            self.vehicles.remove(s)
            s.close()

    def close(self) -> None:
        self.stop.set()
        self.join(timeout=2)
        for s in (self.gcs, *self.vehicles):
            s.close()
        self.vehicles = []


class ChannelProcess:
    """``Channel`` in a process of its own (a relay thread in the test's process shares its
    interpreter lock with everything the test does: on a loaded machine it fell seconds
    behind and its vehicles were taken for lost)."""

    def __init__(self, vehicle_ports: list[int]):
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "channel", *map(str, vehicle_ports)],
            cwd=REPO, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.port = int(self.proc.stdout.readline())

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)
        if self.proc.stdout:
            self.proc.stdout.close()


@dataclass
class FlownFleet:
    out: Path
    fleet: object  # FleetPlan re-planned from the fleet key (the command post's)
    doc: dict
    tracks: dict[int, dict] = field(default_factory=dict)  # sysid -> t (fleet s), x, y, lat, lon
    keeper: dict = field(default_factory=dict)  # keep-time's summary
    drop: dict | None = None  # drop.json
    upload_stdout: str = ""


def plan(out: Path, mission: str, system_ids=(11, 12, 13), *extra: str) -> None:
    p = run_cli("plan", mission, "-o", str(out), "--vehicles", str(len(system_ids)),
                "--system-ids", ",".join(map(str, system_ids)), *extra, timeout_s=300)
    assert p.returncode == 0, p.stderr


def fly(tmp: Path, out: Path, *, speedup: float, order: list[int], shared: list[int],
        drop: int | None, drop_at_laps: float, drop_after_s: float = 10.0,
        timeout_s: float = 300.0) -> FlownFleet:
    doc, fkey = check_fleet_folder(out / "fleet.json", out / "fleet.key")
    fleet = planned_fleet(doc, fkey)
    lap_s = float(doc["lap_s"])
    sitls: dict[int, Sitl] = {}
    channel = None
    keeper = None
    try:
        for v in fleet.vehicles:
            lon, lat = v.planned.home_lonlat
            sitls[v.system_id] = Sitl("--home", f"{lat},{lon},0", "--sysid", str(v.system_id),
                                      "--speedup", str(speedup),
                                      "--track", str(tmp / f"track-{v.system_id}.csv"),
                                      "--vehicle", v.planned.geo.params.vehicle)
        specs = [f"{s}={sitls[s].url}" for s in sitls if s not in shared]
        if shared:
            channel = ChannelProcess([sitls[s].port for s in shared])
            specs.append(f"{','.join(map(str, shared))}={channel.url}")
        connect = [a for s in specs for a in ("--connect", s)]
        keeper = subprocess.Popen(
            [sys.executable, "-m", "protean_mav", "upload", str(out / "fleet.json"), *connect,
             "--only", ",".join(map(str, order)), "--start", "--keep-time",
             "--drop-after", str(drop_after_s), "--no-signing-warning"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        summary, said = _follow(keeper, sitls, drop, drop_at_laps * lap_s, timeout_s)
    finally:
        if keeper is not None and keeper.poll() is None:
            keeper.kill()
            keeper.wait()
        for s in sitls.values():
            s.close()
        if channel is not None:
            channel.close()
    return load_flown(tmp, out, keeper=summary, upload_stdout=said, fleet=fleet, doc=doc)


def load_flown(tmp: Path, out: Path, *, keeper: dict | None = None, upload_stdout: str = "",
               fleet=None, doc: dict | None = None) -> FlownFleet:
    """The flown fleet of a folder ``fly`` flew in (``tmp``: the SITLs' tracks; ``out``: the
    fleet folder with its start and drop records), e.g. one the bench kept (--keep)."""
    if doc is None or fleet is None:
        doc, fkey = check_fleet_folder(out / "fleet.json", out / "fleet.key")
        fleet = planned_fleet(doc, fkey)
    flown = FlownFleet(out, fleet, doc, keeper=keeper or {}, upload_stdout=upload_stdout)
    starts = read_start((out / "fleet-start.json").read_bytes(), "fleet-start.json")
    if (out / "drop.json").exists():
        flown.drop = json.loads((out / "drop.json").read_text())
    for v in fleet.vehicles:
        tr = read_sitl_track(tmp / f"track-{v.system_id}.csv")
        st = json.loads((out / v_folder(doc, v.system_id) / "start.json").read_text())
        t = tr.t_s - st["start_time_boot_ms"] / 1000.0 + \
            starts["vehicles"][str(v.system_id)]["offset_s"]
        x, y = fleet.frame.to_enu(tr.lon_deg, tr.lat_deg)
        flown.tracks[v.system_id] = {"t": t, "x": np.asarray(x), "y": np.asarray(y),
                                     "lat": tr.lat_deg, "lon": tr.lon_deg,
                                     "item": tr.current_item}
    return flown


def v_folder(doc: dict, sysid: int) -> str:
    return next(v["folder"] for v in doc["vehicles"] if v["system_id"] == sysid)


def _follow(keeper, sitls, drop, drop_t_s, timeout_s) -> tuple[dict, str]:
    """Read upload's and keep-time's lines until its summary (and all it said); stop the ``drop`` vehicle's SITL once
    the fleet's timetable passes ``drop_t_s``."""
    deadline = time.monotonic() + timeout_s
    summary: dict = {}
    stopped = False
    assert keeper.stdout is not None
    lines = []
    log = open(os.environ["FLEET_FLIGHT_LOG"], "w") if os.environ.get("FLEET_FLIGHT_LOG") \
        else None
    for line in keeper.stdout:
        lines.append(line)
        if log:
            log.write(line)
            log.flush()
        if not line.startswith("{"):
            continue  # upload's status lines
        row = json.loads(line)
        if "summary" in row:
            summary = row["summary"]
        if (drop is not None and not stopped and row.get("system_id") is not None
                and row.get("t_s", 0) >= drop_t_s):
            sitls[drop].close()  # its link goes silent: keep-time drops it
            stopped = True
        if time.monotonic() > deadline:
            raise AssertionError("the fleet flight did not end in time")
    keeper.wait(timeout=30)
    err = keeper.stderr.read() if keeper.stderr else ""
    assert keeper.returncode == 0 and summary, err + "".join(lines[-5:])
    return summary, "".join(lines)


# ---- what the issue measures on flown tracks -------------------------------------------


def grid(flown: FlownFleet, t0: float, t1: float, dt: float = 0.25) -> np.ndarray:
    return np.arange(t0, t1 + 0.5 * dt, dt)


def xy_at(flown: FlownFleet, sysids, t: np.ndarray) -> np.ndarray:
    """(N, T, 2) flown positions (fleet frame) at fleet mission times ``t``."""
    out = []
    for s in sysids:
        tr = flown.tracks[s]
        out.append(np.stack([np.interp(t, tr["t"], tr["x"]), np.interp(t, tr["t"], tr["y"])],
                            axis=-1))
    return np.stack(out)


def min_separation(flown: FlownFleet, sysids, t0: float, t1: float) -> float:
    xy = xy_at(flown, sysids, grid(flown, t0, t1, 0.1))
    best = np.inf
    for i in range(len(sysids)):
        for j in range(i + 1, len(sysids)):
            best = min(best, float(np.hypot(*(xy[i] - xy[j]).T).min()))
    return best


def max_idleness(flown: FlownFleet, sysids, t0: float, t1: float) -> float:
    cov = measure([lambda t: xy_at(flown, sysids, t)], route_xy(flown), t0, t1, SENSOR_RANGE_M)
    return float(np.max(cov.max_idle_s[np.isfinite(cov.max_idle_s)]))


def route_xy(flown: FlownFleet) -> np.ndarray:
    """The closed route in the fleet frame (what coverage measures along)."""
    from protean_mav.planning.parameters import closed_route
    from protean_mav.planning.plan_mission import localized_for_plan

    local, _ = localized_for_plan(flown.fleet.geo)  # as fleet.compare measures
    return np.asarray(closed_route(local), dtype=float)


def replay_p95(flown: FlownFleet, sysid: int, t0: float, t1: float, rule=None) -> float:
    """p95 distance between the flown track and the fleet key's replay of ``sysid`` over
    [t0, t1] (fleet mission time): where ``fleet where`` puts it, its own schedule at the
    fleet timetable's time (fleet.where.fleet_clock), after a drop at the re-spaced fleet
    time (``rule``); up to a tenth of a lap before its own schedule's end."""
    v = next(v for v in flown.fleet.vehicles if v.system_id == sysid)
    tr = flown.tracks[sysid]
    sel = (tr["t"] >= t0) & (tr["t"] <= t1)
    clock = fleet_clock(flown.fleet.timetable, v.slot, rule)
    t = np.array([clock(float(x))[0] for x in tr["t"]])
    # nor its last turn home on its own schedule: a vehicle re-spaced ahead ends its
    # mission earlier in fleet time, stopped within the acceptance radius of its end
    sel &= t <= v.planned.track.duration_s - flown.fleet.lap_s / 10
    t = t[sel]
    pred = Replay(v.planned).positions(t)
    px, py = flown.fleet.frame.to_enu(pred[:, 1], pred[:, 0])
    return float(np.percentile(np.hypot(px - tr["x"][sel], py - tr["y"][sel]), 95))


def waypoints_flown(flown: FlownFleet, sysid: int, margin_m: float = 1.0) -> dict:
    """Every waypoint ``sysid`` flew past against its key's mission: each time the track's
    current item changes (a -> b), the vehicle must be within the acceptance radius (plus
    ``margin_m``) of the key's waypoint a and of every waypoint between a and b (zig-zag
    points closer together than the radius are passed at once), and b must come after a.
    ``flown``: waypoints passed; ``in_order``: those the key's next and where the key puts
    them; ``last``: the last one passed (0-based into the key's path, laps included)."""
    v = next(v for v in flown.fleet.vehicles if v.system_id == sysid)
    pl = v.planned
    layout = pl.layout.stored(home_is_item0=True)  # protean-sitl numbers items as ArduPilot
    wp_of = {layout.waypoint_seq(k): k for k in range(layout.waypoints)}
    tol = float(pl.geo.params.acceptance_radius_m) + margin_m
    wx, wy = flown.fleet.frame.to_enu(pl.lonlat[:, 0], pl.lonlat[:, 1])
    tr = flown.tracks[sysid]
    cur = np.asarray(tr["item"], dtype=np.int64)
    change = np.flatnonzero(np.diff(cur) != 0) + 1
    passed, good, expect = 0, 0, 0
    last = -1
    for i in change:
        a, b = int(cur[i - 1]), int(cur[i])
        ks = [wp_of[s] for s in range(a, max(a, b)) if s in wp_of]
        for k in ks:
            passed += 1
            near = np.hypot(tr["x"][i] - wx[k], tr["y"][i] - wy[k]) <= tol
            good += int(near and k == expect and b > a)
            expect, last = k + 1, k
    return {"flown": passed, "in_order": good, "last": last, "of": layout.waypoints}


def respacing(flown: FlownFleet):
    assert flown.drop is not None
    return fleet_respacing([v.planned for v in flown.fleet.vehicles], flown.fleet.lap_s,
                           int(flown.drop["slot"]), float(flown.drop["drop_s"]))


def spacing_error(flown: FlownFleet, a: int, b: int, t0: float, t1: float) -> float:
    """Largest |gap - 1/2| / (1/2) over [t0, t1] of the two vehicles' phase gap along the
    route (arc length of each flown position on the route, in laps)."""
    from shapely.geometry import LineString, Point

    ring = route_xy(flown)
    line = LineString(ring)
    t = grid(flown, t0, t1, 0.5)
    xy = xy_at(flown, [a, b], t)
    ph = np.array([[line.project(Point(*p)) / line.length for p in xy[k]] for k in range(2)])
    gap = np.mod(ph[0] - ph[1], 1.0)
    gap = np.minimum(gap, 1.0 - gap)  # whichever is ahead
    return float(np.max(np.abs(gap - 0.5)) / 0.5)


if __name__ == "__main__" and sys.argv[1:2] == ["channel"]:
    ch = Channel([int(p) for p in sys.argv[2:]])
    print(ch.port, flush=True)
    ch.run()

"""Several vehicles' telemetry against their keys: the live state of the command post.

Built on the same pieces as ``watch``: ``mavlink.link.open_link`` for each connection,
``mavlink.autopilot.is_autopilot_heartbeat`` to tell a flight controller from ground
stations, peripherals and ghosts, the GCS heartbeat and MAV_CMD_REQUEST_MESSAGE that
``find_autopilot`` sends so a ``udpout`` vehicle learns our address, and ``Replay`` (with
``Replay.schedule_lag_s``) for the prediction. What is new is only the bookkeeping of
several system ids at once.

State of one vehicle (the exact shape of ``GET /api/state``)::

    {"sysid", "actual": {"lat", "lon", "alt_m"} | null, "predicted": {"lat", "lon"} | null,
     "error_m", "schedule_s", "current_item", "link_ok", "clock"}

``alt_m`` is GLOBAL_POSITION_INT's altitude (AMSL, as the SITL's track CSV records it).
Mission time is read on each vehicle's own clock (``protean_mav.planning.vehicle_clock``, the rule
``watch`` uses; ``clock`` names the rule that applied, "ground station clock" when only
this machine's clock was left). While a vehicle's fix is fresh (heard within
``link_timeout_s``) everything is evaluated at that fix's own instant (its time_boot_ms),
so the error compares positions of one instant; otherwise the prediction is for now and
the error is null. ``link_ok``: a heartbeat from that system within ``link_timeout_s``
(3 s, the mission client's "link lost"). Nothing of the key but these positions ever
leaves this module.

A fleet (``serve --fleet``): each vehicle's prediction is its schedule at the fleet
timetable's time (``LoadedMission.schedule_time``), and each state also holds ``arc_m``,
``gap_ahead_m``, ``gap_behind_m``, ``gap_ahead_s``, ``gap_behind_s``; once drop.json
records a vehicle dropped, the others are predicted on the re-spaced timetable and the
dropped one's ``predicted`` is null (web/sources.py ``DropWatch``); ``GET /api/state``
adds ``"fleet": {"mission_s", "lap_s", "route_length_m", "sensor_range_m", "idlest":
{"lat", "lon", "arc_m", "idle_s"} | null}`` (web/fleet_view.py).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as M
from pyproj import Geod

from ..errors import LinkError, MissionInputError
from ..mavlink.autopilot import is_autopilot_heartbeat
from ..mavlink.clock_feed import ClockFeed
from ..planning.vehicle_clock import VehicleClock

if TYPE_CHECKING:
    from ..planning.replay import Replay
    from .fleet_view import RouteWatch
    from .sources import LoadedMission

__all__ = ["Fleet", "FleetReader", "VehicleEntry", "assign_keys"]

LINK_TIMEOUT_S = 3.0


def iso_utc(unix_s: float) -> str:
    return datetime.fromtimestamp(unix_s, tz=UTC).isoformat(
        timespec="milliseconds").replace("+00:00", "Z")


@dataclass
class VehicleEntry:
    sysid: int
    replay: Replay | None = None  # with its start set, or None (no key for it)
    fix: tuple[float, float, float, float] | None = None  # lat, lon, alt_amsl_m, rx unix s
    fix_boot_ms: int = 0  # the fix's time_boot_ms
    current_item: int | None = None
    heartbeat_unix_s: float | None = None
    fixes: int = 0
    state: dict = field(default_factory=dict)
    feed: ClockFeed | None = None  # its clock (when it has a key with a start)
    # a fleet's: its timetable (None once it dropped out: no prediction)
    schedule_time: Callable[[float], float | None] | None = None
    # (lat, lon, own timetable s) of the fix whose schedule_s is still to be worked out
    schedule_of: tuple[float, float, float] | None = None


def assign_keys(missions: list[LoadedMission], explicit: dict[int, LoadedMission]
                ) -> tuple[dict[int, LoadedMission], list[LoadedMission]]:
    """(sysid -> mission, missions still unmatched). ``explicit`` comes from
    ``--key SYSID=FILE``; the others are matched by the system id in their start.json."""

    by_sysid = dict(explicit)
    unmatched = []
    for m in missions:
        if m.system_id is None:
            unmatched.append(m)
            continue
        if m.system_id in by_sysid:
            raise MissionInputError(f"two keys for system {m.system_id}: "
                                    f"{by_sysid[m.system_id].key_path} and {m.key_path}")
        by_sysid[m.system_id] = m
    return by_sysid, unmatched


class Fleet:
    """Thread-safe state of every vehicle heard or expected.

    ``missions`` maps system id -> LoadedMission; ``spare`` missions (no system id known)
    are given, in order, to the first vehicles heard that have no key. ``listeners`` are
    called as ``f(sysid, received_unix_s)`` after each position update, from the reader
    thread.
    """

    def __init__(self, missions: dict[int, LoadedMission], spare=(), *, clock=time.time,
                 link_timeout_s: float = LINK_TIMEOUT_S, watch: RouteWatch | None = None,
                 timetable_xy_at=None):

        self._geod = Geod(ellps="WGS84")
        self._lock = threading.Lock()
        self.clock = clock
        self.link_timeout_s = link_timeout_s
        self.missions = dict(missions)
        self.spare = list(spare)  # missions waiting for a vehicle
        self.vehicles: dict[int, VehicleEntry] = {
            s: self._new_entry(s, m.replay) for s, m in sorted(self.missions.items())}
        self.listeners: list = []
        # a fleet (serve --fleet): gaps along its route and idleness (web/fleet_view.py);
        # ``timetable_xy_at(t) -> (N, T, 2)`` seeds the idleness before telemetry
        self.watch = watch
        self.timetable_xy_at = timetable_xy_at
        # f(sysid, mission or None), called once per new system id
        self.on_new_vehicle: Callable[[int, LoadedMission | None], None] | None = None
        # f(sysid, line): a vehicle's one line about this machine's clock (skew)
        self.on_note: Callable[[int, str], None] | None = None
        for v in self.vehicles.values():
            v.state = self._evaluate(v, clock())

    def _new_entry(self, sysid: int, replay: Replay | None) -> VehicleEntry:
        v = VehicleEntry(sysid, replay)
        m = self.missions.get(sysid)
        v.schedule_time = m.schedule_time if m is not None else None
        if replay is not None and replay.start_record is not None:
            v.feed = ClockFeed(None, sysid, 1, VehicleClock(replay.start_record),
                               ground_clock=self.clock,
                               on_note=lambda line, s=sysid: self._note(s, line))
        return v

    def _note(self, sysid: int, line: str) -> None:
        if self.on_note is not None:
            self.on_note(sysid, line)

    # -- input: one MAVLink message -----------------------------------------------------
    def handle(self, msg, now_unix: float | None = None) -> None:

        now = self.clock() if now_unix is None else now_unix
        t = msg.get_type()
        sysid = msg.get_srcSystem()
        known = self.vehicles.get(sysid)
        if known is not None and known.feed is not None:
            with self._lock:
                known.feed.feed(msg)
        if t == "HEARTBEAT":
            if not is_autopilot_heartbeat(msg):
                return
            with self._lock:
                v = self._entry(sysid)
                v.heartbeat_unix_s = now
                v.state = self._evaluate(v, now)
            return
        if t not in ("GLOBAL_POSITION_INT", "MISSION_CURRENT"):
            return
        with self._lock:
            known = self.vehicles.get(sysid)
            if known is None:
                return  # positions count only from systems that sent an autopilot heartbeat
            v = known
            if t == "MISSION_CURRENT":
                v.current_item = int(msg.seq)
                v.state = self._evaluate(v, now)
                return
            v.fix = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, now)
            v.fix_boot_ms = int(msg.time_boot_ms)
            v.fixes += 1
            v.state = self._evaluate(v, now)
            listeners = list(self.listeners)
        for f in listeners:
            f(sysid, now)

    def _entry(self, sysid: int) -> VehicleEntry:
        v = self.vehicles.get(sysid)
        if v is None:
            m = self.spare.pop(0) if self.spare else None
            if m is not None:
                self.missions[sysid] = m
            v = self.vehicles[sysid] = self._new_entry(sysid, m.replay if m else None)
            if self.on_new_vehicle is not None:
                self.on_new_vehicle(sysid, m)
        return v

    # -- output: the state ---------------------------------------------------------------
    def _evaluate(self, v: VehicleEntry, now: float) -> dict:
        fix = v.fix
        fresh = fix is not None and now - fix[3] <= self.link_timeout_s
        at = fix[3] if fix is not None and fresh else now
        actual: dict | None = None
        predicted: dict | None = None
        err: float | None = None
        sched: float | None = None  # (for a fresh fix, ``_settle`` fills it in)
        source: str | None = None
        v.schedule_of = None
        if fix is not None:
            lat, lon, alt, _ = fix
            actual = {"lat": round(lat, 7), "lon": round(lon, 7), "alt_m": round(alt, 3)}
        r = v.replay
        if r is not None and v.feed is not None:
            clock = v.feed.clock
            reading = (clock.at(v.fix_boot_ms) if fix is not None and fresh else None) \
                or clock.now(at)
            t_s, source = reading.t_s, reading.source
            own_s = t_s if v.schedule_time is None else v.schedule_time(t_s)
            if own_s is not None:  # None: a fleet's vehicle dropped out (drop.json)
                plat, plon, _ = r.position_at(own_s)
                predicted = {"lat": round(plat, 7), "lon": round(plon, 7)}
            if fix is not None and fresh and own_s is not None:
                lat, lon = fix[0], fix[1]
                _, _, d = self._geod.inv(lon, lat, plon, plat)
                err = round(float(d), 2)
                # the schedule lag (a nearest-pass search, 40 ms on a loaded 2-core
                # machine) is worked out when the state is read (``_settle``), for the
                # newest fix only: for every fix, two 10 Hz vehicles took the reader
                # thread most of a loaded CPU, and its answers fell 0.4 to 0.8 s of the
                # vehicles' time behind their streams (tests/test_web_serve.py)
                v.schedule_of = (lat, lon, own_s)
                if self.watch is not None:
                    self._visit(t_s, lat, lon)
        return {"sysid": v.sysid, "actual": actual, "predicted": predicted, "error_m": err,
                "schedule_s": sched, "current_item": v.current_item,
                "link_ok": self._link_ok(v, now), "clock": source}

    def _visit(self, t_s: float, lat: float, lon: float) -> None:
        w = self.watch
        assert w is not None
        if not w.seeded and self.timetable_xy_at is not None:
            w.seed(self.timetable_xy_at, t_s)
        w.visit(t_s, lat, lon)

    def _fleet_view(self, states: list[dict]) -> dict | None:
        """Gaps per vehicle (added to ``states``) and the idlest point, for serve --fleet."""
        w = self.watch
        if w is None:
            return None
        where = {}
        for st in states:
            # the fix while it is fresh (then error_m is known), else the prediction
            p = st["actual"] if st["error_m"] is not None else (st["predicted"] or st["actual"])
            if p is not None:
                where[st["sysid"]] = (p["lat"], p["lon"])
        gaps = w.gaps(where)
        for st in states:
            st.update(gaps.get(st["sysid"], {"arc_m": None, "gap_ahead_m": None,
                                              "gap_behind_m": None, "gap_ahead_s": None,
                                              "gap_behind_s": None}))
        now = self.clock()
        times = [v.feed.clock.now(now).t_s for v in self.vehicles.values() if v.feed is not None]
        t_now = max(times) if times else None
        if t_now is not None and not w.seeded and self.timetable_xy_at is not None \
                and t_now > 0:
            w.seed(self.timetable_xy_at, t_now)
        idlest = w.idlest(t_now) if t_now is not None and t_now > 0 else None
        return {"mission_s": None if t_now is None else round(t_now, 2),
                "lap_s": round(w.lap_s, 3), "route_length_m": round(w.length_m, 3),
                "sensor_range_m": w.sensor_range_m, "idlest": idlest}

    def _link_ok(self, v: VehicleEntry, now: float) -> bool:
        return v.heartbeat_unix_s is not None and now - v.heartbeat_unix_s <= \
            self.link_timeout_s

    def clock_link(self, sysid: int, mav, component_id: int) -> None:
        """The link (its pymavlink ``mav``) on which to ask ``sysid`` for its clock."""
        with self._lock:
            v = self.vehicles.get(sysid)
            if v is not None and v.feed is not None and v.feed.mav is None:
                v.feed.mav, v.feed.component_id = mav, component_id

    def poll_clock(self, sysid: int) -> None:
        """Send the clock requests due to ``sysid`` (from its reader thread)."""
        with self._lock:
            v = self.vehicles.get(sysid)
            if v is not None and v.feed is not None:
                v.feed.poll()

    def refresh(self) -> None:
        """Re-evaluate vehicles whose fix went stale or that have none (prediction moves
        on, link_ok goes false); called periodically by the server."""
        now = self.clock()
        with self._lock:
            for v in self.vehicles.values():
                if v.fix is None or now - v.fix[3] > self.link_timeout_s:
                    v.state = self._evaluate(v, now)
                else:
                    v.state = {**v.state, "link_ok": self._link_ok(v, now)}

    def snapshot(self) -> list[tuple[dict, float | None]]:
        """[(state, fix received unix s or None)] in system-id order."""
        return self.fleet_snapshot()[0]

    def _settle(self, v: VehicleEntry) -> None:
        """The schedule lag of the newest fix, if it is still to be worked out (under the
        lock)."""
        if v.schedule_of is not None and v.replay is not None:
            lat, lon, own_s = v.schedule_of
            v.state = {**v.state, "schedule_s": round(v.replay.schedule_lag_s(lat, lon, own_s),
                                                      2)}
        v.schedule_of = None

    def fleet_snapshot(self) -> tuple[list[tuple[dict, float | None]], dict | None]:
        """(``snapshot()``, the fleet's view or None: ``_fleet_view``)."""
        with self._lock:
            for v in self.vehicles.values():
                self._settle(v)
            snap = [(dict(v.state), v.fix[3] if v.fix else None)
                    for _, v in sorted(self.vehicles.items())]
            view = self._fleet_view([st for st, _ in snap])
        return snap, view

    def state(self) -> dict:
        """The document of ``GET /api/state`` (with ``fleet`` under serve --fleet)."""
        snap, view = self.fleet_snapshot()
        doc: dict = {"vehicles": [s for s, _ in snap], "t_utc": iso_utc(self.clock())}
        if view is not None:
            doc["fleet"] = view
        return doc


class FleetReader:
    """One thread per link feeding a Fleet; GCS heartbeat once a second on each link (a
    ``udpout`` vehicle learns our address from it) and a request for GLOBAL_POSITION_INT
    at ``telemetry_hz`` to every vehicle heard."""

    def __init__(self, fleet: Fleet, links, *, telemetry_hz: float = 10.0, on_error=None):
        self.fleet = fleet
        self.on_error = on_error  # f(LinkError), from the reader thread
        self.links = list(links)
        self.telemetry_hz = telemetry_hz
        self._halt = threading.Event()
        self._threads = [threading.Thread(target=self._run, args=(lk,), daemon=True,
                                          name=f"mavlink {lk.endpoint}") for lk in self.links]
        self.error: Exception | None = None

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        self._halt.set()
        for t in self._threads:
            t.join(timeout=2.0)
        for lk in self.links:
            lk.close()

    def _run(self, link) -> None:

        asked: set[int] = set()
        next_hb = 0.0
        interval_us = int(round(1e6 / self.telemetry_hz))
        try:
            while not self._halt.is_set():
                now = time.monotonic()
                if now >= next_hb:
                    link.gcs_heartbeat()
                    if not asked:  # every vehicle: a heartbeat now
                        link.request_message(0, 0, M.MAVLINK_MSG_ID_HEARTBEAT)
                    next_hb = now + 1.0
                for s in asked:
                    self.fleet.poll_clock(s)
                msg = link.recv(min(next_hb, now + 0.2))
                while msg is not None:
                    self.fleet.handle(msg)
                    s = msg.get_srcSystem()
                    if msg.get_type() == "HEARTBEAT" and s not in asked and \
                            s in self.fleet.vehicles:
                        asked.add(s)
                        link.set_message_interval(s, msg.get_srcComponent(),
                                                  M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                                  interval_us)
                        self.fleet.clock_link(s, link.mav, msg.get_srcComponent())
                    msg = link.recv(0.0)
        except LinkError as exc:
            self.error = exc
            if self.on_error is not None:
                self.on_error(exc)

"""The time-keeper on a MAVLink link: telemetry in, DO_CHANGE_SPEED out.

From GLOBAL_POSITION_INT (position and the vehicle's own clock, ``time_boot_ms``) and
MISSION_CURRENT (the waypoint being flown) it computes the lag behind the key's timetable
(``Replay.timetable_lag_s``), feeds ``protean_mav.planning.timekeeper.TimeKeeper`` and sends the speed
it asks for as MAV_CMD_DO_CHANGE_SPEED, re-sent until a COMMAND_ACK arrives. Nothing here
blocks on an acknowledgement: telemetry keeps flowing into the law while a command is in
flight. A refusal (DENIED, UNSUPPORTED, FAILED) ends the run with a LinkError; silence is a
lost link: nothing is commanded, the vehicle keeps its last speed, and the law resumes when
fixes return.

Mission time is the vehicle's clock since the start, by the one rule of the live views
(``protean_mav.planning.vehicle_clock``, fed by ``clock_feed.ClockFeed``): its GPS time, or its boot
clock since the start start.json recorded on it, or (a UTC start and no GPS time) its boot
clock anchored once through the ground station's clock and ``SIM_SPEEDUP``. Before that
(issue 24) the first fix anchored the ground station's start time to ``time_boot_ms`` times
the rate: on a busy 2-core machine a 40x SITL that was some 20 ms behind its own schedule
when it acknowledged the start put the whole timetable 0.6 to 1.2 s off, for good.
"""

from __future__ import annotations

import json
import sys
import time
from array import array
from collections.abc import Callable
from dataclasses import replace
from functools import cached_property
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import KeyFileError, LinkError
from ..mission.item_builder import SPEED_TYPE_GROUND
from ..mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED, MAV_MISSION_TYPE_MISSION
from ..mission.start_time import MissionStart
from ..patrol.stream import ring_mismatch
from ..planning.key_binding import key_mismatch
from ..planning.timekeeper import KeeperLimits, TimeKeeper
from ..planning.vehicle_clock import VehicleClock
from .clock_feed import ClockFeed
from .link import open_link
from .mission_client import MissionClient
from .signing import load_signing_key

_REFUSALS = {M.MAV_RESULT_DENIED: "denied", M.MAV_RESULT_UNSUPPORTED: "does not support",
             M.MAV_RESULT_FAILED: "failed"}
ACK_RESEND_S = 0.25  # wall seconds between re-sends of an unacknowledged command
ACK_TRIES = 6
LINK_LOST_S = 3.0  # seconds of vehicle time without a message: the link is lost


def check_vehicle_mission(link, vehicle, replay, deadline: float) -> None:
    """The vehicle must hold the key's mission (``key_mismatch``); KeyFileError when it
    holds another."""
    stored = MissionClient(link, vehicle, deadline=deadline).download(MAV_MISSION_TYPE_MISSION)
    if getattr(replay, "patrol", None) is not None:  # an endless patrol's ring
        why = ring_mismatch(replay, stored, vehicle)
        if why is not None:
            raise KeyFileError(f"the vehicle flies another mission than this key's: {why}")
        return
    why = key_mismatch(replay.planned, stored, layout=vehicle.layout_of(len(stored)),
                       exact=False)
    if why is not None:
        raise KeyFileError(f"the vehicle flies another mission than this key's: it holds {why}")


class KeeperRun:
    def __init__(self, link, vehicle, replay, *, clock_rate: float | None = None, stream=None,
                 tty: bool | None = None, limits: KeeperLimits | None = None,
                 ground_clock=time.time):
        self.link, self.vehicle, self.replay = link, vehicle, replay
        if limits is None:  # the plan's (a caller that knows them spares planning it here)
            p = replay.planned.geo.params
            limits = KeeperLimits(
                cruise_mps=replay.planned.plan.speed_mps,
                max_speed_mps=p.max_speed_mps or replay.planned.plan.speed_mps / 0.85)
        self.keeper = TimeKeeper(limits)
        start = replay.start_record
        assert isinstance(start, MissionStart)  # replay_for_flight / upload --start set it
        self.clock = VehicleClock(start, rate=clock_rate)
        self.feed = ClockFeed(getattr(link, "mav", None), vehicle.system_id, vehicle.component_id, self.clock,
                              ground_clock=ground_clock, on_note=self._note)
        self.stream = stream if stream is not None else sys.stdout
        self.tty = tty if tty is not None else bool(getattr(self.stream, "isatty", None)
                                                    and self.stream.isatty())
        self.seq: int | None = None
        self._was_not_auto = False  # a HEARTBEAT said another mode since the last AUTO
        self._failed_in: str | None = None  # a FAILED answer the next HEARTBEAT judges
        self.clock_source: str | None = None  # which rule of vehicle_clock placed the fixes
        self.pending: list[float] | None = None  # [speed, confirmation, next send wall, tries]
        self.fixes = 0
        self.acked = 0
        self.lags = LagLog()  # (mission t, lag) of every fix
        self.link_losses = 0
        self.last_rx = time.monotonic()
        self.lost = False
        self.finished = False
        # a fleet's member (mavlink/fleet_keeper.py): its own mission time plus this offset
        # is the fleet's (None: not known yet, e.g. before the clock rate is), and the
        # fleet's mission time maps to a time on its own timetable and the rate that
        # timetable runs at (a re-spacing after a drop: protean_mav.fleet.drop)
        self.mission_offset_s: Callable[[], float | None] = lambda: 0.0
        self.timetable: Callable[[float], tuple[float, float]] = lambda t: (t, 1.0)
        self.label: int | None = None  # the system id on status lines (a fleet's)
        self._base_limits = self.keeper.limits
        self._rate = 1.0
        self._next_hb = self._next_status = 0.0  # wall times of the loop's 1 Hz duties

    @cached_property
    def last_seq(self) -> int:
        """The plan's last waypoint index (the mission has finished past it)."""
        return len(self.replay.planned.plan.path) - 1

    @property
    def link_lost_wall_s(self) -> float:
        """Wall seconds without a message that are LINK_LOST_S of the vehicle's time."""
        return max(0.2, LINK_LOST_S / (self.clock.rate or 1.0))

    def _note(self, line: str) -> None:
        sys.stderr.write(f"protean-mav keep-time: {line}\n")
        sys.stderr.flush()

    # ---- messages ----------------------------------------------------------------------
    def handle(self, msg) -> None:
        if msg.get_srcSystem() != self.vehicle.system_id:
            return
        self.feed.feed(msg)
        kind = msg.get_type()
        self.last_rx = time.monotonic()
        if self.lost:  # the link is back; the item it knew may be long past
            self.lost = False
            self.seq = None
        if kind == "MISSION_CURRENT":
            self.seq = int(msg.seq)
        elif kind == "HEARTBEAT":
            self._mode(msg)
        elif kind == "MISSION_ITEM_REACHED":
            idx = self.replay.waypoint_index(int(msg.seq), self.vehicle.home_is_item0)
            if idx >= self.last_seq:
                self.finished = True
        elif kind == "GLOBAL_POSITION_INT":
            self._fix(msg)
        elif kind == "COMMAND_ACK" and msg.command == MAV_CMD_DO_CHANGE_SPEED \
                and self._acks_us(msg):
            self._ack(msg)

    def _mode(self, msg) -> None:
        """An ArduPilot copter or rover switched into AUTO from another mode (an operator's
        pause in LOITER, HOLD or GUIDED, say) flies its cruise parameter until the mission's
        next speed item (Copter ``ModeAuto::init``: WPNAV_SPEED; Rover ``ModeAuto::_enter``
        -> ``wp_nav.init()``: WP_SPEED; docs/sitl.md, "A copter's speed in flight", "Speeds
        commanded"): the speed commanded before is gone, so the law commands its speed again
        at the next fix. While it is in another mode the law commands nothing (its speed is
        the mode's; Rover answers FAILED in HOLD) and drops the command in flight: no ack
        after that can confirm a speed the return to AUTO reset. (ArduPilot's other vehicles
        and PX4: not read.)"""
        v = self.vehicle
        if msg.get_srcComponent() != v.component_id or not (
                v.is_ardupilot and (v.is_copter or v.is_rover)):
            return
        auto = v.in_auto(int(msg.base_mode), int(msg.custom_mode))
        if auto and self._was_not_auto:
            self.keeper.speed_reset()
        self._was_not_auto = not auto
        failed, self._failed_in = self._failed_in, None
        if failed is not None and auto:  # refused in AUTO: the keeper cannot set its speed
            raise LinkError(failed)
        if not auto:  # paused (LOITER, say): nothing to keep until AUTO; no re-send
            self.pending = None

    def _fix(self, msg) -> None:
        reading = self.clock.at(msg.time_boot_ms)
        if reading is None:
            return  # the vehicle's clock is not placed on the timetable yet
        offset = self.mission_offset_s()
        if offset is None:
            return
        t, self.clock_source = reading.t_s + offset, reading.source
        t_sched, rate = self.timetable(t)
        if rate != self._rate:  # re-spacing: its whole timetable runs at ``rate``
            self._rate = rate
            base = self._base_limits
            self.keeper.limits = replace(
                base, cruise_mps=min(base.max_speed_mps, base.cruise_mps * rate))
        lat, lon = msg.lat / 1e7, msg.lon / 1e7
        idx = None if self.seq is None else self.replay.waypoint_index(
            self.seq, self.vehicle.home_is_item0)
        self.fixes += 1
        if idx is not None and not 0 <= idx <= self.last_seq:
            # taking off or landing: the vehicle climbs where the path says it waits, so
            # there is no leg to keep time on (a copter's take-off read as seconds "behind"
            # wound the law up before the first waypoint)
            return
        lag = self.replay.timetable_lag_s(lat, lon, t_sched, idx) / rate
        self.lags.append((t, lag))
        if t_sched > self.replay.duration_s:
            if t_sched > self.replay.duration_s + 30.0:
                self.finished = True  # the end was not reported; the timetable is over
            return  # past the timetable: nothing left to keep
        if self._was_not_auto:
            return  # out of AUTO (``_mode``): its speed is the mode's, not the law's
        u = self.keeper.update(t, lag)
        if u is not None:
            self.pending = [u, 0, 0.0, 0]
            self._send_pending()

    def _send_pending(self) -> None:
        if self.pending is None:
            return
        now = time.monotonic()
        if now < self.pending[2]:
            return
        if self.pending[3] >= ACK_TRIES:
            self.pending = None  # unacknowledged: the link is poor; the law will ask again
            return
        u, conf = self.pending[0], self.pending[1]
        self.link.mav.command_long_send(self.vehicle.system_id, self.vehicle.component_id,
                                        MAV_CMD_DO_CHANGE_SPEED, conf, SPEED_TYPE_GROUND, u,
                                        -1.0, 0, 0, 0, 0)
        self.pending[1] = min(255, conf + 1)
        self.pending[2] = now + ACK_RESEND_S
        self.pending[3] += 1

    def _acks_us(self, msg) -> bool:
        """A COMMAND_ACK is ours when it targets our system and component (or 0: a vehicle
        that does not fill them in), as MAVLink routing delivers it: on a radio shared
        with another ground station, that one's speed command acknowledged is not ours."""
        ours = (getattr(self.link, "source_system", None),
                getattr(self.link, "source_component", None))
        for field_name, mine in zip(("target_system", "target_component"), ours, strict=True):
            got = getattr(msg, field_name, 0) or 0
            if mine is not None and got not in (0, mine):
                return False
        return True

    def _ack(self, msg) -> None:
        if msg.result == M.MAV_RESULT_ACCEPTED:
            if self.pending is not None:
                self.keeper.confirmed(self.pending[0])
                self.acked += 1
                self.pending = None
            return
        if msg.result in _REFUSALS:
            why = (f"{self.vehicle.describe()} {_REFUSALS[msg.result]} "
                   f"MAV_CMD_DO_CHANGE_SPEED: the time-keeper cannot set its speed")
            v = self.vehicle
            if msg.result == M.MAV_RESULT_FAILED and v.is_ardupilot and (
                    v.is_copter or v.is_rover):
                # ArduCopter 4.5+ answers FAILED in a mode without a speed to set (LOITER:
                # ``Mode::set_speed_NE_ms``), Rover in HOLD (docs/sitl.md, "Speeds
                # commanded"), and the HEARTBEAT says the new mode up to a second later: an
                # operator's pause ended the run. The next one decides.
                self.pending = None
                if not self._was_not_auto:
                    self._failed_in = why
                return
            raise LinkError(why)

    # ---- the loop ----------------------------------------------------------------------
    def run(self, *, duration_s: float | None = None) -> dict:
        end = None if duration_s is None else time.monotonic() + duration_s
        self.link.set_message_interval(self.vehicle.system_id, self.vehicle.component_id,
                                       M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)  # 10 Hz
        self._next_hb = self._next_status = 0.0
        while not self.finished and (end is None or time.monotonic() < end):
            msg = self.link.recv(self.housekeeping(time.monotonic()))
            while msg is not None:
                self.handle(msg)
                msg = self.link.recv(0.0)
        self._status(final=True)
        return self.summary()

    def housekeeping(self, now: float) -> float:
        """One turn of the loop's duties at wall time ``now``: the ground station's heartbeat
        (1 Hz), link-loss detection, the status line (1 Hz), the clock feed, a command's
        re-send. Returns when the next one is due (at most 50 ms on)."""
        if now >= self._next_hb:
            self.link.gcs_heartbeat()
            self._next_hb = now + 1.0
        if not self.lost and now - self.last_rx > self.link_lost_wall_s:
            self.lost = True
            self.link_losses += 1
            self.pending = None
        if now >= self._next_status:
            self._status()
            self._next_status = now + 1.0
        self.feed.poll()
        self._send_pending()
        return min(self._next_hb, self._next_status, now + 0.05)

    def _status(self, final: bool = False) -> None:
        t, lag = self.lags[-1] if self.lags else (0.0, 0.0)
        row = {"t_s": round(t, 2), "behind_s": round(lag, 2),
               "speed_mps": round(self.keeper.commanded_mps, 3),
               "link": "lost" if self.lost else "ok", "commands": self.acked}
        if self.label is not None:
            row = {"system_id": self.label, **row}
        if self.tty:
            word = "behind" if lag >= 0 else "ahead"
            state = "  LINK LOST: vehicle holds its last speed" if self.lost else ""
            who = "" if self.label is None else f"vehicle {self.label}: "
            self.stream.write(f"\r{who}t {t:8.1f} s  {abs(lag):6.2f} s {word:6}  speed "
                              f"{self.keeper.commanded_mps:5.2f} m/s{state}\x1b[K"
                              + ("\n" if final else ""))
        else:
            self.stream.write(json.dumps(row, separators=(",", ":")) + "\n")
        self.stream.flush()

    def summary(self) -> dict:
        lags = np.array(self.lags.lag_s, dtype=np.float64) if self.lags else np.zeros(0)
        out: dict[str, Any] = {"fixes": self.fixes, "commands_acknowledged": self.acked,
               "link_losses": self.link_losses, "finished": self.finished,
               "clock": self.clock_source}
        if lags.size:
            a = np.abs(lags)
            out.update(lag_median_s=round(float(np.median(a)), 3),
                       lag_p95_s=round(float(np.percentile(a, 95)), 3),
                       lag_max_s=round(float(a.max()), 3))
        if lags.size and np.isfinite(self.replay.duration_s):  # an endless patrol has no
            # "after the first lap" of a bounded plan (and planning one took it a second)
            lap_s = self.replay.duration_s / self.replay.planned.plan.laps
            t = np.array(self.lags.t_s, dtype=np.float64)
            later = np.abs(lags[(t > lap_s) & (t <= self.replay.duration_s)])
            if later.size:
                out["after_first_lap"] = {
                    "fixes": int(later.size), "lag_median_s": round(float(np.median(later)), 3),
                    "lag_p95_s": round(float(np.percentile(later, 95)), 3),
                    "lag_max_s": round(float(later.max()), 3)}
        return out


class LagLog:
    """The (mission time, lag) of every fix, as two arrays of doubles: 16 bytes a fix where a
    list of float tuples took about 110, which over an endless patrol's night (10 fixes a
    second, 288,000 in 8 h) grew the process by some 30 MB (bench/bench_patrol_soak.py)."""

    def __init__(self) -> None:
        self.t_s = array("d")
        self.lag_s = array("d")

    def append(self, row: tuple[float, float]) -> None:
        self.t_s.append(row[0])
        self.lag_s.append(row[1])

    def __len__(self) -> int:
        return len(self.t_s)

    def __getitem__(self, k: int) -> tuple[float, float]:
        return self.t_s[k], self.lag_s[k]

    def __iter__(self):
        return zip(self.t_s, self.lag_s, strict=True)


def open_vehicle_link(url: str, *, baud: int | None = None, signing_key=None):
    """The ground station's link to a vehicle, signed when ``signing_key`` (a key file) is
    given."""
    sig = None if signing_key is None else load_signing_key(signing_key)
    return open_link(url, baud=baud, signing_key=sig)


def run_keeper(link, vehicle, replay, *, stream=None, duration_s: float | None = None,
               clock_rate: float | None = None) -> dict:
    """Hold ``vehicle`` to ``replay``'s timetable until its mission ends; the summary."""
    run = KeeperRun(link, vehicle, replay, clock_rate=clock_rate, stream=stream)
    summary = run.run(duration_s=duration_s)
    out = stream if stream is not None else sys.stdout
    if not run.tty:
        out.write(json.dumps({"summary": summary}) + "\n")
        out.flush()
    return summary

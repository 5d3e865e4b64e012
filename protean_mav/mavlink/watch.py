"""``protean-mav watch``: a flying mission against the key's prediction, live.

``MissionWatch`` compares the vehicle's GLOBAL_POSITION_INT with ally replay each tick and
prints how far the vehicle is from where the key says it should be.
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as M
from pyproj import Geod

from ..mission.start_time import iso_utc
from ..planning.vehicle_clock import VehicleClock
from .clock_feed import ClockFeed


class MissionWatch:
    """Compare a vehicle's GLOBAL_POSITION_INT with ally replay, live.

    ``replay`` is a ``protean_mav.planning.replay.Replay`` with its start set. Each tick
    (``rate_hz``) places the latest fix on the key's timetable by the vehicle's own clock
    (``protean_mav.planning.vehicle_clock``: its GPS time, else its boot clock; the ground station's
    clock only as a last resort, named in ``clock``), so the prediction and the fix are of
    one instant: the horizontal error in metres (WGS84 geodesic, pyproj) and the schedule
    error in seconds. It optionally sends the prediction for now as a ghost vehicle, and
    draws: a redrawn block on a terminal, else one JSON line. ``run`` returns a summary.
    ``clock`` is the ground station's clock (``time.time``; a test gives a wrong one).
    """

    def __init__(self, link, vehicle, replay, *, ghost=None, stream=None, tty=None,
                 rate_hz: float = 2.0, clock=None, err=None):

        self.link = link
        self.vehicle = vehicle
        self.replay = replay
        self.ghost = ghost
        self.stream = stream if stream is not None else sys.stdout
        self.err = err if err is not None else sys.stderr
        self.tty = tty if tty is not None else bool(getattr(self.stream, "isatty", None)
                                                    and self.stream.isatty())
        self.dt_s = 1.0 / rate_hz
        self.clock = clock or time.time
        self.vclock = VehicleClock(replay.start_record)
        self.feed = ClockFeed(link.mav, vehicle.system_id, vehicle.component_id, self.vclock,
                              ground_clock=self.clock, on_note=self._note)
        self._geod = Geod(ellps="WGS84")
        # (lat, lon, alt_amsl_m, rel_alt_m, time_boot_ms, received s on self.clock)
        self.fix: tuple[float, float, float, float, int, float] | None = None
        self.errors_m: list[float] = []
        self.lags_s: list[float] = []
        self.ticks = 0
        self.source: str | None = None
        self.notes: list[str] = []
        self._drawn_lines = 0

    def _note(self, line: str) -> None:
        self.notes.append(line)
        self.err.write(f"protean-mav watch: {line}\n")
        self.err.flush()

    def _request_position_stream(self) -> None:
        self.link.set_message_interval(self.vehicle.system_id, self.vehicle.component_id,
                                       M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 250_000)  # 4 Hz

    def run(self, *, duration_s: float | None = None) -> dict:
        end = None if duration_s is None else time.monotonic() + duration_s
        self._request_position_stream()
        next_tick = time.monotonic()
        next_hb = 0.0
        while end is None or time.monotonic() < end:
            now = time.monotonic()
            if now >= next_hb:
                self.link.gcs_heartbeat()  # keeps a udpout vehicle talking to us
                next_hb = now + 1.0
            self.feed.poll()
            if now >= next_tick:
                self._tick()
                next_tick = now + self.dt_s
            wake = min(next_tick, next_hb) if end is None else min(next_tick, next_hb, end)
            msg = self.link.recv(wake)
            while msg is not None:
                if msg.get_srcSystem() == self.vehicle.system_id:
                    self.feed.feed(msg)
                    if msg.get_type() == "GLOBAL_POSITION_INT":
                        self.fix = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0,
                                    msg.relative_alt / 1000.0, int(msg.time_boot_ms),
                                    self.clock())
                msg = self.link.recv(0.0)
            if self.ghost is not None:
                self.ghost.tick()
        return self.summary()

    def _tick(self) -> None:

        now = self.clock()
        fix = self.fix
        reading = None
        if fix is not None:  # the fix's own instant, on the vehicle's clock when it can be
            reading = self.vclock.at(fix[4]) or self.vclock.now(fix[5])
        else:
            reading = self.vclock.now(now)
        t_s, self.source = reading.t_s, reading.source
        plat, plon, palt = self.replay.position_at(t_s)
        home_amsl = None
        err = None
        row = {"t_utc": iso_utc(self.vclock.utc_at(t_s)), "t_s": round(t_s, 3),
               "clock": reading.source,
               "predicted": {"lat": round(plat, 7), "lon": round(plon, 7),
                             "rel_alt_m": round(palt, 2)}}
        if fix is not None:
            lat, lon, alt, rel, _boot, at = fix
            home_amsl = alt - rel
            _, _, err = self._geod.inv(lon, lat, plon, plat)
            age = now - at
            row["actual"] = {"lat": round(lat, 7), "lon": round(lon, 7),
                             "rel_alt_m": round(rel, 2), "age_s": round(age, 2)}
            row["error_m"] = round(err, 2)
            # the same error in time: seconds behind the key's timetable (negative: ahead)
            lag = self.replay.schedule_lag_s(lat, lon, t_s)
            row["behind_s"] = round(lag, 2)
            if age < 2.0:
                self.errors_m.append(err)
                self.lags_s.append(lag)
        if self.ghost is not None:
            # where the key says the vehicle is at the instant of the fix a ground station
            # shows beside it; without a fresh fix, where it says the vehicle is now
            fresh = fix is not None and now - fix[5] < 2.0
            glat, glon, galt = (plat, plon, palt) if fresh else \
                self.replay.position_at(self.vclock.now(now).t_s)
            self.ghost.send_position(glat, glon, (home_amsl or 0.0) + galt, galt)
        self.ticks += 1
        self._draw(row, t_s, err)

    def _draw(self, row: dict, t_s: float, err) -> None:

        if not self.tty:
            self.stream.write(json.dumps(row, separators=(",", ":")) + "\n")
            self.stream.flush()
            return
        p = row["predicted"]
        of = (f"{self.replay.duration_s:.1f} s" if math.isfinite(self.replay.duration_s)
              else "an endless patrol")
        lines = [
            f"{self.vehicle.describe()}   t = {t_s:8.1f} s of {of}"
            f"   ({row['clock']})",
            f"  predicted  {p['lat']:11.7f} {p['lon']:12.7f}  {p['rel_alt_m']:6.1f} m",
        ]
        if "actual" in row:
            a = row["actual"]
            lines.append(f"  actual     {a['lat']:11.7f} {a['lon']:12.7f}  "
                         f"{a['rel_alt_m']:6.1f} m   (fix {a['age_s']:.1f} s old)")
            s = self.summary()
            lines.append(f"  error      {err:8.2f} m   (mean {s['mean_error_m']:.2f} m, "
                         f"max {s['max_error_m']:.2f} m over {s['fixes']} fixes)")
            lag = row["behind_s"]
            lines.append(f"  schedule   {abs(lag):8.2f} s {'behind' if lag >= 0 else 'ahead'}")
        else:
            lines.append("  actual     (no GLOBAL_POSITION_INT yet)")
        if self.ghost is not None:
            lines.append(f"  ghost      system {self.ghost.system_id} -> "
                         f"{self.ghost.link.endpoint}")
        out = ""
        if self._drawn_lines:
            out += f"\x1b[{self._drawn_lines}F"  # back to the first line of the block
        out += "".join(f"{ln}\x1b[K\n" for ln in lines)
        if len(lines) < self._drawn_lines:
            out += "\x1b[J"
        self._drawn_lines = len(lines)
        self.stream.write(out)
        self.stream.flush()

    def summary(self) -> dict:
        e = self.errors_m
        skew = self.vclock.skew_s
        return {"ticks": self.ticks, "fixes": len(e),
                "mean_error_m": round(sum(e) / len(e), 3) if e else None,
                "p95_error_m": round(float(np.percentile(e, 95)), 3) if e else None,
                "max_error_m": round(max(e), 3) if e else None,
                "max_abs_behind_s": round(max(abs(v) for v in self.lags_s), 3)
                if self.lags_s else None,
                "clock": self.source,
                "ground_station_skew_s": None if skew is None else round(skew, 3)}

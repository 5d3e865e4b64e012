"""``protean-mav watch``: a flying mission against the key's prediction, live.

``MissionWatch`` compares the vehicle's GLOBAL_POSITION_INT with ally replay each tick and
prints how far the vehicle is from where the key says it should be.
"""

from __future__ import annotations

import json
import sys
import time
from datetime import UTC, datetime

from pyproj import Geod


class MissionWatch:
    """Compare a vehicle's GLOBAL_POSITION_INT with ally replay, live.

    ``replay`` is a ``protean_mav.planning.replay.Replay`` with its start time set. Each tick
    (``rate_hz``) computes the predicted position for the current UTC time, the horizontal
    error in metres (WGS84 geodesic, pyproj) to the latest fix, optionally sends the
    prediction as a ghost vehicle, and draws: a redrawn block on a terminal, else one
    JSON line. ``run`` returns a summary dict.
    """

    def __init__(self, link, vehicle, replay, *, ghost=None, stream=None, tty=None,
                 rate_hz: float = 2.0, clock=None):

        self.link = link
        self.vehicle = vehicle
        self.replay = replay
        self.ghost = ghost
        self.stream = stream if stream is not None else sys.stdout
        self.tty = tty if tty is not None else bool(getattr(self.stream, "isatty", None)
                                                    and self.stream.isatty())
        self.dt_s = 1.0 / rate_hz
        self.clock = clock or time.time
        self._geod = Geod(ellps="WGS84")
        # (lat, lon, alt_amsl_m, rel_alt_m, received_unix_s)
        self.fix: tuple[float, float, float, float, float] | None = None
        self.errors_m: list[float] = []
        self.lags_s: list[float] = []
        self.ticks = 0
        self._drawn_lines = 0

    def _request_position_stream(self) -> None:
        # MAV_CMD_SET_MESSAGE_INTERVAL(GLOBAL_POSITION_INT=33, 4 Hz); best effort, no ACK
        # needed (ArduPilot streams it by default on most links, the SITL always does).
        self.link.mav.command_long_send(self.vehicle.system_id, self.vehicle.component_id,
                                        511, 0, 33, 250_000, 0, 0, 0, 0, 0)

    def run(self, *, duration_s: float | None = None) -> dict:
        end = None if duration_s is None else time.monotonic() + duration_s
        self._request_position_stream()
        next_tick = time.monotonic()
        next_hb = 0.0
        while end is None or time.monotonic() < end:
            now = time.monotonic()
            if now >= next_hb:
                self.link.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS heartbeat keeps udpout alive
                next_hb = now + 1.0
            if now >= next_tick:
                self._tick()
                next_tick = now + self.dt_s
            wake = min(next_tick, next_hb) if end is None else min(next_tick, next_hb, end)
            msg = self.link.recv(wake)
            while msg is not None:
                if (msg.get_type() == "GLOBAL_POSITION_INT"
                        and msg.get_srcSystem() == self.vehicle.system_id):
                    self.fix = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0,
                                msg.relative_alt / 1000.0, self.clock())
                msg = self.link.recv(0.0)
            if self.ghost is not None:
                self.ghost.tick()
        return self.summary()

    def _tick(self) -> None:

        now_unix = self.clock()
        t_s = self.replay.seconds_since_start(datetime.fromtimestamp(now_unix, tz=UTC))
        plat, plon, palt = self.replay.position_at(t_s)
        home_amsl = None
        err = None
        row = {"t_utc": datetime.fromtimestamp(now_unix, tz=UTC).isoformat(
                   timespec="milliseconds").replace("+00:00", "Z"),
               "t_s": round(t_s, 3),
               "predicted": {"lat": round(plat, 7), "lon": round(plon, 7),
                             "rel_alt_m": round(palt, 2)}}
        if self.fix is not None:
            lat, lon, alt, rel, at = self.fix
            home_amsl = alt - rel
            _, _, err = self._geod.inv(lon, lat, plon, plat)
            age = now_unix - at
            row["actual"] = {"lat": round(lat, 7), "lon": round(lon, 7),
                             "rel_alt_m": round(rel, 2), "age_s": round(age, 2)}
            row["error_m"] = round(err, 2)
            # the same error in time: seconds behind the key's timetable (negative: ahead)
            lag = self.replay.schedule_lag_s(lat, lon, t_s - age)
            row["behind_s"] = round(lag, 2)
            if age < 2.0:
                self.errors_m.append(err)
                self.lags_s.append(lag)
        if self.ghost is not None:
            self.ghost.send_position(plat, plon, (home_amsl or 0.0) + palt, palt)
        self.ticks += 1
        self._draw(row, t_s, err)

    def _draw(self, row: dict, t_s: float, err) -> None:

        if not self.tty:
            self.stream.write(json.dumps(row, separators=(",", ":")) + "\n")
            self.stream.flush()
            return
        p = row["predicted"]
        lines = [
            f"{self.vehicle.describe()}   t = {t_s:8.1f} s of {self.replay.duration_s:.1f} s",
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
        return {"ticks": self.ticks, "fixes": len(e),
                "mean_error_m": round(sum(e) / len(e), 3) if e else None,
                "max_error_m": round(max(e), 3) if e else None,
                "max_abs_behind_s": round(max(abs(v) for v in self.lags_s), 3)
                if self.lags_s else None}

"""Mission time on the vehicle's clock: the one rule of every live view (``watch``,
``serve``, the ghost vehicle) and of ``keep-time``'s link loop.

Whose clock says where the vehicle should be now? Not the ground station's: a laptop's
clock may be minutes off, and a simulator at speed-up runs its own clock K times faster
(ArduPilot's SITL and protean-sitl both have ``SIM_SPEEDUP``). The vehicle stamps what it
sends with its boot clock (``time_boot_ms``) and, once its GPS has time, says in SYSTEM_TIME
which UTC that boot clock stands for. A message stamped ``b`` (ms since boot) is therefore
placed on the mission's timetable by the first rule that applies:

1. ``gps``: the newest SYSTEM_TIME with a GPS time gives ``offset = time_unix_usec / 1000 -
   time_boot_ms``; mission time is ``(b + offset) / 1000 - start``. Used when the start is a
   UTC time (the key's, ``--start``) or was taken on the vehicle's GPS clock.
2. ``boot``: the start was recorded on the vehicle's boot clock (start.json's
   ``start_time_boot_ms``, same boot): mission time is ``(b - start_boot_ms) / 1000``.
3. ``anchored``: a UTC start and no GPS time: the boot clock is anchored once to the start
   through the ground station's clock and the vehicle's clock rate (``SIM_SPEEDUP``, else
   1): ``boot_at_start = b - (received - start) * rate``. A fix read late only makes that
   estimate smaller, so the anchor is the largest of the first ``ANCHOR_FIXES`` estimates,
   then fixed.
4. ``ground station``: nothing of the vehicle's clock is known (no message yet): mission
   time is ``(now - start) * rate`` on the ground station's clock, the last resort, and
   every view says so.

Between messages a view asks for "now": the last stamped message's mission time plus the
ground-station seconds since it arrived times the rate. A vehicle that reboots (its boot
clock jumps back) loses rules 2 and 3 until they can be set up again, and rule 1 until its
next SYSTEM_TIME.

The ground station's clock is compared with the vehicle's GPS time at the first SYSTEM_TIME
(``skew_s``, ground station minus vehicle); more than ``SKEW_REPORT_S`` is reported once, in
one line (``skew_report``).

Pure: fed message fields and the ground station's receive times, no I/O, no clock of its
own (``protean_mav.mavlink.clock_feed`` drives it on a link). ``time_boot_ms`` wraps after
49.7 days of uptime; that is not handled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime

from ..mission.start_time import START_UTC, START_VEHICLE_BOOT, START_VEHICLE_GPS, MissionStart

__all__ = ["ANCHORED", "BOOT", "GPS", "GROUND_STATION", "ClockReading", "VehicleClock",
           "vehicle_start"]

GPS = "vehicle GPS time"
BOOT = "vehicle boot clock"
ANCHORED = "vehicle boot clock anchored to the ground station's"
GROUND_STATION = "ground station clock"

SKEW_REPORT_S = 1.0
ANCHOR_FIXES = 10
REBOOT_STEP_MS = 2000  # the boot clock going back more than this: the vehicle rebooted


@dataclass(frozen=True)
class ClockReading:
    t_s: float  # mission seconds since the start
    source: str  # GPS, BOOT, ANCHORED or GROUND_STATION


class VehicleClock:
    """One vehicle's clock against one mission start.

    ``rate`` is the vehicle's seconds per ground-station second (``SIM_SPEEDUP``); None
    while it is not known yet (rule 3 waits for it; the others do not need it for a fix).
    """

    def __init__(self, start: MissionStart, rate: float | None = None):
        self.start = start
        self.rate = rate
        self.gps_offset_ms: int | None = None  # vehicle UTC ms minus time_boot_ms
        self.last_boot_ms: int | None = None  # newest time_boot_ms heard
        self.last_rx_s: float | None = None  # when it arrived (ground station s)
        self.skew_s: float | None = None  # ground station minus vehicle GPS time, at connect
        self.reboots = 0
        self._boot_valid = start.boot_ms is not None and start.clock != START_UTC
        self._anchor_ms: float | None = None  # rule 3: boot ms at the start
        self._anchor_n = 0
        self._skew_said = False

    # -- input ---------------------------------------------------------------------------
    def set_rate(self, rate: float) -> None:
        if math.isfinite(rate) and rate > 0:
            self.rate = float(rate)

    def observe(self, boot_ms: int, rx_s: float, unix_us: int | None = None) -> None:
        """A message of this vehicle stamped ``boot_ms`` arrived at ``rx_s`` (ground station
        seconds); ``unix_us`` is SYSTEM_TIME's time_unix_usec (0: no GPS time yet)."""
        boot_ms = int(boot_ms)
        if self.last_boot_ms is not None and boot_ms < self.last_boot_ms - REBOOT_STEP_MS:
            self._rebooted()
        if self.last_boot_ms is None or boot_ms >= self.last_boot_ms:
            self.last_boot_ms, self.last_rx_s = boot_ms, rx_s
        if unix_us:
            self.gps_offset_ms = int(unix_us) // 1000 - boot_ms
            if self.skew_s is None:
                self.skew_s = rx_s - unix_us / 1e6
        elif self._anchor_n < ANCHOR_FIXES and self._rule3_applies() and self.rate is not None:
            est = boot_ms - (rx_s - self.start.unix_s) * self.rate * 1000.0
            self._anchor_ms = est if self._anchor_ms is None else max(self._anchor_ms, est)
            self._anchor_n += 1

    def observe_message(self, msg, rx_s: float) -> None:
        """``observe`` from a pymavlink message (any type; those without time_boot_ms are
        ignored)."""
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is None:
            return
        unix_us = msg.time_unix_usec if msg.get_type() == "SYSTEM_TIME" else None
        self.observe(boot_ms, rx_s, unix_us)

    def _rebooted(self) -> None:
        self.reboots += 1
        self._boot_valid = False
        self.gps_offset_ms = None
        self._anchor_ms, self._anchor_n = None, 0
        self.last_boot_ms = self.last_rx_s = None

    def _rule3_applies(self) -> bool:
        return self.gps_offset_ms is None and not self._boot_valid

    # -- output --------------------------------------------------------------------------
    def at(self, boot_ms: int) -> ClockReading | None:
        """Mission time of a message stamped ``boot_ms``; None while no rule of the vehicle's
        clock applies yet (rule 3 waiting for the rate or a fix)."""
        st = self.start
        if self.gps_offset_ms is not None and st.clock in (START_UTC, START_VEHICLE_GPS):
            return ClockReading((boot_ms + self.gps_offset_ms) / 1000.0 - st.unix_s, GPS)
        if self._boot_valid and st.boot_ms is not None:
            return ClockReading((boot_ms - st.boot_ms) / 1000.0, BOOT)
        if self._anchor_ms is not None:
            return ClockReading((boot_ms - self._anchor_ms) / 1000.0, ANCHORED)
        return None

    def now(self, now_s: float) -> ClockReading:
        """Mission time at ground-station time ``now_s``: from the vehicle's newest stamp
        when a rule applies, else from the ground station's clock (GROUND_STATION)."""
        rate = self.rate or 1.0
        if self.last_boot_ms is not None and self.last_rx_s is not None:
            r = self.at(self.last_boot_ms)
            if r is not None:
                return ClockReading(r.t_s + (now_s - self.last_rx_s) * rate, r.source)
        return ClockReading((now_s - self.start.unix_s) * rate, GROUND_STATION)

    def utc_at(self, t_s: float) -> datetime:
        """The UTC instant of mission time ``t_s`` on the start's clock."""
        return datetime.fromtimestamp(self.start.unix_s + t_s, tz=UTC)

    def skew_report(self) -> str | None:
        """The one line about a ground-station clock more than SKEW_REPORT_S off the
        vehicle's GPS time, the first time it is asked for after the skew is known (and the
        rate, which the line names when the vehicle is a simulator at speed-up)."""
        if self._skew_said or self.skew_s is None or self.rate is None:
            return None
        self._skew_said = True
        if abs(self.skew_s) <= SKEW_REPORT_S:
            return None
        word = "behind" if self.skew_s < 0 else "ahead of"
        sim = (f"; SIM_SPEEDUP {self.rate:g}: a simulator's clock runs {self.rate:g} times "
               "as fast" if abs(self.rate - 1.0) > 1e-6 else "")
        return (f"the ground station's clock is {abs(self.skew_s):.1f} s {word} the vehicle's "
                f"GPS time (SYSTEM_TIME{sim}); mission time is taken from the vehicle's clock")


def vehicle_start(before_boot_ms: int | None, after_boot_ms: int | None,
                  gps_offset_ms: int | None, ground_station_utc: datetime) -> MissionStart:
    """The start on the vehicle's clock from the stamps around its acknowledgement of
    MISSION_START: the vehicle sends in order, so the acknowledgement lies after the last
    stamped message before it and before the first after it; the start is the middle of
    the two (half a telemetry period at most off). Without stamps: the ground station's
    clock (a plain UTC start)."""
    stamps = [b for b in (before_boot_ms, after_boot_ms) if b is not None]
    if not stamps:
        return MissionStart(ground_station_utc, START_UTC)
    boot_ms = round(sum(stamps) / len(stamps))
    if gps_offset_ms is None:
        return MissionStart(ground_station_utc, START_VEHICLE_BOOT, boot_ms)
    utc = datetime.fromtimestamp((boot_ms + gps_offset_ms) / 1000.0, tz=UTC)
    return MissionStart(utc, START_VEHICLE_GPS, boot_ms)

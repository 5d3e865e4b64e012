"""The one clock rule of the live views (protean_mav.planning.vehicle_clock), fed by hand, and the
start on the vehicle's clock that upload --start takes (clock_feed.StartStamps) from real
MAVLink 2 frames packed and parsed by pymavlink; and the GPS time protean-sitl's clock
service puts in SYSTEM_TIME (sitl/clock.py)."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from datetime import UTC, datetime  # noqa: E402

import pytest  # noqa: E402

from protean_mav.mavlink.clock_feed import ClockFeed, StartStamps  # noqa: E402
from protean_mav.mavlink.link import mavutil  # noqa: E402
from protean_mav.mission.start_time import (  # noqa: E402
    START_UTC,
    START_VEHICLE_BOOT,
    START_VEHICLE_GPS,
    MissionStart,
)
from protean_mav.planning.vehicle_clock import (  # noqa: E402
    ANCHOR_FIXES,
    ANCHORED,
    BOOT,
    GPS,
    GROUND_STATION,
    VehicleClock,
    vehicle_start,
)
from protean_mav.sitl.clock import GpsClock  # noqa: E402
from protean_mav.sitl.state import VehicleState  # noqa: E402

T0 = 1_800_000_000.0  # the mission start, UNIX s
BOOT_UTC = T0 - 100.0  # the vehicle booted 100 s (of its clock) before the start


def utc(unix_s: float) -> datetime:
    return datetime.fromtimestamp(unix_s, tz=UTC)


def sim(speedup: float, skew_s: float = 0.0):
    """A vehicle whose clock runs ``speedup`` times the ground station's, booted at
    BOOT_UTC; the ground station's clock is ``skew_s`` off. -> (stamp(t), ground(t)) for
    vehicle seconds since boot t."""
    return (lambda t: (int(t * 1000), int((BOOT_UTC + t) * 1e6)),
            lambda t: BOOT_UTC + t / speedup + skew_s)


@pytest.mark.parametrize("speedup", [0.5, 1.0, 5.0, 40.0])
@pytest.mark.parametrize("skew_s", [0.0, -300.0, 3600.0])
def test_gps_time_places_fixes_whatever_the_ground_clock_and_speedup(speedup, skew_s):
    stamp, ground = sim(speedup, skew_s)
    c = VehicleClock(MissionStart(utc(T0)), rate=speedup)
    boot, unix_us = stamp(99.0)
    c.observe(boot, ground(99.0), unix_us)  # SYSTEM_TIME
    for t in (100.0, 130.25, 160.5):
        r = c.at(stamp(t)[0])
        assert r.source == GPS and r.t_s == pytest.approx(t - 100.0, abs=1e-3)
    c.observe(stamp(160.5)[0], ground(160.5))
    later = c.now(ground(170.5))  # 10 vehicle seconds after the newest stamp
    assert later.source == GPS and later.t_s == pytest.approx(70.5, abs=1e-3)


def test_boot_clock_start_needs_neither_gps_nor_rate_and_a_reboot_drops_it():
    start = MissionStart(utc(T0), START_VEHICLE_BOOT, boot_ms=100_000)
    c = VehicleClock(start)  # rate unknown
    r = c.at(130_000)
    assert r.source == BOOT and r.t_s == pytest.approx(30.0)
    c.observe(130_000, 5.0)
    c.observe(2_000, 6.0)  # the boot clock jumped back: the vehicle rebooted
    assert c.reboots == 1 and c.at(3_000) is None
    assert c.now(7.0).source == GROUND_STATION


def test_gps_start_prefers_gps_but_a_boot_start_never_mixes_clocks():
    stamp, ground = sim(5.0, skew_s=50.0)
    gps_start = MissionStart(utc(T0), START_VEHICLE_GPS, boot_ms=100_000)
    boot_start = MissionStart(utc(ground(100.0)), START_VEHICLE_BOOT, boot_ms=100_000)
    for start in (gps_start, boot_start):
        c = VehicleClock(start, rate=5.0)
        c.observe(*stamp(101.0)[:1], ground(101.0), stamp(101.0)[1])
        r = c.at(stamp(120.0)[0])
        assert r.t_s == pytest.approx(20.0, abs=1e-3)
        assert r.source == (GPS if start is gps_start else BOOT)


def test_anchored_once_to_a_utc_start_takes_the_least_delayed_fix():
    stamp, ground = sim(40.0)
    c = VehicleClock(MissionStart(utc(ground(100.0))))  # a UTC start, on the ground clock
    c.observe(stamp(100.0)[0], ground(100.0))
    assert c.at(stamp(100.0)[0]) is None  # waits for the rate (SIM_SPEEDUP)
    assert c.now(ground(100.0)).source == GROUND_STATION
    c.set_rate(40.0)
    delays = [0.05, 0.01, 0.0, 0.03] + [0.002] * ANCHOR_FIXES  # ground seconds late
    for k, d in enumerate(delays):
        t = 101.0 + k
        c.observe(stamp(t)[0], ground(t) + d)
    r = c.at(stamp(200.0)[0])
    assert r.source == ANCHORED and r.t_s == pytest.approx(100.0, abs=1e-3)


def test_the_skew_is_said_once_in_one_line_and_only_over_a_second():
    for skew_s, said in ((0.4, False), (-75.0, True)):
        stamp, ground = sim(1.0, skew_s)
        c = VehicleClock(MissionStart(utc(T0)))
        c.observe(stamp(99.0)[0], ground(99.0), stamp(99.0)[1])
        assert c.skew_s == pytest.approx(skew_s, abs=1e-3)
        assert c.skew_report() is None  # the rate is not known yet
        c.set_rate(1.0)
        line = c.skew_report()
        assert (line is not None) == said and c.skew_report() is None
        if said:
            assert "\n" not in line and "75.0 s behind the vehicle's GPS time" in line


def test_vehicle_start_is_the_middle_of_the_stamps_around_it():
    gs = utc(T0 + 12.0)
    assert vehicle_start(None, None, None, gs) == MissionStart(gs, START_UTC)
    s = vehicle_start(100_000, 100_200, None, gs)
    assert s.clock == START_VEHICLE_BOOT and s.boot_ms == 100_100 and s.utc == gs
    s = vehicle_start(100_000, 100_200, int(BOOT_UTC * 1000), gs)
    assert s.clock == START_VEHICLE_GPS and s.unix_s == pytest.approx(BOOT_UTC + 100.1)


# ---- from MAVLink frames -------------------------------------------------------------------


def frame(sysid: int, build):
    mod = mavutil().mavlink
    tx = mod.MAVLink(None, srcSystem=sysid, srcComponent=1)
    msg = mod.MAVLink(None).parse_char(build(mod).pack(tx))
    assert msg is not None
    return msg


def system_time(boot_ms, unix_us, sysid=1):
    return frame(sysid, lambda m: m.MAVLink_system_time_message(unix_us, boot_ms))


def position(boot_ms, sysid=1):
    return frame(sysid, lambda m: m.MAVLink_global_position_int_message(
        boot_ms, 473977420, 85455940, 488000, 0, 0, 0, 0, 65535))


def ack(command, sysid=1):
    return frame(sysid, lambda m: m.MAVLink_command_ack_message(command, 0, 0, 0, 255, 190))


def mission_current(state, sysid=1):
    return frame(sysid, lambda m: m.MAVLink_mission_current_message(1, 10, state, 1))


def test_start_stamps_take_the_mission_becoming_active_in_arrival_order():
    """protean-sitl starts the mission when armed in AUTO and says so
    with MISSION_CURRENT (state active) a command before MISSION_START."""
    st = StartStamps(1)
    for m in (system_time(5_000, int(BOOT_UTC * 1e6) + 5_000_000), ack(176),
              position(9_900), system_time(10_000, int(BOOT_UTC * 1e6) + 10_000_000),
              position(10_000, sysid=2), mission_current(3), ack(400),
              system_time(10_000, int(BOOT_UTC * 1e6) + 10_000_000), position(10_100),
              ack(300), position(10_900)):
        st(m)
    assert st.done and st.started_by.startswith("mission active")
    assert (st.before_ms, st.after_ms) == (10_000, 10_000)
    s = vehicle_start(st.before_ms, st.after_ms, st.gps_offset_ms, utc(T0))
    assert s.clock == START_VEHICLE_GPS and s.unix_s == pytest.approx(BOOT_UTC + 10.0)


def test_start_stamps_fall_back_on_mission_start_and_ignore_an_active_state_before_auto():
    st = StartStamps(1)
    for m in (mission_current(3), position(1_000), ack(176), position(2_000), ack(400),
              position(3_000), ack(300), position(3_200)):
        st(m)
    assert st.started_by == "MISSION_START acknowledged"
    assert (st.before_ms, st.after_ms) == (3_000, 3_200) and st.gps_offset_ms is None


class FakeMav:
    def __init__(self):
        self.sent = []

    def param_request_read_send(self, *a):
        self.sent.append(("param", a))

    def command_long_send(self, *a):
        self.sent.append(("command", a))


def test_clock_feed_asks_once_reads_sim_speedup_and_says_the_skew_once():
    mav, notes = FakeMav(), []
    clock = VehicleClock(MissionStart(utc(T0)))
    feed = ClockFeed(mav, 1, 1, clock, ground_clock=lambda: BOOT_UTC + 1000.0,
                     on_note=notes.append)
    feed.poll()
    assert [k for k, _ in mav.sent] == ["param", "command"]  # SIM_SPEEDUP, SYSTEM_TIME
    feed.feed(frame(1, lambda m: m.MAVLink_param_value_message(b"SIM_SPEEDUP", 5.0, 9, 3, 7)))
    feed.feed(system_time(20_000, int((BOOT_UTC + 20.0) * 1e6)))
    assert clock.rate == 5.0 and len(notes) == 1 and "980.0 s ahead of" in notes[0]
    assert "SIM_SPEEDUP 5" in notes[0]
    feed.feed(system_time(21_000, int((BOOT_UTC + 21.0) * 1e6)))
    assert len(notes) == 1


def test_clock_feed_takes_a_vehicle_without_sim_speedup_as_real_time(monkeypatch):
    import protean_mav.mavlink.clock_feed as cf

    now = [0.0]
    monkeypatch.setattr(cf.time, "monotonic", lambda: now[0])
    mav = FakeMav()
    feed = ClockFeed(mav, 1, 1, VehicleClock(MissionStart(utc(T0))))
    for _ in range(cf.TRIES + 1):
        feed.poll()
        now[0] += cf.RETRY_S
    assert sum(1 for k, _ in mav.sent if k == "param") == cf.TRIES
    assert feed.clock.rate == 1.0


def test_the_sitl_gps_time_is_utc_at_boot_plus_simulated_time():
    """As ArduPilot's SITL (SIM_GPS.cpp simulation_timeval): no GPS time before the loop
    runs, then the host's UTC at start less the simulated time already flown, plus
    simulated time; a second start keeps the clock."""
    st = VehicleState(body=None)  # type: ignore[arg-type]  # the clock never reads the body
    host = [1_790_000_000.25]
    clock = GpsClock(st, utc=lambda: host[0])
    st.sim_t = 2.0
    m = clock.system_time_message()
    assert (m.time_unix_usec, m.time_boot_ms) == (0, 2000) and clock.utc_s() is None
    clock.start()
    st.sim_t = 12.5  # 10.5 simulated seconds later, however long that took on the host
    host[0] += 1.0
    clock.start()
    m = clock.system_time_message()
    assert m.time_boot_ms == 12_500
    assert m.time_unix_usec == round((1_790_000_000.25 - 2.0 + 12.5) * 1e6)
    assert st.utc_at_boot_s == 1_790_000_000.25 - 2.0

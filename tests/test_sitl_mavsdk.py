"""MAVSDK (C++ library, ground-station role) as the independent judge of the SITL."""

from __future__ import annotations

import gc
import threading
import time
from contextlib import contextmanager

import pytest
from mavsdk.mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action.action import Action
from mavsdk.plugins.mission_raw.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw.mission_raw import (
    MissionRaw,
    MissionRawError,
    MissionRawResult,
)
from sitl_helpers import sitl_process, zigzag_mission

from protean_mav.sitl import SitlConfig, Vehicle

pytestmark = pytest.mark.slow


def _raw(it):
    return RawItem(it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                   it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)


def _key(r):
    from protean_mav.mission.items import MissionItem

    return MissionItem(r.seq, r.frame, r.command, r.current, r.autocontinue, r.param1,
                       r.param2, r.param3, r.param4, r.x, r.y, r.z, r.mission_type).key()


@contextmanager
def _ground_station(port):
    """MAVSDK in the ground-station role, torn down in this thread.

    MAVSDK objects must be destroyed by the thread that owns them: left to the garbage
    collector they may be finalised in whatever thread runs it (here possibly the SITL's
    own loop), and the C++ library aborts the process.
    """
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    plugins = []
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot"
        yield system, plugins
    finally:
        for p in reversed(plugins):
            p.destroy()
        plugins.clear()
        sdk.destroy()
        gc.collect()


def test_mavsdk_upload_download_fly_500_items(tmp_path):
    items = zigzag_mission(500, copter=True)
    track = tmp_path / "track.csv"
    progress = []
    done = threading.Event()

    def on_progress(p, _ud):
        progress.append((p.current, p.total))
        if p.total and p.current >= p.total:
            done.set()

    sitl = sitl_process("--vehicle", "copter", "--speedup", "40", "--track", str(track))
    with sitl as (_proc, port), _ground_station(port) as (system, plugins):
        mission = MissionRaw(system)
        action = Action(system)
        plugins += [mission, action]
        t0 = time.monotonic()
        mission.upload_mission([_raw(it) for it in items])
        upload_s = time.monotonic() - t0
        back = mission.download_mission()
        assert [_key(r) for r in back] == [it.key() for it in items]
        mission.subscribe_mission_progress(on_progress)
        action.arm()
        mission.start_mission()
        assert done.wait(60.0), f"mission did not finish; last progress {progress[-3:]}"
        # progress reaches its total when the last item becomes current; MAVSDK calls the
        # mission finished once that item is reported reached
        deadline = time.monotonic() + 30.0
        tick = threading.Event()  # never set: paces polling a condition with a deadline
        while not mission.is_mission_finished() and time.monotonic() < deadline:
            tick.wait(0.05)
        assert mission.is_mission_finished(), progress[-3:]
    print(f"500 items uploaded by MAVSDK in {upload_s:.2f} s; last progress {progress[-1]}")
    currents = [c for c, _ in progress]
    assert currents == sorted(currents), "progress went backwards"
    assert currents[-1] == progress[-1][1]
    assert len(set(currents)) > 100  # MAVSDK saw the items go by, not just the end
    rows = track.read_text().splitlines()
    assert rows[0].startswith("time_s,lat_deg,lon_deg,alt_m,speed_mps,current_item")
    seqs = [int(r.rsplit(",", 1)[1]) for r in rows[1:]]
    flown = [s for s in seqs if s >= 0]
    assert flown == sorted(flown) and flown[-1] == 499


def test_mavsdk_upload_survives_20_percent_loss():
    """MAVSDK sends one item at most 5 times: at 20% loss each way that alone fails about
    0.03% of items (0.2**5), ~2% of 60-item uploads, whatever the vehicle does. So, like an
    operator, the test allows one more attempt; the vehicle's re-requests must carry it."""
    items = zigzag_mission(60, copter=False)
    cfg = SitlConfig(connect="udpin:127.0.0.1:0", loss=0.2, seed=3, speedup=5)
    with Vehicle(cfg) as v, _ground_station(v.port) as (system, plugins):
        mission = MissionRaw(system)
        plugins.append(mission)
        t0 = time.monotonic()
        for attempt in (1, 2):
            try:
                mission.upload_mission([_raw(it) for it in items])
                break
            except MissionRawError as exc:
                if attempt == 2 or exc.result != MissionRawResult.TIMEOUT:
                    raise
        print(f"60 items uploaded through 20% loss in {time.monotonic() - t0:.1f} s, "
              f"attempt {attempt}, {v.stats()['mission_rerequests']} re-requests")
        assert [it.key() for it in v.mission.plans[0]] == [it.key() for it in items]
        st = v.stats()
        assert st["rx_lost"] > 5 and st["tx_lost"] > 5  # the faults really were there
        assert st["mission_rerequests"] > 5  # and the vehicle's re-requests recovered them

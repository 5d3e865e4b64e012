"""Issue 19 on protean-sitl: a fleet of 3 rovers uploaded from its fleet file, started one
after another out of slot order, held to the fleet's one timetable by `keep-time --fleet`
(vehicle 11 on its own link, 12 and 13 behind one UDP port, told apart by system id), and
vehicle 12 lost mid-patrol (its SITL stops; keep-time drops it after --drop-after). One
flight, shared by every assertion (the campus patrol at full length is
bench/bench_fleet_sitl.py).

The route is a 40 m square, lap 80 s, 3 laps, flown at 15x. Windows on the fleet's
timetable: lap 1 is the catching up of the staggered starts; lap 2 to the drop (12's SITL
stopped at 1.35 laps, dropped 10 s of its time later) is the held patrol; the drop's re-spacing takes one lap, after which the two are measured.
Figures are printed as one JSON line (pytest -s).
"""

from __future__ import annotations

import json

import pytest
from fleet_flight import (
    fly,
    max_idleness,
    min_separation,
    plan,
    replay_p95,
    respacing,
    spacing_error,
    waypoints_flown,
)
from fleet_helpers import mission
from upload_helpers import Sitl, free_udp_port, run_cli, stored_mission

from protean_mav.cli import main
from protean_mav.planning.planned import uploaded_items

# one flight for the module: every test of it on one xdist worker
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("fleet_sitl")]

SPEEDUP = 15.0
LAPS = 3
DROP_AT_LAPS = 1.35
DROP_AFTER_S = 10.0
ORDER = [13, 11, 12]
YARD = [(0, 0), (40, 0), (40, 40), (0, 40)]


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fleet_sitl")
    src = mission(tmp, "yard", YARD, tmax_s=80, laps=LAPS)
    out = tmp / "fleet"
    plan(out, src)
    f = fly(tmp, out, speedup=SPEEDUP, order=ORDER, shared=[12, 13], drop=12,
            drop_at_laps=DROP_AT_LAPS, drop_after_s=DROP_AFTER_S)
    return f


def test_fleet_uploaded_started_in_order_and_brought_onto_one_timetable(flown):
    starts = {}
    for v in flown.fleet.vehicles:
        assert f"protean-mav: vehicle {v.system_id}: done: " in flown.upload_stdout
        st = json.loads((flown.out / f"vehicle-{v.system_id}" / "start.json").read_text())
        assert st["vehicle"]["system_id"] == v.system_id  # each addressed by its own id
        assert st["mission_items"] == len(uploaded_items(v.planned))
        starts[v.system_id] = st["ground_station_utc"]
    assert sorted(starts, key=starts.get) == ORDER  # started one after another, as asked
    rec = json.loads((flown.out / "fleet-start.json").read_text())["vehicles"]
    offsets = [rec[str(s)]["offset_s"] for s in ORDER]
    assert offsets[0] == 0.0 and offsets == sorted(offsets)  # the later, the further behind
    # every vehicle flew its key's mission to its end, but the one dropped
    for s in (11, 13):
        assert flown.keeper["fleet"][str(s)]["finished"], flown.keeper


def test_flown_fleet_measures(flown):
    """The drop is detected and recorded (its time when noticed, the last fix said); the
    vehicles keep the stated separation on their flown tracks. The issue's replay p95
    (<= 0.5 m; <= 1 m after the drop), idleness (within 10 % of lap / 3: the 5 m sensor
    range takes some 5 s, 19 % of this short lap, off the longest gap of a fleet exactly
    on its timetable) and spacing (within 10 % after the drop) are printed (pytest -s), not
    asserted, and measured at full length in bench/bench_fleet_sitl.py (BENCHMARKS.md):
    at 15x a wall second's stall is 15 s of the vehicles' time, and the replay p95 that
    was 0.06 to 0.31 m in two runs by hand (load 5 to 7) was 10 to 16 m under the lock with
    `-n 2` beside tests/test_fleet.py (2026-12-17): no margin a loaded machine keeps."""
    lap = flown.fleet.lap_s
    ids = [v.system_id for v in flown.fleet.vehicles]
    assert flown.drop is not None and flown.drop["system_id"] == 12, flown.drop
    drop = respacing(flown)
    held = (lap, drop.drop_s)  # lap 2 to the drop
    end = flown.fleet.vehicles[0].planned.track.duration_s - lap / 10  # the last turn home
    after = (drop.drop_s + drop.duration_s, end)
    others = [s for s in ids if s != 12]
    res = {
        "replay_p95_m": {s: round(replay_p95(flown, s, *held), 3) for s in ids},
        "min_separation_m": round(min_separation(flown, ids, 0.0, drop.drop_s), 3),
        "stated_min_m": flown.doc["min_separation_m"],
        "max_idle_s": round(max_idleness(flown, ids, *held), 2),
        "lap_over_3_s": round(lap / 3, 2),
        "drop_s": flown.drop["drop_s"],
        "spacing_error_after": round(spacing_error(flown, *others, *after), 4),
        "replay_after_drop_p95_m": {s: round(replay_p95(flown, s, *after, rule=drop), 3)
                                    for s in others},
        "keeper": {s: {k: flown.keeper["fleet"][str(s)].get(k)
                       for k in ("lag_median_s", "lag_p95_s", "commands_acknowledged")}
                   for s in ids},
    }
    print(json.dumps({"fleet_sitl": res}))
    # its SITL is stopped at the first status line past DROP_AT_LAPS (one a wall second:
    # 15 s of its time); the drop time is when its silence passes DROP_AFTER_S
    first = DROP_AT_LAPS * lap + DROP_AFTER_S
    assert first - 1 <= drop.drop_s <= first + 25, flown.drop
    assert "its last fix at" in flown.drop["reason"], flown.drop
    assert flown.keeper["fleet"]["12"]["dropped"] and flown.keeper["drop"]["slot"] == 1
    assert res["min_separation_m"] >= flown.doc["min_separation_m"], res
    # every waypoint each vehicle flew past is its key's next, where its key puts it (a
    # position check at each change of the track's current item: no clock in it, so it
    # holds on a loaded machine); the two kept to the end flew all but the last
    for s in ids:
        wp = waypoints_flown(flown, s)
        assert wp["flown"] > 0 and wp["in_order"] == wp["flown"], (s, wp)
        if s != 12:
            assert wp["last"] >= wp["of"] - 2, (s, wp)



def test_fleet_where_replays_the_recorded_drop(flown, capsys):
    """An ally with the fleet key and drop.json: `fleet where` puts the dropped vehicle
    out and the others on their re-spaced timetables."""
    drop = respacing(flown)
    t = drop.drop_s + drop.duration_s + 5.0
    capsys.readouterr()
    assert main(["fleet", "where", str(flown.out / "fleet.json"), "--at", str(t), "--json"]) == 0
    rows = {r["system_id"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows[12]["lat"] is None
    for v in flown.fleet.vehicles:
        if v.system_id != 12:
            # the fleet timetable (fleet.plan.schedule_time) at the re-spaced fleet time
            assert rows[v.system_id]["schedule_s"] == pytest.approx(
                float(flown.fleet.schedule_time(v.slot, drop.schedule_time(v.slot, t))))



def test_one_vehicle_failing_names_it_and_starts_none(flown):
    """After the flight: a fresh SITL for vehicle 11, nothing where 12 should be. 11 gets
    its mission, 12 fails (no heartbeat) in one line that says which and what the other
    holds, and nothing is started; the failed vehicle's own upload is a transaction."""
    v11 = next(v for v in flown.fleet.vehicles if v.system_id == 11)
    lon, lat = v11.planned.home_lonlat
    with Sitl("--home", f"{lat},{lon},0", "--sysid", "11", "--speedup", "10") as sitl:
        p = run_cli("upload", str(flown.out / "fleet.json"), "--connect", f"11={sitl.url}",
                    "--connect", f"12,13=udpout:127.0.0.1:{free_udp_port()}", "--only", "11,12",
                    "--start", "--timeout", "2", "--no-signing-warning")
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert p.returncode == 3 and len(lines) == 1, p.stderr
        assert lines[0].startswith("protean-mav: error: vehicle 12: ")
        assert "vehicle(s) 11 hold their new missions" in lines[0] and "none started" in lines[0]
        assert "started at" not in p.stdout
        held = stored_mission(sitl.url)
        assert len(held) == len(uploaded_items(v11.planned))

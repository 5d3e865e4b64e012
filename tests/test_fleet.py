"""The fleet (issue 19): keys derived from one fleet key, vehicles at equal phase, kept
apart on their schedules (a route that crosses itself and one that runs back beside
itself are refused where and when they conflict), bad input refused in one line with
nothing written, the fleet file authenticated. In-process through ``cli.main``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import snapshot
from fleet_helpers import EIGHT, HAIRPIN, SQUARE, lonlat, mission

from protean_mav.cli import main
from protean_mav.fleet.keys import FleetKey, new_fleet_key
from protean_mav.fleet.separation import closest_approach


def run(capsys, *args) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="module")
def square_fleet(tmp_path_factory):
    """Three vehicles on a 60 m square, planned once for several checks."""
    tmp = tmp_path_factory.mktemp("fleet")
    src = mission(tmp, "square", SQUARE)
    out = tmp / "out"
    rc = main(["plan", src, "-o", str(out), "--vehicles", "3", "--system-ids", "4,5,6",
               "--json"])
    assert rc == 0
    return src, out


# ---- 1. planning --------------------------------------------------------------------------


def test_fleet_key_derivation_is_keyed_per_slot():
    fk = new_fleet_key()
    a, b = fk.vehicle_key(0), fk.vehicle_key(1)
    assert a.keyed_secret != b.keyed_secret and a.keyed_secret != fk.secret
    assert fk.vehicle_key(0).keyed_secret == a.keyed_secret  # deterministic
    # RFC 5869 written out with hmac alone (extract, then one block of expand): the
    # derivation is HKDF-SHA256 with the documented salt and info
    import hashlib
    import hmac

    ikm = bytes(range(32))
    prk = hmac.new(b"protean-mav fleet v1", ikm, hashlib.sha256).digest()
    okm = hmac.new(prk, b"vehicle 7" + b"\x01", hashlib.sha256).digest()
    assert FleetKey(ikm).vehicle_key(7).keyed_secret == okm
    assert "secret" not in repr(fk) and fk.secret.hex() not in repr(fk)


def test_fleet_folders_keys_and_file(square_fleet, capsys):
    src, out = square_fleet
    doc = json.loads((out / "fleet.json").read_text())
    assert [v["system_id"] for v in doc["vehicles"]] == [4, 5, 6]
    # equal phase in time along vehicle 0's schedule: on the square (AWG on every leg)
    # within 2 % of a lap of equal lengths
    phases = [v["phase"] for v in doc["vehicles"]]
    assert phases[0] == 0.0 and phases == pytest.approx([0, 1 / 3, 2 / 3], abs=0.02)
    for name in ("mission.plan", "mission.waypoints", "path.geojson", "patrol.key"):
        for v in doc["vehicles"]:
            assert (out / v["folder"] / name).stat().st_mode & 0o777 == 0o600
    assert (out / "fleet.key").stat().st_mode & 0o777 == 0o600
    length = doc["route_length_m"]
    assert length == pytest.approx(240, rel=1e-3)
    assert [v["offset_m"] for v in doc["vehicles"]] == pytest.approx(
        [p * length for p in phases], abs=0.002)
    # each vehicle's path starts at its offset: vehicle 2 about 80 m on, up the east side
    first = json.loads((out / "vehicle-5" / "path.geojson").read_text())[
        "features"][0]["geometry"]["coordinates"][0]
    north = (doc["vehicles"][1]["offset_m"] - length / 4) * 240.0 / length  # nominal metres
    assert first == pytest.approx(lonlat(60, north), abs=2e-6)
    sep = doc["separation"]
    assert doc["min_separation_m"] == pytest.approx(2 * 0.5 + 1.0)
    assert sep["bound_m"] >= doc["min_separation_m"] and sep["closest_m"] > 40
    # each vehicle key is the one a single-vehicle replay reads
    rc, o, e = run(capsys, "replay", out / "vehicle-5" / "patrol.key", "--at", "0")
    assert rc == 0, e
    # the same fleet key and mission: byte-identical files
    before = snapshot(out)
    rc, _, e = run(capsys, "plan", src, "-o", out, "--vehicles", "3", "--system-ids", "4,5,6")
    assert rc == 0, e
    assert snapshot(out) == before


def test_vehicles_property_of_the_mission(tmp_path, capsys):
    src = mission(tmp_path, "prop", SQUARE, vehicles=2)
    rc, o, e = run(capsys, "plan", src, "-o", tmp_path / "o", "--json")
    assert rc == 0, e
    assert [v["system_id"] for v in json.loads(o)["vehicles"]] == [1, 2]


# ---- 2. kept apart ------------------------------------------------------------------------


# The separation each is refused at whatever the key: on the hairpin the two sides are
# 1.8 m apart and each zig-zag within alpha/2 = 0.5 m of its side, so passing vehicles come
# at most 2.8 m close (at the default 2.00 m, 14 of 15 fleet keys tried were refused, the
# 15th came 2.01 m close); on the eight both vehicles reach the crossing from half a lap
# apart (the closest came 0.12 to 10.3 m over 15 keys: 12 of 15 under the default).
@pytest.mark.parametrize("ring,where,sep", [(HAIRPIN, (60.0, 0.9), "3.5"),
                                            (EIGHT, (20.0, 20.0), "20")])
def test_route_beside_or_across_itself_is_refused_with_time_and_place(tmp_path, capsys,
                                                                      ring, where, sep):
    src = mission(tmp_path, "tight", ring)
    out = tmp_path / "o"
    rc, o, e = run(capsys, "plan", src, "-o", out, "--vehicles", "2", "--min-separation", sep)
    assert rc != 0 and len(e.strip().splitlines()) == 1, e
    assert "would come" in e and "s after the start" in e
    assert f"minimum separation is {float(sep):.2f} m (given)" in e
    east = float(e.split("(E ")[1].split(" m")[0])
    north = float(e.split(", N ")[1].split(" m")[0])
    # the place is where the route meets itself (the ENU frame is the route's bbox centre)
    lo = np.array([min(p[0] for p in ring), min(p[1] for p in ring)])
    hi = np.array([max(p[0] for p in ring), max(p[1] for p in ring)])
    centre = (lo + hi) / 2
    got = np.array([east, north]) + centre
    assert np.hypot(*(got - np.array(where))) < 25.0, (got, where)
    assert not out.exists()


def test_separation_check_cannot_miss_a_crossing_between_samples():
    """Two vehicles crossing at right angles at 2 m/s meet between two 1 s samples: the
    sampled distances stay over 2 m, the bound and its refinement find the encounter."""
    def xy_at(t):
        t = np.atleast_1d(t)
        a = np.stack([2.0 * (t - 10.5), np.zeros_like(t)], axis=-1)
        b = np.stack([np.zeros_like(t), 2.0 * (t - 10.5)], axis=-1)
        return np.stack([a, b])

    coarse = np.hypot(*(xy_at(np.arange(0.0, 21.0))[0] - xy_at(np.arange(0.0, 21.0))[1]).T)
    assert coarse.min() > 1.4  # the samples alone would pass a 1 m minimum
    got = closest_approach(xy_at, 0.0, 21.0, 2.0, 1.0, dt_s=1.0)
    assert not got.keeps(1.0) and got.distance_m < 1.0 and abs(got.t_s - 10.5) < 0.3
    far = closest_approach(xy_at, 0.0, 21.0, 2.0, 1.0e-3, dt_s=1.0, min_dt_s=1e-6)
    assert far.bound_m <= far.distance_m


# ---- 3. bad input: one line, nothing written ----------------------------------------------


@pytest.mark.parametrize("args,words", [
    (["--vehicles", "0"], "at least one vehicle"),
    (["--vehicles", "5", "--min-separation", "50"], "do not fit"),
    (["--vehicles", "2", "--system-ids", "3,3"], "two vehicles have system id 3"),
    (["--system-ids", "1,300"], "out of range"),
])
def test_bad_fleet_input_is_one_line_and_writes_nothing(tmp_path, capsys, args, words):
    src = mission(tmp_path, "sq", SQUARE)
    out = tmp_path / "o"
    rc, o, e = run(capsys, "plan", src, "-o", out, *args)
    assert rc != 0 and len(e.strip().splitlines()) == 1 and words in e, e
    assert not out.exists()


def test_hand_edited_fleet_file_is_refused(square_fleet, capsys, tmp_path):
    _, out = square_fleet
    rc, o, e = run(capsys, "fleet", "check", out / "fleet.json")
    assert rc == 0 and "authentic" in o, e
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    text = (copy / "fleet.json").read_text()
    (copy / "fleet.json").write_text(text.replace('"system_id": 5', '"system_id": 9'))
    before = snapshot(copy)
    rc, o, e = run(capsys, "fleet", "check", copy / "fleet.json")
    assert rc != 0 and len(e.strip().splitlines()) == 1 and "changed after it was planned" in e
    assert snapshot(copy) == before
    # a vehicle key swapped for another vehicle's
    (copy / "fleet.json").write_text(text)
    (copy / "vehicle-4" / "patrol.key").write_bytes((copy / "vehicle-5" / "patrol.key")
                                                    .read_bytes())
    rc, o, e = run(capsys, "fleet", "check", copy / "fleet.json")
    assert rc != 0 and "not the key this fleet key derives for slot 0" in e


def test_encrypted_fleet_key(tmp_path, capsys, monkeypatch):
    """--passphrase seals the fleet key and every vehicle key as mission keys are sealed
    (age scrypt; one vehicle: each seal costs a second of scrypt)."""
    from protean_mav.cli.key_access import KeyAccess
    from protean_mav.fleet.checks import load_fleet_key

    monkeypatch.setenv("PROTEAN_MAV_PASSPHRASE", "correct horse")
    src = mission(tmp_path, "sq", SQUARE)
    out = tmp_path / "o"
    rc, o, e = run(capsys, "plan", src, "-o", out, "--vehicles", "1", "--passphrase", "--json")
    assert rc == 0, e
    assert json.loads(o)["key_encrypted"] is True
    for f in (out / "fleet.key", out / "vehicle-1" / "patrol.key"):
        assert f.read_bytes().startswith(b"age-encryption.org/v1\n-> scrypt ")
        assert f.stat().st_mode & 0o777 == 0o600
    fk = load_fleet_key(out / "fleet.key", KeyAccess())  # the passphrase from the environment
    assert fk.vehicles == 1 and fk.fingerprint() == json.loads(o)["fleet_key_fingerprint"]


def test_drop_rule_respaces_the_planned_schedules_within_a_lap(tmp_path):
    """Slot 1 of 3 drops at 40 s: replaying the two others' schedules at the re-spaced
    timetable times puts them half a lap apart (within 10 %) one lap later; without the
    rule they stay a third / two thirds apart."""
    from shapely.geometry import LineString

    from protean_mav.fleet.drop import respace
    from protean_mav.fleet.plan import plan_fleet
    from protean_mav.mission.geojson import load_mission
    from protean_mav.planning.parameters import closed_route, cruise_limit_mps
    from protean_mav.planning.plan_mission import localized_for_plan

    geo = load_mission(mission(tmp_path, "sq3", SQUARE, laps=3, tmax_s=150, speed_reserve_pct=30))
    fleet = plan_fleet(geo, new_fleet_key(), [1, 2, 3])
    p = fleet.vehicles[0].planned.geo.params
    ratio = p.max_speed_mps / max(v.planned.plan.speed_mps for v in fleet.vehicles)
    assert ratio >= p.max_speed_mps / cruise_limit_mps(p) - 1e-9
    r = respace(3, 1, 40.0, fleet.lap_s, ratio)
    assert r.laps == 1
    local, _ = localized_for_plan(geo)
    ring = LineString(closed_route(local))
    t = 40.0 + fleet.lap_s + 5.0

    def spacing(times):
        xy = fleet.xy_at(np.array(times))  # (3, 3, 2): every vehicle at every time asked
        s = [ring.project(_point(xy[k, k])) / ring.length for k in (0, 2)]
        return (s[0] - s[1]) % 1.0  # slot 0 ahead of slot 2 by this share of the lap

    kept = spacing([r.schedule_time(0, t), t, r.schedule_time(2, t)])
    assert abs(kept - 0.5) <= 0.05, kept
    assert abs(spacing([t, t, t]) - 1 / 3) <= 0.05


def _point(xy):
    from shapely.geometry import Point

    return Point(float(xy[0]), float(xy[1]))


def test_phases_are_equal_in_time_not_in_length():
    """A vehicle twice as slow on the first half of a 240 m square (as on a zig-zag in a
    danger zone): half a lap of time is 90 m of route, 0.375 of its length, not 0.5; a
    lateral jitter that projects back along the route does not move the phase back."""
    from protean_mav.fleet.spacing import time_phases

    square = np.array([[0, 0], [60, 0], [60, 60], [0, 60], [0, 0]], dtype=float)
    cum = np.array([0.0, 60, 120, 180, 240])

    def xy_at(t):
        t = np.atleast_1d(t)
        s = np.where(t < 120.0, t, 120.0 + 2.0 * (t - 120.0)) % 240.0
        x = np.interp(s, cum, square[:, 0])
        y = np.interp(s, cum, square[:, 1])
        jitter = 0.4 * np.sin(3.0 * t)  # across and along the route
        return np.column_stack([x + jitter, y + jitter])

    assert time_phases(square, xy_at, 180.0, 2) == pytest.approx((0.0, 0.375), abs=2e-3)
    assert time_phases(square, xy_at, 180.0, 3) == pytest.approx((0.0, 0.25, 0.5), abs=2e-3)
    assert time_phases(square, xy_at, 180.0, 1) == (0.0,)


def test_a_fleet_key_serves_one_fleet(square_fleet, capsys):
    """The fleet key is bound to its route and N: another N with it is refused, nothing
    written."""
    src, out = square_fleet
    before = snapshot(out)
    rc, o, e = run(capsys, "plan", src, "-o", out, "--vehicles", "2")
    assert rc != 0 and "one fleet key serves one fleet" in e and len(e.strip().splitlines()) == 1
    assert snapshot(out) == before


def test_fleet_where_from_the_fleet_key_alone(square_fleet, capsys):
    """The command post's positions from the fleet key equal each vehicle key's own replay
    at the fleet timetable's time;
    after --drop the dropped one is gone and the others are on the re-spaced timetable."""
    from protean_mav.planning.replay import Replay

    _, out = square_fleet
    rc, o, e = run(capsys, "fleet", "where", out / "fleet.json", "--at", "50", "--json")
    assert rc == 0, e
    rows = json.loads(o)
    assert [r["system_id"] for r in rows] == [4, 5, 6]
    doc = json.loads((out / "fleet.json").read_text())
    lo, hi = doc["timetable"]["speed_factor_min"], doc["timetable"]["speed_factor_max"]
    for r in rows:  # each vehicle key's own replay, at the fleet timetable's time for it
        assert 50.0 * lo - 1e-6 <= r["schedule_s"] <= 50.0 * hi + 1e-6
        lat, lon, _ = Replay.from_key_file(out / f"vehicle-{r['system_id']}" / "patrol.key"
                                           ).position_at(r["schedule_s"])
        assert (r["lat"], r["lon"]) == pytest.approx((lat, lon), abs=1e-9)
    rc, o, e = run(capsys, "fleet", "where", out / "fleet.json", "--at", "100", "--drop",
                   "5@40", "--json")
    assert rc == 0, e
    after = {r["system_id"]: r for r in json.loads(o)}
    assert after[5]["lat"] is None
    assert after[6]["schedule_s"] < 100.0 < after[4]["schedule_s"]  # 6 falls back, 4 closes up
    rc, o, e = run(capsys, "fleet", "where", out / "fleet.json", "--at", "1", "--drop", "9@3")
    assert rc != 0 and "no vehicle 9" in e


def test_fleet_timetable_revisits_every_point_at_lap_over_n(tmp_path):
    """The fleet timetable (spacing.arc_timetable) on a square with a danger zone on one
    side (the zig-zag there, the reference leg elsewhere: uneven progress): every vehicle
    within the share of its speed reserve the timetable may use, each knot reached by the
    vehicles lap / N apart from the second lap on, and no point of the route idle longer
    than lap / N (the sensor range takes a little off)."""
    from protean_mav.fleet.coverage import measure
    from protean_mav.fleet.plan import plan_fleet
    from protean_mav.mission.geojson import load_mission
    from protean_mav.planning.parameters import closed_route
    from protean_mav.planning.plan_mission import localized_for_plan

    geo = load_mission(mission(tmp_path, "sqz", SQUARE, [(5, -10), (55, -10), (55, 10),
                                                         (5, 10)], laps=3))
    fleet = plan_fleet(geo, new_fleet_key(), [1, 2, 3])
    tt, n, lap = fleet.timetable, 3, fleet.lap_s
    for k in range(n):
        f = tt.speed_factors(k)
        assert tt.low - 1e-9 <= f.min() and f.max() <= tt.cap + 1e-9
    # every vehicle's passes at the route's first vertex (arc 0), 3 laps
    local, _ = localized_for_plan(geo)
    route = closed_route(local)
    t = np.arange(0.0, 3 * lap, 0.1)
    xy = fleet.xy_at(t)
    passes = []
    for k in range(n):
        near = t[np.hypot(*(xy[k] - route[0]).T) < 1.0]
        passes += list(near[np.concatenate([[True], np.diff(near) > 5.0])])
    passes = np.sort([p for p in passes if p > lap])
    assert np.diff(passes) == pytest.approx(lap / n, abs=0.02 * lap / n), passes
    end = min(float(k[-1]) for k in tt.knots_t_s)
    cov = measure([fleet.xy_at], route, 0.0, end, 5.0)
    assert cov.max_idle_s.max() <= lap / n, cov.max_idle_s.max()

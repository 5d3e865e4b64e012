"""The first `replay --at` of an endless lap (issue 23: < 0.5 s cold): it flies lap L - 1 only
until a flight proves that lap fits (planning.endless ``_carry_s``, lap_fit.FIT_PROOF_S),
which must give the carry the full speed search gives, and it imports only what the answer
needs (no pyrage for a plaintext key, nothing of the plotting, the web view or MAVLink)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from dataclasses import replace

import pytest
from conftest import KEYED_SECRET

from protean_mav.mission.bundled import resolve
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.planning import lap_fit, lap_flight, schedule_cache
from protean_mav.planning.endless import EndlessPatrol, with_patrol_radius
from protean_mav.planning.key import MissionKey, save_key
from protean_mav.planning.plan_mission import plan_new_mission


def _endless_key(mission: str, secret: bytes, **params) -> MissionKey:
    """An endless key of ``mission`` as `plan --endless` binds one (the patrol's radius)."""
    geo = load_mission(resolve(mission))
    geo = replace(geo, params=replace(geo.params, **params))
    key = MissionKey(None, None, source="keyed", keyed_secret=secret)
    planned, _ = with_patrol_radius(plan_new_mission(geo, source=key.entropy()), None)
    return key.bound_to(mission_document(planned.geo)).as_endless()


@pytest.fixture(scope="module")
def campus() -> MissionKey:
    return _endless_key("missions/campus_patrol.geojson", KEYED_SECRET)


@pytest.fixture(scope="module")
def late() -> MissionKey:
    """tests/test_lap_fit.py's late key: case study 2's square at tau 1.2 s, no speed
    reserve, where a third to a half of the laps overrun t_max."""
    return _endless_key("missions/case2_square.geojson", hashlib.sha256(b"g").digest(),
                        tau_s=1.2, speed_reserve_pct=0.0)


def _flights(monkeypatch) -> list[float]:
    """The speeds of every lap flight from now on."""
    flown: list[float] = []
    fly = lap_flight.LapFlight.fly

    def counted(self, speed):
        flown.append(speed)
        return fly(self, speed)

    monkeypatch.setattr(lap_flight.LapFlight, "fly", counted)
    return flown


@pytest.mark.parametrize("which, laps, unproved_min", [("campus", range(1, 9), 0),
                                                       ("late", range(1, 13), 1)])
def test_a_lap_proved_to_fit_carries_what_its_full_search_carries(
        which, laps, unproved_min, campus, late, monkeypatch):
    """For each lap L, the carry a fresh patrol finds (lap L - 1 probed: its search stopped
    at the first flight within FIT_PROOF_S of t_max) is the carry of lap L - 1's full
    search, as on main; the probe proves some laps (fewer flights) and not others (the full
    search then, flown once: the late key's overrunning laps, a campus lap whose flight
    time jumps across t_max between two float32 speeds, when a key has one)."""
    key = campus if which == "campus" else late
    flown = _flights(monkeypatch)
    proved = unproved = 0
    for L in laps:
        patrol = EndlessPatrol(key)  # nothing at hand: lap L - 1 is probed
        P = patrol.period_s
        del flown[:]
        carry = patrol._carry_s(L)
        probe_flights = len(flown)
        del flown[:]
        full = patrol._plan_lap(L - 1, 0.0, check=False)  # lap L - 1's full search
        full_flights = len(flown)
        assert carry == lap_fit.carry_s(full, P), L
        if lap_fit.proves_fit(patrol._plan_lap(L - 1, 0.0, check=False,
                                               within_s=lap_fit.FIT_PROOF_S), P):
            proved += 1
            assert carry == 0.0 and probe_flights <= full_flights
        else:  # the probe was the full search: no second one
            unproved += 1
            assert probe_flights == full_flights
    assert proved >= 2 and unproved >= unproved_min, (proved, unproved)


def test_a_first_ask_imports_only_what_its_answer_needs(tmp_path, late):
    """A plaintext key's first ask (an empty cache) imports no pyrage, no cryptography,
    nothing of matplotlib, bokeh, pymavlink or MAVSDK, and none of the package's plotting,
    web or MAVLink modules; it answers, and keeps the lap for the next ask."""
    key_path = save_key(late, tmp_path / "patrol.key")
    cache = tmp_path / "cache"
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "protean_mav", "replay",
                           str(key_path), "--at", "250.5"],
                          env=dict(os.environ, **{schedule_cache.ENV_DIR: str(cache)}),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('{"t_s": 250.5, ')
    imported = {line.split("|")[-1].strip() for line in proc.stderr.splitlines()
                if line.startswith("import time:")}
    assert {"numpy", "pyproj", "protean_mav.planning.endless"} <= imported  # it planned
    top = {name.split(".")[0] for name in imported}
    assert not {"pyrage", "cryptography", "matplotlib", "bokeh", "pymavlink", "mavsdk",
                "getpass", "termios"} & top
    assert not [m for m in imported if m.startswith(
        ("protean_mav.plot", "protean_mav.web", "protean_mav.mavlink", "protean_mav.sitl",
         "protean_mav.adversary", "protean_mav.paper", "protean_mav.fleet"))]
    assert any(p.name.endswith(".npz") for p in cache.iterdir())  # written after the answer

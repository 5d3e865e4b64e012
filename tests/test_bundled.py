"""The bundled missions: the package finds them (importlib.resources), each plans for any
key, and a key that does not fit gets a message that agrees with itself.

Deterministic: the keys are a fixed list (``_fixed_keys``) or drawn by Hypothesis from a
fixed seed, and ``plan_new_key`` is handed them in place of the CSPRNG's draws
(``_drawing_from``), so every run plans the same keys.
"""

import hashlib
import os
from contextlib import contextmanager
from dataclasses import replace

import pytest
from cli_helpers import MISSIONS
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from protean_mav.errors import InfeasibleMissionError, KeyDoesNotFitError
from protean_mav.mission import bundled
from protean_mav.mission.geojson import load_mission
from protean_mav.planning import plan_mission
from protean_mav.planning.key import MissionKey
from protean_mav.planning.parameters import cruise_limit_mps, resolve_new_mission
from protean_mav.planning.plan_mission import plan_geo_mission, plan_new_key, plan_new_mission

NAMES = sorted(p.stem for p in MISSIONS.glob("*.geojson"))


def test_the_package_finds_every_file_of_missions():
    assert bundled.names() == NAMES and len(NAMES) >= 7
    for name in NAMES:
        assert bundled.mission_path(name).read_bytes() == (MISSIONS / f"{name}.geojson").read_bytes()


def test_resolve_maps_the_readme_paths_only_when_they_are_absent(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bundled.resolve("missions/case1_octagon.geojson") == bundled.mission_path("case1_octagon")
    assert str(bundled.resolve("missions/nope.geojson")) == "missions/nope.geojson"
    (tmp_path / "missions").mkdir()
    own = tmp_path / "missions" / "case1_octagon.geojson"
    own.write_text("{}")
    assert bundled.resolve("missions/case1_octagon.geojson").resolve() == own


def _keyed(secret: bytes) -> MissionKey:
    return MissionKey(None, None, source="keyed", keyed_secret=secret)


def _fixed_keys(n: int, tag: str = "reserve test"):
    """``n`` keyed keys from fixed secrets: the same keys every run."""
    return [_keyed(hashlib.sha256(f"{tag} {i}".encode()).digest()) for i in range(n)]


@contextmanager
def _drawing_from(keys):
    """``plan_new_key`` draws its fresh keys from ``keys`` (in order) instead of the CSPRNG."""
    stream = iter(keys)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plan_mission, "new_key", lambda source, timing=None: next(stream))
        yield


_GEO = {name: load_mission(bundled.mission_path(name)) for name in NAMES}
# 8 key streams per bundled mission in the suite (each is a plan_new_key: up to 8 plans);
# bench/bench_bundled_keys.py runs the same property over 50 and more
KEY_STREAMS = int(os.environ.get("PROTEAN_MAV_KEY_STREAMS", "8"))


@pytest.mark.parametrize("name", NAMES)
@seed(2018)  # Curiac et al., Entropy 2018: the same key streams on every run
@settings(max_examples=KEY_STREAMS, database=None, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(secrets=st.lists(st.binary(min_size=32, max_size=32), min_size=8, max_size=8,
                        unique=True))
def test_every_bundled_mission_plans_whatever_keys_are_drawn(name, secrets):
    """Whatever 256-bit secrets the CSPRNG yields, ``plan_new_key`` returns a plan the
    vehicle can fly (drawing again past a key that does not fit) from the first of them
    that fits."""
    geo = _GEO[name]
    keys = [_keyed(s) for s in secrets]
    with _drawing_from(keys):
        planned, key = plan_new_key(geo)
    assert planned.plan.speed_mps <= (geo.params.max_speed_mps or float("inf"))
    k = keys.index(key)
    for before in keys[:k]:  # every key it passed over was one that does not fit
        with pytest.raises(KeyDoesNotFitError):
            plan_new_mission(geo, source=before.entropy())


def test_a_key_that_does_not_fit_case1_says_which_alpha_would():
    """Case study 1 at alpha 1.7 m (the paper's choice for its state) needs more than the
    rover's 1 m/s on one lap for about 1 key in 30. Such a key is refused with an alpha that
    really fits it, and plan_new_key never returns one."""
    geo = load_mission(MISSIONS / "case1_octagon.geojson")
    for k in _fixed_keys(2000, "case1 misfit"):
        try:
            plan_geo_mission(geo, source=k.entropy())
        except KeyDoesNotFitError as exc:
            msg = str(exc)
            break
    else:
        pytest.fail("no key of the 2000 failed to fit: the test lost its subject")
    fits = float(msg.split("fits alpha up to ")[1].split(" m")[0])
    assert 0 < fits < 1.7 and "another key" in msg
    lower = replace(geo, params=replace(geo.params, alpha_m=fits))
    assert plan_geo_mission(lower, source=k.entropy()).plan.speed_mps <= 1.0
    # plan_new_key draws again past it, to the next key of the list
    nxt = _fixed_keys(1, "case1 fits")[0]
    with _drawing_from([k, nxt]):
        planned, key = plan_new_key(geo)
    assert key == nxt and planned.plan.speed_mps <= 1.0


def test_a_key_whose_path_eats_the_speed_reserve_is_drawn_again():
    """Case study 2 has one lap, so a key's path length varies much: at its alpha 1.3 m
    about 1 fresh key in 500 needs more than the 85 % of top speed the default reserve
    leaves (CI met one when the test above drew 50 streams). Such a key is refused as one that does
    not fit, which plan_new_key draws again; above Sec. 4's alpha_max within the reserve,
    the refusal stays a plain InfeasibleMissionError. alpha 1.49 m (near alpha_max) makes
    such keys common enough to test on fixed keys."""
    geo = load_mission(MISSIONS / "case2_square.geojson")
    limit = cruise_limit_mps(resolve_new_mission(geo).params)
    assert limit is not None and limit < geo.params.max_speed_mps

    def outcomes(alpha_m):
        g = replace(geo, params=replace(geo.params, alpha_m=alpha_m))
        out = []
        for k in _fixed_keys(30):
            try:
                out.append(plan_new_mission(g, source=k.entropy()).plan.speed_mps)
            except InfeasibleMissionError as exc:
                out.append(exc)
        return g, out

    near, got = outcomes(1.49)
    misfits = [e for e in got if isinstance(e, KeyDoesNotFitError)]
    assert misfits and all("speed reserve" in str(e) and "another key" in str(e)
                           for e in misfits)
    assert all(v <= limit for v in got if isinstance(v, float))
    assert all(isinstance(e, KeyDoesNotFitError) for e in got if isinstance(e, Exception))
    with _drawing_from(_fixed_keys(8, "reserve draw")):
        planned, _ = plan_new_key(replace(geo, params=replace(geo.params, alpha_m=1.44)))
    assert planned.plan.speed_mps <= limit
    _, above = outcomes(1.7)
    refused = [e for e in above if isinstance(e, Exception)]
    assert refused and not any(isinstance(e, KeyDoesNotFitError) for e in refused)
    assert all("speed reserve" in str(e) or "maximum" in str(e) for e in refused)

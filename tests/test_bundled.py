"""The bundled missions: the package finds them (importlib.resources), each plans for 50
fresh keys in a row, and a key that does not fit gets a message that agrees with itself."""

import pytest
from cli_helpers import MISSIONS

from protean_mav.errors import KeyDoesNotFitError
from protean_mav.mission import bundled
from protean_mav.mission.geojson import load_mission
from protean_mav.planning.plan_mission import plan_geo_mission, plan_new_key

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


@pytest.mark.parametrize("name", NAMES)
def test_every_bundled_mission_plans_for_50_fresh_keys_in_a_row(name):
    geo = load_mission(bundled.mission_path(name))
    fingerprints = set()
    for _ in range(50):
        planned, key = plan_new_key(geo)
        assert planned.plan.speed_mps <= (geo.params.max_speed_mps or float("inf"))
        fingerprints.add(key.fingerprint())  # the secret, of whichever source
    assert len(fingerprints) == 50


def test_a_key_that_does_not_fit_case1_says_which_alpha_would():
    """Case study 1 at alpha 1.7 m (the paper's choice for its state) needs more than the
    rover's 1 m/s on one lap for about 1 key in 30. Such a key is refused with an alpha that
    really fits it, and plan_new_key never returns one."""
    geo = load_mission(MISSIONS / "case1_octagon.geojson")
    from protean_mav.planning.key import new_key

    for _ in range(2000):
        k = new_key()
        try:
            plan_geo_mission(geo, source=k.entropy())
        except KeyDoesNotFitError as exc:
            msg = str(exc)
            break
    else:
        pytest.fail("no key in 2000 failed to fit: the test lost its subject")
    fits = float(msg.split("fits alpha up to ")[1].split(" m")[0])
    assert 0 < fits < 1.7 and "another key" in msg
    from dataclasses import replace

    lower = replace(geo, params=replace(geo.params, alpha_m=fits))
    assert plan_geo_mission(lower, source=k.entropy()).plan.speed_mps <= 1.0


def _fixed_keys(n: int):
    """``n`` keyed keys from fixed secrets: the same keys every run."""
    import hashlib

    from protean_mav.planning.key import MissionKey

    return [MissionKey(None, None, source="keyed",
                       keyed_secret=hashlib.sha256(f"reserve test {i}".encode()).digest())
            for i in range(n)]


def test_a_key_whose_path_eats_the_speed_reserve_is_drawn_again():
    """Case study 2 has one lap, so a key's path length varies much: at its alpha 1.3 m
    about 1 fresh key in 500 needs more than the 85 % of top speed the default reserve
    leaves (CI met one, in the 50-key test above). Such a key is refused as one that does
    not fit, which plan_new_key draws again; above Sec. 4's alpha_max within the reserve,
    the refusal stays a plain InfeasibleMissionError. alpha 1.49 m (near alpha_max) makes
    such keys common enough to test on fixed keys."""
    from dataclasses import replace

    from protean_mav.errors import InfeasibleMissionError
    from protean_mav.planning.parameters import cruise_limit_mps, resolve_new_mission
    from protean_mav.planning.plan_mission import plan_new_mission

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
    planned, _ = plan_new_key(replace(geo, params=replace(geo.params, alpha_m=1.44)))
    assert planned.plan.speed_mps <= limit
    _, above = outcomes(1.7)
    refused = [e for e in above if isinstance(e, Exception)]
    assert refused and not any(isinstance(e, KeyDoesNotFitError) for e in refused)
    assert all("speed reserve" in str(e) or "maximum" in str(e) for e in refused)

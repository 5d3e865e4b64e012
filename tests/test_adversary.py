"""The adversary library: the state-recovery attack, the predictors, the Monte Carlo."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from cli_helpers import MISSIONS
from conftest import KEYED_SECRET

from protean_mav.adversary.assess import PREDICTORS, aggregate, build_scenario, run_task, shot_tasks
from protean_mav.adversary.parallel import LocalExecutor
from protean_mav.adversary.predictors import ConstantTurnRate, ConstantVelocity, Kalman
from protean_mav.adversary.recovery import next_waypoint_experiment, uniform_guess_rate
from protean_mav.adversary.shots import wilson_interval
from protean_mav.chaos import CatMapSource, KeyedSource
from protean_mav.mission.geojson import load_mission
from protean_mav.paper.published import PAPER_STATE
from protean_mav.planning.plan_mission import plan_geo_mission

Z99 = 2.5758293035489004


def campus(laps: int):
    geo = load_mission(MISSIONS / "campus_patrol.geojson")
    return replace(geo, params=replace(geo.params, laps=laps))


def test_knows_the_method_breaks_catmap_and_not_keyed_on_the_campus_patrol():
    # The acceptance: sigma 0.05 m, 0.5 m, the bundled campus patrol. 40 laps give
    # 2,880 windows, so the 99 % interval of the uniform rate is about +-1.3 points.
    geo = campus(40)
    rng = np.random.default_rng(0)
    cat = next_waypoint_experiment(plan_geo_mission(geo, source=CatMapSource(*PAPER_STATE)).plan,
                                   0.05, 0.5, rng)
    assert cat.windows == 2880
    assert cat.rate >= 0.80, cat.rate
    keyed = next_waypoint_experiment(
        plan_geo_mission(geo, source=KeyedSource(KEYED_SECRET)).plan, 0.05, 0.5, rng)
    p_u = keyed.uniform_rate  # the 0.5 m disc against the 3 m square, from the closed form
    assert 0.07 < p_u < 0.08
    half = Z99 * math.sqrt(p_u * (1 - p_u) / keyed.windows)
    assert abs(keyed.rate - p_u) <= half, (keyed.rate, p_u, half)
    # ... and uniform guesses in the same squares (Monte Carlo) agree with the closed form.
    assert abs(keyed.uniform_mc_rate - p_u) <= half


def test_without_noise_the_attack_is_exact_on_every_leg_direction():
    # The octagon has legs towards -x, where eq. (3)'s atan flips the square.
    plan = plan_geo_mission(load_mission(MISSIONS / "case1_octagon.geojson"), *PAPER_STATE).plan
    r = next_waypoint_experiment(plan, 0.0, 0.5, np.random.default_rng(1))
    assert r.windows > 50 and r.hits == r.windows
    assert float(r.errors_m.max()) < 1e-6


def test_uniform_guess_rate_closed_form_matches_monte_carlo():
    rng = np.random.default_rng(2)
    a, r, n = 3.0, 0.5, 400_000
    g, t = rng.random((n, 2)) * a, rng.random((n, 2)) * a
    mc = float(np.mean(np.hypot(*(g - t).T) <= r))
    p = uniform_guess_rate(a, r)
    assert abs(mc - p) < Z99 * math.sqrt(p * (1 - p) / n)
    assert uniform_guess_rate(1.0, 1.0) == pytest.approx(math.pi - 8 / 3 + 0.5)


def test_wilson_interval_contains_the_rate_and_narrows():
    lo, hi = wilson_interval(50, 100)
    assert lo < 0.5 < hi and hi - lo < 0.27
    lo2, hi2 = wilson_interval(500, 1000)
    assert hi2 - lo2 < hi - lo
    assert wilson_interval(0, 10)[0] == 0.0


def _observe(fn, rel_t):
    return np.stack([fn(t) for t in rel_t], 1)


def test_kinematic_predictors_are_exact_on_their_own_motion():
    rel = (np.arange(41) - 40) / 10.0
    h = np.array([1.5, 5.0])
    line = _observe(lambda t: np.array([[1.0 + 0.8 * t, 2.0 - 0.3 * t]]), rel)
    want = np.array([[1.0 + 0.8 * h[0], 2.0 - 0.3 * h[0]], [1.0 + 0.8 * h[1], 2.0 - 0.3 * h[1]]])
    for pr in (ConstantVelocity(), ConstantTurnRate(), Kalman(0.05)):
        got = pr.predict(rel, line, np.zeros(1), h)
        assert np.allclose(got[0], want, atol=0.02 if pr.name == "kalman" else 1e-9), pr.name
    w, R = 0.3, 4.0  # a circle: CTRV follows it, constant velocity does not
    circ = _observe(lambda t: np.array([[R * np.cos(w * t), R * np.sin(w * t)]]), rel)
    want = np.stack([R * np.cos(w * h), R * np.sin(w * h)], -1)
    assert np.allclose(ConstantTurnRate().predict(rel, circ, np.zeros(1), h)[0], want, atol=0.05)
    assert not np.allclose(ConstantVelocity().predict(rel, circ, np.zeros(1), h)[0], want,
                           atol=0.5)


@pytest.fixture(scope="module")
def small_scenario():
    return build_scenario(campus(1), seed=3, paths=("reference", "awg-catmap", "awg-keyed",
                                                    "random-walk"), flown=False)


def test_tasks_are_pure_and_the_local_pool_gives_the_same_numbers(small_scenario):
    sc = small_scenario
    tasks = shot_tasks(sc, 700)
    assert [t.shots for t in tasks[:2]] == [500, 200] and len(tasks) == 2 * len(sc.specs)
    one = [run_task(sc, t) for t in tasks]
    assert all(np.array_equal(a, run_task(sc, t)) for a, t in zip(one, tasks[:3]))
    two = LocalExecutor(2).map(run_task, sc, tasks)
    assert all(np.array_equal(a, b) for a, b in zip(one, two))
    rows = aggregate(sc, tasks, one)
    assert len(rows) == len(sc.specs) * len(PREDICTORS) * 4
    by = {(r["path"], r["predictor"], r["flight_s"]): r for r in rows}
    # The reference route at the route speed is exactly what "knows the route" predicts;
    # against the AWG paths it is far from that; the attack beats it on catmap only.
    assert by[("reference", "knows-route", 4.0)]["rate"] > 0.99
    assert by[("awg-catmap", "knows-route", 1.0)]["rate"] < 0.5
    assert by[("awg-catmap", "knows-method", 1.0)]["rate"] > \
        by[("awg-keyed", "knows-method", 1.0)]["ci99"][1]
    for r in rows:
        assert r["ci99"][0] <= r["rate"] <= r["ci99"][1] and r["shots"] == 700


def test_without_noise_knows_method_follows_the_orbit_across_legs_and_laps():
    # Case 2's square has every leg in danger: the cat-map state runs on through the corner
    # vertices and from lap to lap. With sigma = 0 and the plan's own speed, every shot that
    # the attack takes must hit (the history of 4 s always holds two AWG waypoints here).
    from protean_mav.adversary.shots import Observer, Shooter

    geo = load_mission(MISSIONS / "case2_square.geojson")
    geo = replace(geo, params=replace(geo.params, laps=3))
    sc = build_scenario(geo, seed=4, paths=("awg-catmap",), flown=False,
                        observer=Observer(sigma_m=0.0), shooter=Shooter(radius_m=0.01))
    tasks = shot_tasks(sc, 1000)
    rows = aggregate(sc, tasks, [run_task(sc, t) for t in tasks])
    method = [r for r in rows if r["predictor"] == "knows-method"]
    assert [r["hits"] for r in method] == [1000] * 4
    route = [r for r in rows if r["predictor"] == "knows-route"]
    assert all(r["hits"] < 500 for r in route)

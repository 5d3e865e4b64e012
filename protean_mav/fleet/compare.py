"""A fleet against its two baselines, on the same route with the same number of vehicles
(issue 19, item 5): the AWG fleet (its schedules, one or several fleet keys), the same
fleet on the reference route (equal phases, the reference speed L / t_max, no zig-zag),
and Agmon, Kraus and Kaminka's probabilistic forward/back patrol (protean_mav.fleet.agmon)
with its optimal p for each intruder time t.

Idleness of the Agmon patrol is simulated at the median of the optimal p over the
intruder times t where its PPD is strictly between 0 and 1 (where a random patrol has
something to gain; p = 1 when there is none); its PPD is exact. Pure: plans in, numbers out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..planning.parameters import closed_route
from ..planning.plan_mission import localized_for_plan
from .agmon import AgmonPatrol, simulate_gaps
from .coverage import Coverage, measure, reference_xy_at
from .plan import FleetPlan

__all__ = ["Comparison", "compare"]


@dataclass(frozen=True)
class Comparison:
    vehicles: int
    sensor_range_m: float
    route_length_m: float
    lap_s: float
    window_s: float
    fleets: int  # fleet keys sampled
    awg: Coverage
    reference: Coverage
    agmon: AgmonPatrol
    agmon_idle_p: float
    agmon_max_idle_s: float
    agmon_mean_idle_s: float
    t_s: tuple[float, ...]
    ppd_awg: tuple[dict, ...]
    ppd_reference: tuple[dict, ...]
    ppd_agmon: tuple[tuple[float, float], ...]  # (p*, weakest PPD) per t

    def rows(self) -> list[dict]:
        return [{"t_s": t, "awg": a["ppd"], "awg_lo": a["lo"], "awg_hi": a["hi"],
                 "awg_mean": a["mean_ppd"], "reference": r["ppd"],
                 "reference_mean": r["mean_ppd"], "agmon": g[1], "agmon_p": g[0]}
                for t, a, r, g in zip(self.t_s, self.ppd_awg, self.ppd_reference,
                                      self.ppd_agmon)]


def compare(fleets: list[FleetPlan], sensor_range_m: float, t_s, *, dt_s: float = 0.25,
            agmon_units: int = 20_000, seed: int = 0) -> Comparison:
    """Measure ``fleets`` (the same route and N, any fleet keys) against the baselines."""
    f0 = fleets[0]
    n = len(f0.vehicles)
    local, _ = localized_for_plan(f0.geo)
    route = closed_route(local)
    end = min(float(t[-1]) for f in fleets for t in f.timetable.knots_t_s)  # fleet time
    awg = measure([f.xy_at for f in fleets], route, 0.0, end, sensor_range_m, dt_s)
    speed = f0.route_length_m / f0.lap_s
    # at constant speed on the reference route, equal time phases are equal lengths
    ref_xy = reference_xy_at(route, [k * f0.route_length_m / n for k in range(n)], speed)
    ref = measure([ref_xy], route, 0.0, end, sensor_range_m, dt_s)
    t = tuple(float(x) for x in np.atleast_1d(t_s))
    agmon = AgmonPatrol.on_route(f0.route_length_m, speed, sensor_range_m, n)
    agmon_ppd = agmon.optimal_all(t)
    # idleness at the p that is optimal where randomness matters (0 < PPD < 1), else p = 1
    mixed = [pp for pp, v in agmon_ppd if 0.0 < v < 1.0]
    p_idle = float(np.median(mixed)) if mixed else 1.0
    gaps = simulate_gaps(agmon, p_idle, agmon_units, np.random.default_rng(seed))
    all_gaps = [g for g in gaps if len(g)]
    span = agmon_units * agmon.unit_s
    max_idle = max(float(g.max()) for g in all_gaps) if all_gaps else float("inf")
    mean_idle = float(np.mean([(g * g).sum() / 2.0 / span for g in gaps]))
    return Comparison(n, sensor_range_m, f0.route_length_m, f0.lap_s, end, len(fleets),
                      awg, ref, agmon, p_idle, max_idle, mean_idle, t,
                      tuple(awg.weakest(t)), tuple(ref.weakest(t)),
                      tuple(agmon_ppd))

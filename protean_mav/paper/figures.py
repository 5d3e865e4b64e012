"""The seed paper's figures (Curiac et al., Entropy 2018, Figs. 3, 5-13) drawn from OUR
implementation.

Pure plotting: every ``figN_*`` function computes its data with the project's own code
(``planning``, ``sim``) and returns a matplotlib ``Figure``; nothing is hand-drawn. The look
(figure size, styles, polygons, PNG bytes) is ``plot.draw``'s, shared with the scene behind
``protean-mav plot``: only matplotlib's object API, so no display, no pyplot state.

``FIGURES`` lists them by name; ``draw_figures(outdir, only=...)`` renders them to PNG files
atomically (``plot.draw.save_png``).

This module is longer than 400 lines because it holds one function per figure of the paper
(ten) beside the case studies' settings they share; each figure is short, and a module per
figure would scatter one reproduction over ten files.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..chaos import cat_map_orbit
from ..errors import MissionInputError
from ..mission.bundled import mission_path
from ..mission.geojson import load_mission
from ..planning.awg import awg
from ..planning.metrics import mae, plan_metrics
from ..planning.plan_mission import plan_geo_mission
from ..planning.planner import additional_count, estimate_alpha_max, plan_local
from ..plot.draw import (
    ALT_COLOR,
    FTO_COLOR,
    REF_STYLE,
    draw_scene,
    metres_axes,
    new_figure,
    poly_patch,
    save_png,
)
from ..sim.offline import SENSOR_RANGE_M, fly_plan
from ..sim.world import Obstacle, World
from .published import PAPER_STATE, case2_obstacles

#: Case study 1 (Sec. 5.1): the octagon P1..P9 in metres, t_max 120 s, robot limit 1 m/s.
OCTAGON = np.array([(5, 0), (0, 5), (0, 10), (5, 15), (10, 15), (15, 10), (15, 5), (10, 0),
                    (5, 0)], dtype=float)
CASE1_TMAX_S = 120.0
CASE1_ALPHA_M = 1.7
ROBOT_MAX_SPEED_MPS = 1.0
#: Case study 2 (Sec. 5.2): the square P1(1,1) P2(1,11) P3(11,11) P4(11,1), back to P1.
SQUARE = np.array([(1, 1), (1, 11), (11, 11), (11, 1), (1, 1)], dtype=float)
CASE2_ALPHA_M = 1.3
CASE2_V_MPS = 0.4024  # the paper's ANDC = 0.4024 changes/s = v of eq. (9) with tau = 1 s
CASE2_TMAX_S = 40.0 / CASE2_V_MPS
CASE2_ROBOT_SPEED_MPS = 1.0  # "moving with a constant speed of 1 m/s"


# ---- Fig. 3: compound motion, eq. (2) --------------------------------------------------

def compound_motion(x0: float, y0: float, v: float, steps: int) -> np.ndarray:
    """Eq. (2): the cat map (1) in a frame dragged along x at v per step; rows j = 0..steps
    (row 0 is the initial state, at x~ = x0)."""

    xs, ys = cat_map_orbit(x0, y0, steps)
    j = np.arange(1, steps + 1, dtype=float)
    xt = np.concatenate([[x0], np.asarray(xs) + v * j])  # eq. (2), x~_j = x^_j + v j
    yt = np.concatenate([[y0], np.asarray(ys)])  # eq. (2), y~_j = y^_j
    return np.column_stack([xt, yt])


def fig3_compound_motion(speeds=(0.0, 0.25, 0.5), steps: int = 100, state: tuple[float, float] = PAPER_STATE):
    fig = new_figure(6.4, 6.0)
    axes = fig.subplots(len(speeds), 1)
    for ax, v in zip(np.atleast_1d(axes), speeds):
        xy = compound_motion(*state, v, steps)
        ax.plot(xy[:, 0], xy[:, 1], "-", color=ALT_COLOR, lw=0.7)
        ax.plot(xy[:, 0], xy[:, 1], ".", color="k", ms=2.5)
        ax.axhline(0.5, color="0.5", lw=0.8, ls=":")
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(f"v = {v:g} per step, {steps} steps from {state}", fontsize=9)
        ax.set_ylabel("y~ [unit square]")
        ax.grid(True, lw=0.4, alpha=0.5)
    np.atleast_1d(axes)[-1].set_xlabel("x~ [unit square; frame dragged by v per step]")
    fig.suptitle("Fig. 3 - compound motion of eq. (2): cat map dragged along x", fontsize=10)
    return fig


# ---- Fig. 5: one leg -------------------------------------------------------------------

def fig5_one_leg(p_i=(1.0, 4.0), p_next=(5.0, 1.0), alpha_m: float = 2.0, v: float = 0.5,
                 state: tuple[float, float] = PAPER_STATE):

    p_i, p_next = np.asarray(p_i, float), np.asarray(p_next, float)
    L = float(np.hypot(*(p_next - p_i)))
    M = additional_count(L, v, 1.0)  # eq. (10) with tau = 1
    Q, _, _ = awg(p_i, p_next, M, *state, v, alpha_m)
    fig = new_figure(6.4, 5.2)
    ax = fig.subplots()
    u = (p_next - p_i) / L
    n = np.array([-u[1], u[0]]) * alpha_m / 2.0
    # The alpha x alpha square of eq. (4) slides along the leg by v per sample, so the band
    # +-alpha/2 around the leg is swept from P_i to v M_i + alpha along it (past P_i+1).
    far = p_i + u * max(L, v * M + alpha_m)
    band = np.array([p_i + n, far + n, far - n, p_i - n])
    ax.fill(band[:, 0], band[:, 1], color="tab:orange", alpha=0.15,
            label=f"+-alpha/2 = {alpha_m / 2:g} m band swept by the square")
    for s in (1, -1):
        ax.plot([p_i[0] + s * n[0], far[0] + s * n[0]],
                [p_i[1] + s * n[1], far[1] + s * n[1]], color="tab:orange", lw=0.8)
    for j, ls in ((1, ":"), (M, "-.")):
        c0 = p_i + u * v * j - n  # corner of the dragged square at sample j, eq. (6)
        sq = np.array([c0, c0 + u * alpha_m, c0 + u * alpha_m + 2 * n, c0 + 2 * n, c0])
        ax.plot(sq[:, 0], sq[:, 1], ls, color="tab:brown", lw=0.9,
                label=f"alpha x alpha square at j = {j}")
    ax.plot(*np.vstack([p_i, p_next]).T, **REF_STYLE, label="segment P_i P_i+1")
    path = np.vstack([p_i, Q, p_next])
    ax.plot(path[:, 0], path[:, 1], "-", color=ALT_COLOR, lw=1.3, label="altered path")
    ax.plot(Q[:, 0], Q[:, 1], "o", color=ALT_COLOR, ms=5, label=f"Q_i,j (M_i = {M})")
    for k, q in enumerate(Q, start=1):
        ax.annotate(str(k), q, textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.plot(*np.vstack([p_i, p_next]).T, "ks", ms=6)
    ax.annotate("P_i(1, 4)", p_i, textcoords="offset points", xytext=(-10, 8), fontsize=8)
    ax.annotate("P_i+1(5, 1)", p_next, textcoords="offset points", xytext=(-10, -14),
                fontsize=8)
    metres_axes(ax, f"Fig. 5 - AWG on one leg: alpha = {alpha_m:g} m, v = {v:g} m per step, "
                f"state {state}")
    ax.legend(fontsize=8, loc="upper right")
    return fig


# ---- case study 1 ----------------------------------------------------------------------

def case1_plan(alpha_m: float = CASE1_ALPHA_M, laps: int = 1, danger=None, state: tuple[float, float] = PAPER_STATE):

    return plan_local(OCTAGON, CASE1_TMAX_S, *state, alpha_m, laps, danger=danger)


def speed_vs_alpha(alphas: Sequence[float], laps: int = 20, state: tuple[float, float] = PAPER_STATE) -> np.ndarray:
    """Required constant speed (m/s) of ``laps`` laps of case study 1, per alpha."""
    return np.array([case1_plan(float(a), laps, state=state).speed_mps for a in alphas])


def fig6_speed_vs_alpha(alphas=None, laps: int = 20, state: tuple[float, float] = PAPER_STATE):

    alphas = np.round(np.arange(0.1, 3.01, 0.1), 6) if alphas is None else np.asarray(alphas)
    speeds = speed_vs_alpha(alphas, laps, state)
    a_max = estimate_alpha_max(OCTAGON, CASE1_TMAX_S, *state, ROBOT_MAX_SPEED_MPS,
                               sim_laps=laps, tol_m=1e-3)
    v1 = case1_plan(CASE1_ALPHA_M, laps, state=state).speed_mps
    fig = new_figure(6.4, 4.6)
    ax = fig.subplots()
    ax.plot(alphas, speeds, "o-", color=ALT_COLOR, ms=3.5, lw=1.2,
            label=f"required speed, {laps} laps")
    ax.axhline(ROBOT_MAX_SPEED_MPS, color="tab:red", lw=1.0,
               label=f"robot limit {ROBOT_MAX_SPEED_MPS:g} m/s")
    ax.axvline(CASE1_ALPHA_M, color="tab:green", lw=1.0, ls="--",
               label=f"alpha = {CASE1_ALPHA_M:g} m: {v1:.4f} m/s")
    ax.axvline(a_max, color="tab:red", lw=0.8, ls=":", label=f"alpha_max = {a_max:.3f} m")
    ax.set_xlabel("alpha [m]")
    ax.set_ylabel("required speed [m/s]")
    ax.set_title("Fig. 6 - speed needed vs alpha (case study 1, t_max 120 s per lap)",
                 fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize=8, loc="upper left")
    return fig


def fig7_altered_path(state: tuple[float, float] = PAPER_STATE):

    plan = case1_plan(state=state)
    m = plan_metrics(plan)
    fig = new_figure(6.0, 6.0)
    ax = fig.subplots()
    ax.plot(*plan.reference_xy.T, **REF_STYLE, label="reference path")
    ax.plot(*plan.path.T, "-", color=ALT_COLOR, lw=1.1, label="altered path")
    ax.plot(*plan.path[plan.is_awg].T, ".", color=ALT_COLOR, ms=4)
    ax.plot(*plan.reference_xy.T, "ks", ms=5, label="P_1..P_9")
    metres_axes(ax, f"Fig. 7 - altered vs reference, case study 1, one lap\nalpha = "
                f"{plan.alpha_m:g} m, v = {plan.v_mps:.4f} m/s (eq. 9), needed "
                f"{plan.speed_mps:.4f} m/s\nMAE = {m.mae_m:.4f} m (L = {m.L}), "
                f"MAA = {m.maa_rad:.4f} rad, {int(plan.is_awg.sum())} additional waypoints")
    ax.legend(fontsize=8, loc="center")
    return fig


def campus_planned(state: tuple[float, float] = PAPER_STATE):
    """missions/campus_patrol.geojson planned with the paper's state (``plan_geo_mission``)."""

    return plan_geo_mission(load_mission(mission_path("campus_patrol")), *state)


def fig8_danger_zones(state: tuple[float, float] = PAPER_STATE, zoom_half_m: float = 14.0):
    planned = campus_planned(state)
    local, plan = planned.local, planned.plan
    route = np.asarray(local.route_xy)
    ref = plan.reference_xy
    cross = ref[[not any(np.array_equal(r, q) for q in route) for r in ref]]
    lap1 = plan.lap == 0
    fig = new_figure(11.0, 5.6)
    axes = fig.subplots(1, 2)
    for k, ax in enumerate(axes):
        draw_scene(ax, reference_xy=route, altered_xy=plan.path[lap1],
                   danger=[z.geometry for z in local.danger],
                   obstacles=[o.geometry for o in local.obstacles],
                   boundary=local.boundary.geometry if local.boundary is not None else None,
                   awg_xy=plan.path[plan.is_awg & lap1])
        if len(cross):
            ax.plot(*cross.T, "D", color="tab:purple", ms=6, label="zone crossings (new P_i)")
        if k == 1 and len(cross):
            c = cross[0]
            ax.set_xlim(c[0] - zoom_half_m, c[0] + zoom_half_m)
            ax.set_ylim(c[1] - zoom_half_m, c[1] + zoom_half_m)
            metres_axes(ax, f"zoom where the route crosses the zone border ({2 * zoom_half_m:g} m wide)")
        else:
            metres_axes(ax, f"{local.name}, lap 1 of {plan.laps}, alpha = {plan.alpha_m:g} m")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle("Fig. 8 - path in danger and safety zones: AWG only on the legs inside the "
                 "danger zone (missions/campus_patrol.geojson, local metres)", fontsize=10)
    return fig


def fig9_three_laps(state: tuple[float, float] = PAPER_STATE):
    plan = case1_plan(laps=3, state=state)
    fig = new_figure(6.0, 6.0)
    ax = fig.subplots()
    ax.plot(*plan.reference_xy.T, **REF_STYLE, label="reference path")
    for lap, color in zip(range(3), ("tab:blue", "tab:orange", "tab:green")):
        sel = plan.lap == lap
        idx = np.flatnonzero(sel)
        if idx[0] > 0:  # start each lap from the vertex that ended the previous one
            idx = np.concatenate([[idx[0] - 1], idx])
        ax.plot(*plan.path[idx].T, "-", color=color, lw=1.0, label=f"lap {lap + 1}")
    ax.plot(*plan.reference_xy.T, "ks", ms=4)
    laps = [plan.path[(plan.lap == k) & plan.is_awg] for k in range(3)]
    n = min(len(p) for p in laps)
    # the j-th additional waypoint of one lap against the j-th of another
    gaps = [np.hypot(*(laps[a][:n] - laps[b][:n]).T) for a in range(3) for b in range(a + 1, 3)]
    mean_gap = min(float(g.mean()) for g in gaps)
    min_gap = min(float(g.min()) for g in gaps)
    metres_axes(ax, "Fig. 9 - three consecutive laps, case study 1 (alpha 1.7 m)\n"
                f"j-th waypoints of two laps: {mean_gap:.2f} m apart on average, "
                f"closest {min_gap:.3f} m")
    ax.legend(fontsize=8, loc="center")
    return fig


def mae_vs_alpha(alphas: Sequence[float], laps: int = 12, points_per_lap: int = 120,
                 state: tuple[float, float] = PAPER_STATE) -> np.ndarray:

    return np.array([plan_metrics(case1_plan(float(a), laps, state=state), points_per_lap).mae_m
                     for a in alphas])


def fig10_mae_vs_alpha(alphas=None, laps: int = 12, state: tuple[float, float] = PAPER_STATE):
    alphas = np.round(np.arange(0.1, 3.01, 0.1), 6) if alphas is None else np.asarray(alphas)
    maes = mae_vs_alpha(alphas, laps, 120, state)
    k, c = np.polyfit(alphas, maes, 1)
    r = np.corrcoef(alphas, maes)[0, 1]
    m17 = mae_vs_alpha([CASE1_ALPHA_M], laps, 120, state)[0]
    fig = new_figure(6.4, 4.6)
    ax = fig.subplots()
    ax.plot(alphas, maes, "o", color=ALT_COLOR, ms=4, label=f"MAE, L = {120 * laps}")
    ax.plot(alphas, k * alphas + c, "-", color="0.4", lw=0.9,
            label=f"fit {k:.3f} alpha {c:+.3f} (r = {r:.4f})")
    ax.axvline(CASE1_ALPHA_M, color="tab:green", lw=0.9, ls="--",
               label=f"alpha = {CASE1_ALPHA_M:g} m: MAE {m17:.4f} m")
    ax.set_xlabel("alpha [m]")
    ax.set_ylabel("MAE [m]")
    ax.set_title(f"Fig. 10 - MAE (eq. 11) vs alpha, case study 1, {laps} laps x 120 points",
                 fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(fontsize=8, loc="upper left")
    return fig


# ---- case study 2: flown tracks (offline robot, TangentBug, 0.5 m sensor) -------------

@dataclass(frozen=True)
class FlownRun:
    label: str
    xy: np.ndarray  # flown track
    waypoints: np.ndarray  # the waypoints given to the robot
    is_awg: np.ndarray
    dropped: np.ndarray  # positions of dropped additional waypoints
    t_end_s: float
    ok: bool
    fictive: tuple = ()  # FTO baseline: (polygon, onset_s) of every fictive obstacle placed


def case2_plan(state: tuple[float, float] = PAPER_STATE):

    return plan_local(SQUARE, CASE2_TMAX_S, *state, CASE2_ALPHA_M)


def _fly_case2(method: str, obstacles, state) -> FlownRun:
    """The case-study-2 plan flown by the offline robot (``sim.offline.fly_plan``: 1 m/s,
    TangentBug, 0.5 m sensor), the obstacles unknown to it."""

    plan = case2_plan(state)
    world = World(Obstacle(n, g, False) for n, g in obstacles)
    flown = fly_plan(plan, method, world, CASE2_ROBOT_SPEED_MPS)
    run = flown.run
    gone = np.array([flown.waypoints[d.index] for d in run.dropped]).reshape(-1, 2)
    return FlownRun(method.upper(), run.xy, flown.waypoints, run.is_awg, gone,
                    float(run.t_s[-1]), run.ok, flown.fictive)


def fly_awg(obstacles=(), state: tuple[float, float] = PAPER_STATE) -> FlownRun:
    """The case-study-2 AWG plan flown; additional waypoints among the obstacles are dropped
    by the 2x time rule or as unreachable."""
    return _fly_case2("awg", obstacles, state)


def fly_fto(obstacles=()) -> FlownRun:
    """The square flown with the FTO baseline (our reconstruction, docs/fto.md)."""
    return _fly_case2("fto", obstacles, PAPER_STATE)


def _track_mae(xy: np.ndarray) -> float:

    return mae(SQUARE, xy, 120)


def _draw_run(ax, run: FlownRun, color: str, obstacles, show_wp: bool = True) -> None:
    for k, (_, g) in enumerate(obstacles):
        poly_patch(ax, g, facecolor="0.55", edgecolor="k", lw=0.6,
                    label="obstacle (unknown to the robot)" if k == 0 else None)
    for k, (poly, onset_s) in enumerate(run.fictive):
        poly_patch(ax, poly, facecolor="none", edgecolor=FTO_COLOR, lw=0.8, hatch="////",
                    label="fictive obstacle (while active)" if k == 0 else None)
        c = poly.centroid
        ax.annotate(f"{onset_s:.0f} s", (c.x, c.y), textcoords="offset points", xytext=(5, 5),
                    fontsize=7, color=FTO_COLOR)
    ax.plot(*SQUARE.T, **REF_STYLE, label="reference path")
    ax.plot(*run.xy.T, "-", color=color, lw=1.1,
            label=f"{run.label} flown track ({run.t_end_s:.0f} s)")
    if show_wp and run.is_awg.any():
        ax.plot(*run.waypoints[run.is_awg].T, ".", color=color, ms=3.5, alpha=0.7,
                label="additional waypoints")
    if len(run.dropped):
        ax.plot(*run.dropped.T, "x", color="k", ms=5, label=f"dropped ({len(run.dropped)})")
    ax.plot(*SQUARE.T, "ks", ms=4)
    ax.set_xlim(-0.5, 13.0)
    ax.set_ylim(-0.5, 13.0)


def fig11_obstacles(state: tuple[float, float] = PAPER_STATE):
    obstacles = case2_obstacles()
    run = fly_awg(obstacles, state)
    free = fly_awg((), state)
    fig = new_figure(6.2, 6.4)
    ax = fig.subplots()
    ax.plot(*free.xy.T, "-", color="0.75", lw=0.8, label="same plan, no obstacles")
    _draw_run(ax, run, ALT_COLOR, obstacles)
    metres_axes(ax, "Fig. 11 - AWG among fixed obstacles (case study 2, alpha 1.3 m)\n"
                f"TangentBug, {SENSOR_RANGE_M:g} m sensor, {CASE2_ROBOT_SPEED_MPS:g} m/s; "
                f"{len(run.dropped)} of {int(run.is_awg.sum())} additional waypoints dropped")
    ax.legend(fontsize=7, loc="center")
    return fig


def _fig_compare(obstacles, title: str, state: tuple[float, float] = PAPER_STATE):
    awg_run = fly_awg(obstacles, state)
    fto_run = fly_fto(obstacles)
    fig = new_figure(10.0, 5.4)
    axes = fig.subplots(1, 2)
    for ax, run, color in zip(axes, (awg_run, fto_run), (ALT_COLOR, FTO_COLOR)):
        _draw_run(ax, run, color, obstacles)
        metres_axes(ax, f"{run.label}: track MAE {_track_mae(run.xy):.3f} m (L = 120)"
                    + ("" if run.ok else "  [a reference waypoint was NOT reached]"))
        ax.legend(fontsize=7, loc="center")
    fig.suptitle(title, fontsize=10)
    return fig


def fig12_fto_vs_awg(state: tuple[float, float] = PAPER_STATE):
    return _fig_compare((), "Fig. 12 - AWG (alpha 1.3 m) vs FTO baseline, obstacle-free "
                            "square (case study 2), flown by the offline robot", state)


def fig13_obstacles_compare(state: tuple[float, float] = PAPER_STATE):
    return _fig_compare(case2_obstacles(), "Fig. 13 - AWG vs FTO among fixed obstacles "
                                           "(case study 2), TangentBug with a "
                                           f"{SENSOR_RANGE_M:g} m sensor", state)


#: name -> (function, one-line description)
FIGURES: dict[str, tuple[Callable, str]] = {
    "fig3": (fig3_compound_motion, "compound motion of eq. (2), v = 0, 0.25, 0.5"),
    "fig5": (fig5_one_leg, "AWG on one leg P(1,4) -> P(5,1), alpha 2, v 0.5"),
    "fig6": (fig6_speed_vs_alpha, "required speed vs alpha, case study 1, 20 laps"),
    "fig7": (fig7_altered_path, "altered vs reference path, case study 1"),
    "fig8": (fig8_danger_zones, "danger zones (campus patrol), AWG only inside"),
    "fig9": (fig9_three_laps, "three laps of the octagon"),
    "fig10": (fig10_mae_vs_alpha, "MAE (L = 1440) vs alpha"),
    "fig11": (fig11_obstacles, "AWG among obstacles, flown (TangentBug)"),
    "fig12": (fig12_fto_vs_awg, "AWG vs FTO, obstacle-free square, flown"),
    "fig13": (fig13_obstacles_compare, "AWG vs FTO among obstacles, flown"),
}


def parse_only(only: str | None) -> list[str]:
    """``"fig3,fig7"`` (or ``"3,7"``) -> figure names; unknown names are a MissionInputError."""

    if not only:
        return list(FIGURES)
    names = []
    for tok in only.split(","):
        t = tok.strip().lower()
        if not t:
            continue
        if not t.startswith("fig"):
            t = "fig" + t
        if t not in FIGURES:
            raise MissionInputError(
                f"unknown figure {tok.strip()!r}; choose from {', '.join(FIGURES)}")
        if t not in names:
            names.append(t)
    if not names:
        raise MissionInputError("--only names no figure")
    return names


def draw_figures(outdir: str | Path, names: Iterable[str] | None = None,
                 progress: Callable[[str, Path, float], None] | None = None) -> list[Path]:
    """Render the named figures (default: all) to ``outdir/<name>.png``; returns the paths.
    ``progress(name, path, seconds)`` is called after each one."""

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in (list(FIGURES) if names is None else list(names)):
        t0 = time.perf_counter()
        fig = FIGURES[name][0]()
        path = save_png(fig, out / f"{name}.png")
        written.append(path)
        if progress is not None:
            progress(name, path, time.perf_counter() - t0)
    return written



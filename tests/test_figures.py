"""`protean-mav figures`: every figure of the paper drawn from our implementation.

The command runs as a user runs it (a subprocess, real files); its refusals, --only, --list
and --help in this process (what they say and write, not the process); the data behind the
figures is checked against what the paper says it shows (Sec. 3-5).
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from cli_helpers import run_cli, run_cli_here

from protean_mav.paper import figures as F
from protean_mav.sim.offline import REACH_RADIUS_M

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def coloured_fraction(path, rgb) -> float:
    """Share of pixels within a small distance of ``rgb`` (0-1 floats)."""
    from matplotlib.image import imread

    img = imread(path)[:, :, :3]
    return float((np.abs(img - np.asarray(rgb)).max(axis=2) < 0.08).mean())


def test_figures_command_writes_every_png(tmp_path):
    out = tmp_path / "figs"
    proc = run_cli("figures", "-o", out, timeout=90)
    assert proc.returncode == 0, proc.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(f"{n}.png" for n in F.FIGURES)  # and no temporary file left
    from matplotlib.colors import to_rgb

    blue = to_rgb(F.ALT_COLOR)
    for name in F.FIGURES:
        data = (out / f"{name}.png").read_bytes()
        w, h = png_size(data)
        assert 500 <= w <= 1200 and 400 <= h <= 800, (name, w, h)
        assert 15_000 < len(data) < 200_000, (name, len(data))
        assert coloured_fraction(out / f"{name}.png", blue) > 0.0005, name  # data was drawn
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == len(F.FIGURES) and lines[0].startswith("[1/10] ")


def test_only_subset_and_list(tmp_path):
    proc = run_cli_here("figures", "-o", tmp_path, "--only", "fig3, 7,fig3", "-q")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig3.png", "fig7.png"]
    assert proc.stderr == ""
    listing = run_cli_here("figures", "--list")
    assert listing.returncode == 0 and len(listing.stdout.splitlines()) == len(F.FIGURES)


@pytest.mark.parametrize("args", [("--only", "fig4"), ("--only", ","), ()])
def test_bad_figure_requests_fail_in_one_line(tmp_path, args):
    out = tmp_path / "x"
    proc = run_cli_here("figures", *(("-o", out) if args else ()), *args)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("protean-mav: error: ")
    assert not out.exists()


def test_output_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    proc = run_cli_here("figures", "-o", f, "--only", "fig3")
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert f.read_text() == "x"


def test_help_has_examples():
    proc = run_cli_here("figures", "--help")
    assert proc.returncode == 0 and "protean-mav figures -o docs/figures" in proc.stdout


# ---- the data behind the figures -------------------------------------------------------

def test_fig3_compound_motion_is_eq2():
    from protean_mav.chaos import cat_map_orbit

    for v in (0.0, 0.25, 0.5):
        xy = F.compound_motion(0.4, 0.644, v, 100)
        xs, ys = cat_map_orbit(0.4, 0.644, 100)
        assert np.array_equal(xy[1:, 1], ys)
        assert np.allclose(xy[1:, 0] - v * np.arange(1, 101), xs, atol=1e-12)
        assert np.all((xy[:, 1] >= 0) & (xy[:, 1] < 1))


def test_fig6_speed_grows_with_alpha_and_crosses_the_limit_past_1_7():
    alphas = np.arange(0.2, 3.01, 0.4)
    v = F.speed_vs_alpha(alphas, laps=20)
    assert np.all(np.diff(v) > 0)
    v17 = F.speed_vs_alpha([1.7], laps=20)[0]
    assert v17 < 1.0 < F.speed_vs_alpha([2.0], laps=20)[0]  # the paper picks alpha 1.7
    # with no zig-zag the robot needs the reference speed of eq. (9): 0.4024 m/s
    assert F.speed_vs_alpha([1e-6], laps=20)[0] == pytest.approx(0.4024, abs=1e-3)


def test_fig10_mae_is_roughly_linear_in_alpha():
    alphas = np.arange(0.6, 3.01, 0.3)
    m = F.mae_vs_alpha(alphas, laps=12)
    assert np.all(np.diff(m) > 0)
    assert np.corrcoef(alphas, m)[0, 1] > 0.99


def test_fig12_runs_reach_every_reference_waypoint_and_stay_clear():
    from protean_mav.sim.world import Obstacle, World

    for run in (F.fly_awg(), F.fly_fto(), F.fly_awg(F.case2_obstacles()),
                F.fly_fto(F.case2_obstacles())):
        assert run.ok, run.label
    world = World(Obstacle(n, g, False) for n, g in F.case2_obstacles())
    with_obst = F.fly_awg(F.case2_obstacles())
    assert not world.check_track(with_obst.xy)
    assert len(with_obst.dropped) > 0  # waypoints inside obstacles are left out
    free = F.fly_awg()
    assert len(free.dropped) == 0
    fto = F.fly_fto()
    onsets = [t for _, t in fto.fictive]
    assert len(onsets) >= 3 and all(2.0 <= b - a <= 20.0 for a, b in zip(onsets, onsets[1:]))
    # the FTO robot deviates from the square where (and only because) walls appeared
    from shapely.geometry import LineString, Point

    square = LineString(F.SQUARE)
    assert max(square.distance(Point(p)) for p in fto.xy[::4]) > 0.2
    # the obstacle-free AWG track passes every planned waypoint within the reach radius
    for q in free.waypoints:
        assert np.hypot(*(free.xy - q).T).min() <= REACH_RADIUS_M + 1e-9

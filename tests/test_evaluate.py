"""protean-mav evaluate --quick, and the committed full results."""

from __future__ import annotations

import json

import pytest
from cli_helpers import ROOT, run_cli

from protean_mav.paper.evaluate import PAPER, atan2_path
from protean_mav.paper.report import results_markdown


@pytest.mark.xdist_group("wheel")  # shares quick_evaluation with tests/test_wheel.py
def test_quick_run_writes_both_tables(quick_evaluation):
    out, stderr = quick_evaluation
    assert "case study 2" in stderr  # progress lines
    md = (out / "results.md").read_text()
    res = json.loads((out / "results.json").read_text())
    rows = res["rows"]
    # the paper's numbers beside ours
    for key in PAPER:
        for v in PAPER[key].values():
            assert (f"{v:.4f}" if isinstance(v, float) else v) in md
    by = {(r["case"], r["method"], r["path"]): r for r in rows}
    c2 = by[("case 2 square", "awg", "planned")]
    assert c2["paper"]["mae_m"] == 0.7120 and c2["L"] == 120
    assert by[("case 1 octagon", "awg", "planned")]["required_speed_mps"] > 0.9
    for method in ("none", "awg", "fto", "hybrid"):
        r = by[("scene_large", method, "flown")]
        assert r["ok"] and r["violations"] == 0
        assert r["near_time_s"] > 0
    assert by[("scene_large", "hybrid", "flown")]["fictive"] > 0
    assert by[("case 2 + Fig. 11 obstacles", "fto", "flown")]["fictive"] > 0


def test_committed_full_results_match_the_paper_where_we_say_they_do():
    res = json.loads((ROOT / "docs" / "results.json").read_text())
    assert res["quick"] is False
    by = {(r["case"], r["method"], r["path"]): r for r in res["rows"]}
    c2 = by[("case 2 square", "awg", "planned")]
    assert c2["L"] == 1440
    # README and results.md say "within 0.2 % (MAE) and 0.1 % (MAA)": pinned to that rounding
    assert round(abs(c2["mae_m"] - 0.7120) / 0.7120 * 100, 1) == 0.2
    assert round(abs(c2["maa_rad"] - 0.7854) / 0.7854 * 100, 1) == 0.1
    # README's atan2 reading of case 1 (12 laps), computed by the same run
    assert round(res["readings"]["case1_atan2_mae_m"], 4) == 0.8971
    assert round(res["readings"]["case1_atan2_required_speed_mps"], 4) == 0.9482
    assert round(res["readings"]["case2_atan2_mae_m"], 4) == 0.5763
    # every sentence of the committed results.md is rendered from the committed JSON
    assert results_markdown(res) == (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    flown = [r for r in res["rows"] if r["path"] == "flown"]
    assert flown and all(r["ok"] and r["violations"] == 0 for r in flown)
    assert {r["case"] for r in flown} >= {"scene_small", "scene_medium", "scene_large",
                                          "scene_unknown"}
    assert len(res["seed_study"]) == 8


def test_help_has_examples():
    p = run_cli("evaluate", "--help", check=True)
    assert "Examples:" in p.stdout and "--quick" in p.stdout


def test_output_is_a_file(tmp_path):
    f = tmp_path / "x"
    f.write_text("keep")
    p = run_cli("evaluate", "-o", f, "--quick", "-q")
    assert p.returncode != 0 and len(p.stderr.strip().splitlines()) == 1
    assert f.read_text() == "keep"


def test_atan2_reading_is_awg_with_atan2_in_eq3(monkeypatch):
    """atan2_path (AWG with -alpha on legs heading towards -x) is the planner run with
    eq. (3)'s theta = atan2(dy, dx): patch the planner's leg angle and compare."""
    import math

    import numpy as np

    from protean_mav.planning import awg as awg_module
    from protean_mav.planning.planner import plan_local

    octagon = np.array([(5, 0), (0, 5), (0, 10), (5, 15), (10, 15), (15, 10), (15, 5), (10, 0),
                        (5, 0)], dtype=float)
    literal = plan_local(octagon, 120.0, 0.4, 0.644, 1.7, laps=2)
    ours = atan2_path(literal)
    monkeypatch.setattr(awg_module, "leg_angle",
                        lambda dx, dy: math.atan2(dy, dx) if (dx, dy) != (0, 0) else 0.0)
    patched = plan_local(octagon, 120.0, 0.4, 0.644, 1.7, laps=2)
    assert ours.shape == patched.path.shape
    np.testing.assert_allclose(ours, patched.path, atol=1e-9)
    assert not np.allclose(ours, literal.path)  # the three -x legs moved
    flipped = np.diff(octagon[:, 0]) < 0
    assert flipped.sum() == 3

"""`protean-mav preview`: one HTML file that opens in Debian's chromium with the network
blocked, draws the mission, and moves the predicted marker with the time slider."""

from __future__ import annotations

import json
import shutil

import pytest
from cli_helpers import MISSIONS, run_cli, snapshot
from web_helpers import (
    blend,
    browser_page,
    colour_pixels,
    needs_chromium,
    one_line_error,
    secrets_of,
)

from protean_mav.web.figure import ALPHA, COLOURS

# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = pytest.mark.xdist_group("web_preview")


@pytest.fixture(scope="module")
def campus(tmp_path_factory):
    d = tmp_path_factory.mktemp("web")
    run_cli("plan", MISSIONS / "campus_patrol.geojson", "-o", d / "campus", check=True)
    run_cli("preview", d / "campus", "-o", d / "campus.html", check=True)
    return d


def test_preview_file_is_self_contained_and_holds_no_secret(campus):
    html = (campus / "campus.html").read_text()
    assert "<script src=" not in html and "cdn.bokeh.org" not in html
    assert "Bokeh" in html and len(html) > 500_000  # BokehJS itself is inline
    assert "openstreetmap" not in html.lower()  # no tiles unless asked for
    for s in secrets_of(campus / "campus" / "patrol.key"):
        assert s not in html


def test_preview_tiles_only_when_asked(campus, tmp_path):
    run_cli("preview", campus / "campus", "-o", tmp_path / "t.html", "--tiles", check=True)
    assert "tile.openstreetmap.org" in (tmp_path / "t.html").read_text()


@needs_chromium
def test_preview_offline_draws_mission_and_slider_moves_marker(campus):
    with browser_page() as P:
        page = P.page
        page.goto((campus / "campus.html").as_uri())
        page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
        page.wait_for_selector(".noUi-handle")
        page.wait_for_timeout(500)  # let the canvas finish its first paint
        doc = "Bokeh.documents[0]"
        n = page.evaluate(f"""() => Object.fromEntries(
            ['reference', 'path', 'danger', 'obstacles', 'boundary', 'home'].map(
              k => [k, {doc}.get_model_by_name(k).data[k == 'danger' || k == 'obstacles'
                    || k == 'boundary' ? 'xs' : 'x'].length]))""")
        assert n["path"] > 100 and n["reference"] >= 8 and n["danger"] == 1
        assert n["obstacles"] == 2 and n["boundary"] == 1 and n["home"] == 1
        shot = page.screenshot()
        # Each layer shows its own colour on the canvas (fills blended over white).
        for what, rgb, least in (
                ("danger zone", blend(COLOURS["danger"], ALPHA["danger"]), 5000),
                ("obstacles", blend(COLOURS["obstacle"], ALPHA["obstacle"]), 1000),
                ("reference route", blend(COLOURS["reference"], 1.0), 200),
                ("altered path", blend(COLOURS["path"], 1.0), 500),
                ("boundary", blend(COLOURS["boundary"], 1.0), 300)):
            count, _ = colour_pixels(shot, rgb)
            assert count >= least, f"{what}: {count} pixels of {rgb}"
        magenta = blend(COLOURS["predicted"], 1.0)
        n0, at0 = colour_pixels(shot, magenta)
        assert n0 > 50
        # Drag the slider's handle a sixth of the way (half a lap of the three: the far side
        # of the loop from where the vehicle starts), as a user would.
        handle = page.locator(".noUi-handle").first
        box = handle.bounding_box()
        bar = page.locator(".noUi-base").first.bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        page.mouse.move(bar["x"] + bar["width"] * 0.17, box["y"] + box["height"] / 2, steps=8)
        page.mouse.up()
        t = page.evaluate(f"() => {doc}.get_model_by_name('predicted').data.t_s[0]")
        end = page.evaluate(f"() => {doc}.get_model_by_name('t_slider').end")
        assert 0.1 * end < t < 0.25 * end
        page.wait_for_timeout(300)
        n1, at1 = colour_pixels(page.screenshot(), magenta)
        assert n1 > 50
        moved_px = ((at1[0] - at0[0]) ** 2 + (at1[1] - at0[1]) ** 2) ** 0.5
        assert moved_px > 100, (at0, at1)
    assert P.console_errors == [] and P.blocked == []


@needs_chromium
def test_preview_draws_unknown_obstacles(tmp_path):
    run_cli("plan", MISSIONS / "scene_unknown.geojson", "-o", tmp_path / "s", check=True)
    run_cli("preview", tmp_path / "s" / "patrol.key", "-o", tmp_path / "s.html", check=True)
    with browser_page() as P:
        P.page.goto((tmp_path / "s.html").as_uri())
        P.page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
        P.page.wait_for_timeout(500)
        k = P.page.evaluate(
            "() => Bokeh.documents[0].get_model_by_name('unknown').data.xs.length")
        assert k >= 1
        count, _ = colour_pixels(P.page.screenshot(), blend(COLOURS["unknown"], ALPHA["unknown"]))
        assert count > 20
    assert P.console_errors == [] and P.blocked == []


def _with_hole_in_danger_zone(src, dst, keep=0.2):
    """The mission at ``src`` with a hole cut in its danger zone, leaving a frame of
    ``keep`` of the zone's width and height on each side (a hole of 0.6 x 0.6 of it)."""
    mission = json.loads(src.read_text())
    (zone,) = [f for f in mission["features"] if f["properties"]["role"] == "danger"]
    ring = zone["geometry"]["coordinates"][0]
    lons, lats = [p[0] for p in ring], [p[1] for p in ring]
    x0, x1, y0, y1 = min(lons), max(lons), min(lats), max(lats)
    a, b = x0 + keep * (x1 - x0), x1 - keep * (x1 - x0)
    c, d = y0 + keep * (y1 - y0), y1 - keep * (y1 - y0)
    zone["geometry"]["coordinates"].append([[a, c], [a, d], [b, d], [b, c], [a, c]])
    dst.write_text(json.dumps(mission))
    return dst


@needs_chromium
def test_preview_draws_a_hole_in_a_danger_zone_open(campus, tmp_path):
    holed = _with_hole_in_danger_zone(MISSIONS / "campus_patrol.geojson",
                                      tmp_path / "holed.geojson")
    run_cli("plan", holed, "-o", tmp_path / "h", check=True)
    run_cli("preview", tmp_path / "h", "-o", tmp_path / "h.html", check=True)
    fill = blend(COLOURS["danger"], ALPHA["danger"])
    counts = {}
    with browser_page() as P:
        for what, html in (("full", campus / "campus.html"), ("holed", tmp_path / "h.html")):
            P.page.goto(html.as_uri())
            P.page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
            P.page.wait_for_timeout(500)
            rings = P.page.evaluate("() => Bokeh.documents[0].get_model_by_name('danger')"
                                    ".data.xs[0][0].length")
            assert rings == (2 if what == "holed" else 1)
            counts[what], _ = colour_pixels(P.page.screenshot(), fill)
    # The hole is 36 % of the zone: its fill is gone there (routes drawn over both).
    assert 0.45 * counts["full"] < counts["holed"] < 0.8 * counts["full"], counts
    assert P.console_errors == [] and P.blocked == []


def test_preview_bad_input_is_one_line_and_writes_nothing(campus, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    one_line_error(run_cli("preview", tmp_path / "nope", "-o", out / "x.html"), "no such")
    one_line_error(run_cli("preview", campus / "campus", "-o", out / "x.png"), ".html")
    # a folder whose patrol.key is the key of another mission
    other = tmp_path / "other"
    run_cli("plan", MISSIONS / "case2_square.geojson", "-o", other, check=True)
    mixed = tmp_path / "mixed"
    shutil.copytree(campus / "campus", mixed)
    shutil.copy2(other / "patrol.key", mixed / "patrol.key")
    one_line_error(run_cli("preview", mixed, "-o", out / "x.html"), "another mission")
    assert snapshot(out) == {}


def test_preview_help_has_examples():
    proc = run_cli("preview", "--help", check=True)
    assert "Examples:" in proc.stdout and "offline" in proc.stdout

"""The map both pages draw on: a Bokeh figure on Web Mercator axes and the mission's
vector layers (danger zones, obstacles, boundary, route, altered path, home).

Colours are fixed here, once, so the pages and their browser tests agree on them.
Background tiles are added only when asked for (``tiles=True``); without them nothing on
the page refers to the network.
"""

from __future__ import annotations

import xyzservices.providers as xyz
from bokeh.models import ColumnDataSource, Range1d
from bokeh.plotting import figure

__all__ = ["COLOURS", "draw_mission", "map_figure"]

COLOURS = {
    "danger": "#e4572e",
    "obstacle": "#3d3d3d",
    "unknown": "#8e44ad",
    "boundary": "#2e86ab",
    "reference": "#f2a541",
    "path": "#1b998b",
    "home": "#000000",
    "predicted": "#ff00ff",
    "actual": "#0057ff",
}
ALPHA = {"danger": 0.25, "obstacle": 0.85, "unknown": 0.35}
#: The background tiles of ``tiles=True`` (guard.py lets the pages load images from it).
TILE_PROVIDER = xyz.OpenStreetMap.Mapnik


def map_figure(bounds, *, tiles: bool = False, title: str | None = None, height: int = 640):
    """A figure with mercator axes framing ``bounds`` (x0, x1, y0, y1) with a margin."""

    x0, x1, y0, y1 = bounds
    pad = max(x1 - x0, y1 - y0, 20.0) * 0.08
    fig = figure(
        title=title, x_axis_type="mercator", y_axis_type="mercator", match_aspect=True,
        x_range=Range1d(x0 - pad, x1 + pad), y_range=Range1d(y0 - pad, y1 + pad),
        sizing_mode="stretch_width", height=height,
        tools="pan,wheel_zoom,box_zoom,reset,save", active_scroll="wheel_zoom",
        output_backend="canvas",
    )
    fig.xaxis.axis_label = "longitude"
    fig.yaxis.axis_label = "latitude"
    if tiles:

        fig.add_tile(TILE_PROVIDER, retina=False)
    return fig


def draw_mission(fig, layers, *, show_path: bool = True, suffix: str = "",
                 areas: bool = True):
    """Draw a MapLayers on ``fig``; returns the waypoint renderer (for hover), or None.

    ``suffix`` distinguishes the models of several missions on one map (names are how the
    browser tests find them); ``areas=False`` leaves out the zones, obstacles and boundary
    (another mission on the same map already drew the same ones)."""

    def src(data, name):
        return ColumnDataSource(data, name=f"{name}{suffix}")

    c = COLOURS
    if areas and len(layers.boundary):
        fig.multi_polygons("xs", "ys", source=src(layers.boundary.columns(), "boundary"),
                    fill_alpha=0.0, line_color=c["boundary"], line_width=2, line_dash="dashed",
                    legend_label="boundary", name=f"boundary{suffix}_layer")
    if areas and len(layers.danger):
        fig.multi_polygons("xs", "ys", source=src(layers.danger.columns(), "danger"),
                    fill_color=c["danger"], fill_alpha=ALPHA["danger"],
                    line_color=c["danger"], line_width=1.5, legend_label="danger zone",
                    name=f"danger{suffix}_layer")
    if areas and len(layers.obstacles_known):
        fig.multi_polygons("xs", "ys", source=src(layers.obstacles_known.columns(), "obstacles"),
                    fill_color=c["obstacle"], fill_alpha=ALPHA["obstacle"],
                    line_color=c["obstacle"], legend_label="obstacle (known)",
                    name=f"obstacles{suffix}_layer")
    if areas and len(layers.obstacles_unknown):
        fig.multi_polygons("xs", "ys", source=src(layers.obstacles_unknown.columns(), "unknown"),
                    fill_color=c["unknown"], fill_alpha=ALPHA["unknown"],
                    line_color=c["unknown"], line_dash="dotted",
                    legend_label="obstacle (unknown to the planner)", name=f"unknown{suffix}_layer")
    fig.line("x", "y", source=src(layers.reference, "reference"), line_color=c["reference"],
             line_width=4, line_dash=[10, 6], legend_label="reference route",
             name=f"reference{suffix}_layer")
    wp = None
    if show_path:
        path = src(layers.path, "path")
        fig.line("x", "y", source=path, line_color=c["path"], line_width=1.5,
                 legend_label="altered path", name=f"path{suffix}_layer")
        wp = fig.scatter("x", "y", source=path, size=5, color=c["path"],
                         legend_label="altered path", name=f"waypoints{suffix}_layer")
    fig.scatter("x", "y", source=src(layers.home, "home"), marker="square", size=11,
                color=c["home"], legend_label="home", name=f"home{suffix}_layer")
    fig.legend.click_policy = "hide"
    fig.legend.location = "top_left"
    fig.legend.background_fill_alpha = 0.8
    return wp

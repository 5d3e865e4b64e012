"""``protean-mav preview``: one self-contained HTML file of a plan that opens offline.

Bokeh's ``file_html`` with ``INLINE`` resources writes BokehJS into the file itself, so
the page needs no network. The predicted position under the time slider is Bokeh's own
``LinearInterpolator`` transform over the key's predicted track; the slider's only script
sets the marker's time.
"""

from __future__ import annotations

import html
from datetime import timedelta

from bokeh.embed import file_html
from bokeh.layouts import column
from bokeh.models import ColumnDataSource, CustomJS, HoverTool, LinearInterpolator
from bokeh.models.widgets.markups import Div
from bokeh.models.widgets.sliders import Slider
from bokeh.resources import INLINE
from bokeh.transform import transform

from .figure import COLOURS, draw_mission, map_figure
from .mapdata import layers_from_planned, predicted_samples

__all__ = ["preview_html"]


def preview_html(planned, replay, *, tiles: bool = False) -> str:
    """The page as one HTML string (BokehJS inline)."""



    layers = layers_from_planned(planned, replay)
    plan = planned.plan
    fig = map_figure(layers.bounds(), tiles=tiles)
    tooltips = [("waypoint", "@seq (@kind)"), ("due", "@t_s{0.0} s after start"),
                ("lat, lon", "@lat{0.0000000}, @lon{0.0000000}")]
    if replay.start is not None:
        layers.path["due_utc"] = [
            (replay.start + timedelta(seconds=t)).strftime("%H:%M:%S") for t in
            layers.path["t_s"]]
        tooltips.insert(2, ("due (UTC)", "@due_utc"))
    wp = draw_mission(fig, layers, show_path=True)
    fig.add_tools(HoverTool(renderers=[wp], tooltips=tooltips))

    track = predicted_samples(replay)
    ix = LinearInterpolator(x=track["t_s"], y=track["x"], clip=True)
    iy = LinearInterpolator(x=track["t_s"], y=track["y"], clip=True)
    predicted = ColumnDataSource({"t_s": [0.0]}, name="predicted")
    fig.scatter(transform("t_s", ix), transform("t_s", iy), source=predicted, size=16,
                color=COLOURS["predicted"], line_color="white", line_width=2,
                legend_label="predicted position", name="predicted_marker")
    duration = float(track["t_s"][-1])
    slider = Slider(start=0.0, end=max(duration, 1.0), value=0.0, step=0.5,
                    title="mission time (s)", name="t_slider", sizing_mode="stretch_width")
    slider.js_on_change("value", CustomJS(args={"src": predicted},
                                          code="src.data = {t_s: [cb_obj.value]};"))
    start = (f"started {replay.start.isoformat().replace('+00:00', 'Z')}"
             if replay.start is not None else "not started yet (times after start)")
    head = Div(text=(
        f"<h2 style='margin:0'>{_escape(layers.name)}</h2>"
        f"<p style='margin:4px 0'>{len(layers.path['x'])} waypoints, {plan.laps} lap(s), "
        f"alpha {plan.alpha_m:g} m, {plan.speed_mps:.2f} m/s, {duration:.0f} s; {start}. "
        "Hover a waypoint for its time; move the slider for the predicted position.</p>"),
        name="header", sizing_mode="stretch_width")
    layout = column(head, fig, slider, sizing_mode="stretch_width")
    return file_html(layout, resources=INLINE, title=f"protean-mav preview: {layers.name}")


def _escape(text: str) -> str:

    return html.escape(text, quote=True)

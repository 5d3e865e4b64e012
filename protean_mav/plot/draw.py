"""Drawing in local metres with matplotlib's object API: the project's one look (figure
size and DPI, the styles of the reference route and the altered path, polygons with holes,
PNG bytes) and the scene behind ``protean-mav plot`` (read by ``plot.scene``).

Only ``matplotlib.figure.Figure`` rendered by the Agg canvas is used: no display, no pyplot
state. The paper's figures (``paper.figures``) draw with the same helpers.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch
from matplotlib.path import Path as MPath

from ..fileio import write_atomic

DPI = 100
REF_STYLE = {"color": "0.35", "lw": 1.6, "ls": "--"}
ALT_COLOR = "tab:blue"
FTO_COLOR = "tab:red"


def new_figure(width_in: float = 6.4, height_in: float = 5.2):

    return Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")


def metres_axes(ax, title: str, equal: bool = True) -> None:
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    if equal:  # fixed limits (autoscale off) keep them and shape the box instead
        ax.set_aspect("equal", adjustable="datalim" if ax.get_autoscale_on() else "box")
    ax.grid(True, lw=0.4, alpha=0.5)


def poly_patch(ax, geom, **style) -> None:
    """Fill a shapely (Multi)Polygon in local metres."""

    geom = getattr(geom, "geometry", geom)
    parts = getattr(geom, "geoms", [geom])
    for i, part in enumerate(parts):
        rings = [np.asarray(part.exterior.coords)] + [np.asarray(r.coords)
                                                     for r in part.interiors]
        verts = np.vstack(rings)
        codes = np.concatenate([[MPath.MOVETO] + [MPath.LINETO] * (len(r) - 2)
                                + [MPath.CLOSEPOLY] for r in rings])
        kw = dict(style)
        if i:
            kw.pop("label", None)
        ax.add_patch(PathPatch(MPath(verts, codes), **kw))


def to_png(fig) -> bytes:
    """The PNG bytes of a Figure (Agg canvas, DPI dpi)."""

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def save_png(fig, path: str | Path, *, secret: bool = False) -> Path:
    """Write a Figure as PNG atomically (temp file + rename); mode 0600 when ``secret``
    (a drawing of a real mission's altered path)."""

    return write_atomic(path, to_png(fig), secret=secret)


def draw_scene(ax, *, reference_xy=None, altered_xy=None, track_xy=None, danger=(),
               obstacles=(), boundary=None, awg_xy=None) -> None:
    """Draw a mission scene in local metres on ``ax``: boundary, danger zones, obstacles,
    reference route, altered path (and its additional waypoints), flown track."""
    if boundary is not None:
        poly_patch(ax, boundary, facecolor="none", edgecolor="tab:green", lw=1.2,
                    label="boundary")
    for k, z in enumerate(danger):
        poly_patch(ax, z, facecolor="tab:red", alpha=0.12, edgecolor="tab:red", lw=0.8,
                    label="danger zone" if k == 0 else None)
    for k, o in enumerate(obstacles):
        poly_patch(ax, o, facecolor="0.55", edgecolor="k", lw=0.6,
                    label="obstacle" if k == 0 else None)
    if reference_xy is not None and len(reference_xy):
        ax.plot(*np.asarray(reference_xy).T, **REF_STYLE, label="reference route", zorder=3)
    if altered_xy is not None and len(altered_xy):
        ax.plot(*np.asarray(altered_xy).T, "-", color=ALT_COLOR, lw=1.0, label="altered path")
    if awg_xy is not None and len(awg_xy):
        ax.plot(*np.asarray(awg_xy).T, ".", color=ALT_COLOR, ms=3, label="additional waypoints")
    if track_xy is not None and len(track_xy):
        ax.plot(*np.asarray(track_xy).T, "-", color="tab:orange", lw=1.0, label="flown track")
    if reference_xy is not None and len(reference_xy):
        ax.plot(*np.asarray(reference_xy).T, "ks", ms=4)


def scene_figure(title: str, **scene):
    """A Figure with one scene (see ``draw_scene``), axes in metres, legend."""
    fig = new_figure(6.6, 6.2)
    ax = fig.subplots()
    draw_scene(ax, **scene)
    metres_axes(ax, title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="best")
    return fig


def plot_scene(scene):
    """The Figure of a ``scene.Scene`` (``protean-mav plot``)."""
    return scene_figure(scene.title, **scene.kwargs())

"""``protean-mav serve``: the live command post, a Bokeh server app.

Bokeh's Tornado application (``BokehTornado``) serves the page, BokehJS from the Python
package (nothing from the network) and its own WebSocket protocol: each browser session
gets a Bokeh Document whose data sources we replace when telemetry arrives, and Bokeh
pushes the change to that browser. ``GET /api/state`` is one more Tornado handler beside
it. We bind the sockets ourselves (``bokeh.server.util.bind_sockets``) so that port 0
works and the WebSocket origin check names the port actually bound.

Pushes are coalesced per session: a telemetry message schedules one update of a session
(``Document.add_next_tick_callback``, the thread-safe way into Bokeh's loop) unless one is
already waiting, and that update sends the newest state of every vehicle. So a session
gets the telemetry rate when it keeps up and the newest state when it does not.

The page receives positions only: the reference route and the areas of each mission, the
actual and predicted position of each vehicle and the numbers of the state. Neither the
key's secret nor the future altered path is sent.
"""

from __future__ import annotations

import json
import threading
from functools import partial

from tornado.web import RequestHandler

__all__ = ["CommandPost"]

LOOPBACK = ("127.0.0.1", "localhost", "::1")


class CommandPost:
    def __init__(self, fleet, *, host: str = "127.0.0.1", port: int = 8765,
                 tiles: bool = False, allow_origins=(), refresh_s: float = 1.0):
        self.fleet = fleet
        self.host = host
        self.port = port
        self.tiles = tiles
        self.allow_origins = list(allow_origins)
        self.refresh_s = refresh_s
        self._docs: dict = {}  # Document -> update pending
        self._docs_lock = threading.Lock()
        self._cache = (None, None)  # (version, columns)
        self._version = 0
        self.server = None
        self.layers = {}
        from .mapdata import layers_from_planned

        for sysid, m in sorted(fleet.missions.items()):
            self.layers[sysid] = layers_from_planned(m.planned)
        self._spare_layers = [layers_from_planned(m.planned) for m in fleet._spare]
        fleet.listeners.append(self._on_telemetry)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def loopback(self) -> bool:
        return self.host in LOOPBACK

    # -- start / stop ---------------------------------------------------------------------
    def start(self) -> None:
        """Bind and start serving on the current IOLoop; ProteanError if the port is taken."""
        from bokeh.application import Application
        from bokeh.application.handlers.function import FunctionHandler
        from bokeh.server.server import BaseServer
        from bokeh.server.tornado import BokehTornado
        from bokeh.server.util import bind_sockets
        from tornado.httpserver import HTTPServer
        from tornado.ioloop import IOLoop, PeriodicCallback

        from ..errors import ProteanError

        try:
            sockets, self.port = bind_sockets(self.host, self.port)
        except OSError as exc:
            raise ProteanError(f"cannot listen on {self.host}:{self.port}: "
                               f"{exc.strerror or exc}") from None
        if self.loopback:
            origins = [f"{h}:{self.port}" for h in ("127.0.0.1", "localhost")]
        else:
            origins = [f"{self.host}:{self.port}"] + self.allow_origins
        app = Application(FunctionHandler(self._make_doc))
        tornado_app = BokehTornado(
            {"/": app}, extra_websocket_origins=origins,
            extra_patterns=[(r"/api/state", _StateHandler, {"fleet": self.fleet})])
        http = HTTPServer(tornado_app)
        http.add_sockets(sockets)
        self.server = BaseServer(IOLoop.current(), tornado_app, http)
        self.server.start()
        self._ticker = PeriodicCallback(self._tick, self.refresh_s * 1000.0)
        self._ticker.start()

    def stop(self) -> None:
        if self.server is not None:
            self._ticker.stop()
            self.server.stop(wait=False)
            self.server = None

    # -- the page -------------------------------------------------------------------------
    def _make_doc(self, doc) -> None:
        from bokeh.layouts import column
        from bokeh.models import (
            ColumnDataSource,
            DataTable,
            Div,
            HoverTool,
            LabelSet,
            TableColumn,
        )

        from .figure import COLOURS, draw_mission, map_figure

        all_layers = [*self.layers.values(), *self._spare_layers]
        x0, x1, y0, y1 = zip(*(lay.bounds() for lay in all_layers))
        fig = map_figure((min(x0), max(x1), min(y0), max(y1)), tiles=self.tiles)
        for sysid, lay in self.layers.items():
            draw_mission(fig, lay, show_path=False, suffix=f"_{sysid}")
        for i, lay in enumerate(self._spare_layers):
            draw_mission(fig, lay, show_path=False, suffix=f"_spare{i}")
        cols = self._columns()
        err = ColumnDataSource(cols["error"], name="error_lines")
        actual = ColumnDataSource(cols["actual"], name="actual")
        predicted = ColumnDataSource(cols["predicted"], name="predicted")
        table = ColumnDataSource(cols["table"], name="table")
        fig.multi_line("xs", "ys", source=err, line_color="#555555", line_width=1.5,
                       line_dash="dashed", legend_label="error")
        fig.scatter("x", "y", source=predicted, size=16, color=COLOURS["predicted"],
                    line_color="white", line_width=2, legend_label="predicted (from key)",
                    name="predicted_marker")
        a = fig.scatter("x", "y", source=actual, size=16, marker="triangle",
                        color=COLOURS["actual"], line_color="white", line_width=2,
                        legend_label="actual (telemetry)", name="actual_marker")
        fig.add_layout(LabelSet(x="x", y="y", text="label", source=actual, x_offset=10,
                                y_offset=6, text_font_size="12px"))
        fig.add_tools(HoverTool(renderers=[a], tooltips=[
            ("system", "@sysid"), ("error", "@error_m m"), ("schedule", "@schedule_s s")]))
        head = Div(text=self._header(cols), name="header", sizing_mode="stretch_width")
        grid = DataTable(source=table, name="state_table", height=180,
                         sizing_mode="stretch_width", index_position=None, columns=[
                             TableColumn(field="sysid", title="system"),
                             TableColumn(field="link", title="link"),
                             TableColumn(field="error_m", title="error (m)"),
                             TableColumn(field="schedule_s", title="behind schedule (s)"),
                             TableColumn(field="current_item", title="mission item"),
                             TableColumn(field="lat", title="lat"),
                             TableColumn(field="lon", title="lon")])
        doc.add_root(column(head, fig, grid, sizing_mode="stretch_width"))
        doc.title = "protean-mav command post"
        with self._docs_lock:
            self._docs[doc] = False
        doc.on_session_destroyed(partial(self._forget, doc))

    def _forget(self, doc, _ctx) -> None:
        with self._docs_lock:
            self._docs.pop(doc, None)

    def _header(self, cols) -> str:
        n = len(cols["table"]["sysid"])
        ok = sum(1 for s in cols["table"]["link"] if s == "ok")
        return (f"<b>protean-mav command post</b> &middot; {n} vehicle(s), {ok} heard "
                f"&middot; {cols['t_utc']} &middot; actual &#9650; from telemetry, "
                "predicted &#9679; from each key (keys stay on the server)")

    # -- state -> columns -----------------------------------------------------------------
    def _columns(self) -> dict:
        from .fleet import iso_utc
        from .mapdata import to_mercator

        version = self._version
        if self._cache[0] == version:
            return self._cache[1]
        snap = self.fleet.snapshot()
        act = {"x": [], "y": [], "sysid": [], "label": [], "error_m": [], "schedule_s": [],
               "rx_unix": []}
        pred = {"x": [], "y": [], "sysid": []}
        err = {"xs": [], "ys": [], "sysid": []}
        tab = {k: [] for k in ("sysid", "link", "error_m", "schedule_s", "current_item",
                               "lat", "lon")}
        for s, rx in snap:
            a, p = s["actual"], s["predicted"]
            ax = ay = px = py = None
            if a is not None:
                ax, ay = (float(v[0]) for v in to_mercator([a["lon"]], [a["lat"]]))
                act["x"].append(ax)
                act["y"].append(ay)
                act["sysid"].append(s["sysid"])
                act["label"].append(f"{s['sysid']}")
                act["error_m"].append(s["error_m"])
                act["schedule_s"].append(s["schedule_s"])
                act["rx_unix"].append(rx)
            if p is not None:
                px, py = (float(v[0]) for v in to_mercator([p["lon"]], [p["lat"]]))
                pred["x"].append(px)
                pred["y"].append(py)
                pred["sysid"].append(s["sysid"])
            if ax is not None and px is not None:
                err["xs"].append([ax, px])
                err["ys"].append([ay, py])
                err["sysid"].append(s["sysid"])
            tab["sysid"].append(s["sysid"])
            tab["link"].append("ok" if s["link_ok"] else "lost")
            tab["error_m"].append("" if s["error_m"] is None else f"{s['error_m']:.2f}")
            tab["schedule_s"].append("" if s["schedule_s"] is None else
                                     f"{s['schedule_s']:+.1f}")
            tab["current_item"].append("" if s["current_item"] is None else
                                       str(s["current_item"]))
            tab["lat"].append("" if a is None else f"{a['lat']:.7f}")
            tab["lon"].append("" if a is None else f"{a['lon']:.7f}")
        cols = {"actual": act, "predicted": pred, "error": err, "table": tab,
                "t_utc": iso_utc(self.fleet.clock())}
        self._cache = (version, cols)
        return cols

    # -- pushing --------------------------------------------------------------------------
    def _on_telemetry(self, _sysid, _rx_unix) -> None:
        self._version += 1
        self._schedule_all()

    def _schedule_all(self) -> None:
        with self._docs_lock:
            docs = [d for d, pending in self._docs.items() if not pending]
            for d in docs:
                self._docs[d] = True
        for d in docs:
            d.add_next_tick_callback(partial(self._push, d))

    def _push(self, doc) -> None:
        with self._docs_lock:
            if doc not in self._docs:
                return
            self._docs[doc] = False
        cols = self._columns()
        doc.get_model_by_name("actual").data = cols["actual"]
        doc.get_model_by_name("predicted").data = cols["predicted"]
        doc.get_model_by_name("error_lines").data = cols["error"]
        doc.get_model_by_name("table").data = cols["table"]

    def _tick(self) -> None:
        """Once a second: stale fixes, link state and predictions without telemetry move
        on, and the header's clock."""
        self.fleet.refresh()
        self._version += 1
        cols = self._columns()
        with self._docs_lock:
            docs = list(self._docs)
        for d in docs:
            d.add_next_tick_callback(partial(self._push_header, d, self._header(cols)))
        self._schedule_all()

    def _push_header(self, doc, text) -> None:
        h = doc.get_model_by_name("header")
        if h is not None:
            h.text = text


class _StateHandler(RequestHandler):
    def initialize(self, fleet) -> None:
        self.fleet = fleet

    def get(self) -> None:
        self.fleet.refresh()
        self.set_header("Content-Type", "application/json")
        self.set_header("Cache-Control", "no-store")
        self.write(json.dumps(self.fleet.state()))

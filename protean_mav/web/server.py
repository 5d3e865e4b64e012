"""``protean-mav serve``: the live command post, a Bokeh server app.

Bokeh's Tornado application (``BokehTornado``) serves the page, BokehJS from the Python
package (nothing from the network) and its own WebSocket protocol: each browser session
gets a Bokeh Document whose data sources we replace when telemetry arrives, and Bokeh
pushes the change to that browser. ``GET /api/state`` is one more Tornado handler beside
it. We bind the sockets ourselves (``bokeh.server.util.bind_sockets``) so that port 0
works and the WebSocket origin check names the port actually bound.

Pushes are coalesced: a telemetry message (from a reader thread) wakes the loop, which
flushes at most every ``min_push_s`` (20 ms): the newest state of every vehicle, as one
data source, goes to each session that has no update still waiting
(``Document.add_next_tick_callback``). So a session gets every fix of a 10 Hz vehicle
while the server keeps up, and the newest state when it does not.

Every request must name this server in its Host header, and every page comes with a CSP
that forbids framing (``guard.py``: DNS rebinding, clickjacking). Given an access token
(``serve`` requires one off loopback, unless told ``--no-login``),
the page asks for it first (``access.TokenAuth``: Bokeh's authentication hooks, a login
page and a signed cookie; ``/api/state`` takes the token as a bearer header); with a
certificate the server speaks HTTPS and WSS.

The page receives positions only: the reference route and the areas of each mission, the
actual and predicted position of each vehicle and the numbers of the state. Neither the
key's secret nor the future altered path is sent.
"""

from __future__ import annotations

import json
import threading
import time
from functools import partial

from bokeh.application import Application
from bokeh.application.handlers.function import FunctionHandler
from bokeh.layouts import column
from bokeh.models import ColumnDataSource, HoverTool
from bokeh.models.annotations.labels import LabelSet
from bokeh.models.widgets.markups import Div
from bokeh.models.widgets.tables import DataTable, TableColumn
from bokeh.server.server import BaseServer
from bokeh.server.tornado import BokehTornado
from bokeh.server.util import bind_sockets
from bokeh.server.views.auth_request_handler import AuthRequestHandler
from tornado.httpserver import HTTPServer
from tornado.ioloop import IOLoop, PeriodicCallback

from ..errors import ProteanError
from . import is_loopback
from .access import COOKIE
from .figure import COLOURS, draw_mission, map_figure
from .fleet import iso_utc
from .guard import WILDCARDS, HostGuard, allowed_hosts, header_transform, tile_origins
from .mapdata import layers_from_planned, to_mercator

__all__ = ["CommandPost", "is_loopback"]


class CommandPost:
    def __init__(self, fleet, *, host: str = "127.0.0.1", port: int = 8765,
                 tiles: bool = False, allow_origins=(), refresh_s: float = 1.0,
                 min_push_s: float = 0.02, auth=None, ssl_context=None, allow_hosts=()):
        self.fleet = fleet
        self.host = host
        self.port = port
        self.tiles = tiles
        self.allow_origins = list(allow_origins)
        self.allow_hosts = [h.strip() for h in allow_hosts if h.strip()]  # web/guard.py
        self.refresh_s = refresh_s
        self.min_push_s = min_push_s
        self.auth = auth  # access.TokenAuth, or None: no login
        self.ssl_context = ssl_context  # ssl.SSLContext, or None: plain HTTP
        self._loop: IOLoop | None = None
        self._flush_scheduled = False
        self._last_flush = 0.0
        self._docs: dict = {}  # Document -> update pending
        self._docs_lock = threading.Lock()
        self._cache: tuple[int | None, dict] = (None, {})  # (version, columns)
        self._idlest: dict = {}  # the idleness marker's source (serve --fleet)
        self._version = 0
        self.server: BaseServer | None = None
        self.layers = {}

        for sysid, m in sorted(fleet.missions.items()):
            self.layers[sysid] = layers_from_planned(m.planned)
        self._spare_layers = [layers_from_planned(m.planned) for m in fleet.spare]
        fleet.listeners.append(self._on_telemetry)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        scheme = "https" if self.ssl_context is not None else "http"
        return f"{scheme}://{host}:{self.port}/"

    @property
    def loopback(self) -> bool:
        return is_loopback(self.host)

    # -- start / stop ---------------------------------------------------------------------
    def start(self) -> None:
        """Bind and start serving on the current IOLoop; ProteanError if the port is taken."""


        try:
            sockets, self.port = bind_sockets(self.host, self.port)
        except OSError as exc:
            raise ProteanError(f"cannot listen on {self.host}:{self.port}: "
                               f"{exc.strerror or exc}") from None
        if self.loopback:
            origins = [f"{h}:{self.port}" for h in ("127.0.0.1", "localhost")]
        else:
            origins = [f"{self.host}:{self.port}"] + self.allow_origins
        origins += [f"{h}:{self.port}" for h in self.allow_hosts]  # pages under those names
        app = Application(FunctionHandler(self._make_doc))
        login = {} if self.auth is None else {
            "auth_provider": self.auth, "cookie_secret": self.auth.cookie_secret,
            "secret_key": self.auth.session_secret, "sign_sessions": True,
            "exclude_cookies": [COOKIE]}  # Bokeh copies cookies into its session token
        tornado_app = BokehTornado(
            {"/": app}, extra_websocket_origins=origins,
            extra_patterns=[(r"/api/state", _StateHandler, {"fleet": self.fleet})], **login)
        tornado_app.add_transform(header_transform(tile_origins(self.tiles)))
        guard = HostGuard(tornado_app, allowed_hosts(self.host, self.allow_hosts), self.port,
                          any_ip=self.host.strip("[]") in WILDCARDS)
        http = HTTPServer(guard, ssl_options=self.ssl_context)
        http.add_sockets(sockets)
        loop = self._loop = IOLoop.current()
        self.server = server = BaseServer(loop, tornado_app, http)
        server.start()
        self._ticker = PeriodicCallback(self._tick, self.refresh_s * 1000.0)
        self._ticker.start()

    def stop(self) -> None:
        if self.server is not None:
            self._ticker.stop()
            self.server.stop(wait=False)
            self.server = None

    # -- the page -------------------------------------------------------------------------
    def _make_doc(self, doc) -> None:


        all_layers = [*self.layers.values(), *self._spare_layers]
        x0, x1, y0, y1 = zip(*(lay.bounds() for lay in all_layers))
        fig = map_figure((min(x0), max(x1), min(y0), max(y1)), tiles=self.tiles)
        drawn = set()
        named = [(f"_{s}", lay) for s, lay in self.layers.items()]
        named += [(f"_spare{i}", lay) for i, lay in enumerate(self._spare_layers)]
        for suffix, lay in named:
            same = lay.areas_signature() in drawn  # two vehicles in one area: draw it once
            drawn.add(lay.areas_signature())
            draw_mission(fig, lay, show_path=False, suffix=suffix, areas=not same)
        # One source for markers, error lines and table: one WebSocket message per push.
        src = ColumnDataSource(self._columns(), name="vehicles")
        fig.segment("x", "y", "px", "py", source=src, line_color="#555555", line_width=1.5,
                    line_dash="dashed", legend_label="error")
        # a ring, so that it shows around the actual marker when the two agree
        fig.scatter("px", "py", source=src, size=24, fill_alpha=0.0,
                    line_color=COLOURS["predicted"], line_width=3,
                    legend_label="predicted (from key)", name="predicted_marker")
        a = fig.scatter("x", "y", source=src, size=16, marker="triangle",
                        color=COLOURS["actual"], line_color="white", line_width=2,
                        legend_label="actual (telemetry)", name="actual_marker")
        fig.add_layout(LabelSet(x="x", y="y", text="label", source=src, x_offset=10,
                                y_offset=6, text_font_size="12px"))
        fig.add_tools(HoverTool(renderers=[a], tooltips=[
            ("system", "@label"), ("error", "@error m"), ("behind schedule", "@schedule s")]))
        fleet_mode = self.fleet.watch is not None
        if fleet_mode:  # serve --fleet: the point of the route unvisited longest
            idle = ColumnDataSource(self._idlest_columns(), name="idlest")
            fig.scatter("x", "y", source=idle, size=22, marker="x", line_color="#d62728",
                        line_width=4, legend_label="longest idle now", name="idlest_marker")
            fig.add_layout(LabelSet(x="x", y="y", text="label", source=idle, x_offset=12,
                                    y_offset=-16, text_font_size="12px",
                                    text_color="#d62728"))
        head = Div(text=self._header(), name="header", sizing_mode="stretch_width")
        grid = DataTable(source=src, name="state_table", height=180,
                         sizing_mode="stretch_width", index_position=None, columns=[
                             TableColumn(field="label", title="system"),
                             TableColumn(field="link", title="link"),
                             TableColumn(field="error", title="error (m)"),
                             TableColumn(field="schedule", title="behind schedule (s)"),
                             TableColumn(field="item", title="mission item"),
                             TableColumn(field="clock", title="clock"),
                             TableColumn(field="lat", title="lat"),
                             TableColumn(field="lon", title="lon"),
                             *([TableColumn(field="gap_ahead", title="gap ahead (m / s)"),
                                TableColumn(field="gap_behind", title="gap behind (m / s)")]
                               if fleet_mode else [])])
        doc.add_root(column(head, fig, grid, sizing_mode="stretch_width"))
        doc.title = "protean-mav command post"
        with self._docs_lock:
            self._docs[doc] = False
        doc.on_session_destroyed(partial(self._forget, doc))

    def _forget(self, doc, _ctx) -> None:
        with self._docs_lock:
            self._docs.pop(doc, None)

    def _header(self) -> str:

        snap = self.fleet.snapshot()
        ok = sum(1 for st, _ in snap if st["link_ok"])
        return (f"<b>protean-mav command post</b> &middot; {len(snap)} vehicle(s), {ok} "
                f"heard &middot; {iso_utc(self.fleet.clock())} &middot; actual &#9650; from "
                "telemetry, predicted &#9675; from each key (keys stay on the server)")

    # -- state -> columns -----------------------------------------------------------------
    def _columns(self) -> dict:
        """The fleet's newest state as the page's one data source (NaN: not known)."""

        version = self._version
        if self._cache[0] == version:
            return self._cache[1]
        snap, view = self.fleet.fleet_snapshot()
        nan = float("nan")
        lon = [st["actual"]["lon"] if st["actual"] else nan for st, _ in snap]
        lat = [st["actual"]["lat"] if st["actual"] else nan for st, _ in snap]
        plon = [st["predicted"]["lon"] if st["predicted"] else nan for st, _ in snap]
        plat = [st["predicted"]["lat"] if st["predicted"] else nan for st, _ in snap]
        x, y = to_mercator(lon + plon, lat + plat)
        n = len(snap)

        def fmt(v, spec):
            return "" if v is None else format(v, spec)

        cols = {
            "sysid": [st["sysid"] for st, _ in snap],
            "label": [str(st["sysid"]) for st, _ in snap],
            "x": x[:n].tolist(), "y": y[:n].tolist(),
            "px": x[n:].tolist(), "py": y[n:].tolist(),
            "rx_unix": [nan if rx is None else rx for _, rx in snap],
            "link": ["ok" if st["link_ok"] else "lost" for st, _ in snap],
            "error": [fmt(st["error_m"], ".2f") for st, _ in snap],
            "schedule": [fmt(st["schedule_s"], "+.1f") for st, _ in snap],
            "item": [fmt(st["current_item"], "d") for st, _ in snap],
            "clock": [st["clock"] or "" for st, _ in snap],
            "lat": ["" if v != v else f"{v:.7f}" for v in lat],
            "lon": ["" if v != v else f"{v:.7f}" for v in lon],
        }
        if view is not None:
            def gap(st, side):
                m, t = st.get(f"gap_{side}_m"), st.get(f"gap_{side}_s")
                return "" if m is None else f"{m:.0f} m / {t:.0f} s"

            cols["gap_ahead"] = [gap(st, "ahead") for st, _ in snap]
            cols["gap_behind"] = [gap(st, "behind") for st, _ in snap]
        self._idlest = self._idlest_of(view)
        self._cache = (version, cols)
        return cols

    def _idlest_of(self, view) -> dict:
        """The idleness marker's one-row source (empty while unknown)."""
        p = None if view is None else view["idlest"]
        if p is None:
            return {"x": [], "y": [], "label": [], "idle_s": [], "arc_m": []}
        x, y = to_mercator([p["lon"]], [p["lat"]])
        return {"x": x.tolist(), "y": y.tolist(),
                "label": [f"idle {p['idle_s']:.0f} s"], "idle_s": [p["idle_s"]],
                "arc_m": [p["arc_m"]]}

    def _idlest_columns(self) -> dict:
        self._columns()
        return self._idlest

    # -- pushing --------------------------------------------------------------------------
    def _on_telemetry(self, _sysid, _rx_unix) -> None:
        """From a reader thread: new state. IOLoop.add_callback is thread-safe."""
        self._version += 1
        if self._loop is not None:
            self._loop.add_callback(self._wake)

    def _wake(self) -> None:
        """On the loop: one flush at most every ``min_push_s``, each with the newest state
        of every vehicle (a 10 Hz vehicle's every fix goes out while the server keeps up)."""

        if self._flush_scheduled:
            return
        self._flush_scheduled = True
        delay = max(0.0, self._last_flush + self.min_push_s - time.monotonic())
        assert self._loop is not None  # started
        self._loop.call_later(delay, self._flush)

    def _flush(self) -> None:

        self._flush_scheduled = False
        self._last_flush = time.monotonic()
        cols = self._columns()
        idle = self._idlest
        with self._docs_lock:
            docs = [d for d, pending in self._docs.items() if not pending]
            for d in docs:
                self._docs[d] = True
        for d in docs:
            d.add_next_tick_callback(partial(self._push, d, cols, idle))

    def _push(self, doc, cols, idle) -> None:
        with self._docs_lock:
            if doc not in self._docs:
                return
            self._docs[doc] = False
        doc.get_model_by_name("vehicles").data = {k: list(v) for k, v in cols.items()}
        marker = doc.get_model_by_name("idlest")
        if marker is not None:
            marker.data = {k: list(v) for k, v in idle.items()}

    def _tick(self) -> None:
        """Once a second: stale fixes, link state and predictions without telemetry move
        on, and the header's clock."""
        self.fleet.refresh()
        self._version += 1
        text = self._header()
        with self._docs_lock:
            docs = list(self._docs)
        for d in docs:
            d.add_next_tick_callback(partial(self._push_header, d, text))
        self._wake()

    def _push_header(self, doc, text) -> None:
        h = doc.get_model_by_name("header")
        if h is not None:
            h.text = text


class _StateHandler(AuthRequestHandler):
    """Bokeh's own request handler with its auth hooks: ``current_user`` is None exactly
    when a login is asked for and this request has neither cookie nor bearer token."""

    def initialize(self, fleet) -> None:
        self.fleet = fleet

    def get(self) -> None:
        if self.current_user is None:
            self.set_status(401)
            self.set_header("WWW-Authenticate", 'Bearer realm="protean-mav"')
            self.set_header("Content-Type", "application/json")
            self.write(json.dumps({"error": "send the access token: "
                                            "Authorization: Bearer TOKEN"}))
            return
        self.fleet.refresh()
        self.set_header("Content-Type", "application/json")
        self.set_header("Cache-Control", "no-store")
        self.write(json.dumps(self.fleet.state()))

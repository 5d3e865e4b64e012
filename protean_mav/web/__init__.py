"""The command post in a browser: ``preview`` (one offline HTML file of a plan) and
``serve`` (a live map of several vehicles beside where their keys say they are).

Both are drawn by Bokeh (docs/command-post.md says why): its JavaScript, BokehJS, ships
inside the Python wheel, so ``preview`` inlines it into the file and ``serve`` serves it
from the package; nothing is fetched from the network unless ``--tiles`` asks for map
tiles.

    mapdata.py  a planned mission as map layers (Web Mercator), the predicted track
    preview.py  the standalone page (file_html with inline resources)
    fleet.py    several vehicles' telemetry against their keys: the live state
    server.py   the Bokeh server app, its WebSocket push and GET /api/state
"""

from __future__ import annotations

from ..errors import ProteanError

#: The host names only this machine can reach (here, not in server.py, so that serve checks
#: its arguments before it imports Bokeh).
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def is_loopback(host: str) -> bool:
    """True for an address only this machine can reach."""
    return host in LOOPBACK


def require_bokeh() -> None:
    """One clear line when the ``web`` extra is not installed."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        raise ProteanError("the browser pages need Bokeh: pip install 'protean-mav[web]'") from None

"""The local ENU plane: WGS84 lon/lat <-> east/north metres around an origin, with pyproj.

The plane is PROJ's azimuthal equidistant projection centred on the origin: distances and
bearings from the origin are exact, and over a patrol-sized area (well under 25 km) the
scale error elsewhere stays below 3e-6. It works at any latitude, poles included, and
across the antimeridian, because the projection is centred on the mission rather than on
Greenwich. The forward/inverse pair round-trips to well under a millimetre.
"""

from __future__ import annotations

import math
import threading
import warnings
from collections import OrderedDict

import numpy as np
from pyproj import CRS, Transformer

from ..errors import MissionInputError

#: Largest distance from the origin a local frame accepts. Beyond it a flat frame stops being
#: honest about distances (and a patrol that large is not one vehicle's beat).
MAX_RADIUS_M = 25_000.0


class LocalFrame:
    """East/north metres around ``(lon0, lat0)``."""

    def __init__(self, lon0_deg: float, lat0_deg: float):
        if not (math.isfinite(lon0_deg) and math.isfinite(lat0_deg)):
            raise MissionInputError("frame origin is not a finite coordinate")
        if not -90.0 <= lat0_deg <= 90.0:
            raise MissionInputError(f"frame origin latitude {lat0_deg} outside [-90, 90]")
        lon0 = float(lon0_deg)
        if not -180.0 <= lon0 < 180.0:  # normalise only when needed: it costs the last bits
            lon0 = ((lon0 + 180.0) % 360.0) - 180.0
        self.lon0_deg = lon0
        self.lat0_deg = float(lat0_deg)

    def _transformer(self, inverse: bool) -> Transformer:
        """The forward (lon/lat -> metres) or inverse transformer of this origin: built on
        first use, one direction at a time, and shared by every frame of the same origin in
        this thread (``_transformer_for``): building one costs PROJ about 50 ms, and a
        mission's reader, planner and replay each make a frame of the same origin."""
        return _transformer_for(self.lat0_deg, self.lon0_deg, inverse)

    def to_enu(self, lon_deg, lat_deg) -> tuple[np.ndarray, np.ndarray]:
        """Longitudes/latitudes (degrees) to east/north metres."""
        fwd = self._transformer(False)
        e, n = fwd.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        return np.asarray(e, dtype=float), np.asarray(n, dtype=float)

    def to_lonlat(self, e_m, n_m) -> tuple[np.ndarray, np.ndarray]:
        """East/north metres to longitudes/latitudes (degrees, lon in [-180, 180))."""
        inv = self._transformer(True)
        lon, lat = inv.transform(np.asarray(e_m, dtype=float), np.asarray(n_m, dtype=float))
        lon = ((np.asarray(lon, dtype=float) + 180.0) % 360.0) - 180.0
        return lon, np.asarray(lat, dtype=float)

    def check_extent(self, e_m, n_m, what: str = "mission") -> None:
        """Refuse geometry too far from the origin for a local flat frame."""
        r = np.hypot(np.asarray(e_m, dtype=float), np.asarray(n_m, dtype=float))
        if r.size and (not np.all(np.isfinite(r)) or float(r.max()) > MAX_RADIUS_M):
            far = float(np.nanmax(r)) if np.any(np.isfinite(r)) else float("inf")
            raise MissionInputError(
                f"{what} spans {far / 1000:.1f} km from its centre; a local frame covers at "
                f"most {MAX_RADIUS_M / 1000:.0f} km - split it into smaller patrols"
            )

    def __repr__(self) -> str:
        return f"LocalFrame(lon0={self.lon0_deg!r}, lat0={self.lat0_deg!r})"


def aeqd_pipeline(lat0_deg: float, lon0_deg: float, inverse: bool) -> str:
    """The PROJ pipeline ``Transformer.from_crs(EPSG:4326, +proj=aeqd ..., always_xy=True)``
    chooses (and its inverse), written out: degrees to radians, then the azimuthal
    equidistant projection on WGS84. Built from this string the transformer is the same
    operation, bit for bit (tests/test_endless.py compares the two on random points), in
    6 ms instead of the 50-150 ms PROJ spends searching its database for it."""
    # The CRS PROJ builds from our definition carries the origin as PROJ rounds it (15
    # significant digits, its own way): take the numbers from there (5 ms, no search).
    crs = CRS.from_proj4(f"+proj=aeqd +lat_0={lat0_deg!r} +lon_0={lon0_deg!r} "
                         "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "You will likely lose important projection
        proj4 = crs.to_proj4()  # information": not for aeqd on an ellipsoid
    opts = dict(t.lstrip("+").split("=", 1) for t in proj4.split() if "=" in t)
    aeqd = f"proj=aeqd lat_0={opts['lat_0']} lon_0={opts['lon_0']} x_0=0 y_0=0 ellps=WGS84"
    if inverse:
        return f"proj=pipeline step inv {aeqd} step proj=unitconvert xy_in=rad xy_out=deg"
    return f"proj=pipeline step proj=unitconvert xy_in=deg xy_out=rad step {aeqd}"


#: Per thread (a PROJ transformer is not to be shared between threads): (lat0, lon0,
#: inverse) -> Transformer; a small bounded cache, the oldest dropped first.
_LOCAL = threading.local()
_CACHE_SIZE = 16


def _transformer_for(lat0_deg: float, lon0_deg: float, inverse: bool) -> Transformer:
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = OrderedDict()
    k = (lat0_deg, lon0_deg, inverse)
    tr = cache.get(k)
    if tr is None:
        tr = cache[k] = Transformer.from_pipeline(aeqd_pipeline(lat0_deg, lon0_deg, inverse))
        while len(cache) > _CACHE_SIZE:
            cache.popitem(last=False)
    return tr

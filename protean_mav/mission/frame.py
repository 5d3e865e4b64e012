"""The local ENU plane: WGS84 lon/lat <-> east/north metres around an origin, with pyproj.

The plane is PROJ's azimuthal equidistant projection centred on the origin: distances and
bearings from the origin are exact, and over a patrol-sized area (well under 25 km) the
scale error elsewhere stays below 3e-6. It works at any latitude, poles included, and
across the antimeridian, because the projection is centred on the mission rather than on
Greenwich. The forward/inverse pair round-trips to well under a millimetre.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
from pyproj import CRS, Transformer

from ..errors import MissionInputError

#: Largest distance from the origin a local frame accepts. Beyond it a flat frame stops being
#: honest about distances (and a patrol that large is not one vehicle's beat).
MAX_RADIUS_M = 25_000.0
#: How PROJ begins the conversion of a geographic (degree) CRS to a projected one.
_DEG_TO_RAD = "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step "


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

    @cached_property
    def _transformers(self):
        """The forward and inverse pipelines of this plane.

        ``Transformer.from_crs(EPSG:4326, local)`` picks exactly these two pipelines (one
        ellipsoid, no datum shift), but it searches PROJ's database of operations to find
        them: 0.09 s per direction here, paid by every plan, replay, import and fuzz case.
        The projected CRS's own conversion is the same pipeline, written by PROJ with the
        origin as PROJ formats it (15 significant digits), so it is built directly.
        tests/test_geo.py pins that both pipelines and their outputs are bit-identical to
        ``from_crs``'s for hundreds of origins, poles and antimeridian included.
        """
        local = CRS.from_proj4(
            f"+proj=aeqd +lat_0={self.lat0_deg!r} +lon_0={self.lon0_deg!r} "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        conversion = local.coordinate_operation
        forward = conversion.to_proj4() if conversion is not None else ""
        if not forward.startswith(_DEG_TO_RAD):  # not what PROJ writes for this CRS: be safe
            wgs84 = CRS.from_epsg(4326)
            return (Transformer.from_crs(wgs84, local, always_xy=True),
                    Transformer.from_crs(local, wgs84, always_xy=True))
        aeqd = forward[len(_DEG_TO_RAD):]
        inverse = f"+proj=pipeline +step +inv {aeqd} +step +proj=unitconvert +xy_in=rad +xy_out=deg"
        return Transformer.from_pipeline(forward), Transformer.from_pipeline(inverse)

    def to_enu(self, lon_deg, lat_deg) -> tuple[np.ndarray, np.ndarray]:
        """Longitudes/latitudes (degrees) to east/north metres."""
        fwd, _ = self._transformers
        e, n = fwd.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        return np.asarray(e, dtype=float), np.asarray(n, dtype=float)

    def to_lonlat(self, e_m, n_m) -> tuple[np.ndarray, np.ndarray]:
        """East/north metres to longitudes/latitudes (degrees, lon in [-180, 180))."""
        _, inv = self._transformers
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

"""Mission input from GIS files: GeoPackage, Shapefile and KML, read through pyogrio (GDAL).

Field teams keep their areas in these formats; QGroundControl itself imports KML and SHP
polygons. A file is read into the same GeoJSON-like FeatureCollection ``mission.geojson.parse_mission``
validates, so every rule and every message of the GeoJSON input holds here too:

* the role of a feature is its ``role`` attribute, or else the name of its layer
  (``patrol``, ``danger``, ``obstacle``, ``boundary``, or their plurals): one layer per role;
* a Shapefile holds one geometry type, so the patrol line and the polygons cannot share one:
  ``plan area/patrol.shp`` reads that file and the Shapefiles beside it named after a role
  (``obstacles.shp``, ``boundary.shp``, ...), each a layer;
* attribute names are matched case-insensitively (KML's ``Name`` is ``name``); a Shapefile
  field name cut to 10 characters by the format (``max_speed_``) is read as the one mission
  parameter it starts;
* polygon rings are oriented by RFC 7946's right-hand rule (exterior counterclockwise), as
  GDAL's own GeoJSON export does: a Shapefile stores exterior rings clockwise;
* geometries in another CRS are reprojected to WGS84 longitude/latitude with pyproj; a
  Shapefile without a .prj is taken as WGS84, as GDAL reports no CRS for it.

pyogrio is an optional extra (``pip install 'protean-mav[gis]'``); without it these formats
end in one line saying so. GeoJSON never needs it.
"""

from __future__ import annotations

import math
import os
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError
from shapely.errors import GEOSException
from shapely.geometry import mapping

from ..errors import MissionInputError, clip
from .limits import DEFAULT_LIMITS, Limits
from .spec import ROLES

__all__ = ["GIS_SUFFIXES", "is_gis_path", "gis_document"]

#: File name endings read through GDAL, and the GDAL driver that writes each.
GIS_SUFFIXES = {".gpkg": "GPKG", ".shp": "ESRI Shapefile", ".kml": "KML"}

INSTALL_HINT = "pip install 'protean-mav[gis]' (it installs pyogrio, a GDAL binding)"

_PARAM_KEYS = ("alpha_m", "tmax_s", "speed_mps", "laps", "tau_s", "altitude_m", "vehicle",
               "max_speed_mps", "acceptance_radius_m", "safety_buffer_m", "max_accel_mps2",
               "max_yaw_rate_dps", "frame_origin", "home", "known", "name", "role")
_SHAPEFILE_FIELD_CHARS = 10


def is_gis_path(path: str | os.PathLike) -> bool:
    return Path(path).suffix.lower() in GIS_SUFFIXES


def _pyogrio(source: str):
    try:
        import pyogrio
    except ImportError:
        kind = Path(source).suffix.lower()
        raise MissionInputError(
            f"{source}: reading {kind} files needs the GIS extra: {INSTALL_HINT}"
        ) from None
    return pyogrio


def gis_document(path: str | os.PathLike, limits: Limits = DEFAULT_LIMITS) -> dict:
    """The file's features as a GeoJSON FeatureCollection (WGS84 lon/lat, roles resolved).

    Each file read (a Shapefile and its siblings) is at most ``limits.input_bytes``."""
    source = str(path)
    pyogrio = _pyogrio(source)
    if not Path(path).is_file():
        raise MissionInputError(f"{source}: no such file")
    layers: list[tuple[str, str]] = []  # (data source, layer)
    for ds in _data_sources(Path(path)):
        limits.check("input_bytes", _dataset_bytes(Path(ds)), ds)
        try:
            with _gdal_quiet():
                layers += [(ds, str(row[0])) for row in pyogrio.list_layers(ds)]
        except Exception as exc:  # pyogrio.errors.DataSourceError and GDAL's own errors
            raise MissionInputError(f"{ds}: cannot read: {_first_line(exc)}") from None
    features: list[dict] = []
    for ds, layer in layers:
        with _gdal_quiet():
            features.extend(_layer_features(pyogrio, ds, layer, len(layers)))
    if not features:
        raise MissionInputError(f"{source}: no features in any layer")
    return {"type": "FeatureCollection", "features": features}


def _data_sources(path: Path) -> list[str]:
    """The file itself; for a Shapefile also its siblings named after a role."""
    if path.suffix.lower() != ".shp":
        return [str(path)]
    siblings = sorted(p for p in path.parent.glob("*") if p.suffix.lower() == ".shp"
                      and p != path and _layer_role(p.stem) is not None)
    return [str(path)] + [str(p) for p in siblings]


@contextmanager
def _gdal_quiet():
    """GDAL's warnings (pyogrio raises them as RuntimeWarning: "GPKG: bad application_id")
    are not for the user: a file that cannot be read ends in one error line, one that can
    be read needs no note."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _dataset_bytes(path: Path) -> int:
    """Bytes of a data source: the file, and for a Shapefile its .dbf/.shx/... too."""
    if path.suffix.lower() != ".shp":
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.parent.glob(path.stem + ".*") if p.is_file())


def _first_line(exc: BaseException) -> str:
    """GDAL's message, first line, without its advice to name a driver (``CSV:path``),
    which is no help here."""
    text = str(exc).strip().splitlines()
    if not text:
        return type(exc).__name__
    line = text[0].split("; It might help to specify the correct driver")[0]
    return line[:200]


def _layer_features(pyogrio, source: str, layer: str, n_layers: int) -> list[dict]:

    try:
        meta, _fids, wkb, field_data = pyogrio.raw.read(source, layer=layer)
    except Exception as exc:
        raise MissionInputError(f"{source}: layer {clip(layer)}: cannot read: "
                                f"{_first_line(exc)}") from None
    fields = [str(f) for f in meta["fields"]]
    is_shapefile = Path(source).suffix.lower() == ".shp"
    keys = [_field_key(f, is_shapefile) for f in fields]
    layer_role = _layer_role(layer)
    to_wgs84 = _transformer(meta.get("crs"), source, layer)
    out = []
    for i in range(len(wkb)):
        props: dict[str, Any] = {}
        for key, column in zip(keys, field_data):
            value = _plain(column[i])
            if value is not None:
                props[key] = value
        if "known" in props:
            props["known"] = _flag(props["known"])
        if props.get("role") is None:
            if layer_role is None:
                where = (f"layer {clip(layer)}" if n_layers > 1
                         else f"layer {clip(layer)} (the only one)")
                raise MissionInputError(
                    f"{source}: {where}, feature {i + 1} has no 'role' attribute and the "
                    f"layer is not named after a role ({', '.join(ROLES)})"
                )
            props["role"] = layer_role
        geom = None
        if wkb[i] is not None:
            try:
                g = shapely.from_wkb(wkb[i])
                if to_wgs84 is not None:
                    g = shapely.transform(g, to_wgs84, include_z=False)
                g = shapely.orient_polygons(g, exterior_cw=False)  # RFC 7946's right-hand rule
                geom = mapping(shapely.force_2d(g))
            except (GEOSException, ValueError, TypeError) as exc:  # WKB GEOS will not read
                raise MissionInputError(
                    f"{source}: layer {clip(layer)}, feature {i + 1}: damaged geometry "
                    f"({_first_line(exc)})") from None
        out.append({"type": "Feature", "properties": props,
                    "geometry": _lists(geom) if geom is not None else None})
    return out


def _field_key(field: str, is_shapefile: bool) -> str:
    key = field.strip().lower()
    if is_shapefile and len(key) == _SHAPEFILE_FIELD_CHARS and key not in _PARAM_KEYS:
        full = [k for k in _PARAM_KEYS if k.startswith(key)]
        if len(full) == 1:  # the .dbf cut the name at 10 characters
            return full[0]
    return key


#: Layer names that say a role (lower case): the role itself, plurals, "danger zones".
_LAYER_ROLES = {
    **{role: role for role in ROLES},
    "patrols": "patrol", "routes": "patrol", "route": "patrol",
    "dangers": "danger", "danger zone": "danger", "danger zones": "danger",
    "danger_zone": "danger", "danger_zones": "danger",
    "obstacles": "obstacle", "boundaries": "boundary",
}


def _layer_role(layer: str) -> str | None:
    return _LAYER_ROLES.get(layer.strip().lower())


def _plain(v: Any) -> Any:
    """A GDAL attribute value as plain JSON (numpy scalars unwrapped; NaN / empty = absent)."""
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, str) and not v.strip():
        return None
    return v


#: How GIS files spell a boolean: GeoPackage stores an integer (0/1, a float 0.0/1.0 when
#: the column has nulls and is read as float), KML and Shapefile text fields hold words.
_TRUE = ("true", "1", "yes", "y", "t")
_FALSE = ("false", "0", "no", "n", "f")


def _flag(v: Any) -> Any:
    """``known`` as GIS files hold it, as a bool; anything else is left for the reader's
    one-line error."""
    if isinstance(v, bool):
        return v
    if isinstance(v, int | float) and v in (0, 1):
        return bool(v)
    if isinstance(v, str):
        word = v.strip().lower()
        if word in _TRUE or word in _FALSE:
            return word in _TRUE
    return v


def _lists(obj: Any) -> Any:
    """shapely's ``mapping`` gives tuples; the GeoJSON reader wants JSON arrays."""
    if isinstance(obj, (list, tuple)):
        return [_lists(x) for x in obj]
    if isinstance(obj, dict):
        return {k: _lists(v) for k, v in obj.items()}
    return obj


def _transformer(crs: str | None, source: str, layer: str):
    """A vectorised (x, y) -> (lon, lat) function, or None when the layer is already WGS84."""
    if not crs:
        return None

    try:
        src = CRS.from_user_input(crs)
    except CRSError:
        raise MissionInputError(f"{source}: layer {clip(layer)} has a CRS pyproj cannot read: "
                                f"{str(crs)[:80]}") from None
    wgs84 = CRS.from_epsg(4326)
    if src.equals(wgs84, ignore_axis_order=True) or src == CRS.from_user_input("OGC:CRS84"):
        return None
    t = Transformer.from_crs(src, wgs84, always_xy=True)

    def apply(xy):

        lon, lat = t.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([lon, lat])

    return apply

"""Flown-track CSV files: the one schema, its writers and its reader.

Two layouts, one header line each, columns found by header name when read:

- the vehicle track ``protean-sitl --track`` writes, one row per telemetry period
  (``SITL_COLUMNS``): ``time_s`` simulated seconds, ``lat_deg``/``lon_deg`` WGS84,
  ``alt_m`` AMSL, ``speed_mps`` ground speed, ``current_item`` the mission item being flown
  (-1 outside AUTO);
- the offline track ``protean-mav simulate --track`` writes, one row per physics step
  (``OFFLINE_COLUMNS``): ``t_s`` seconds, ``x_m``/``y_m`` local ENU metres, ``lat``/``lon``
  WGS84, ``clearance_m`` distance to the nearest obstacle (empty without obstacles).

``read_track`` reads either (and hand-made files using the aliases below);
``read_sitl_track`` insists on the vehicle layout. Every problem is a ``TrackFileError``:
one sentence, for the CLI's one-line error. The stdlib ``csv`` module parses; the writers
format with fixed decimals so that the same flight gives the same bytes.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MissionInputError

SITL_COLUMNS = ("time_s", "lat_deg", "lon_deg", "alt_m", "speed_mps", "current_item")
OFFLINE_COLUMNS = ("t_s", "x_m", "y_m", "lat", "lon", "clearance_m")

#: Header names a reader accepts per quantity, in order of preference.
X_NAMES = ("x_m", "east_m", "e_m", "x")
Y_NAMES = ("y_m", "north_m", "n_m", "y")
LAT_NAMES = ("lat_deg", "lat", "latitude")
LON_NAMES = ("lon_deg", "lon", "lng", "longitude")
T_NAMES = ("time_s", "t_s", "time", "t")


class TrackFileError(MissionInputError):
    """A track CSV that cannot be read, or is not a track."""


# ---- writers -----------------------------------------------------------------------------

def sitl_header() -> str:
    """The vehicle track's header line."""
    return ",".join(SITL_COLUMNS) + "\n"


def sitl_row(t_s: float, lat_deg: float, lon_deg: float, alt_m: float, speed_mps: float,
             current_item: int) -> str:
    """One vehicle track row (1 ms, ~1 mm in lat/lon, 1 mm, 1 mm/s)."""
    return (f"{t_s:.3f},{lat_deg:.8f},{lon_deg:.8f},{alt_m:.3f},{speed_mps:.3f},"
            f"{current_item}\n")


def offline_track_csv(t_s, xy, lat, lon, clearance_m) -> str:
    """The offline track as CSV text (``OFFLINE_COLUMNS``); a non-finite clearance (no
    obstacle at all) is written empty."""
    lines = [",".join(OFFLINE_COLUMNS)]
    for t, (x, y), la, lo, c in zip(t_s, np.asarray(xy), lat, lon, clearance_m):
        lines.append(f"{t:.3f},{x:.4f},{y:.4f},{la:.9f},{lo:.9f},"
                     + (f"{c:.4f}" if math.isfinite(c) else ""))
    return "\n".join(lines) + "\n"


# ---- readers -----------------------------------------------------------------------------

@dataclass(frozen=True)
class TrackTable:
    """The positions of a track CSV. ``lonlat`` (degrees) when the file has lat/lon columns,
    else ``xy`` (local metres); ``t_s`` None when it has no time column (NaN where a row has
    none)."""

    path: Path
    t_s: np.ndarray | None
    lonlat: np.ndarray | None
    xy: np.ndarray | None

    @property
    def is_geographic(self) -> bool:
        return self.lonlat is not None


def _rows(p: Path) -> list[list[str]]:
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise TrackFileError(f"cannot read {p}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error):
        raise TrackFileError(f"{p} is not a CSV text file") from None
    if not rows:
        raise TrackFileError(f"{p} is empty")
    return rows


def header_has_positions(first_line: str) -> bool:
    """Whether a header line names x/y or lat/lon columns (to tell a track file by its
    content)."""
    head = [h.strip().lower() for h in first_line.split(",")]
    return "," in first_line and any(c in head for c in X_NAMES + LAT_NAMES)


def read_track(path: str | os.PathLike) -> TrackTable:
    """Read a track CSV of either layout; lat/lon are preferred over x/y when both exist.
    Blank lines and rows without a finite position are skipped."""
    p = Path(path)
    rows = _rows(p)
    head = [h.strip().lower() for h in rows[0]]

    def col(names) -> int | None:
        return next((head.index(n) for n in names if n in head), None)

    ix, iy, ilat, ilon, it = (col(c) for c in (X_NAMES, Y_NAMES, LAT_NAMES, LON_NAMES, T_NAMES))
    if ilat is not None and ilon is not None:
        cols, geo = (ilon, ilat), True
    elif ix is not None and iy is not None:
        cols, geo = (ix, iy), False
    else:
        raise TrackFileError(
            f"{p}: no position columns in the header (want lat_deg,lon_deg or x_m,y_m; "
            f"found {','.join(head[:8]) or 'nothing'})")
    data = []
    for lineno, r in enumerate(rows[1:], start=2):
        if not r or all(not c.strip() for c in r):
            continue
        try:
            vals = [float(r[c]) for c in cols] + [float(r[it]) if it is not None else math.nan]
        except (IndexError, ValueError):
            raise TrackFileError(f"{p} line {lineno}: not a number where a position "
                                 "should be") from None
        data.append(vals)
    arr = np.asarray(data, dtype=float).reshape(-1, 3)
    arr = arr[np.all(np.isfinite(arr[:, :2]), axis=1)]
    if len(arr) == 0:
        raise TrackFileError(f"{p} has no track rows")
    t = arr[:, 2] if it is not None else None
    if geo:
        if np.any(np.abs(arr[:, 1]) > 90.0) or np.any(np.abs(arr[:, 0]) > 360.0):
            raise TrackFileError(f"{p}: latitudes/longitudes out of range")
        return TrackTable(p, t, arr[:, :2].copy(), None)
    return TrackTable(p, t, None, arr[:, :2].copy())


@dataclass(frozen=True)
class FlownTrack:
    """A vehicle track (``SITL_COLUMNS``), one array per column."""

    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    speed_mps: np.ndarray
    current_item: np.ndarray


def read_sitl_track(path: str | os.PathLike) -> FlownTrack:
    """Read a vehicle track; every one of ``SITL_COLUMNS`` must be there and numeric."""
    p = Path(path)
    rows = _rows(p)
    head = [h.strip() for h in rows[0]]
    if any(c not in head for c in SITL_COLUMNS):
        raise TrackFileError(f"{p} is not a protean-sitl track (columns {','.join(SITL_COLUMNS)})")
    idx = [head.index(c) for c in SITL_COLUMNS]
    try:
        data = np.array([[float(r[i]) for i in idx] for r in rows[1:] if r], dtype=float)
    except (IndexError, ValueError):
        raise TrackFileError(f"{p}: a track row is not numeric") from None
    if data.size == 0:
        raise TrackFileError(f"{p} has no track rows")
    c = dict(zip(SITL_COLUMNS, data.T))
    return FlownTrack(t_s=c["time_s"], lat_deg=c["lat_deg"], lon_deg=c["lon_deg"],
                      alt_m=c["alt_m"], speed_mps=c["speed_mps"],
                      current_item=c["current_item"].astype(np.int64))

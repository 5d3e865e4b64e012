"""The one track CSV module: both layouts written and read back, the vehicle layout the
SITL writes, and every bad file a one-sentence TrackFileError."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protean_mav.errors import MissionInputError
from protean_mav.formats.track_csv import (
    OFFLINE_COLUMNS,
    SITL_COLUMNS,
    TrackFileError,
    offline_track_csv,
    read_sitl_track,
    read_track,
    sitl_header,
    sitl_row,
)


def test_vehicle_layout_round_trip(tmp_path):
    p = tmp_path / "flown.csv"
    p.write_text(sitl_header() + sitl_row(0.0, 47.3977420, 8.5455940, 488.0, 0.0, -1)
                 + sitl_row(0.1, 47.39774201, 8.54559412, 488.0, 0.25, 1))
    assert p.read_text().splitlines()[0] == ",".join(SITL_COLUMNS)
    assert p.read_text().splitlines()[2] == "0.100,47.39774201,8.54559412,488.000,0.250,1"
    tr = read_sitl_track(p)
    assert list(tr.t_s) == [0.0, 0.1] and list(tr.current_item) == [-1, 1]
    assert tr.current_item.dtype == np.int64 and tr.speed_mps[1] == 0.25
    table = read_track(p)
    assert table.is_geographic and table.xy is None
    assert np.array_equal(table.lonlat, [[8.545594, 47.397742], [8.54559412, 47.39774201]])


def test_offline_layout_round_trip(tmp_path):
    text = offline_track_csv([0.0, 0.05], [(1.0, 2.0), (1.05, 2.0)], [47.1, 47.2], [8.1, 8.2],
                             [math.inf, 0.25])
    assert text.splitlines() == [",".join(OFFLINE_COLUMNS),
                                 "0.000,1.0000,2.0000,47.100000000,8.100000000,",
                                 "0.050,1.0500,2.0000,47.200000000,8.200000000,0.2500"]
    p = tmp_path / "sim.csv"
    p.write_text(text)
    table = read_track(p)
    assert table.is_geographic  # lat/lon preferred over x/y
    assert list(table.t_s) == [0.0, 0.05]
    xy_only = tmp_path / "xy.csv"
    xy_only.write_text("t_s,x_m,y_m\n0,1,2\n\n1,3,4\n")
    t = read_track(xy_only)
    assert t.lonlat is None and np.array_equal(t.xy, [[1, 2], [3, 4]])


@pytest.mark.parametrize("content, words", [
    (b"", "is empty"),
    (b"\xff\xfe\x00garbage", "not a CSV text file"),
    (b"a,b\n1,2\n", "no position columns"),
    (b"time_s,lat_deg,lon_deg\n0,47.3,8.5\n1,x,8.5\n", "line 3: not a number"),
    (b"lat,lon\n95,8\n", "out of range"),
    (b"x_m,y_m\nnan,1\n", "no track rows"),
])
def test_bad_files_are_one_sentence(tmp_path, content, words):
    p = tmp_path / "t.csv"
    p.write_bytes(content)
    with pytest.raises(TrackFileError, match=words) as exc:
        read_track(p)
    assert isinstance(exc.value, MissionInputError) and "\n" not in str(exc.value)


def test_sitl_reader_wants_every_vehicle_column(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("time_s,lat_deg,lon_deg\n0,47,8\n")
    with pytest.raises(TrackFileError, match="not a protean-sitl track"):
        read_sitl_track(p)
    p.write_text(sitl_header() + "0,47,8,1,x,1\n")
    with pytest.raises(TrackFileError, match="not numeric"):
        read_sitl_track(p)
    with pytest.raises(TrackFileError, match="cannot read"):
        read_sitl_track(tmp_path / "missing.csv")

"""The SITL's track file (``--track``): one CSV row per telemetry sample, written atomically.

Rows go to a temporary file next to the target, which replaces the target only when the
vehicle stops (``finish``), so a reader never sees a half-written track.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TextIO

from protean_mav.fileio import output_mode
from protean_mav.formats.track_csv import sitl_header, sitl_row

HEADER = sitl_header()  # the one track CSV module's vehicle layout


class TrackWriter:
    def __init__(self, path: str) -> None:
        self.path = path
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                         dir=target.parent)
        fh = os.fdopen(fd, "w", encoding="utf-8")
        # the path flown in simulation is the one the vehicle will fly: secret, as the
        # `simulate` track is (0600, or stricter by the umask)
        os.fchmod(fh.fileno(), output_mode(secret=True))
        fh.write(HEADER)
        self._fh: TextIO | None = fh

    def row(self, t_s: float, lat: float, lon: float, alt: float, speed_mps: float,
            current_item: int) -> None:
        if self._fh is None:
            raise ValueError(f"{self.path}: the track is finished")
        self._fh.write(sitl_row(t_s, lat, lon, alt, speed_mps, current_item))

    def finish(self) -> None:
        """Flush, sync and move the file into place (once; later calls do nothing)."""
        fh, self._fh = self._fh, None
        if fh is None:
            return
        fh.flush()
        os.fsync(fh.fileno())
        fh.close()
        os.replace(self._tmp, self.path)

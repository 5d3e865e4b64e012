"""Progress of a transfer on the terminal: "mission upload: item k of N, r items/s".

Only drawn when the stream is a terminal (stderr by default); on a pipe or a log file it
stays silent, so scripts and CI logs get only the final summary line.
"""

from __future__ import annotations

import sys
import time


class TransferProgress:
    """Callable ``(done, total)``; redraws at most ``rate_hz`` times a second."""

    def __init__(self, label: str, stream=None, *, rate_hz: float = 10.0, enabled=None):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self._min_dt_s = 1.0 / rate_hz
        self._t0: float | None = None
        self._last_draw = 0.0
        self._drawn = False
        self.done = 0
        self.total = 0

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
        self.done, self.total = done, total
        if not self.enabled:
            return
        if done < total and now - self._last_draw < self._min_dt_s:
            return
        self._last_draw = now
        elapsed = now - self._t0
        rate = f", {done / elapsed:.0f} items/s" if elapsed > 0.05 else ""
        self.stream.write(f"\r{self.label}: item {done} of {total}{rate}\x1b[K")
        self.stream.flush()
        self._drawn = True

    def finish(self) -> None:
        """End the progress line (leave the cursor on a fresh line)."""
        if self.enabled and self._drawn:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self._drawn = False

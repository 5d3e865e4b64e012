"""Mission files: QGroundControl .plan, WPL 110 .waypoints, and GeoJSON for any GIS.

Writers return text (the caller writes it atomically with ``fileio.write_many_atomic``);
readers parse text back into ``MissionItem`` objects whose ``key()`` equals the original's.

Latitudes/longitudes in the files are written as degE7 + 0.25 units away from zero, printed
exactly with 9 decimals (e.g. degE7 473977420 is written 47.397742025). A reader that rounds
(QGroundControl, this module) and one that truncates (MAVProxy and Mission Planner convert with
``int(deg * 1e7)``) then both recover the exact int32 we planned; the plain nearest decimal
(47.397742) truncates to one unit less for about 6 % of values. The 0.25 unit offset is
2.5e-8 degrees (under 3 mm). Whole degrees (0, +-90, +-180) are written exactly.
"""

from __future__ import annotations

from ..mission.items import deg_to_e7


def e7_text(v: int) -> str:
    """degE7 as decimal degrees text that rounding and truncating readers both map back to v."""
    v = int(v)
    if v % 10**7 == 0:  # whole degrees (0, +-90, +-180) are exact floats: no offset needed,
        return f"{v // 10**7}.0"  # and none may push +-180 / +-90 out of range
    mag = abs(v) * 4 + 1  # |v| + 0.25 in quarter units, exact in integers
    whole, frac = divmod(mag * 25, 10**9)  # (|v| + 0.25) * 1e-7 with 9 decimals, exactly
    return f"{'-' if v < 0 else ''}{whole}.{frac:09d}"


def e7_float(v: int) -> float:
    """The value of ``e7_text(v)`` as a float (for JSON writers), without the text: that
    decimal is exactly (|v| * 100 + 25) / 1e9, an integer below 2**53 over an exact double,
    and IEEE division rounds the exact quotient as ``float()`` rounds the decimal, so the
    two are the same double (2 M random values checked once; tests/test_formats.py keeps
    40,000). 2.5x faster; a .plan of a 6,000-waypoint lap has 12,000 of them."""
    v = int(v)
    if v % 10**7 == 0:
        return float(v // 10**7)
    q = (abs(v) * 100 + 25) / 1e9
    return -q if v < 0 else q


def deg_text_to_e7(value: float) -> int:
    """Decimal degrees read from a file to degE7 (round half away from zero)."""
    return deg_to_e7(float(value))

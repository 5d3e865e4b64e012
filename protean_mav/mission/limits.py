"""Bounds on the work one mission may ask for, each with a default and a flag to raise it.

A mission file is small; what it asks for need not be: ``laps: 1e9`` or ``tau_s: 1e-9``
asks for billions of path points, a boundary of a million vertices for a 100 MB fence.
Every reader and the planner check these counts *before* the work (a count is cheap, the
work is not) and refuse with one line naming the file, the count, the limit and the flag:

    area.geojson: the plan needs 3,000,000,003 path points (3 per lap x 1,000,000,000
    laps); the limit is 1,000,000 (--limit-path-points N raises it)

========================  =========  ==============================================
limit                     default    what it bounds
========================  =========  ==============================================
``input_bytes``           16 MiB     a mission file read (GeoJSON, .plan, .waypoints, GIS)
``route_vertices``        10,000     vertices of the patrol route
``area_vertices``         10,000     vertices of the boundary, obstacles and danger zones
``path_points``           1,000,000  points the planner computes (laps x points per lap)
``items``                 10,000     mission items a plan writes (home included)
========================  =========  ==============================================

The defaults are far above any mission drawn by hand (the bundled campus patrol has 10
route vertices, 20 area vertices and about 270 items) and keep the worst case a few hundred MB
and a few seconds; ``items`` is also above what autopilots store on a flight controller
(PX4's navigator: 2,000, ``NUM_MISSIONS_SUPPORTED`` in src/modules/navigator/navigation.h),
while MAVLink itself allows 65,535. Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from ..errors import MissionInputError

__all__ = ["DEFAULT_LIMITS", "LimitError", "Limits"]


class LimitError(MissionInputError):
    """A mission asks for more than a limit allows (the message names the flag)."""


#: limit -> (the command-line flag that raises it, how a count of it is said)
FLAGS = {
    "input_bytes": ("--limit-input-mb", "bytes"),
    "route_vertices": ("--limit-route-vertices", "route vertices"),
    "area_vertices": ("--limit-area-vertices", "area vertices"),
    "path_points": ("--limit-path-points", "path points"),
    "items": ("--limit-items", "mission items"),
}

MIB = 2**20


@dataclass(frozen=True)
class Limits:
    input_bytes: int = 16 * MIB  # a .plan of 65,535 items is 11 MB
    route_vertices: int = 10_000
    area_vertices: int = 10_000
    path_points: int = 1_000_000
    items: int = 10_000

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise MissionInputError(f"{FLAGS[f.name][0]} must be a whole number >= 1, "
                                        f"got {v!r}")

    def check(self, name: str, count: int, where: str, detail: str = "") -> None:
        """Raise LimitError when ``count`` exceeds the limit ``name``.

        ``where`` names the file (and feature); ``detail`` says how the count arises."""
        limit = getattr(self, name)
        if count <= limit:
            return
        flag, unit = FLAGS[name]
        if name == "input_bytes":
            what = f"is {count / MIB:,.1f} MiB"
            bound = f"{limit / MIB:,.0f} MiB"
        elif name == "area_vertices":  # counted over the features read so far
            what = f"brings the {unit} to {count:,}"
            bound = f"{limit:,}"
        else:
            what = f"{'needs' if name in ('path_points', 'items') else 'has'} {count:,} {unit}"
            bound = f"{limit:,}"
        extra = f" ({detail})" if detail else ""
        raise LimitError(f"{where}: {what}{extra}; the limit is {bound} ({flag} N raises it)")


DEFAULT_LIMITS = Limits()

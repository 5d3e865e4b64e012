"""Read a planned mission back for upload: OUTDIR/mission.plan, a .plan or a .waypoints file.

``load_mission_source`` picks the reader by suffix (``qgc_plan`` or ``wpl``) and returns a
``MissionSource``: the mission items, the fence items and home, as the files hold them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import MissionInputError
from ..mission.items import MissionItem
from ..mission.layout import MissionLayout
from ..mission.limits import DEFAULT_LIMITS, Limits
from .qgc_plan import read_plan
from .wpl import read_waypoints


@dataclass(frozen=True)
class MissionSource:
    """What to upload, read from OUTDIR/mission.plan, a .plan or a .waypoints file."""

    path: str  # the file read
    outdir: str  # where start.json goes
    items: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    home_lonlat_alt: tuple[float, float, float] | None
    # The file says what the fence is, none included (a .plan's geoFence): the upload
    # makes the vehicle's fence this one. A .waypoints file says nothing about a fence.
    carries_fence: bool = True

    @property
    def layout(self) -> MissionLayout:
        """The files hold no home item (it is a line or a field of its own)."""
        return MissionLayout.plain(len(self.items), fence_items=len(self.fence))


def load_mission_source(path, limits: Limits = DEFAULT_LIMITS) -> MissionSource:
    """Read a planned mission; MissionInputError (one line) for anything wrong. Only the
    file size is held to ``limits``: a plan written with raised limits still uploads (the
    16-bit counts and the vehicle's capacity are checked by the upload)."""
    p = Path(path)
    if p.is_dir():
        for name in ("mission.plan", "mission.waypoints"):
            if (p / name).is_file():
                return load_mission_source(p / name, limits)
        found = sorted(q.name for q in p.iterdir() if q.suffix in (".plan", ".waypoints"))
        if len(found) == 1:
            return load_mission_source(p / found[0], limits)
        raise MissionInputError(
            f"{p}: no mission.plan or mission.waypoints in this folder"
            + (f" (found {', '.join(found)}; name one)" if found else
               " (run: protean-mav plan ... -o " + str(p) + ")")
        )
    try:
        limits.check("input_bytes", p.stat().st_size, str(p))
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionInputError(f"{p}: no such file or folder") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionInputError(f"{p}: cannot read ({exc.__class__.__name__})") from None
    home: MissionItem | tuple[float, float, float] | None
    if p.suffix == ".plan":
        items, fence, home = read_plan(text, source=str(p))
    elif p.suffix in (".waypoints", ".txt") or text.startswith("QGC WPL"):
        home, items = read_waypoints(text, source=str(p))
        fence = []
    else:
        raise MissionInputError(f"{p}: expected a .plan or .waypoints file")
    home_lla: tuple[float, float, float] | None = None
    if isinstance(home, MissionItem):
        home_lla = (home.lon_deg, home.lat_deg, float(home.z))
    elif home is not None:
        lon, lat, alt = (float(v) for v in home)
        home_lla = (lon, lat, alt)
    if not items:
        raise MissionInputError(f"{p}: the mission has no items")
    return MissionSource(str(p), str(p.parent), tuple(items), tuple(fence), home_lla,
                         carries_fence=p.suffix == ".plan")

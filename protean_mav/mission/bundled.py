"""The example missions shipped with protean-mav.

They live in the checkout's top-level ``missions/`` and ship inside the wheel as package
data ``protean_mav/missions`` (in the checkout that name is a symlink to ``../missions``;
pyproject.toml's package-data puts the files themselves into the wheel). They are read
with ``importlib.resources``, so ``evaluate``, ``figures`` and the README's examples work
from an installed package as from the checkout.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

from ..errors import MissionInputError

DIR_NAME = "missions"


def missions_dir() -> Path:
    """The directory of the bundled mission files (a real directory: pip installs wheels
    unpacked; a zipped install is not supported)."""
    d = Path(str(files("protean_mav") / DIR_NAME))
    if not d.is_dir():
        raise MissionInputError(f"the bundled missions are missing ({d}): reinstall protean-mav")
    return d


def names() -> list[str]:
    """The bundled missions' names (file names without ``.geojson``), sorted."""
    return sorted(p.stem for p in missions_dir().glob("*.geojson"))


def mission_path(name: str) -> Path:
    """The bundled mission ``name`` (``case1_octagon`` or ``case1_octagon.geojson``)."""
    stem = name[: -len(".geojson")] if name.endswith(".geojson") else name
    p = missions_dir() / f"{stem}.geojson"
    if not p.is_file():
        raise MissionInputError(
            f"no bundled mission {name!r}; bundled: {', '.join(names())}")
    return p


def resolve(path: str | os.PathLike) -> Path:
    """``path`` itself when it exists; otherwise, for ``missions/NAME.geojson`` naming a
    bundled mission (the README's examples, run outside the checkout), the bundled copy.
    Anything else is returned unchanged for the reader to report."""
    p = Path(path)
    if p.exists() or p.parent != Path(DIR_NAME) or p.suffix != ".geojson":
        return p
    q = missions_dir() / p.name
    return q if q.is_file() else p

"""What ``protean-mav plot`` draws, read from its inputs: a plan folder, a patrol.key, a
path.geojson or a track CSV (``formats.track_csv``), as a ``Scene`` in local metres.
Drawing it is ``plot.draw.plot_scene``'s job; this module only reads and projects.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import shape

from ..encryption import Unlock, is_sealed
from ..errors import MissionInputError
from ..formats.track_csv import header_has_positions, read_track
from ..mission.frame import LocalFrame
from ..planning.key import load_key
from ..planning.key_binding import planned_from_key


@dataclass
class Scene:
    """What ``protean-mav plot`` draws, in local metres (shapely polygons for areas)."""

    title: str
    frame: LocalFrame | None = None  # the LocalFrame used, when the input was lon/lat
    reference_xy: np.ndarray | None = None
    altered_xy: np.ndarray | None = None
    awg_xy: np.ndarray | None = None
    track_xy: np.ndarray | None = None
    danger: list | None = None
    obstacles: list | None = None
    boundary: object | None = None

    def kwargs(self) -> dict:
        return {"reference_xy": self.reference_xy, "altered_xy": self.altered_xy,
                "awg_xy": self.awg_xy, "track_xy": self.track_xy,
                "danger": self.danger or [], "obstacles": self.obstacles or [],
                "boundary": self.boundary}


def scene_from_planned(planned) -> Scene:
    """A PlannedMission (``planning.planned``) as a Scene in its own local frame."""
    local, plan = planned.local, planned.plan
    return Scene(
        title=(f"{local.name}\n{len(plan.path)} waypoints, {plan.laps} lap(s), "
               f"alpha {plan.alpha_m:g} m, {plan.speed_mps:.3f} m/s"),
        frame=planned.frame,
        reference_xy=np.asarray(local.route_xy, dtype=float),
        altered_xy=plan.path, awg_xy=plan.path[plan.is_awg],
        danger=[z.geometry for z in local.danger],
        obstacles=[o.geometry for o in local.obstacles],
        boundary=local.boundary.geometry if local.boundary is not None else None,
    )


def scene_from_key(path: str | Path, unlock: Unlock | None = None) -> Scene:
    """Re-plan the mission a key holds (what an ally does) and draw it."""
    return scene_from_planned(planned_from_key(load_key(path, unlock)))


def _project_geom(geom, frame):
    return shapely.transform(geom, lambda c: np.column_stack(frame.to_enu(c[:, 0], c[:, 1])))


def scene_from_path_geojson(path: str | Path, frame=None) -> Scene:
    """A ``path.geojson`` written by ``plan`` (roles reference / altered / waypoint / danger /
    obstacle / boundary), projected to metres around the centre of its route (or ``frame``)."""

    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MissionInputError(f"cannot read {p}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, ValueError):
        raise MissionInputError(f"{p} is not JSON") from None
    feats = doc.get("features") if isinstance(doc, dict) else None
    if not isinstance(feats, list):
        raise MissionInputError(f"{p} is not a GeoJSON FeatureCollection")
    by_role: dict[str, list] = {}
    wp_awg = []
    try:
        for f in feats:
            role = (f.get("properties") or {}).get("role")
            if role not in ("reference", "altered", "waypoint", "danger", "obstacle",
                            "boundary"):
                continue
            by_role.setdefault(role, []).append(shape(f["geometry"]))
            if role == "waypoint":
                wp_awg.append(bool(f["properties"].get("awg")))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise MissionInputError(f"{p}: a feature is not valid GeoJSON ({exc})") from None
    if not by_role.get("reference") and not by_role.get("altered"):
        raise MissionInputError(
            f"{p} has no 'reference' or 'altered' path: not a path.geojson from `protean-mav "
            "plan` (a mission file is planned first: protean-mav plan FILE -o DIR)")
    lines = by_role.get("reference", []) + by_role.get("altered", [])
    if frame is None:
        lon0, lat0, lon1, lat1 = np.array([g.bounds for g in lines]).T
        frame = LocalFrame(0.5 * (lon0.min() + lon1.max()), 0.5 * (lat0.min() + lat1.max()))

    def xy(g) -> np.ndarray:
        c = np.asarray(g.coords, dtype=float)[:, :2]
        e, n = frame.to_enu(c[:, 0], c[:, 1])
        return np.column_stack([e, n])

    ref = xy(by_role["reference"][0]) if by_role.get("reference") else None
    alt = xy(by_role["altered"][0]) if by_role.get("altered") else None
    awg = None
    if by_role.get("waypoint"):
        pts = np.array([g.coords[0][:2] for g in by_role["waypoint"]], dtype=float)
        sel = np.asarray(wp_awg, dtype=bool)
        e, n = frame.to_enu(pts[sel, 0], pts[sel, 1])
        awg = np.column_stack([e, n])
    bnd = by_role.get("boundary")
    name = next((f.get("properties", {}).get("name") for f in feats
                 if isinstance(f, dict) and (f.get("properties") or {}).get("role") == "altered"),
                None) or p.stem
    return Scene(
        title=f"{name}\n{0 if alt is None else len(alt)} waypoints ({p.name})",
        frame=frame, reference_xy=ref, altered_xy=alt, awg_xy=awg,
        danger=[_project_geom(g, frame) for g in by_role.get("danger", [])],
        obstacles=[_project_geom(g, frame) for g in by_role.get("obstacle", [])],
        boundary=_project_geom(bnd[0], frame) if bnd else None,
    )


def read_track_xy(path: str | Path, frame: LocalFrame | None = None
                  ) -> tuple[np.ndarray | None, np.ndarray, LocalFrame | None]:
    """A track CSV (``formats.track_csv``, either layout) in local metres: (t_s or None, xy,
    frame). Lat/lon are projected with ``frame`` (default: around the track's centre); x/y
    columns are taken as local metres already (frame stays as given)."""
    table = read_track(path)
    if table.xy is not None:
        return table.t_s, table.xy, frame
    assert table.lonlat is not None
    ll = table.lonlat
    if frame is None:
        frame = LocalFrame(0.5 * (ll[:, 0].min() + ll[:, 0].max()),
                           0.5 * (ll[:, 1].min() + ll[:, 1].max()))
    e, n = frame.to_enu(ll[:, 0], ll[:, 1])
    return table.t_s, np.column_stack([e, n]), frame


def _sniff(path: Path) -> str:
    """'plan-dir', 'key', 'geojson' or 'track' from what the file is, not only its name."""
    if path.is_dir():
        return "plan-dir"
    if not path.exists():
        raise MissionInputError(f"{path} does not exist")
    try:
        with path.open("rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise MissionInputError(f"cannot read {path}: {exc.strerror or exc}") from None
    if is_sealed(head):
        return "key"  # a key encrypted with age
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff \t\r\n")
    if b"\0" in head or not text:
        raise MissionInputError(f"{path} is {'empty' if not text else 'binary'}: want a plan "
                                "folder, patrol.key, path.geojson or a track CSV")
    if text.startswith("{"):
        return "key" if '"protean-mav-key"' in head.decode("utf-8", "replace") else "geojson"
    if header_has_positions(text.splitlines()[0]):
        return "track"
    raise MissionInputError(f"cannot tell what {path} is: want a plan folder, patrol.key, "
                            "path.geojson or a track CSV with a header line")


def load_scene(path: str | Path, unlock: Unlock | None = None) -> Scene:
    """The Scene of a plan folder, a key (opened with ``unlock`` when encrypted), a
    path.geojson or a track CSV."""
    p = Path(path)
    kind = _sniff(p)
    if kind == "plan-dir":
        if (p / "patrol.key").is_file():
            return scene_from_key(p / "patrol.key", unlock)
        if (p / "path.geojson").is_file():
            return scene_from_path_geojson(p / "path.geojson")
        raise MissionInputError(f"{p} holds neither patrol.key nor path.geojson: not an "
                                "output folder of `protean-mav plan`")
    if kind == "key":
        return scene_from_key(p, unlock)
    if kind == "geojson":
        return scene_from_path_geojson(p)
    t, xy, frame = read_track_xy(p)
    return Scene(title=_track_title(p, t, xy), frame=frame, track_xy=xy)


def _track_title(p: Path, t, xy) -> str:
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
    dur = "" if t is None or not np.isfinite(t).any() else \
        f", {np.nanmax(t) - np.nanmin(t):.1f} s"
    return f"track {p.name}: {len(xy)} samples, {length:.1f} m{dur}"


def track_over_plan(track_path: str | Path, plan_path: str | Path,
                    unlock: Unlock | None = None) -> Scene:
    """A flown track drawn over the plan it flew: lat/lon tracks are projected into the
    plan's frame; x/y tracks are taken to be in that frame already."""
    scene = load_scene(plan_path, unlock)
    if scene.track_xy is not None:
        raise MissionInputError(f"{plan_path} is a track, not a plan")
    p = Path(track_path)
    if _sniff(p) != "track":
        raise MissionInputError(f"{p} is not a track CSV")
    t, xy, _ = read_track_xy(p, scene.frame)
    scene.track_xy = xy
    scene.title = scene.title + "\n" + _track_title(p, t, xy)
    return scene



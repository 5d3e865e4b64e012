"""Known obstacles and the boundary (paper Sec. 4 end, Sec. 5.2), with shapely.

Only additional (AWG) waypoints are ever dropped; reference waypoints are the mission. The
rules:
1. obstacles are grown by a safety buffer; the reference route must not cut a grown
   obstacle nor leave the boundary (shrunk by the same buffer) - a clear error names it;
2. additional waypoints inside a grown obstacle or outside the shrunk boundary are dropped;
3. then, while some leg of the path still cuts a grown obstacle or leaves the boundary, one
   additional endpoint of each such leg is dropped. This terminates: with every additional
   waypoint gone the path is the reference route, which rule 1 checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString

from ..errors import InfeasibleMissionError


@dataclass(frozen=True)
class SafetyFilter:
    names: tuple[str, ...]  # obstacle names, for messages
    grown: tuple  # shapely polygons, obstacles grown by the buffer
    inside: object | None  # shapely polygon every point/leg must lie in, or None
    buffer_m: float

    @classmethod
    def build(cls, obstacles, boundary, buffer_m: float) -> SafetyFilter:
        names, grown = [], []
        for k, ob in enumerate(obstacles or ()):
            if isinstance(ob, tuple):
                name, geom, known = ob[0], ob[1], True
            else:
                name, geom, known = ob.name, ob.geometry, getattr(ob, "known", True)
            if not known:
                continue  # unknown obstacles are discovered by the vehicle's sensor
            names.append(name or f"obstacle #{k + 1}")
            grown.append(geom.buffer(buffer_m) if buffer_m > 0 else geom)
        inside = None
        if boundary is not None:
            geom = getattr(boundary, "geometry", boundary)
            inside = geom.buffer(-buffer_m) if buffer_m > 0 else geom
        return cls(tuple(names), tuple(grown), inside, float(buffer_m))

    @property
    def active(self) -> bool:
        return bool(self.grown) or self.inside is not None

    def check_reference(self, ref: np.ndarray) -> None:
        """Rule 1: the user's route itself must be clear."""
        if not self.active:
            return

        if self.inside is not None:
            out = ~shapely.contains_xy(self.inside, ref[:, 0], ref[:, 1])
            if np.any(out):
                k = int(np.argmax(out))
                raise InfeasibleMissionError(
                    f"route point {k + 1} lies outside the boundary (or within the "
                    f"{self.buffer_m:g} m safety buffer of its edge)"
                )
        bad = self._bad_segments(ref)
        if bad.size:
            leg = int(bad[0])
            who = self._blocker(ref[leg], ref[leg + 1])
            raise InfeasibleMissionError(
                f"route leg {leg + 1} (points {leg + 1}-{leg + 2}) {who}; move the route or "
                "the obstacle"
            )

    def _blocker(self, a, b) -> str:

        seg = LineString([a, b])
        for name, g in zip(self.names, self.grown):
            if _cuts(seg, g):
                return f"crosses obstacle '{name}' (grown by the {self.buffer_m:g} m safety buffer)"
        return "leaves the boundary"

    def _bad_segments(self, path: np.ndarray) -> np.ndarray:
        """Indices k of legs path[k] -> path[k+1] that cut an obstacle or leave the boundary."""

        if len(path) < 2:
            return np.empty(0, dtype=np.int64)
        coords = np.stack([path[:-1], path[1:]], axis=1)
        segs = shapely.linestrings(coords)
        bad = np.zeros(len(segs), dtype=bool)
        if self.grown:
            tree = shapely.STRtree(list(self.grown))
            seg_idx, poly_idx = tree.query(segs, predicate="intersects")
            if seg_idx.size:
                touching = shapely.touches(segs[seg_idx], np.asarray(self.grown)[poly_idx])
                bad[seg_idx[~touching]] = True
        if self.inside is not None:
            bad |= ~shapely.covers(self.inside, segs)
        return np.flatnonzero(bad)

    def filter(self, path: np.ndarray, is_additional: np.ndarray):
        """Rules 2-3. Returns (keep mask, dropped for obstacles, dropped for the boundary)."""
        keep = np.ones(len(path), dtype=bool)
        if not self.active:
            return keep, 0, 0

        n_obst = n_bound = 0
        if self.grown:
            in_obst = np.zeros(len(path), dtype=bool)
            for g in self.grown:
                in_obst |= shapely.contains_xy(g, path[:, 0], path[:, 1])
            drop = in_obst & is_additional
            n_obst += int(drop.sum())
            keep &= ~drop
        if self.inside is not None:
            outside = ~shapely.contains_xy(self.inside, path[:, 0], path[:, 1])
            drop = outside & is_additional & keep
            n_bound += int(drop.sum())
            keep &= ~drop
        while True:
            idx = np.flatnonzero(keep)
            bad = self._bad_segments(path[idx])
            if bad.size == 0:
                break
            for k in bad:
                a, b = idx[k], idx[k + 1]
                # Drop the additional endpoint; when both are, the later one (the earlier
                # already has a clear leg behind it).
                victim = b if is_additional[b] else a
                if not is_additional[victim]:  # pragma: no cover - excluded by rule 1
                    raise AssertionError("a reference leg cuts an obstacle after rule 1")
                if keep[victim]:
                    keep[victim] = False
                    n_obst += 1
        return keep, n_obst, n_bound


def _cuts(seg, poly) -> bool:
    return seg.intersects(poly) and not seg.touches(poly)

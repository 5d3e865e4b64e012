"""From planned positions (WGS84) to MAVLink mission items.

The list built here is exactly what the autopilot should store, and the mission files
(.plan, .waypoints) are written from it. Item shapes:

* rover:  DO_CHANGE_SPEED, then one NAV_WAYPOINT per planned position;
* with keyed timing (key-format version 5) a DO_CHANGE_SPEED also stands right before each
  waypoint whose segment (from the waypoint before it) is flown at another speed than the
  segment before: the follower runs it when it reaches it, between the two waypoints;
* copter: NAV_TAKEOFF (at home, to the patrol altitude), DO_CHANGE_SPEED, the waypoints,
  NAV_RETURN_TO_LAUNCH.

Positions use MAV_FRAME_GLOBAL_RELATIVE_ALT (3, altitude relative to home) unless the caller
asks for another altitude reference. MISSION_ITEM_INT carries x/y of every global frame as
int32 degE7, frame 3 included; frame 3 is also the frame QGroundControl and Mission Planner
edit as "relative" (frame 6 is shown raw or blank), and ArduPilot reports frame 6 back as 3
anyway (docs/formats.md). Commands without a position use MAV_FRAME_MISSION. The home item
(ArduPilot's item 0) is separate: ``protean_mav.mission.items.home_item``.

Yaw (param4 of NAV_WAYPOINT / NAV_TAKEOFF) is 0, not NaN: ArduPilot's AP_Mission keeps only
param1 of these commands on Rover and Copter, so the value never reaches the vehicle, and a
NaN becomes a null in a .plan that Mission Planner reads as 0 anyway.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import InfeasibleMissionError, MissionInputError
from .items import MAX_PLAN_ITEMS, MissionItem, deg_to_e7, fence_items_e7, lon_to_e7
from .layout import MissionLayout
from .mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
)
from .spec import VEHICLES

#: MAVLink mission sequence numbers are uint16; ArduPilot also keeps item 0 for home.
MAX_MISSION_ITEMS = MAX_PLAN_ITEMS

#: DO_CHANGE_SPEED param1: speed type 1 = ground speed.
SPEED_TYPE_GROUND = 1.0


def _finite_pos(name: str, v: float) -> float:
    v = float(v)
    if not math.isfinite(v) or v <= 0:
        raise MissionInputError(f"{name} must be a positive finite number, got {v!r}")
    return v


def _lonlat_array(points, what: str) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what} must be a (K, 2) array of [lon, lat], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MissionInputError(f"{what} contain a non-finite coordinate")
    if np.any(np.abs(arr[:, 1]) > 90.0):
        raise MissionInputError(f"{what} contain a latitude outside [-90, 90]")
    return arr


def patrol_layout(vehicle: str, waypoints: int, fence_items: int = 0,
                  speed_before: Sequence[int] = ()) -> MissionLayout:
    """Where the items ``build_mission_items`` makes sit (no home item: ``stored`` adds it);
    ``speed_before``: the waypoints with a speed change right before them (keyed timing)."""
    copter = vehicle == "copter"
    first = 2 if copter else 1  # (NAV_TAKEOFF,) DO_CHANGE_SPEED
    n = first + waypoints + len(speed_before)
    return MissionLayout(items=n + (1 if copter else 0),
                         takeoff=0 if copter else None, speed=first - 1, first_waypoint=first,
                         waypoints=waypoints, rtl=n if copter else None,
                         fence_items=fence_items, speed_before=tuple(int(k) for k in speed_before))


def build_mission_items(
    waypoints_lonlat,
    *,
    altitude_m: float,
    vehicle: str,
    speed_mps: float,
    acceptance_radius_m: float,
    home_lonlat: Sequence[float],
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT,
    speed_changes: Sequence[tuple[int, float]] = (),
) -> list[MissionItem]:
    """Mission items (no home item) for the planned positions, sequence numbers from 0.

    ``frame`` is the altitude reference of every positioned item (relative to home unless a
    mission asks for another). ``speed_changes``: (waypoint index k > 0, speed m/s), k
    ascending: a DO_CHANGE_SPEED right before waypoint k (keyed timing)."""
    if vehicle not in VEHICLES:
        raise MissionInputError(f"vehicle must be one of {', '.join(VEHICLES)}, got {vehicle!r}")
    wps = _lonlat_array(waypoints_lonlat, "waypoints")
    if len(wps) == 0:
        raise InfeasibleMissionError("the plan has no waypoints")
    speed = _finite_pos("speed_mps", speed_mps)
    accept = _finite_pos("acceptance_radius_m", acceptance_radius_m)
    alt = float(altitude_m)
    if not math.isfinite(alt) or alt < 0:
        raise MissionInputError(f"altitude_m must be a finite number >= 0, got {altitude_m!r}")
    if vehicle == "copter" and alt <= 0:
        raise MissionInputError("a copter patrol needs altitude_m > 0 (take-off altitude)")
    (home,) = _lonlat_array([home_lonlat], "home")

    changes = [(int(k), _finite_pos("a keyed speed", v)) for k, v in speed_changes]
    before = [k for k, _ in changes]
    if before != sorted(set(before)) or any(not 0 < k < len(wps) for k in before):
        raise ValueError("speed changes must stand before distinct waypoints 1..K-1, ascending")
    layout = patrol_layout(vehicle, len(wps), speed_before=before)
    total = layout.stored(home_is_item0=True).items  # with the home item ArduPilot keeps
    if total > MAX_MISSION_ITEMS:
        raise InfeasibleMissionError(
            f"the mission needs {total} items; MAVLink allows at most {MAX_MISSION_ITEMS} - "
            "shorten the route, fly fewer laps per upload, or raise tau_s"
        )

    items: list[MissionItem] = []

    def add(**kw) -> None:
        items.append(MissionItem(seq=len(items), **kw))

    if layout.takeoff is not None:
        add(frame=frame, command=MAV_CMD_NAV_TAKEOFF,
            param1=0.0, param2=0.0, param3=0.0, param4=0.0,
            x=deg_to_e7(home[1]), y=lon_to_e7(home[0]), z=alt)
    add(frame=MAV_FRAME_MISSION, command=MAV_CMD_DO_CHANGE_SPEED,
        param1=SPEED_TYPE_GROUND, param2=speed, param3=-1.0, param4=0.0)
    lat_e7 = _deg_to_e7_array(wps[:, 1])
    lon_e7 = _deg_to_e7_array(((wps[:, 0] + 180.0) % 360.0) - 180.0)
    first = len(items)
    assert first == layout.first_waypoint
    if not changes:
        items.extend(
            MissionItem(first + k, frame, MAV_CMD_NAV_WAYPOINT, 0, 1,
                        0.0, accept, 0.0, 0.0, x, y, alt)
            for k, (x, y) in enumerate(zip(lat_e7.tolist(), lon_e7.tolist()))
        )
    else:  # keyed timing: the waypoints with their speed items between them
        speed_at = dict(changes)
        for k, (x, y) in enumerate(zip(lat_e7.tolist(), lon_e7.tolist())):
            if k in speed_at:
                add(frame=MAV_FRAME_MISSION, command=MAV_CMD_DO_CHANGE_SPEED,
                    param1=SPEED_TYPE_GROUND, param2=speed_at[k], param3=-1.0, param4=0.0)
            items.append(MissionItem(len(items), frame, MAV_CMD_NAV_WAYPOINT, 0, 1,
                                     0.0, accept, 0.0, 0.0, x, y, alt))
        assert len(items) == first + len(wps) + len(changes)
    if layout.rtl is not None:
        add(frame=MAV_FRAME_MISSION, command=MAV_CMD_NAV_RETURN_TO_LAUNCH)
    return items


def _deg_to_e7_array(deg: np.ndarray) -> np.ndarray:
    """``deg_to_e7`` element-wise, bit for bit (same float64 product, round half away from 0)."""
    v = np.asarray(deg, dtype=np.float64) * 1e7
    return np.where(v >= 0, np.floor(v + 0.5), -np.floor(-v + 0.5)).astype(np.int64)


def _ring_vertices(ring, what: str) -> list[tuple[float, float]]:
    """A ring's vertices as (lon, lat), without the closing repeat; at least 3."""
    if hasattr(ring, "exterior"):  # a shapely Polygon: its exterior ring
        ring = list(ring.exterior.coords)
    pts = [tuple(float(v) for v in p[:2]) for p in ring]
    arr = _lonlat_array(pts, what) if pts else np.zeros((0, 2))
    verts = [(float(a), float(b)) for a, b in arr]
    if len(verts) > 1 and verts[0] == verts[-1]:
        verts = verts[:-1]
    if len(verts) < 3:
        raise MissionInputError(f"{what} has {len(verts)} vertices; a fence polygon needs 3")
    return verts


def build_fence_items(boundary_lonlat, obstacles_lonlat: Sequence) -> list[MissionItem]:
    """Geofence items: the boundary as an inclusion polygon, each obstacle as an exclusion.

    Rings are sequences of (lon, lat) (a closing repeat is dropped) or shapely Polygons (their
    exterior is used). ``param1`` of every vertex is the vertex count of its polygon.
    """
    polys: list[tuple[bool, list[tuple[int, int]]]] = []
    if boundary_lonlat is not None:
        verts = _ring_vertices(boundary_lonlat, "boundary")
        polys.append((True, [(deg_to_e7(lat), lon_to_e7(lon)) for lon, lat in verts]))
    for k, ring in enumerate(obstacles_lonlat, start=1):
        verts = _ring_vertices(ring, f"obstacle #{k}")
        polys.append((False, [(deg_to_e7(lat), lon_to_e7(lon)) for lon, lat in verts]))
    return fence_items_e7(polys)

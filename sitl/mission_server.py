"""The SITL's mission protocol: a thin driver of ``mission_protocol.server.MissionServer``.

The protocol itself (uploads item by item, re-requests, ACK codes, downloads, clearing, the
lost-final-ACK repeats) is the shared state machine; this room adds what is this vehicle's:

* which items it flies (``check_item``: ArduPilot's frames and commands per plan type),
* what a new mission does (AUTO restarts from item 1, MISSION_CURRENT is announced),
* ArduPilot's "guided goto" (MISSION_ITEM with current=2, only when armed),
* the re-request timer's floor: 0.1 s plus the configured link latency both ways and a
  request's air time at the configured baud, so the vehicle does not ask again for an
  item that is still on its way (a ground station charges every re-send against its
  budget: MAVSDK sends one item at most 5 times).
"""

from __future__ import annotations

from protean_mav.mavlink.mission_protocol.constants import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_INVALID,
    MAV_MISSION_INVALID_PARAM1,
    MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME,
)
from protean_mav.mavlink.mission_protocol.server import MissionServer
from protean_mav.mavlink.mission_protocol.timer import RoundTripTimer
from protean_mav.mission.items import MissionItem
from protean_mav.mission.mavlink_enums import (
    FENCE_COMMANDS,
    GLOBAL_FRAMES,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_RALLY_POINT,
    MAV_FRAME_MISSION,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    xy_is_latlon,
)

UPLOAD_RETRY_MIN_S = 0.1
UPLOAD_RETRY_MAX_S = 0.4

#: Fence items whose param1 is their polygon's vertex count.
POLYGON_VERTEX_COMMANDS = (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                           MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)

#: Frames the vehicle flies: the global ones (TERRAIN: flat ground here, so like relative
#: altitude) and MISSION (no position).
MISSION_FRAMES = GLOBAL_FRAMES | {MAV_FRAME_MISSION}


def check_item(item: MissionItem, mission_type: int) -> int:
    """MAV_MISSION_ACCEPTED or the error code for an item of a plan of ``mission_type``."""
    if mission_type == MAV_MISSION_TYPE_MISSION:
        if item.frame not in MISSION_FRAMES:
            return MAV_MISSION_UNSUPPORTED_FRAME
        if item.command in FENCE_COMMANDS or item.command == MAV_CMD_NAV_RALLY_POINT:
            return MAV_MISSION_UNSUPPORTED
    else:
        if item.frame not in GLOBAL_FRAMES:
            return MAV_MISSION_UNSUPPORTED_FRAME
        if mission_type == MAV_MISSION_TYPE_FENCE:
            if item.command not in FENCE_COMMANDS:
                return MAV_MISSION_UNSUPPORTED
            # ArduPilot keeps a polygon's vertex count in a uint8 and refuses param1 outside
            # 0..255 (MissionItemProtocol_Fence.cpp, convert_MISSION_ITEM_INT_to_AC_Poly-
            # FenceItem); the whole fence upload then fails, the old fence stays
            if item.command in POLYGON_VERTEX_COMMANDS and not 0 <= item.param1 <= 255:
                return MAV_MISSION_INVALID_PARAM1
        elif item.command != MAV_CMD_NAV_RALLY_POINT:
            return MAV_MISSION_UNSUPPORTED
    if xy_is_latlon(item.frame, item.command) and not (
            abs(item.x) <= 900_000_000 and abs(item.y) <= 1_800_000_000):
        return MAV_MISSION_INVALID
    return MAV_MISSION_ACCEPTED


def retry_timer(latency_ms: float, baud: int) -> RoundTripTimer:
    """The vehicle's re-request timer: 3x the measured round trip (one sample; RFC 6298
    after), between the floor above and max(0.4 s, floor), never backing off."""
    floor = UPLOAD_RETRY_MIN_S + 2.0 * latency_ms / 1000.0 + (300.0 / baud * 10 if baud else 0.0)
    return RoundTripTimer(floor_s=floor, ceiling_s=max(UPLOAD_RETRY_MAX_S, floor),
                          initial_s=floor, backoff_after=None)


class MissionRoom:
    """Owns ``missions`` (the MissionServer) and ``store`` (its plans).

    One part of ``SitlVehicle`` (sitl/vehicle.py assembles the rooms).
    """

    def _init_missions(self) -> None:
        c = self.cfg
        self.missions = MissionServer(
            (c.sysid, c.compid), capacity=c.capacity, timer=retry_timer(c.latency_ms, c.baud),
            check_item=check_item, on_replaced=self._plan_replaced,
            on_guided_item=self._guided_item)
        self.store = self.missions.store

    def _mission_message(self, msg, now: float) -> None:
        for m in self.missions.feed(msg, now):
            self.mav.send(m)

    def _mission_poll(self, now: float) -> None:
        for m in self.missions.poll(now):
            self.mav.send(m)

    def _replace_plan(self, mtype: int, items) -> None:
        self.missions.replace(mtype, items)

    def _plan_replaced(self, mtype: int, items) -> None:
        if mtype == MAV_MISSION_TYPE_MISSION:
            self.follower = None
            self.mission_current = 0
            self.mission_state = 2 if len(items) > 1 else 1
            if self.mode_names.get(self.custom_mode) == "AUTO":
                self._enter_mode(self.custom_mode)
            self._send_mission_current()

    def _guided_item(self, item: MissionItem) -> bool:
        """ArduPilot's "guided mode goto": a MISSION_ITEM(_INT) with current=2."""
        ok = self.armed and item.frame in GLOBAL_FRAMES
        if ok:
            self._goto_items([item])
        return ok

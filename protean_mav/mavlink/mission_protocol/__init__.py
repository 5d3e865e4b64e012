"""The MAVLink mission protocol, written once and sans-IO (no sockets, no clock).

- ``constants``: the protocol's own numbers (MAV_MISSION_RESULT) and a sentence for each;
  the commands, frames, mission types and the frame rule (which items carry lat/lon in
  x/y) are the model's, ``protean_mav.mission.mavlink_enums``.
- ``codec``: MISSION_ITEM / MISSION_ITEM_INT messages <-> ``protean_mav.mission.items.MissionItem``
  and the other mission messages.
- ``timer``: the one round-trip timer both sides use to decide when to ask again.
- ``client``: the ground station's state machines (upload, partial write, download, clear).
- ``server``: the vehicle's state machine (receive uploads, serve downloads, clear).

Every state machine is driven the same way: ``feed(message, now)`` and ``poll(now)`` return
the messages to send; the caller owns the socket and the clock. The uploader
(``protean_mav.mavlink.mission_client``) and the SITL (``protean_mav.sitl.mission``) are two thin
drivers around them, and tests drive them with a fake clock (tests/test_mission_protocol.py).
"""

"""MAVLink FTP (the FTP microservice of the MAVLink guide) as sans-IO state machines.

``protocol``: the 251-byte payload of FILE_TRANSFER_PROTOCOL, opcodes and NAK codes.
``client``: a ground station's client (read and write files, truncate, reset sessions).
``server``: a vehicle's server over a small file-system interface.
``mission_dat``: ArduPilot's ``@MISSION/mission.dat`` (also fence, rally) file codec.

None of them touches a socket or a clock: drivers feed payloads with ``now`` and send
what comes back (see ``protean_mav.mavlink.ftp_transfer`` and ``protean_mav.sitl.ftp``).
"""

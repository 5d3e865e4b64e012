"""What a service is handed to talk to the ground station, instead of the whole vehicle.

``Send`` puts one MAVLink message on the vehicle's link (signed, through the link's faults);
``ForMe`` says whether a message is addressed to this vehicle; ``Now`` reads the wall clock
the protocol timers run on (the loop's ``time.monotonic()`` of this pass).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mavlink.mission_protocol.codec import statustext_message

Send = Callable[[Any], None]
ForMe = Callable[[Any], bool]
Now = Callable[[], float]

SEVERITY_WARNING = M.MAV_SEVERITY_WARNING
SEVERITY_INFO = M.MAV_SEVERITY_INFO


def say(send: Send, severity: int, text: str) -> None:
    """A STATUSTEXT, as ArduPilot reports what it did."""
    send(statustext_message(severity, text))

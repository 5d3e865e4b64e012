"""User-facing errors.

Anything a user can cause (bad file, impossible speed, unreachable autopilot) is raised as a
``ProteanError``; the CLI prints its message as one line on stderr and exits non-zero.
"""


class ProteanError(Exception):
    """An error caused by the user's input or environment, with a one-line message."""

    exit_code = 2


class MissionInputError(ProteanError):
    """The mission file (GeoJSON) or its parameters are invalid."""


class InfeasibleMissionError(ProteanError):
    """The mission cannot be flown as asked (speed, obstacles, boundary)."""


class KeyDoesNotFitError(InfeasibleMissionError):
    """The mission's alpha satisfies eq. (8) for the long-run alpha_max of Sec. 4, but this
    key's own laps happen to be longer than average and need more speed than the vehicle
    has, or its zig-zag's waypoints lie too close for the acceptance radius: another key
    fits (``planning.plan_mission.plan_new_key`` draws one)."""


class KeyFileError(ProteanError):
    """The mission key is unreadable, malformed, or belongs to another mission."""


class LinkError(ProteanError):
    """The MAVLink peer did not answer, refused, or the link dropped."""

    exit_code = 3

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


class OutputError(ProteanError):
    """An output file cannot be written (no permission, a file where a folder should be,
    a full disk); nothing was written. ``path`` and ``reason`` for callers that say it
    their own way."""

    def __init__(self, path, reason: str):
        self.path, self.reason = path, reason
        super().__init__(f"cannot write {path}: {reason}")


#: The longest a value quoted in an error message may be (a message stays one sane line).
CLIP_CHARS = 60


def clip(value, limit: int = CLIP_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters (head ... tail), for quoting user input."""
    text = repr(value)
    if len(text) <= limit:
        return text
    keep = max(8, limit - 20)
    return f"{text[:keep]}...{text[-12:]} ({len(text)} characters)"


#: The longest error line the command line prints.
MAX_MESSAGE_CHARS = 600


def one_line(message: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """An error message as one line of at most ``limit`` characters: the safety net behind
    every message (whatever a library or the input put into it)."""
    text = " ".join(str(message).split())
    if len(text) <= limit:
        return text
    return text[: limit - 40] + f" ... [{len(text) - limit + 40} more characters]"

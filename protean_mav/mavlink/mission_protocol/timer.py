"""The one round-trip timer of the mission protocol: when to ask again.

Both sides wait for an answer, then ask again: the ground station re-sends MISSION_COUNT
or the item last asked for, the vehicle re-requests the item it waits for. How long to
wait comes from the measured round trip (RFC 6298: SRTT + max(G, 4 RTTVAR); with one
sample that is 3x the round trip), clamped between a floor and a ceiling. Karn's rule is the caller's:
only an answer to a first send is a sample. Unlike TCP, a radio's losses are not congestion,
so a back-off never carries over to the next step: each step starts again from the measured
round trip (``new_step``), or from twice the timeout that fired when that step's answer
could not be timed (``unsampled``), until a clean sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: RFC 6298's G (2.4), as a share of SRTT. A radio's round trips cluster at the unqueued
#: time, so RTTVAR decays to a millisecond or two, while an answer that waits behind a
#: telemetry burst (194 bytes, 34 ms at 57,600 baud) comes 20-30 % later: at SRTT + 4 RTTVAR
#: alone 42 of 300 items of a one-at-a-time read-back were asked twice, each answered twice.
MARGIN = 0.5


@dataclass
class RoundTripTimer:
    """Retransmission timeout from measured round trips.

    ``backoff_after``: silences in a row tolerated at the same timeout before it doubles
    (random radio loss, then a vehicle that is slow rather than lossy); None never backs off
    (the vehicle side: a ground station counts every re-request against its own budget).
    """

    floor_s: float
    ceiling_s: float
    initial_s: float
    backoff_after: int | None = 2
    srtt_s: float | None = None
    rttvar_s: float = 0.0
    rto_s: float = field(init=False)
    _silences: int = field(init=False, default=0)
    _carry_s: float = field(init=False, default=0.0)  # see unsampled

    def __post_init__(self) -> None:
        self.rto_s = self.base_s()

    def base_s(self) -> float:
        """Timeout of a new step: from the measured round trip, or the initial guess."""
        if self.srtt_s is None:
            guess = self.initial_s
        else:
            guess = self.srtt_s + max(MARGIN * self.srtt_s, 4 * self.rttvar_s)
        return min(self.ceiling_s, max(self.floor_s, guess, self._carry_s))

    def sample(self, rtt_s: float) -> None:
        """A measured round trip (answer to a first send); also starts a new step."""
        if self.srtt_s is None:
            self.srtt_s, self.rttvar_s = rtt_s, rtt_s / 2
        else:
            self.rttvar_s = 0.75 * self.rttvar_s + 0.25 * abs(self.srtt_s - rtt_s)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt_s
        self._carry_s = 0.0
        self.new_step()

    def unsampled(self) -> None:
        """A step ended by an answer that cannot be timed (it came after a re-send: Karn's
        rule). Karn's algorithm's other half (RFC 6298, 5.7): keep a longer timeout, here
        twice the one that fired, into the next steps until a clean sample arrives. Without
        it a timeout just under the round trip (measured on an upload, then used for a
        download whose answers are larger) fires on every item, every answer then comes
        after a re-send, and no sample ever corrects it: 163 re-sends in a 300-item
        read-back through a 57,600-baud radio, each item sent twice."""
        self._carry_s = min(self.ceiling_s, max(self._carry_s, 2 * self.rto_s))

    def new_step(self) -> None:
        self.rto_s = self.base_s()
        self._silences = 0

    def backoff(self) -> None:
        """After a silence: keep the timeout ``backoff_after`` times, then double it."""
        self._silences += 1
        if self.backoff_after is not None and self._silences > self.backoff_after:
            self.rto_s = min(self.ceiling_s, self.rto_s * 2)

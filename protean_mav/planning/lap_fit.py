"""Whether an endless patrol's laps fit their t_max, and the sentences that say when one
does not (docs/patrol.md, "A lap that does not fit its t_max").

Lap L is due from L t_max to (L + 1) t_max. Its speed is searched so that the vehicle's
kinematics fly it in t_max (``lap_flight.LapFlight.solve``); when no speed within the
vehicle's limits does (its top speed reached, or a copter stopping at every sharp turn of
the zig-zag, whose lap time then no speed brings down), the lap's last waypoint is due
after (L + 1) t_max: it *overruns*. ``planning.endless`` then starts lap L + 1 when lap L
ends and flies it faster, to end on time (``carry_s``; key-format version 6: a version 4
key, made before, starts lap L + 1 at its t_max all the same, its laps overlapping);
`plan --endless` refuses a new key whose checked laps overrun; `patrol`, `replay`,
`watch`, `serve` and `keep-time` say so once per lap (``LapFitNotes``).

Pure: no I/O, nothing heavier than the laps' own fields (the replay's cached path imports
this module: no planner, no solver).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

#: A lap overruns when its last waypoint is due more than this after its t_max. Below it
#: the laps' own float32 speeds leave their ends (a lap's flight time can jump by ~2.8 s
#: between adjacent float32 speeds: docs/patrol.md), and the time-keeper's law takes it
#: out on the next legs; the timetable is left as it is there (keys planned before keep
#: their bits).
OVERRUN_TOLERANCE_S = 0.5
#: A lap flown alone (from L t_max) that ends within this of its t_max is proved to fit
#: (``proves_fit``): its speed search keeps its closest flight, so the lap ends at least as
#: close, under OVERRUN_TOLERANCE_S: no carry. A hundredth of a second under the tolerance:
#: its end is counted from L t_max, whose rounding grows with L (still under 1e-3 s at L
#: t_max = 2^43 s).
FIT_PROOF_S = OVERRUN_TOLERANCE_S - 0.01
#: What every note ends with.
_ADVICE = ("plan a new key with fewer or gentler zig-zags (`plan --endless` says how; "
           "docs/patrol.md)")


def overrun_s(lap, period_s: float) -> float:
    """How long after its t_max lap ``lap`` (an ``endless_laps.Lap``) ends (negative:
    before)."""
    return float(lap.end_s) - (lap.lap + 1) * float(period_s)


def late_start_s(lap, period_s: float) -> float:
    """How long after L t_max lap L starts: the overrun of lap L - 1 it takes on."""
    return float(lap.start_s) - lap.lap * float(period_s)


def overruns(lap, period_s: float) -> bool:
    return overrun_s(lap, period_s) > OVERRUN_TOLERANCE_S


def proves_fit(flight, period_s: float) -> bool:
    """True when ``flight`` (lap L flown alone at one speed of its search, an
    ``endless_laps.Lap``) proves that lap L fits: ``carry_s`` of lap L + 1 is then 0
    whatever speed the full search ends on (planning.endless ``_carry_s``)."""
    return abs(overrun_s(flight, period_s)) <= FIT_PROOF_S


def searched_in_full(flight, period_s: float) -> bool:
    """True when the search that ``flight`` ended (one stopped at its first flight within
    FIT_PROOF_S of t_max) was never stopped so: its closest flight ends farther from t_max
    than FIT_PROOF_S, plus 1 ms for the rounding of its end (``FIT_PROOF_S``). It is then
    the full search's lap, bit for bit."""
    return abs(overrun_s(flight, period_s)) > FIT_PROOF_S + 1e-3


def carry_s(previous_alone, period_s: float) -> float:
    """How late lap L starts, given lap L - 1 flown alone (from its own start, L - 1 t_max):
    its overrun when that is more than the tolerance, else 0 (the timetable of a key whose
    laps fit does not move)."""
    o = overrun_s(previous_alone, period_s)
    return o if o > OVERRUN_TOLERANCE_S else 0.0


def _overran(L: int, P: float, by_s: float) -> str:
    return (f"lap {L} of this endless patrol cannot be flown in its t_max of {P:g} s (it "
            f"takes {P + by_s:.2f} s): lap {L + 1} starts {by_s:.2f} s late and is flown "
            "faster to end on time; " + _ADVICE)


def _overlapped(L: int, P: float, by_s: float) -> str:
    return (f"lap {L} of this endless patrol cannot be flown in its t_max of {P:g} s (it "
            f"takes {P + by_s:.2f} s), and this key (format version 4, made before late laps "
            f"were caught up) starts lap {L + 1} at its t_max all the same: the vehicle, "
            f"still on lap {L}, is about {by_s:.2f} s behind the timetable as lap {L + 1} "
            "starts, and where it is predicted then is off by that much; " + _ADVICE)


def fit_notes(lap, period_s: float, catch_up: bool = True) -> list[tuple[int, str]]:
    """What a lap's timetable says about the fit of its laps: (lap number, sentence) for
    lap L - 1 when lap L starts late (it overran), and for lap L when it ends late.
    ``catch_up``: the key's timetable starts the lap after a late one late (version 6);
    without (version 4) it starts it on time, and the sentence says what that means."""
    L, P = lap.lap, float(period_s)
    notes = []
    late = late_start_s(lap, P)
    if late > OVERRUN_TOLERANCE_S:
        notes.append((L - 1, _overran(L - 1, P, late)))
    over = overrun_s(lap, P)
    if over > OVERRUN_TOLERANCE_S:
        if late > OVERRUN_TOLERANCE_S:
            text = (f"lap {L} of this endless patrol, started {late:.2f} s late, cannot "
                    f"make that up: it ends {over:.2f} s after its t_max, and lap {L + 1}'s "
                    f"timetable, which counts lap {L} flown from its own start, is off by "
                    "that much; " + _ADVICE)
        else:
            text = _overran(L, P, over) if catch_up else _overlapped(L, P, over)
        notes.append((L, text))
    return notes


class LapFitNotes:
    """Says each lap's fit note once (``say``: the command's warning line). An endless
    timetable (``endless_laps.LapTimetable``) is given one as its ``fit_watch`` and calls
    it with each lap's ``fit_notes`` as it reads or plans the lap."""

    def __init__(self, say: Callable[[str], None]):
        self.say = say
        self._said: set[int] = set()

    def __call__(self, notes: Sequence[tuple[int, str]]) -> None:
        for L, text in notes:
            if L not in self._said:
                self._said.add(L)
                self.say(text)

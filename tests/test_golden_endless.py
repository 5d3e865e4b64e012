"""Golden vectors of the endless patrol's key-format versions 4 and 6 (planning/key.py), on
a key with a late lap (tests/late_key.py: lap 0 ends 2.44 s after its t_max).

Version 4 is what acc0b9c and earlier releases planned: every lap from L t_max, the lap
after a late one too. Its vectors were taken with acc0b9c's code, from the key file that
release's binding wrote (the same document as ``late_endless_key(4)``: the fingerprint says
so); an ally holding such a key must replay exactly that. Version 6 (lap-fit's catch-up:
lap 1 starts when lap 0 ends and is flown faster) was taken with faf2132's code, which
planned version 4 keys so; only the fingerprint, the version in the key, is this
release's. The bounded vectors (tests/test_golden.py) do not move.

``laps_sha256``: SHA-256 of laps 0-2's waypoints, due times, speed, start and end
(little-endian float64); ``enu_sha256``: of the timetable's east/north every 0.5 s over
laps 0-2."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from late_key import late_endless_key

from protean_mav.planning.endless import EndlessPatrol

GOLDEN_ENDLESS = {
    4: {"fingerprint": "1d84-2904-96d6", "laps_sha256": "fd52812ed568299e",
        "enu_sha256": "d9545761ea302729"},
    6: {"fingerprint": "ee41-13e5-6fc0", "laps_sha256": "7c978f94f0b1e922",
        "enu_sha256": "5addb3044caff9b5"},
}


def endless_vectors(version: int) -> dict:
    key = late_endless_key(version)
    patrol = EndlessPatrol(key)
    h = hashlib.sha256()
    for L in range(3):
        lap = patrol.lap(L)
        for a in (lap.xy, lap.t_s, np.array([lap.speed_mps, lap.start_s, lap.end_s])):
            h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    x, y = patrol.enu_at(np.arange(0.0, 3 * patrol.period_s, 0.5))
    enu = np.ascontiguousarray(np.column_stack([x, y]), dtype="<f8").tobytes()
    return {"fingerprint": key.fingerprint(), "laps_sha256": h.hexdigest()[:16],
            "enu_sha256": hashlib.sha256(enu).hexdigest()[:16]}


@pytest.mark.parametrize("version", sorted(GOLDEN_ENDLESS))
def test_endless_timetables_are_pinned(version):
    assert endless_vectors(version) == GOLDEN_ENDLESS[version]

"""The patrol loop's gaps between two handled messages (mavlink/loop_gaps.py), on given
wall times."""

from protean_mav.mavlink.loop_gaps import LoopGaps


def test_the_longest_gap_and_the_longer_ones_are_counted():
    g = LoopGaps()
    for now, t_s in [(10.0, 0.0), (10.05, 1.0), (10.35, 2.0), (13.0, 3.0), (13.6, 4.0)]:
        g.tick(now, t_s)
    s = g.summary()
    assert s["loop_max_gap_s"] == 2.65 and s["loop_max_gap_t_s"] == 3.0
    # gaps 0.05, 0.30, 2.65, 0.60 s
    assert s["loop_gaps_over_s"] == {"0.1": 3, "0.25": 3, "0.5": 2, "1": 1, "2": 1}


def test_a_loop_whose_gaps_are_all_short_says_how_short():
    g = LoopGaps()
    for now in (1.0, 1.02, 1.07, 1.09):
        g.tick(now, 0.0)
    s = g.summary()
    assert s["loop_max_gap_s"] == 0.05 and set(s["loop_gaps_over_s"].values()) == {0}

"""The multi-criteria verdicts' statistics on hand-made rows with known answers: exact
McNemar, Holm, the paired t, the margins from solver noise, dominance / trade-off / no
difference, the one rule for unfinished runs; the fronts' comparison; the jittered
starts (seeded, reproducible)."""

from __future__ import annotations

import math

import pytest

from planner.studies import compare as C
from planner.studies import fronts as F
from planner.studies import stats


def _row(seed, ok=True, clearance=1.0, time=50.0, collided=False, status=None):
    return {"seed": seed, "reached": ok and not collided, "collided": collided,
            "min_clearance": 0.0 if collided else clearance, "travel_time": time,
            "path_length": 2 * time,
            "status": status or ("reached" if ok else "stalled")}


def test_exact_mcnemar_is_the_two_sided_binomial_on_the_discordant_worlds():
    # 9 worlds only A succeeded on, 1 only B: p = 2 P(X <= 1 | 10, 1/2) = 2 * 11 / 1024
    assert stats.mcnemar_exact(9, 1) == pytest.approx(22 / 1024)
    assert stats.mcnemar_exact(1, 9) == pytest.approx(22 / 1024)
    assert stats.mcnemar_exact(6, 0) == pytest.approx(2 / 64)
    assert stats.mcnemar_exact(5, 5) == pytest.approx(1.0)
    assert stats.mcnemar_exact(0, 0) == 1.0


def test_holm_steps_down_and_keeps_the_input_order():
    # sorted 0.005 x4 = 0.02, 0.01 x3 = 0.03, 0.03 x2 = 0.06, 0.04 x1 -> max(0.04, 0.06)
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert stats.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert stats.holm([]) == []


def test_the_paired_t_matches_its_textbook_values():
    # diffs 1, 2, 3, 4: mean 2.5, sd sqrt(5/3), t = 2.5 / (sd / 2) = 3.873 on 3 dof
    mean, lo, hi, p = stats.paired_t([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5
    half = 3.182446305284263 * math.sqrt(5 / 3) / 2  # t_0.975(3)
    assert (lo, hi) == (pytest.approx(2.5 - half), pytest.approx(2.5 + half))
    assert p == pytest.approx(0.030466, abs=1e-6)
    assert stats.paired_t([0.0, 0.0, 0.0])[3] == 1.0  # the same on every world: none
    assert stats.paired_t([0.3, 0.3])[3] == 0.0  # a constant non-zero difference
    assert stats.paired_t([]) is None


M = stats.Margins(clearance=0.05, time=1.0)


def _cmp(a, b, margins=M):
    comps, n = stats.apply_holm([stats.compare("w", "A", "B", a, b, margins)])
    assert n == 4
    return comps[0]


def test_a_planner_that_succeeds_where_the_other_stalls_dominates_it():
    a = [_row(i) for i in range(12)]
    b = [_row(i, ok=i < 2) for i in range(12)]  # stalls on 10 worlds
    c = _cmp(a, b)
    s = c.criteria["success"]
    assert s.counts == (10, 0) and s.rates == (1.0, pytest.approx(2 / 12))
    assert s.p == pytest.approx(2 / 1024) and s.p_adj == pytest.approx(4 * 2 / 1024)
    assert c.criteria["clearance"].n == 2  # compared on the worlds both succeeded on
    assert c.verdict() == "A dominates B (+83 % success)"
    assert c.state() == "a"


def test_more_clearance_for_more_time_is_a_trade_off_told_from_the_clearance_side():
    a = [_row(i, clearance=1.5 + 0.01 * (i % 3), time=55.0 + (0.1 if i % 2 else -0.1))
         for i in range(10)]
    b = [_row(i, clearance=1.0, time=50.0) for i in range(10)]
    c = _cmp(a, b)
    assert c.verdict() == "trade-off (A +0.51 m clearance for +5.0 s)"
    assert c.state() == "trade-off"
    assert _cmp(b, a).verdict() == "trade-off (B +0.51 m clearance for +5.0 s)"


def test_a_difference_below_the_margin_is_no_difference_and_above_it_dominates():
    a = [_row(i, clearance=1.02 + 0.001 * (i % 2)) for i in range(10)]
    b = [_row(i, clearance=1.0) for i in range(10)]
    assert _cmp(a, b).criteria["clearance"].p_adj < 1e-6  # significant, yet
    assert _cmp(a, b).verdict() == "no difference"  # 0.02 m is below the 0.05 m margin
    loose = stats.Margins(clearance=0.01, time=1.0)
    assert _cmp(a, b, loose).verdict() == "A dominates B (+0.02 m clearance)"
    assert _cmp(b, a, loose).verdict() == "B dominates A (+0.02 m clearance)"  # B's side
    assert _cmp(b, a, loose).state() == "b"
    assert _cmp(a, a).verdict() == "no difference"


def test_holm_over_the_family_can_take_a_significance_away():
    a = [_row(i) for i in range(7)]
    b = [_row(i, ok=i == 0) for i in range(7)]  # 6 : 0 discordant, raw p = 2 / 64
    one, _ = stats.apply_holm([stats.compare("w", "A", "B", a, b, M)])
    assert one[0].criteria["success"].p == pytest.approx(2 / 64)
    assert one[0].criteria["success"].p_adj == pytest.approx(4 * 2 / 64)  # 0.125
    assert one[0].verdict() == "no difference"
    raw = stats.compare("w", "A", "B", a, b, M).criteria["success"]
    assert raw.p < stats.ALPHA  # it would have counted uncorrected


def test_unfinished_runs_count_only_in_the_rates():
    rows = [{"planner": "p", **_row(0, clearance=1.0)},
            {"planner": "p", **_row(1, ok=False, clearance=3.0)},  # stalled far away
            {"planner": "p", **_row(2, collided=True)}]
    s = C.summarise_rows(rows)[0]
    assert s["min_clearance"][0] == 1.0 and s["travel_time"][0] == 50.0
    assert s["success"][0] == pytest.approx(1 / 3) and s["collisions"][0] == pytest.approx(1 / 3)
    c = stats.compare("w", "A", "B", rows, [_row(i, clearance=0.5) for i in range(3)], M)
    assert c.criteria["clearance"].n == 1 and c.criteria["clearance"].effect == 0.5
    assert c.criteria["collisions"].counts == (1, 0)


def test_noise_margins_are_the_quantile_of_the_solver_differences():
    pairs = [(_row(i, clearance=1.0, time=50.0), _row(i, clearance=1.0 + 0.01 * i,
                                                      time=50.0 + 0.1 * i)) for i in range(11)]
    pairs.append((_row(11), _row(11, ok=False)))  # not both succeeded: left out
    m, fig = stats.noise_margins(pairs, 0.9)
    assert fig["pairs"] == 12 and fig["both_succeeded"] == 11
    assert m.clearance == pytest.approx(0.09) and m.time == pytest.approx(0.9)
    assert fig["clearance"]["median"] == pytest.approx(0.05)


def _pt(planner, setting, c, t, success=1.0):
    return F.FrontPoint(planner, setting, 10, success, c, t)


def test_fronts_keep_the_undominated_settings_and_compare_at_equal_time_and_clearance():
    a = [_pt("a", "d", 1.0, 40.0), _pt("a", "g1", 0.6, 36.0), _pt("a", "h1", 0.9, 45.0),
         _pt("a", "bad", 2.0, 41.0, success=0.5)]
    fa = F.front(a)
    assert [p.setting for p in fa] == ["g1", "d"]  # h1 is beaten by d; bad fails too often
    b = [_pt("b", "d", 0.7, 40.0), _pt("b", "x", 0.5, 37.0)]
    fb = F.front(b)
    fc = F.compare_fronts("a", fa, "b", fb)
    # at times 37, 40 (36 only a reaches): a keeps 0.6 vs 0.5, 1.0 vs 0.7
    assert [t for t, *_ in fc.at_time] == [37.0, 40.0]
    assert fc.side("time", 0.05) == "a"
    assert fc.side("time", 0.2) == "a"  # +0.1 is within 0.2, +0.3 ahead: never behind
    assert fc.side("time", 0.5) == "equal"
    # at clearances 0.5, 0.6, 0.7 a is 1 s, 0 s, 0 s faster... a needs 36, 36, 40 vs 37, 40, 40
    assert [(c, ta, tb) for c, ta, tb in fc.at_clearance] == [
        (0.5, 36.0, 37.0), (0.6, 36.0, 40.0), (0.7, 40.0, 40.0)]
    assert fc.side("clearance", 0.5) == "a"
    assert F.compare_fronts("b", fb, "a", fa).side("clearance", 0.5) == "b"
    crossing = F.compare_fronts("a", fa, "c", [_pt("c", "d", 0.3, 35.0), _pt("c", "e", 1.2, 41.0)])
    assert crossing.side("time", 0.05) == "mixed"  # c ahead at 35 and 41 s, a at 36-40 s
    text = F.sentence(fc, {}, 0.05, 0.5)
    assert "at equal time a keeps more clearance (never less) (a ahead at 2, b at 0" in text
    assert "at equal clearance a is faster (never slower) (a faster at 2, b at 0, within " \
        "the margin at 1 of 3 clearances" in text


def test_jittered_starts_are_seeded_reproducible_and_within_their_bounds():
    from planner.contract.scenario import load_scenario
    from planner.studies.sensitivity import jittered_starts

    sc = load_scenario("narrow-waterway")
    one, two = jittered_starts(sc, 6), jittered_starts(sc, 6)
    assert [s.start for s in one] == [s.start for s in two]
    other = jittered_starts(sc, 6, seed=20)
    assert [s.start for s in one] != [s.start for s in other]
    for s in one:
        assert math.hypot(s.start.x - sc.start.x, s.start.y - sc.start.y) <= 0.5 + 1e-6
        assert abs(s.start.heading - sc.start.heading) <= math.radians(5.0) + 1e-6
        assert s.obstacles == sc.obstacles and s.goal == sc.goal
    assert len({(s.start.x, s.start.y) for s in one}) == 6
    assert jittered_starts(sc, 3) == one[:3]  # start k does not depend on how many

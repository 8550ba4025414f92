"""Rule P3's intervals (comparisons.experiments.common.hierarchical_bootstrap, paired_difference)."""

import numpy as np
import pytest
from scipy import stats

from comparisons import seeds
from comparisons.experiments.common import headline, hierarchical_bootstrap, paired_difference, wilson


def test_one_seed_is_the_ordinary_bootstrap_close_to_the_t_interval():
    """Normal data, 200 reproductions of one seed: the percentile bootstrap and the t interval agree to a few % of
    their width (both estimate σ/√n · 1.96)."""
    x = np.random.default_rng(0).normal(3.0, 2.0, 200)
    out = hierarchical_bootstrap([x])
    lo, hi = stats.t.interval(0.95, x.size - 1, loc=x.mean(), scale=stats.sem(x))
    assert out["mean"] == pytest.approx(x.mean()) and out["n"] == 200 and out["groups"] == 1
    assert out["ci95"][0] == pytest.approx(lo, abs=0.06 * (hi - lo)) and out["ci95"][1] == pytest.approx(hi, abs=0.06 * (hi - lo))


def test_seed_to_seed_spread_widens_the_interval():
    """Five seeds whose means differ (σ_between = 1) with 20 tight reproductions each (σ_within = 0.1): the
    nested interval carries the between-seed spread; pooling the 100 reproductions as if independent hides
    it.  Measured widths 1.32 and 0.33; asserted: more than 2.5× wider."""
    rng = np.random.default_rng(1)
    centres = rng.normal(0.0, 1.0, 5)
    groups = [c + 0.1 * rng.standard_normal(20) for c in centres]
    nested = hierarchical_bootstrap(groups)
    flat = hierarchical_bootstrap([np.concatenate(groups)])
    w_nested = nested["ci95"][1] - nested["ci95"][0]
    w_flat = flat["ci95"][1] - flat["ci95"][0]
    assert w_nested > 2.5 * w_flat
    assert nested["ci95"][0] < nested["mean"] < nested["ci95"][1]


def test_coverage_is_near_95_percent():
    """200 data sets of 5 seeds × 10 reproductions from a known mean: the interval covers it in 93 % of them
    (measured; a percentile bootstrap over 5 seeds under-covers a little).  Asserted 80–99 %: the binomial
    spread of 200 trials is ±3 %; an interval that pooled the reproductions as independent would cover about 76 %."""
    rng = np.random.default_rng(2)
    hits = 0
    for k in range(200):
        groups = [rng.normal(rng.normal(0.0, 0.5), 1.0, 10) for _ in range(5)]
        ci = hierarchical_bootstrap(groups, resamples=400, seed=k)["ci95"]
        hits += ci[0] <= 0.0 <= ci[1]
    assert 0.80 <= hits / 200 <= 0.99


def test_degenerate_rates_take_the_wilson_interval_and_constants_a_point():
    assert hierarchical_bootstrap([[1.0] * 10, [1.0] * 20], rate=True)["ci95"] == wilson(30, 30)
    assert hierarchical_bootstrap([[0.0] * 10], rate=True)["ci95"] == wilson(0, 10)
    assert hierarchical_bootstrap([[1.0]], rate=True)["ci95"] == wilson(1, 1)  # a rate of one reproduction
    assert hierarchical_bootstrap([[2.5, 2.5]])["ci95"] == [2.5, 2.5]
    assert hierarchical_bootstrap([[], [float("nan")]])["n"] == 0


def test_a_rate_is_declared_and_one_value_of_anything_else_has_no_interval():
    """A distance of 0 cm in every reproduction is [0, 0], not Wilson's "0 of n" in cm (the default was a
    rate); one reproduction of a distance, or one paired difference, gives no interval and so no verdict —
    a smoke run's single reproduction read "larger" from the point [x, x]."""
    assert hierarchical_bootstrap([[0.0] * 10])["ci95"] == [0.0, 0.0]
    assert hierarchical_bootstrap([[8.27]])["ci95"] is None and hierarchical_bootstrap([[8.27]])["n"] == 1
    one = paired_difference([[9.0]], [[0.73]])
    assert one["ci95"] is None and one["verdict"] == "not distinguishable" and one["mean"] == pytest.approx(8.27)
    assert paired_difference([[1.0]], [[0.0]], rate=True)["ci95"] == [1.0 - 2 * wilson(0, 1)[1], 1.0]
    h = headline([0.0] * 5)
    assert h["ci95"] == [0.0, 0.0] and h["rate"] is False
    assert headline([0.0] * 5, rate=True)["ci95"] == wilson(0, 5) and headline([1.0], rate=True)["rate"] is True
    assert headline([3.2])["ci95"] is None
    # a fraction in [0, 1] that is the same everywhere: the bound of an unseen reproduction anywhere in [0, 1]
    u = wilson(0, 30)[1]
    assert headline([0.25] * 30, rate=True)["ci95"] == [0.25 - 0.25 * u, 0.25 + 0.75 * u]
    assert headline([1.0] * 30, rate=True)["ci95"] == wilson(30, 30)
    assert wilson(30, 30)[0] == pytest.approx(1.0 - u, abs=1e-15)  # the same bound at the ends
    # pooled over seeds as declared: a constant distance stays a point, a constant rate keeps Wilson's
    assert seeds.aggregate([{"d": headline([0.0] * 3)} for _ in range(4)])["d"]["ci95"] == [0.0, 0.0]
    pooled = seeds.aggregate([{"s": headline([1.0] * 3, rate=True)} for _ in range(4)])["s"]
    assert pooled["ci95"] == wilson(12, 12) and pooled["rate"] is True


def test_the_same_seed_gives_the_same_interval():
    g = [np.arange(5.0), np.arange(7.0) * 2]
    assert hierarchical_bootstrap(g) == hierarchical_bootstrap(g)
    assert hierarchical_bootstrap(g, seed=1) != hierarchical_bootstrap(g, seed=2)


def test_paired_difference_says_larger_only_when_the_interval_excludes_zero():
    rng = np.random.default_rng(3)
    base = [rng.normal(0.0, 1.0, 15) for _ in range(3)]
    shifted = [b + 0.5 + 0.05 * rng.standard_normal(b.size) for b in base]  # the pairing removes the big spread
    assert paired_difference(shifted, base)["verdict"] == "larger"
    assert paired_difference(base, shifted)["verdict"] == "smaller"
    noise = [b + 0.3 * rng.standard_normal(b.size) for b in base]
    assert paired_difference(noise, base)["verdict"] == "not distinguishable"
    with pytest.raises(ValueError, match="same seeds"):
        paired_difference(base, base[:2])


def test_a_difference_that_is_the_same_everywhere_is_not_taken_for_a_rate():
    """Two controllers that did the same thing in every reproduction (a P2 choice that made ours the plain
    controller): the distance differences are all 0, which the rate rule read as "0 successes of 30" and gave
    the Wilson interval [0, 0.114] cm.  A difference of distances is the point [0, 0], even where both arms
    are 0 everywhere; a difference of figures in [0, 1] (``rate=True``) with every pair alike is ±u, u the
    Wilson bound for 0 of n, and with every pair (1, 0) it is [1 − 2u, 1] (the pairs that are not (1, 0) can
    be up to u, and each of them can be (0, 1)).  Across seeds the same."""
    from comparisons import seeds

    d = [[3.2, 1.5, 0.7]] * 10
    same = paired_difference(d, d)
    assert same["ci95"] == [0.0, 0.0] and same["verdict"] == "not distinguishable" and same["rate"] is False
    zeros = [[0.0] * 30]
    assert paired_difference(zeros, zeros)["ci95"] == [0.0, 0.0]  # a distance that is 0 in both arms
    ok = [[1.0] * 20 + [0.0] * 10]
    r = paired_difference(ok, ok, rate=True)
    u = wilson(0, 30)[1]
    assert r["rate"] is True and r["ci95"] == [-u, u] and r["verdict"] == "not distinguishable"
    won = paired_difference([[1.0] * 30], [[0.0] * 30], rate=True)
    assert won["ci95"] == [1.0 - 2 * u, 1.0] and won["verdict"] == "larger"
    assert paired_difference([[0.0] * 30], [[1.0] * 30], rate=True)["ci95"] == [-1.0, -1.0 + 2 * u]
    # a headline figure that is a rate keeps the Wilson interval of its pooled count
    assert hierarchical_bootstrap([[0.0] * 30], rate=True)["ci95"] == wilson(0, 30)
    assert hierarchical_bootstrap([[0.0] * 30])["ci95"] == [0.0, 0.0]
    pooled = seeds.aggregate([{"d": paired_difference(d, d)} for _ in range(5)])["d"]
    assert pooled["ci95"] == [0.0, 0.0] and pooled["verdict"] == "not distinguishable" and pooled["rate"] is False
    pooled_rate = seeds.aggregate([{"d": paired_difference(ok, ok, rate=True)} for _ in range(5)])["d"]
    u150 = wilson(0, 150)[1]
    assert pooled_rate["ci95"] == [-u150, u150] and pooled_rate["rate"] is True
    # a seed without reproductions does not change what the others declare
    empty = paired_difference([[]], [[]], rate=True)
    mixed = seeds.aggregate([{"d": paired_difference(ok, ok, rate=True)} for _ in range(4)] + [{"d": empty}])["d"]
    assert mixed["rate"] is True and mixed["ci95"] == [-wilson(0, 120)[1], wilson(0, 120)[1]]
    # a difference that varies is the bootstrap's, as before
    shifted = [[x + 0.1 * k for k, x in enumerate(g)] for g in d]
    assert paired_difference(shifted, d)["ci95"] == hierarchical_bootstrap(
        [[b - a for a, b in zip(g0, g1)] for g0, g1 in zip(d, shifted)])["ci95"]


def test_the_wilson_interval_ends_exactly_at_0_and_1():
    """0 of n has its lower end at 0 and n of n its upper end at 1, exactly: rounding gave 3e-17 for 0 of 7 (so a
    claim "> 0" held for a rate that never succeeded) and 0.9999999999999999 for 30 of 30."""
    for n in range(1, 60):
        assert wilson(0, n)[0] == 0.0 and wilson(n, n)[1] == 1.0
        assert 0.0 < wilson(0, n)[1] < 1.0 and 0.0 < wilson(n, n)[0] < 1.0
    assert headline([0.0] * 7, rate=True)["ci95"][0] == 0.0

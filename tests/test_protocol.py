"""The comparison protocol's statistics: interval coverage, decisions, the tail, the difference map."""

import numpy as np
import pytest

from aic_cl.protocol import MIN_SEEDS, mean_interval, mse_difference, mse_ratio, tail_share


def test_the_ratio_interval_covers_the_true_ratio():
    """Per-seed MSEs drawn from heavy-tailed (lognormal) laws whose means are in ratio 0.8:
    over 300 experiments of 8 seeds each, the 95 % interval covers 0.8 in 85-99 % of them
    (the percentile bootstrap undercovers a little at 8 samples; fixed seed)."""
    rng = np.random.default_rng(1)
    sigma = 0.6
    covered = 0
    for _ in range(300):
        a = 0.8 * rng.lognormal(-sigma ** 2 / 2, sigma, MIN_SEEDS)
        b = rng.lognormal(-sigma ** 2 / 2, sigma, MIN_SEEDS)
        r = mse_ratio(a, b, resamples=1000)
        covered += r.lo <= 0.8 <= r.hi
    assert 0.85 <= covered / 300 <= 0.99, covered


def test_a_ratio_decides_only_when_its_interval_excludes_one():
    rng = np.random.default_rng(2)
    same = mse_ratio(rng.lognormal(0, 0.5, 8), rng.lognormal(0, 0.5, 8))
    assert same.lo < 1 < same.hi and not same.decided
    better = mse_ratio(0.5 * rng.lognormal(0, 0.1, 12), rng.lognormal(0, 0.1, 12))
    assert better.decided and better.hi < 1 and 0.4 < better.ratio < 0.6
    # two seeds of a heavy tail: a mean ratio far from 1 that decides nothing
    tail = mse_ratio([1.0, 1.1], [0.2, 3.0])
    assert tail.ratio == pytest.approx(2.1 / 3.2) and not tail.decided
    assert np.isnan(mse_ratio([1.0], [1.0, 2.0]).lo)
    r = mse_ratio([1.0, 2.0, 3.0], [2.0, 2.0, 2.0])
    assert (r.lo, r.hi) == (mse_ratio([1.0, 2.0, 3.0], [2.0, 2.0, 2.0]).lo, r.hi)  # fixed seed: repeatable
    assert str(r).startswith("1.000 [")


def test_tail_share():
    ref = np.zeros((100, 100, 3))
    img = ref + 0.01
    assert tail_share(img, ref) == pytest.approx(10 / 10000)  # uniform error: the worst 10 pixels hold 0.1 %
    img[3, 7] = 10.0
    share = 300.0 / (300.0 + 9999 * 3e-4)
    assert tail_share(img, ref) == pytest.approx(share + 9 * 3e-4 / (300.0 + 9999 * 3e-4))
    assert tail_share(ref, ref) == 0.0
    with pytest.raises(ValueError):
        tail_share(ref, ref[:50])


def test_mse_difference_is_negative_where_a_wins():
    ref = np.zeros((4, 5, 3))
    a = [ref + 0.1, ref - 0.1]
    b = [ref + 0.2, ref + 0.0]
    b[1][2, 3] = 1.0
    d = mse_difference(a, b, ref)
    assert d.shape == (4, 5)
    assert d[2, 3] == pytest.approx(0.01 - (0.04 + 1.0) / 2)
    assert d[0, 0] == pytest.approx(0.01 - 0.02)


def test_the_mean_interval_covers_the_mean():
    """95 % bootstrap intervals of the mean of 8 normal draws cover the true mean in 85-99 %
    of 300 experiments (fixed seed); fewer than two values give NaN."""
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(300):
        lo, hi = mean_interval(rng.normal(2.0, 0.5, 8), resamples=1000)
        hits += lo <= 2.0 <= hi
    assert 0.85 <= hits / 300 <= 0.99, hits
    assert all(np.isnan(mean_interval([1.0])))

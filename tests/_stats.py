"""Statistical checks shared by the unbiasedness tests of the sampled methods."""

import numpy as np
from scipy import stats

#: bound on the false-alarm rate of one call of :func:`assert_mean_matches_reference` for an
#: unbiased estimator with normal block means (both of its checks together: 2 x ``ALPHA / 2``);
#: skewed block means (heavy-tailed estimates) raise it, so it is kept small
ALPHA = 1e-3


def t_threshold(k: int, tests: int, alpha: float = ALPHA / 2) -> float:
    """The |t| that ``tests`` Student-t statistics of ``k`` samples each (k - 1 degrees of
    freedom) all stay under with probability ``1 - alpha`` (Bonferroni, two-sided)."""
    return float(stats.t.ppf(1.0 - alpha / (2.0 * max(1, tests)), k - 1))


def assert_mean_matches_reference(imgs, ref, block=4, min_lit=30):
    """The mean of independent renders ``imgs`` (k, H, W, 3) against the ``ref`` image (H, W, 3):
    per ``block`` x ``block`` pixel block and channel, |mean - ref| / standard error under the
    Student-t threshold of k - 1 degrees of freedom that all the lit blocks pass together with
    probability at least 1 - ALPHA / 2 for normal block means (single pixels are too
    heavy-tailed for this test at small sample counts), over at least ``min_lit`` blocks with a spread; and the image mean within its own
    t threshold (at most ALPHA / 2); blocks without a spread (every render the same) must equal
    the reference.  The statistics are t, not z: with 16 renders, a
    z-threshold of 4.5 over 48 block-channels fails an unbiased estimator in 2 % of calls, so a
    new float realisation (another CPU or compiler) could fail it."""
    k, h, w, _ = imgs.shape
    blocks = imgs.reshape(k, h // block, block, w // block, block, 3).mean(axis=(2, 4))
    ref_b = ref.reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    se = blocks.std(axis=0, ddof=1) / np.sqrt(k)
    lit = se > 1e-6 * ref.max()
    t = (blocks.mean(axis=0) - ref_b)[lit] / se[lit]
    limit = t_threshold(k, int(lit.sum()))
    worst = float(np.abs(t).max(initial=0.0))
    assert lit.sum() >= min_lit and worst < limit, (f"{int(lit.sum())} lit blocks (at least {min_lit}): "
                                                    f"largest |t| {worst:.3g}, threshold {limit:.3g}")
    flat = ~lit
    np.testing.assert_allclose(blocks.mean(axis=0)[flat], ref_b[flat], rtol=1e-4, atol=1e-6 * ref.max(),
                               err_msg="blocks that every render gives alike differ from the reference")
    img_means = imgs.mean(axis=(1, 2, 3))
    t_mean = abs(img_means.mean() - ref.mean()) / (img_means.std(ddof=1) / np.sqrt(k))
    assert t_mean < t_threshold(k, 1), (t_mean, t_threshold(k, 1))

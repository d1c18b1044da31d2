"""The check shared by the tests of the contribution kernels against their float64 twins."""

import numpy as np

from aic_cl import contrib


def assert_kernels_match_twins(queue, pts, vpls, clamp, radius, flags):
    """contrib_lum, contrib_visible_sum (60 % of the pairs visible) and contrib_bound_lum (each
    receiver's region of ``radius``) of ``pts`` and ``vpls``, whose device VPLs carry ``flags``:
    float32 against the float64 twins, 1e-4 relative in at least 99.9 % of the pairs (every pair
    up to 1000 pairs; float32 near the lobes' cut-offs), the visible sums within 1e-3 of the
    sum of |contributions|, every value finite and non-negative, and more than 5 % of the pairs
    lit (of 10 pairs or more).  Returns the twins' contributions and bounds (lum_np, b_np)."""
    n, m = len(pts.position), len(vpls.position)
    dv = contrib.DeviceVPLs(queue, vpls, clamp)
    assert set(flags) <= set(dv.flags)
    lum = contrib.contrib_lum(queue, pts, dv)
    lum_np = contrib.contrib_lum_np(pts, vpls, clamp)
    assert np.all(np.isfinite(lum)) and lum.min() >= 0
    close = np.abs(lum - lum_np) <= 1e-4 * lum_np + 1e-30
    assert close.mean() >= (0.999 if n * m > 1000 else 1.0)
    assert (lum > 0).mean() > 0.05 or n * m < 10
    vis = np.random.default_rng(m).random((n, m)) < 0.6
    s = contrib.contrib_visible_sum(queue, pts, dv, vis)
    s_np = contrib.contrib_visible_sum_np(pts, vpls, clamp, vis)
    scale = np.einsum("ijc,ij->ic", np.abs(contrib.contrib_rgb_np(pts, vpls, clamp)), vis) + 1e-30
    assert np.all(np.abs(s - s_np) <= 1e-3 * scale)
    b = contrib.contrib_bound_lum(queue, pts, radius, dv)
    b_np = contrib.contrib_bound_lum_np(pts, radius, vpls, clamp)
    assert np.all(np.isfinite(b)) and b.min() >= 0
    assert (np.abs(b - b_np) <= 1e-4 * np.maximum(b, b_np) + 1e-30).mean() > 0.999
    return lum_np, b_np

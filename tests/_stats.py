"""Statistical checks shared by the unbiasedness tests of the sampled methods."""

import numpy as np


def assert_mean_matches_reference(imgs, ref, block=4, z_max=4.5, min_lit=30, mean_se=3.0):
    """The mean of independent renders ``imgs`` (k, H, W, 3) against the ``ref`` image (H, W, 3):
    per ``block`` x ``block`` pixel block and channel, |mean - ref| / standard error < ``z_max``
    (single pixels are too heavy-tailed for a z-test at small sample counts), over at least
    ``min_lit`` blocks with a spread; and the image mean within ``mean_se`` standard errors."""
    k, h, w, _ = imgs.shape
    blocks = imgs.reshape(k, h // block, block, w // block, block, 3).mean(axis=(2, 4))
    ref_b = ref.reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    se = blocks.std(axis=0, ddof=1) / np.sqrt(k)
    lit = se > 1e-6 * ref.max()
    z = (blocks.mean(axis=0) - ref_b)[lit] / se[lit]
    assert lit.sum() >= min_lit and np.abs(z).max() < z_max, np.abs(z).max()
    img_means = imgs.mean(axis=(1, 2, 3))
    assert abs(img_means.mean() - ref.mean()) < mean_se * img_means.std(ddof=1) / np.sqrt(k)

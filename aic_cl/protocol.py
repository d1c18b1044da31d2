"""Deciding between methods from several seeds: ratios with confidence intervals, the tail
of the error, and where each method wins.

    r = mse_ratio(mse_aic, mse_ic)        # per-seed MSEs of two methods, >= 8 seeds each
    r.ratio, r.lo, r.hi, r.decided         # mean(a) / mean(b), its 95 % bootstrap interval
    tail_share(image, reference)           # share of the squared error in the worst 0.1 % of pixels
    mse_difference(images_a, images_b, reference)   # per-pixel MSE of a minus b, over seeds

A ratio whose interval includes 1 decides nothing (``decided`` is False).  The interval is
the percentile bootstrap over seeds: each method's seeds are resampled independently (the
methods' random streams are independent), ``resamples`` times with a fixed seed, so the
same measurements give the same interval.  With heavy-tailed per-seed errors (a few seeds
that drew a spike) the interval is wide, which is the point: it shows that the mean of two
or three seeds cannot decide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RatioCI", "mse_ratio", "mean_interval", "tail_share", "mse_difference", "MIN_SEEDS"]

#: the fewest seeds a comparison of methods is reported from
MIN_SEEDS = 8


@dataclass(frozen=True)
class RatioCI:
    """``ratio`` = mean(a) / mean(b), its ``level`` interval [``lo``, ``hi``] and the seed counts."""

    ratio: float
    lo: float
    hi: float
    level: float
    n_a: int
    n_b: int

    @property
    def decided(self) -> bool:
        """Whether the interval excludes 1."""
        return bool(self.hi < 1.0 or self.lo > 1.0)

    def __str__(self):
        return f"{self.ratio:.3f} [{self.lo:.3f}, {self.hi:.3f}]"

    def as_dict(self) -> dict:
        """The report's form: ratio, lo, hi, level and decided."""
        return {"ratio": self.ratio, "lo": self.lo, "hi": self.hi, "level": self.level, "decided": self.decided}


def mse_ratio(a, b, level: float = 0.95, resamples: int = 4000, seed: int = 0) -> RatioCI:
    """The ratio of the mean of ``a`` to the mean of ``b`` (per-seed errors, e.g. MSE) with its
    percentile-bootstrap interval at ``level``.  NaN interval when either side has under two
    values or ``b``'s mean is not positive."""
    a = np.asarray(list(a), np.float64)
    b = np.asarray(list(b), np.float64)
    if not (0 < level < 1):
        raise ValueError(f"level {level!r} must lie in (0, 1)")
    mb = b.mean() if b.size else float("nan")
    ratio = float(a.mean() / mb) if a.size and mb > 0 else float("nan")
    if a.size < 2 or b.size < 2 or not mb > 0:
        return RatioCI(ratio, float("nan"), float("nan"), level, int(a.size), int(b.size))
    rng = np.random.default_rng(seed)
    ma = a[rng.integers(0, a.size, (resamples, a.size))].mean(axis=1)
    mbs = b[rng.integers(0, b.size, (resamples, b.size))].mean(axis=1)
    r = ma / np.where(mbs > 0, mbs, np.nan)
    lo, hi = np.nanquantile(r, [(1 - level) / 2, (1 + level) / 2])
    return RatioCI(ratio, float(lo), float(hi), level, int(a.size), int(b.size))


def mean_interval(values, level: float = 0.95, resamples: int = 4000, seed: int = 0) -> tuple[float, float]:
    """The percentile-bootstrap interval at ``level`` of the mean of ``values`` (per-seed
    errors); NaN for fewer than two values.  The accuracy plot's bands."""
    v = np.asarray(list(values), np.float64)
    if v.size < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, v.size, (resamples, v.size))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def tail_share(image: np.ndarray, reference: np.ndarray, fraction: float = 1e-3) -> float:
    """The share of the squared error (summed over channels per pixel) that lies in the worst
    ``fraction`` of pixels (at least one pixel); 0 for an exact image."""
    a = np.asarray(image, np.float64)
    b = np.asarray(reference, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"images differ in shape: {a.shape} against {b.shape}")
    e = ((a - b) ** 2).reshape(a.shape[0] * a.shape[1], -1).sum(axis=1)
    total = e.sum()
    if not total > 0:
        return 0.0
    k = max(1, int(np.ceil(fraction * e.size)))
    return float(np.partition(e, e.size - k)[e.size - k:].sum() / total)


def mse_difference(images_a, images_b, reference: np.ndarray) -> np.ndarray:
    """(H, W): the per-pixel MSE over channels of method a, averaged over its images (seeds),
    minus that of method b.  Negative where a wins."""
    ref = np.asarray(reference, np.float64)

    def mean_mse(images):
        stack = np.asarray(list(images), np.float64)
        if stack.ndim != 4 or stack.shape[1:] != ref.shape:
            raise ValueError(f"images of shape {stack.shape[1:]} against a reference of {ref.shape}")
        return ((stack - ref) ** 2).mean(axis=3).mean(axis=0)

    return mean_mse(images_a) - mean_mse(images_b)

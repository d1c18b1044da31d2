"""Cache points (Georgiev et al.'s "importance records"): where they go and the region each covers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..points import Receivers

__all__ = ["CachePoints", "place_random", "cache_point_radius"]


@dataclass(frozen=True, repr=False)
class CachePoints:
    """Cache points at a subset of the render's receivers.

    index : (R,) int64 indices into the render's receivers
    receivers : the cache points' own shading points (``receivers.take(index)``)
    radius : (R,) float64 radius of each cache point's region (for the bounded distribution B)
    inserted : (R,) bool, True for cache points added by adaptive insertion
    disagreement : (R,) float32 L1 distance in [0, 2] of each cache point's normalised F from
        the one interpolated from its neighbours (``aic+``'s defensive weights), None for the
        methods that do not use it
    """

    index: np.ndarray
    receivers: Receivers
    radius: np.ndarray
    inserted: np.ndarray
    disagreement: np.ndarray | None = None

    def __len__(self):
        return int(self.index.size)

    def __repr__(self):
        return f"CachePoints(n={len(self)}, inserted={int(self.inserted.sum())})"


def place_random(n_receivers: int, count: int, seed: int) -> np.ndarray:
    """``count`` distinct receiver indices chosen uniformly (all of them if fewer), decided by ``seed``.

    Uniform over receivers is uniform over image-space positions of visible surfaces, as
    importance caching places its cache points.
    """
    rng = np.random.Generator(np.random.Philox(key=[int(seed), 0x43414348]))  # 'CACH'
    count = min(int(count), int(n_receivers))
    return np.sort(rng.choice(n_receivers, size=count, replace=False)).astype(np.int64)


def cache_point_radius(positions: np.ndarray, neighbours: int, fallback: float) -> np.ndarray:
    """Region radius of each cache point: the distance to its ``neighbours``-th nearest other cache point.

    That is about the distance over which the cache point is interpolated (each receiver uses
    its ``neighbours`` nearest cache points).  ``fallback`` when there are too few cache points.
    """
    n = len(positions)
    if n <= 1:
        return np.full(n, float(fallback))
    k = min(neighbours, n - 1) + 1
    d, _ = cKDTree(np.asarray(positions, np.float64)).query(positions, k=k)
    return np.asarray(d[:, -1], np.float64)

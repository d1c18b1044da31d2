"""Which cache points a receiver interpolates: the M nearest in position and normal (scipy cKDTree).

Keys are 6-D: ``(p / (NORMAL_SCALE * extent), n)``, so a normal turned by 60 degrees
(|dn| = 1) counts as much as a step of ``NORMAL_SCALE`` (5 %) of the scene's diagonal:
cache points on differently oriented surfaces (the other side of a crease, a wall behind a
thin object) are rarely picked over cache points on the receiver's own surface.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..points import Receivers

__all__ = ["NORMAL_SCALE", "lookup_keys", "nearest_cache_points", "equal_weights"]

NORMAL_SCALE = 0.05


def lookup_keys(position: np.ndarray, normal: np.ndarray, extent: float) -> np.ndarray:
    """(n, 6) float64 kNN keys of points with unit normals."""
    s = 1.0 / (NORMAL_SCALE * max(float(extent), 1e-30))
    return np.hstack([np.asarray(position, np.float64) * s, np.asarray(normal, np.float64)])


def nearest_cache_points(receivers: Receivers, cache_points: Receivers, m: int, extent: float):
    """The ``m`` nearest cache points of every receiver: ``(rec (n, m) int32, key distance (n, m))``.

    Receivers get -1 (and distance inf) for the slots beyond the number of cache points.
    """
    n, r = len(receivers), len(cache_points)
    rec = np.full((n, m), -1, np.int32)
    dist = np.full((n, m), np.inf)
    if n == 0 or r == 0:
        return rec, dist
    k = min(m, r)
    tree = cKDTree(lookup_keys(cache_points.position, cache_points.normal, extent))
    d, i = tree.query(lookup_keys(receivers.position, receivers.normal, extent), k=k, workers=-1)
    d, i = d.reshape(n, k), i.reshape(n, k)
    rec[:, :k] = i
    dist[:, :k] = d
    return rec, dist


def equal_weights(rec: np.ndarray) -> np.ndarray:
    """Importance caching's interpolation: every found cache point weighs the same."""
    return (rec >= 0).astype(np.float32)

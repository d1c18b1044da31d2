"""Which cache points a receiver interpolates (aic_cl/cache/lookup.py): the M nearest in 6-D keys
of position and normal, against a brute-force search."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from aic_cl.cache.lookup import NORMAL_SCALE, equal_weights, lookup_keys, nearest_cache_points
from aic_cl.points import Receivers


def _points(rng, n, extent):
    nrm = rng.standard_normal((n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    z = np.zeros((n, 3))
    return Receivers(rng.random((n, 3)) * extent, nrm, z, z, np.arange(n))


@pytest.mark.parametrize("n, r, m", [(1, 1, 1), (255, 3, 3), (256, 257, 3), (257, 1019, 5), (1019, 2, 3),
                                     (4099, 64, 3)])
def test_nearest_cache_points_are_the_nearest_keys(n, r, m):
    """The m nearest cache points by key distance, nearest first, against every pair's distance
    (ties have probability zero with random points); slots beyond the cache point count are -1
    with distance inf."""
    rng = np.random.default_rng(n + r + m)
    extent = 7.0
    receivers, cache_points = _points(rng, n, extent), _points(rng, r, extent)
    rec, dist = nearest_cache_points(receivers, cache_points, m, extent)
    assert rec.shape == dist.shape == (n, m) and rec.dtype == np.int32
    d = cdist(lookup_keys(receivers.position, receivers.normal, extent),
              lookup_keys(cache_points.position, cache_points.normal, extent))
    k = min(m, r)
    want = np.argsort(d, axis=1, kind="stable")[:, :k]
    np.testing.assert_array_equal(rec[:, :k], want)
    np.testing.assert_allclose(dist[:, :k], np.take_along_axis(d, want, axis=1), rtol=1e-12)
    assert (rec[:, k:] == -1).all() and np.isinf(dist[:, k:]).all()


def test_a_turned_normal_counts_as_a_step_of_a_twentieth_of_the_scene():
    """Keys: position / (NORMAL_SCALE x extent) and the unit normal, so a normal turned by 60
    degrees (|dn| = 1) weighs as much as a step of 5 % of the extent, and a cache point on the other
    side of a thin wall (opposite normal, |dn| = 2) is farther than one 9 % away on the
    receiver's own surface."""
    extent = 3.0
    up, turned, down = [0, 0, 1.0], [np.sqrt(0.75), 0, 0.5], [0, 0, -1.0]
    x = Receivers([[1.0, 1.0, 1.0]], [up], [[0, 0, 0]], [[0, 0, 0]], [0])
    step = NORMAL_SCALE * extent
    recs = Receivers([[1.0, 1.0, 1.0], [1.0 + 1.8 * step, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0 + 0.99 * step, 1.0]],
                     [down, up, turned, up], np.zeros((4, 3)), np.zeros((4, 3)), np.arange(4))
    rec, dist = nearest_cache_points(x, recs, 4, extent)
    np.testing.assert_array_equal(rec[0], [3, 2, 1, 0])
    np.testing.assert_allclose(dist[0], [0.99, 1.0, 1.8, 2.0], rtol=1e-6)


def test_no_cache_points_or_no_receivers():
    rng = np.random.default_rng(0)
    pts = _points(rng, 5, 1.0)
    rec, dist = nearest_cache_points(pts, pts.take(slice(0, 0)), 3, 1.0)
    assert (rec == -1).all() and np.isinf(dist).all() and rec.shape == (5, 3)
    rec, dist = nearest_cache_points(pts.take(slice(0, 0)), pts, 3, 1.0)
    assert rec.shape == dist.shape == (0, 3)
    np.testing.assert_array_equal(equal_weights(np.array([[2, -1, 0]])), [[1, 0, 1]])

"""The alpha-max partition of the cache point distributions (aic_cl/cache/distributions.py,
cl/distributions.cl) against its numpy twin."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401

from aic_cl.cache.distributions import alpha_max_premultiply, alpha_max_premultiply_np


def _weights(rng, R, T, m):
    """(R, T, m) float32 weights over many magnitudes, with zeros, a zero-mass row, and ties:
    in cache point 0 technique 1 copies technique 0 (with the same alpha the two tie everywhere)."""
    w = (rng.random((R, T, m)) * 10.0 ** rng.uniform(-20, 20, (R, T, 1))).astype(np.float32)
    w[rng.random(w.shape) < 0.3] = 0
    if T > 1:
        w[0, 1] = w[0, 0]
        w[-1, -1] = 0  # a zero-mass row never wins
    return w


@pytest.mark.parametrize("m", [1, 255, 256, 257, 1019, 4099])
@pytest.mark.parametrize("R, T", [(1, 1), (1, 4), (3, 4), (257, 4), (5, 3)])
def test_alpha_max_premultiply_matches_twin(ctx_factory, R, T, m):
    """Bit for bit (the kernel only copies or zeroes weights, and both pick the first of equal
    maxima of alpha_t w / mass in float32); each (cache point, VPL) keeps at most one technique,
    exactly one where any of its weights is positive."""
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(R * 1000 + T * 10 + m)
    w = _weights(rng, R, T, m)
    alpha = rng.uniform(0.5, 2.0, T).astype(np.float32)
    if T > 1:
        alpha[1] = alpha[0]
    got = alpha_max_premultiply(queue, w, alpha).get()
    assert got.shape == (R * T * m,) and got.dtype == np.float32
    got = got.reshape(R, T, m)
    np.testing.assert_array_equal(got.view(np.uint32), alpha_max_premultiply_np(w, alpha).view(np.uint32))
    kept = got > 0
    assert (kept.sum(axis=1) <= 1).all()
    np.testing.assert_array_equal(kept.any(axis=1), (w > 0).any(axis=1))
    np.testing.assert_array_equal(got[kept], w[kept])
    if T > 1:
        assert not kept[0, 1].any()  # ties go to the lowest technique
        assert not kept[-1, -1].any()


def test_alpha_max_premultiply_of_nothing(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    for shape in ((0, 4, 5), (3, 4, 0)):
        assert alpha_max_premultiply(queue, np.zeros(shape, np.float32), np.ones(4)).get().shape == (0,)

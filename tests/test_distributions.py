"""The alpha-max partition of the cache point distributions and the mixture sampler's one row
per cache point (aic_cl/cache/distributions.py, cl/distributions.cl) against their numpy twins."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401

from aic_cl.cache.distributions import (alpha_max_mixture, alpha_max_mixture_np, alpha_max_premultiply,
                                        alpha_max_premultiply_np)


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


@pytest.mark.parametrize("m", [1, 255, 256, 257, 1019, 4099])
@pytest.mark.parametrize("R, T", [(1, 1), (1, 4), (3, 4), (257, 4), (5, 3)])
def test_alpha_max_mixture_matches_twin(ctx_factory, R, T, m):
    """Bit for bit (the same partition; one product per entry, masses summed in the same
    order); and the row is the fraction-weighted sum of the partitioned techniques, each
    normalised: sum_t c_t w'_t / mass'_t to float32 rounding, with the zero-mass technique
    (the last of the last cache point) adding nothing."""
    queue = cl.CommandQueue(ctx_factory())
    rng = np.random.default_rng(R * 1000 + T * 10 + m + 1)
    w = _weights(rng, R, T, m)
    alpha = rng.uniform(0.5, 2.0, T).astype(np.float32)
    frac = rng.uniform(0.05, 1.0, T)
    got = alpha_max_mixture(queue, w, alpha, frac).get()
    assert got.shape == (R, m) and got.dtype == np.float32
    np.testing.assert_array_equal(got.view(np.uint32), alpha_max_mixture_np(w, alpha, frac).view(np.uint32))
    part = alpha_max_premultiply_np(w, alpha).astype(np.float64)
    mass = part.sum(axis=2, keepdims=True)
    want = (frac[None, :, None] * np.divide(part, mass, out=np.zeros_like(part), where=mass > 0)).sum(axis=1)
    np.testing.assert_allclose(got, want, rtol=2e-6, atol=0)
    np.testing.assert_array_equal(got > 0, (part > 0).any(axis=1))


def test_alpha_max_mixture_of_a_cache_point_with_one_technique_left(ctx_factory):
    """A cache point whose techniques are all zero but one (every VPL occluded and facing away
    but for C): its row is that technique's distribution alone; a cache point with no weight
    at all gives a zero row; no entry is negative or not finite."""
    queue = cl.CommandQueue(ctx_factory())
    m = 301
    w = np.zeros((3, 4, m), np.float32)
    w[0, 3] = 1.0                     # C alone
    w[1, 1, 7:40] = 2.0 ** -100       # U alone, tiny weights
    w[1, 3] = 0.0
    frac = (0.85, 0.05, 0.05, 0.05)
    got = alpha_max_mixture(queue, w, np.asarray(frac) * np.ones(4), frac).get()
    np.testing.assert_allclose(got[0] / got[0].sum(), 1 / m, rtol=1e-6)
    assert (got[1, 7:40] > 0).all() and (got[1, :7] == 0).all() and (got[1, 40:] == 0).all()
    np.testing.assert_allclose(got[1, 7:40].sum(), 0.05, rtol=1e-6)  # c_U / mass' x mass'
    assert (got[2] == 0).all() and np.isfinite(got).all()


def test_alpha_max_mixture_of_nothing(ctx_factory):
    queue = cl.CommandQueue(ctx_factory())
    for shape in ((0, 4, 5), (3, 4, 0)):
        out = alpha_max_mixture(queue, np.zeros(shape, np.float32), np.ones(4), np.ones(4))
        assert out.shape == (shape[0], shape[2])

"""Property-based tests (hypothesis) of the CDF build/sample pair and the interpolation weights."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from aic_cl import opencl
from aic_cl.cache.weights import clarberg_weights, clarberg_weights_np
from aic_cl.cdf import build_cdfs, sample_rows
from aic_cl.points import Receivers

QUEUE = None


def queue():
    global QUEUE
    if QUEUE is None:
        QUEUE = opencl.get_queue()
    return QUEUE


# weights: zeros, tiny, huge and ordinary values, in rows of awkward lengths
def _f32(lo, hi):  # float32 values (the kernels read float32 weights) between the nearest float32 bounds
    return st.floats(float(np.float32(lo)), float(np.float32(hi)), width=32)


weights = st.one_of(st.just(0.0), _f32(1e-30, 1e-20), _f32(1e-6, 1e3), _f32(1e6, 1e8))
PROFILE = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@PROFILE
@given(st.integers(1, 4).flatmap(lambda rows: st.integers(1, 600).flatmap(
    lambda n: hnp.arrays(np.float32, (rows, n), elements=weights))), st.integers(0, 2**31 - 1))
def test_cdf_build_and_sample(w, seed):
    table = build_cdfs(queue(), w)
    pdf, cdf, mass, flags = table.get()
    w64 = w.astype(np.float64)
    for r in range(w.shape[0]):
        total = w64[r].sum()
        if total == 0:
            assert flags[r] & 1 and not pdf[r].any() and not cdf[r].any()
            continue
        assert flags[r] == 0
        assert cdf[r, -1] == 1.0                                   # last entry exactly 1
        assert np.all(np.diff(cdf[r]) >= 0)                        # monotone
        np.testing.assert_allclose(pdf[r].astype(np.float64).sum(), 1.0, rtol=1e-5)  # pmf sums to 1
        np.testing.assert_allclose(pdf[r], w64[r] / total, rtol=1e-5, atol=1e-37)
    rng = np.random.default_rng(seed)
    k = 64
    rows = rng.integers(0, w.shape[0], k).astype(np.int32)
    u = rng.random(k).astype(np.float32)
    u[:2] = [0.0, np.float32(1 - 2.0**-24)]
    idx, p = sample_rows(queue(), table, rows, u)
    for r, i, pi in zip(rows, idx, p):
        if flags[r] & 1:
            assert i == -1 and pi == 0
            continue
        assert 0 <= i < w.shape[1]
        assert w[r, i] > 0                                          # never a zero-weight entry
        assert pi == pdf[r, i]                                      # the pdf of the drawn index is its pmf


unit3 = hnp.arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(lambda v: np.linalg.norm(v) > 1e-3)


@PROFILE
@given(st.integers(1, 40), st.integers(1, 30), st.floats(1e-3, 10.0), st.integers(0, 2**31 - 1))
def test_interpolation_weights_are_non_negative_and_normalised(n, r, d_max, seed):
    rng = np.random.default_rng(seed)

    def pts(k, spread):
        nrm = rng.standard_normal((k, 3)) + [0, 0, 2]
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        return Receivers(rng.random((k, 3)) * spread, nrm, np.zeros((k, 3)), np.ones((k, 3)), np.arange(k))

    x, recs = pts(n, 1.0), pts(r, 1.0)
    rec = rng.integers(-1, r, (n, 3)).astype(np.int32)
    rec[0, 0] = 0
    recs.position[0] = x.position[0]  # a cache point exactly at a receiver
    w = clarberg_weights(queue(), x, recs, rec, d_max)
    assert np.all(np.isfinite(w)) and np.all(w >= 0)
    found = (rec >= 0).any(axis=1)
    np.testing.assert_allclose(w.sum(axis=1)[found], 1.0, atol=1e-5)
    assert np.all(w[rec < 0] == 0)
    np.testing.assert_allclose(w, clarberg_weights_np(x, recs, rec, d_max), atol=1e-4)

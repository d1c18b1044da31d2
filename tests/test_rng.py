"""Philox4x32-10 on the device against its numpy twin and Random123's known-answer vectors."""

import numpy as np
import pyopencl as cl
import pytest
from pyopencl.tools import pytest_generate_tests_for_pyopencl as pytest_generate_tests  # noqa: F401

from aic_cl import rng

# Random123's kat_vectors for philox4x32_10: (counter, key) -> output
KAT = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
     (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1)),
]


@pytest.mark.parametrize("ctr, key, expect", KAT)
def test_twin_matches_known_answers(ctr, key, expect):
    out = rng.philox4x32(np.array([ctr], np.uint32), np.array([key], np.uint32))
    assert tuple(int(x) for x in out[0]) == expect


@pytest.mark.parametrize("n", [1, 255, 257, 4099])
def test_device_words_equal_twin(ctx_factory, n):
    queue = cl.CommandQueue(ctx_factory())
    r = np.random.default_rng(n)
    pixel = r.integers(0, 2**32, n, dtype=np.uint64)
    sample = r.integers(0, 2**32, n, dtype=np.uint64)
    for seed, stream in [(0, 0), (7, 3), (2**32 - 1, 2**32 - 1)]:
        dev = rng.rng_words(queue, seed, pixel, sample, stream)
        np.testing.assert_array_equal(dev, rng.rng_words_np(seed, pixel, sample, stream))


def test_uniforms_are_in_range_and_uniform():
    w = rng.rng_words_np(1, np.arange(250000), 0, 0)
    u = rng.uniform_from_bits(w).ravel()
    assert u.dtype == np.float32 and u.min() >= 0 and u.max() <= 1 - 2.0**-24
    assert rng.uniform_from_bits(np.array([0xFFFFFFFF], np.uint32))[0] == np.float32(1 - 2.0**-24)
    counts = np.bincount((u * 64).astype(int), minlength=64)
    from scipy.stats import chisquare
    assert chisquare(counts).pvalue > 1e-3


@pytest.mark.parametrize("n", [1, 63, 1000])
def test_eight_lane_words_equal_the_one_lane_words(ctx_factory, n):
    """rng_words8 (the sampler's form: 8 consecutive sample counters at once) gives exactly
    rng_words' words for each lane, including sample counters that wrap past 2^32."""
    import pyopencl.array as cla

    from aic_cl import opencl
    queue = cl.CommandQueue(ctx_factory())
    r = np.random.default_rng(n)
    pixel = r.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32)
    sample = r.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32)
    sample[0] = 2**32 - 3  # lanes 3.. wrap to 0, 1, ...
    out = cla.empty(queue, (32 * n,), np.uint32)
    opencl.run(queue, "rng", "rng_fill8", n, 77, 5, n, pixel, sample, out)
    got = out.get().reshape(n * 8, 4)
    lanes = (sample[:, None].astype(np.uint64) + np.arange(8, dtype=np.uint64)) % 2**32
    want = rng.rng_words_np(77, np.repeat(pixel, 8), lanes.reshape(-1), 5)
    np.testing.assert_array_equal(got, want)

"""Counter-based random numbers: Philox4x32-10 keyed by (seed, pixel, sample, stream).

The device side is ``cl/rng.h`` (Random123's Philox through pyopencl); this module is its
numpy twin and a launcher used by the tests.  See ``cl/rng.h`` for the key and counter
layout.  Identical words on host and device, so the twins of sampling kernels draw the
same samples.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from . import opencl

__all__ = ["philox4x32", "rng_words_np", "uniform_from_bits", "rng_words", "RNG_SALT"]

RNG_SALT = 0x41494321
_M0, _M1 = np.uint64(0xD2511F53), np.uint64(0xCD9E8D57)
_W0, _W1 = 0x9E3779B9, 0xBB67AE85
_MASK = np.uint64(0xFFFFFFFF)


def philox4x32(ctr, key, rounds: int = 10) -> np.ndarray:
    """Philox4x32 (Salmon et al. 2011) over arrays: ``ctr`` (n, 4), ``key`` (n, 2) uint32 -> (n, 4) uint32."""
    c = [np.asarray(ctr, np.uint64)[..., i] for i in range(4)]
    k0 = np.asarray(key, np.uint64)[..., 0].copy()
    k1 = np.asarray(key, np.uint64)[..., 1].copy()
    for r in range(rounds):
        if r:
            k0 = (k0 + np.uint64(_W0)) & _MASK
            k1 = (k1 + np.uint64(_W1)) & _MASK
        p0 = _M0 * c[0]
        p1 = _M1 * c[2]
        hi0, lo0 = p0 >> np.uint64(32), p0 & _MASK
        hi1, lo1 = p1 >> np.uint64(32), p1 & _MASK
        c = [hi1 ^ c[1] ^ k0, lo1, hi0 ^ c[3] ^ k1, lo0]
    return np.stack(c, axis=-1).astype(np.uint32)


def rng_words_np(seed: int, pixel, sample, stream: int) -> np.ndarray:
    """Twin of ``rng_words`` in ``cl/rng.h``: (n, 4) uint32."""
    pixel = np.asarray(pixel, np.uint64)
    sample = np.broadcast_to(np.asarray(sample, np.uint64), pixel.shape)
    n = pixel.shape
    ctr = np.stack([pixel, sample, np.full(n, stream, np.uint64), np.zeros(n, np.uint64)], axis=-1)
    key = np.stack([np.full(n, seed, np.uint64), np.full(n, RNG_SALT, np.uint64)], axis=-1)
    return philox4x32(ctr, key)


def uniform_from_bits(words) -> np.ndarray:
    """32-bit words -> float32 in [0, 1 - 2^-24] (the top 24 bits), as ``uniform_from_bits`` in rng.h."""
    return ((np.asarray(words, np.uint32) >> np.uint32(8)).astype(np.float32) * np.float32(2.0**-24))


def rng_words(queue: cl.CommandQueue, seed: int, pixel, sample, stream: int) -> np.ndarray:
    """The device's words for the given counters, (n, 4) uint32 (for tests)."""
    pixel = np.ascontiguousarray(pixel, np.uint32).reshape(-1)
    sample = np.broadcast_to(sample, pixel.shape)
    n = pixel.size
    out = cla.empty(queue, (n, 4), np.uint32)
    opencl.run(queue, "rng", "rng_fill", n, seed, stream, n, pixel, sample, out)
    return out.get()

"""Interpolation weights of a receiver's cache points (Clarberg and Akenine-Moller 2008, as
adaptive importance caching's eqs. 2-4) and the insertion criterion's L1 distance.

Kernels in ``cl/weights.cl`` (the degenerate cases are documented there); numpy twins here.

Settings (paper values): M = 3 cache points, theta_max = pi / 6, lambda = 5.  d_max, the
maximum search range, is not given by the paper; the default is twice the median over
cache points of the distance to their M-th nearest other cache point, so that a receiver's usual
neighbours fall well inside it wherever the cache points are dense or sparse.
"""

from __future__ import annotations

import math

import numpy as np
import pyopencl.array as cla

from .. import opencl
from ..opencl import columns
from ..points import Receivers

__all__ = ["THETA_MAX", "LAMBDA", "clarberg_weights", "clarberg_weights_np", "interpolation_l1",
           "interpolation_l1_np", "w_floor", "defensive_weights"]

THETA_MAX = math.pi / 6
LAMBDA = 5.0


def w_floor(theta_max: float = THETA_MAX, lam: float = LAMBDA) -> float:
    """w(d_max, theta_max): the unnormalised weight at the edge of the search range."""
    if not 0 < theta_max <= math.pi:
        raise ValueError(f"theta_max {theta_max} must lie in (0, pi]")
    return (1 - theta_max / math.pi) * (1 - 1 / (1 + lam))


def clarberg_weights(queue, receivers: Receivers, cache_points: Receivers, rec: np.ndarray, d_max: float,
                     theta_max: float = THETA_MAX, lam: float = LAMBDA) -> np.ndarray:
    """Normalised weights (n, M) float32 of each receiver's cache points ``rec`` (n, M) (-1: none)."""
    n, m = rec.shape
    if not len(cache_points):
        return np.zeros((n, m), np.float32)
    out = cla.empty(queue, (n, m), np.float32)
    opencl.run(queue, ("weights", (f"-DAIC_M={m}",)), "clarberg_weights", n, n, rec, *columns(receivers.position),
               *columns(receivers.normal), *columns(cache_points.position), *columns(cache_points.normal), 1.0 / d_max, lam,
               w_floor(theta_max, lam), out)
    return out.get()


def clarberg_weights_np(receivers: Receivers, cache_points: Receivers, rec: np.ndarray, d_max: float,
                        theta_max: float = THETA_MAX, lam: float = LAMBDA) -> np.ndarray:
    """Twin of :func:`clarberg_weights`, float64."""
    found = rec >= 0
    r = np.maximum(rec, 0)
    x = receivers.position.astype(np.float64)[:, None]
    n = receivers.normal.astype(np.float64)[:, None]
    dv = cache_points.position.astype(np.float64)[r] - x
    d = np.linalg.norm(dv, axis=-1)
    nk = cache_points.normal.astype(np.float64)[r]
    theta = np.arctan2(np.linalg.norm(np.cross(np.broadcast_to(n, nk.shape), nk), axis=-1), (n * nk).sum(-1))
    dp = d / d_max
    w = (1 - theta / np.pi) * (1 - dp / (1 + lam * dp))
    wf = w_floor(theta_max, lam)
    what = (w - wf) / (1 - wf)
    v = dv / np.where(d > 0, d, 1.0)[..., None]
    sin2 = (np.cross(np.broadcast_to(n, v.shape), v) ** 2).sum(-1)
    dirf = np.where(d > 0, np.sqrt(sin2 / (1 + np.abs((n * v).sum(-1)))), 1.0)
    wk = np.where(found & (what > 0) & (dp <= 1), dirf * what, 0.0)
    s = wk.sum(axis=1, keepdims=True)
    cnt = found.sum(axis=1, keepdims=True)
    equal = np.where(found, 1.0 / np.maximum(cnt, 1), 0.0)
    return np.where(s > 0, wk / np.where(s > 0, s, 1), equal)


def interpolation_l1(queue, pdf, nb: np.ndarray, nw: np.ndarray) -> np.ndarray:
    """(R,) float32: L1 distance of each cache point's pdf row to the mix of its neighbours' rows.

    ``pdf`` (R', nv) float32 device or host array, R' >= R (rows from R on are not read: a
    caller may fill a buffer sized for its whole budget); ``nb`` (R, M) neighbour cache points
    (-1: none), ``nw`` (R, M) their weights (normalised)."""
    R, m = nb.shape
    nv = pdf.shape[-1] if len(pdf.shape) == 2 else pdf.size // max(R, 1)
    out = cla.empty(queue, (R,), np.float32)
    # work-groups of 8 cache points: a render asks for a few dozen to a few thousand cache points,
    # and groups of 64 would leave a few dozen to one core
    opencl.run(queue, ("weights", (f"-DAIC_M={m}",)), "interpolation_l1", (R if nv else 0), R, nv, pdf, nb, nw, out,
               local=(8,))
    return out.get()


def interpolation_l1_np(pdf: np.ndarray, nb: np.ndarray, nw: np.ndarray) -> np.ndarray:
    """Twin of :func:`interpolation_l1`, float64."""
    pdf = np.asarray(pdf, np.float64)
    w = np.where(nb >= 0, nw, 0.0)
    interp = np.einsum("rk,rkj->rj", w, pdf[np.maximum(nb, 0)])
    return np.abs(pdf - interp).sum(axis=1)


def defensive_weights(weights: np.ndarray, rec: np.ndarray, disagreement: np.ndarray) -> np.ndarray:
    """``aic+``'s interpolation: each receiver's ``weights`` (n, M) of its cache points ``rec``
    (n, M; -1: none) mixed with equal weights over them, in the share
    ``eps = min(1, max_k disagreement[rec_k] / 2)``; ``disagreement`` (R,) the L1 distance in
    [0, 2] of each cache point's normalised F from the one interpolated from its neighbours
    (:func:`interpolation_l1`).  Where the cache points agree, the weights stay as given;
    where one of them differs wholly from its neighbours, they are equal weights, so no cache
    point's distribution decides a receiver's pdf alone where its neighbours' tell otherwise.
    (n, M) float32, normalised over the found cache points (the equal part covers every found
    one, so a receiver with a found cache point keeps a positive sum)."""
    # float32 with few full-size temporaries: at 786,432 receivers a float64 version spent
    # 0.3-1 s (most of it faulting in fresh pages), a visible share of an equal-time budget
    w = np.asarray(weights, np.float32)
    n, m = w.shape
    found = rec >= 0
    d = np.asarray(disagreement, np.float32)
    if m == 0 or not len(d):
        eps = np.zeros((n, 1), np.float32)
    else:
        dk = d[np.clip(rec, 0, len(d) - 1)]
        dk[~found] = 0
        eps = np.minimum(dk.max(axis=1, keepdims=True) * np.float32(0.5), np.float32(1))
    s = w.sum(axis=1, keepdims=True)
    out = w * np.divide(1 - eps, s, out=np.zeros_like(s), where=s > 0)
    out += np.where(found, eps / np.maximum(found.sum(axis=1, keepdims=True), 1).astype(np.float32), np.float32(0))
    return out

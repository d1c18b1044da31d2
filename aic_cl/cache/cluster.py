"""Clustering shading points in 6-D (positions and normals), as adaptive importance caching's section 4.1.

A shading point is ``(p', n)``: its position normalised into [-1, 1]^3 by the bounding box
of all shading points (the longest side maps to [-1, 1], proportions kept, so distances
stay isotropic), and its unit normal (also in [-1, 1]^3).  The bounding box of a cluster is
split at its midpoint along its longest axis.  Splitting stops when a cluster holds fewer
than ``max_count`` points or its box is smaller than ``min_extent`` along every axis.

The paper leaves the thresholds open; here they come from the cache-point budget: the
cluster with the most points is split first, until ``target`` clusters exist (or no
cluster may be split).  That is the recursive split with the count threshold set to the
size that yields ``target`` clusters, and it makes the number of initial cache points
exact, so that part of the budget is left for insertion by construction.
"""

from __future__ import annotations

import heapq

import numpy as np

__all__ = ["cluster_keys", "cluster_points", "one_per_cluster"]


def cluster_keys(position: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(n, 6) float64: positions normalised into [-1, 1]^3 (aspect kept), then normals."""
    p = np.asarray(position, np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    half = max(float((hi - lo).max()) / 2, 1e-30)
    return np.hstack([(p - (lo + hi) / 2) / half, np.asarray(normal, np.float64)])


def cluster_points(keys: np.ndarray, target: int, min_extent: float = 1e-3) -> np.ndarray:
    """Cluster label (n,) int64 of every point, labels 0 .. K-1 with K <= ``target``.

    Every point gets exactly one label.  A cluster whose box is below ``min_extent`` on
    every axis (in the normalised units) is never split.
    """
    n = len(keys)
    if n == 0:
        return np.zeros(0, np.int64)
    target = max(1, int(target))
    # heap of (-count, tie, member indices); members are index arrays into keys
    heap = [(-n, 0, np.arange(n))]
    final = []
    tie = 1
    while heap and len(heap) + len(final) < target:
        negc, _, idx = heapq.heappop(heap)
        k = keys[idx]
        lo, hi = k.min(axis=0), k.max(axis=0)
        ext = hi - lo
        axis = int(np.argmax(ext))
        if ext[axis] <= min_extent or len(idx) < 2:
            final.append(idx)
            continue
        left = k[:, axis] <= (lo[axis] + hi[axis]) / 2  # the midpoint of a real extent: both halves non-empty
        for part in (idx[left], idx[~left]):
            heapq.heappush(heap, (-len(part), tie, part))
            tie += 1
    final.extend(item[2] for item in heap)
    labels = np.empty(n, np.int64)
    # label clusters in order of their smallest member, so labels do not depend on heap order
    final.sort(key=lambda a: int(a.min()))
    for c, idx in enumerate(final):
        labels[idx] = c
    return labels


def one_per_cluster(labels: np.ndarray, rng: np.random.Generator, exclude: np.ndarray | None = None) -> np.ndarray:
    """One random member per cluster (index (K,) into the points; -1 for a cluster with no
    member left when ``exclude`` (a bool mask of points already taken) is given)."""
    n = len(labels)
    k = int(labels.max()) + 1 if n else 0
    key = rng.random(n)
    if exclude is not None:
        key = np.where(exclude, np.inf, key)
    order = np.lexsort((key, labels))          # by cluster, then by random key
    first = np.searchsorted(labels[order], np.arange(k))
    pick = order[np.minimum(first, n - 1)]
    ok = (first < n) & (labels[pick] == np.arange(k)) & np.isfinite(key[pick])
    return np.where(ok, pick, -1)

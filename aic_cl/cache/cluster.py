"""Clustering shading points in 6-D (positions and normals), as adaptive importance caching's section 4.1.

A shading point is ``(p', n)``: its position normalised into [-1, 1]^3 by the bounding box
of all shading points (the longest side maps to [-1, 1], proportions kept, so distances
stay isotropic), and its unit normal (also in [-1, 1]^3).  The bounding box of a cluster is
split at its midpoint along its longest axis.  Splitting stops when a cluster holds fewer
than ``max_count`` points or its box is smaller than ``min_extent`` along every axis.

The paper leaves the thresholds open.  Two stop rules:

* :func:`cluster_points` (the default, ``cluster_stop="target"``): the thresholds come from
  the cache-point budget: the cluster with the most points is split first, until ``target``
  clusters exist (or no cluster may be split).  That is the recursive split with the count
  threshold set to the size that yields ``target`` clusters, and it makes the number of
  initial cache points exact, so that part of the budget is left for insertion by
  construction.
* :func:`cluster_points_thresholds` (``cluster_stop="thresholds"``, the paper's rule as
  written): every cluster is split until it holds at most ``max_count`` points or its box
  is at most ``min_extent`` on every axis; the number of clusters is what the thresholds
  give.
"""

from __future__ import annotations

import heapq

import numpy as np

__all__ = ["cluster_keys", "cluster_points", "cluster_points_thresholds", "one_per_cluster"]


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

    The biggest cluster (ties: the one made first) is split next.  Each cluster is a
    contiguous range of a permuted copy of the keys, one row per dimension, so a split
    reads its range in place and partitions it stably; labels go to clusters in order of
    their smallest member.  (The same clusters as splitting index sets, in a fraction of
    the time: ``tests/test_aic.py`` keeps that form as the reference.)
    """
    n = len(keys)
    if n == 0:
        return np.zeros(0, np.int64)
    target = max(1, int(target))
    kt = np.ascontiguousarray(np.asarray(keys, np.float64).T)  # (d, n), permuted with `member`
    member = np.arange(n)
    # heap of (-count, tie, start, stop): the cluster is member[start:stop]
    heap = [(-n, 0, 0, n)]
    final = []
    tie = 1
    while heap and len(heap) + len(final) < target:
        _, _, a, b = heapq.heappop(heap)
        k = kt[:, a:b]
        lo, hi = k.min(axis=1), k.max(axis=1)
        ext = hi - lo
        axis = int(np.argmax(ext))
        if ext[axis] <= min_extent or b - a < 2:
            final.append((a, b))
            continue
        left = k[axis] <= (lo[axis] + hi[axis]) / 2  # the midpoint of a real extent: both halves non-empty
        perm = np.concatenate([np.flatnonzero(left), np.flatnonzero(~left)])  # a stable partition
        nl = int(np.count_nonzero(left))
        kt[:, a:b] = k.take(perm, axis=1)
        member[a:b] = member[a:b][perm]
        for part in ((a, a + nl), (a + nl, b)):
            heapq.heappush(heap, (-(part[1] - part[0]), tie) + part)
            tie += 1
    final.extend(item[2:] for item in heap)
    return _labels(member, final)


def cluster_points_thresholds(keys: np.ndarray, max_count: int, min_extent: float) -> np.ndarray:
    """Cluster label (n,) int64 of every point under the paper's stop rule: a cluster is split
    at its box's midpoint along the longest axis unless it holds at most ``max_count`` points
    or its box is at most ``min_extent`` on every axis (normalised units: positions in
    [-1, 1]^3, normals).  Labels 0 .. K-1 in order of each cluster's smallest member, as
    :func:`cluster_points`; K is whatever the thresholds give.
    """
    n = len(keys)
    if n == 0:
        return np.zeros(0, np.int64)
    max_count = max(1, int(max_count))
    kt = np.ascontiguousarray(np.asarray(keys, np.float64).T)  # (d, n), permuted with `member`
    member = np.arange(n)
    stack, final = [(0, n)], []
    while stack:
        a, b = stack.pop()
        if b - a <= max_count:
            final.append((a, b))
            continue
        k = kt[:, a:b]
        lo, hi = k.min(axis=1), k.max(axis=1)
        ext = hi - lo
        axis = int(np.argmax(ext))
        if ext[axis] <= min_extent:
            final.append((a, b))
            continue
        left = k[axis] <= (lo[axis] + hi[axis]) / 2  # the midpoint of a real extent: both halves non-empty
        perm = np.concatenate([np.flatnonzero(left), np.flatnonzero(~left)])  # a stable partition
        nl = int(np.count_nonzero(left))
        kt[:, a:b] = k.take(perm, axis=1)
        member[a:b] = member[a:b][perm]
        stack += [(a + nl, b), (a, a + nl)]
    return _labels(member, final)


def _labels(member: np.ndarray, final: list) -> np.ndarray:
    """Labels of clusters ``member[a:b]`` for ``(a, b)`` in ``final``, in order of their smallest member."""
    labels = np.empty(len(member), np.int64)
    # label clusters in order of their smallest member, so labels do not depend on the split order
    final = sorted(final, key=lambda r: int(member[r[0]:r[1]].min()))
    for c, (a, b) in enumerate(final):
        labels[member[a:b]] = c
    return labels


def one_per_cluster(labels: np.ndarray, rng: np.random.Generator, exclude: np.ndarray | None = None) -> np.ndarray:
    """One random member per cluster (index (K,) into the points; -1 for a cluster with no
    member left when ``exclude`` (a bool mask of points already taken) is given).

    Every point gets a uniform key (``rng.random(n)``, excluded points +inf); a cluster's
    pick is its member with the smallest key, the lowest index among equal keys."""
    labels = np.asarray(labels)
    n = len(labels)
    k = int(labels.max()) + 1 if n else 0
    key = rng.random(n)
    if exclude is not None:
        key = np.where(exclude, np.inf, key)
    pick = np.full(k, -1, np.int64)
    if n == 0:
        return pick
    by = np.argsort(labels, kind="stable")        # by cluster, members in index order
    counts = np.bincount(labels, minlength=k)
    seg = np.repeat(np.arange(k), counts)          # cluster of each position of `by`
    ks = key[by]
    starts = np.cumsum(counts) - counts
    used = counts > 0
    low = np.full(k, np.inf)
    low[used] = np.minimum.reduceat(ks, starts[used])
    at = np.flatnonzero(ks == low[seg])             # members holding their cluster's smallest key
    first = at[np.r_[True, seg[at[1:]] != seg[at[:-1]]]]
    pick[seg[first]] = by[first]
    return np.where((pick >= 0) & np.isfinite(key[np.maximum(pick, 0)]), pick, -1)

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

Both are numpy twins of :func:`cluster_labels`, which a render calls: the splits run on the
device (``cl/cluster.cl``), every cluster of a level of the split tree in one launch, and
the host replays the stop rule on the tree's counts.  A cluster's split depends on its
members alone, never on when it is split, so the labels are the twins' exactly.
"""

from __future__ import annotations

import heapq

import numpy as np
import pyopencl.array as cla

from .. import opencl

__all__ = ["cluster_keys", "cluster_labels", "cluster_order", "cluster_points", "cluster_points_thresholds",
           "one_per_cluster"]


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
        nl = _split_at_midpoint(kt, member, a, b, min_extent) if b - a >= 2 else None
        if nl is None:
            final.append((a, b))
            continue
        for part in ((a, a + nl), (a + nl, b)):
            heapq.heappush(heap, (-(part[1] - part[0]), tie) + part)
            tie += 1
    final.extend(item[2:] for item in heap)
    return _labels(member, final)


def _split_at_midpoint(kt: np.ndarray, member: np.ndarray, a: int, b: int, min_extent: float) -> int | None:
    """Split the cluster ``member[a:b]`` (keys ``kt[:, a:b]``, (d, n)) in place at its box's
    midpoint along the longest axis, the left points first (a stable partition); returns
    their count, or ``None`` (nothing moved) when the box is at most ``min_extent`` on every axis."""
    k = kt[:, a:b]
    lo, hi = k.min(axis=1), k.max(axis=1)
    ext = hi - lo
    axis = int(np.argmax(ext))
    if ext[axis] <= min_extent:
        return None
    left = k[axis] <= (lo[axis] + hi[axis]) / 2  # the midpoint of a real extent: both halves non-empty
    perm = np.concatenate([np.flatnonzero(left), np.flatnonzero(~left)])  # a stable partition
    nl = int(np.count_nonzero(left))
    kt[:, a:b] = k.take(perm, axis=1)
    member[a:b] = member[a:b][perm]
    return nl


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
        nl = _split_at_midpoint(kt, member, a, b, min_extent)
        if nl is None:
            final.append((a, b))
            continue
        stack += [(a + nl, b), (a, a + nl)]
    return _labels(member, final)


def cluster_labels(queue, keys: np.ndarray, target: int | None = None, *, max_count: int | None = None,
                   min_extent: float = 1e-3) -> np.ndarray:
    """Cluster label (n,) int64 of every point of ``keys`` (n, 6), split on the device.

    With ``target``: :func:`cluster_points` (the most populous cluster first until ``target``
    clusters exist); with ``max_count``: :func:`cluster_points_thresholds`.  The same labels
    as those twins, bit for bit.
    """
    keys = np.asarray(keys, np.float64)
    n = len(keys)
    if (target is None) == (max_count is None):
        raise ValueError("cluster_labels takes one stop rule: target or max_count")
    if keys.ndim != 2 or keys.shape[1] != 6:
        raise ValueError(f"cluster keys must be (n, 6), not {keys.shape}")
    if n == 0:
        return np.zeros(0, np.int64)
    tree = _SplitTree(queue, keys, min_extent)
    if max_count is not None:
        max_count = max(1, int(max_count))
        level = [0] if n > max_count else []
        while level:
            level = [c for c in tree.split(level) if tree.count(c) > max_count]
        return tree.labels([v for v in range(len(tree.start)) if tree.child[v] < 0])
    target = max(1, int(target))
    # split every cluster big enough to be split under the rule (about half the final mean
    # and more), a level per launch; the replay below splits any other one it reaches
    floor = max(2, n // (2 * target))
    level = [0] if target > 1 else []
    while level:
        level = [c for c in tree.split(level) if tree.count(c) >= floor]
    heap, final, tie = [(-n, 0, 0)], [], 1
    while heap and len(heap) + len(final) < target:
        _, _, v = heapq.heappop(heap)
        if tree.child[v] == _SplitTree.UNKNOWN:
            tree.split([v])
        if tree.child[v] == _SplitTree.LEAF:
            final.append(v)
            continue
        for c in (tree.child[v], tree.child[v] + 1):
            heapq.heappush(heap, (-tree.count(c), tie, c))
            tie += 1
    return tree.labels(final + [item[2] for item in heap])


class _SplitTree:
    """The split tree of the clustering, grown on the device: node v is the range
    ``start[v] .. stop[v]`` of the device's permuted points; ``child[v]`` its left child
    (the right one is next), ``LEAF`` when its box may not be split, ``UNKNOWN`` when not
    split yet.  Splitting a node permutes only within its range, so every node's range
    holds its members however deep the tree grows below it."""

    UNKNOWN, LEAF = -2, -1

    def __init__(self, queue, keys: np.ndarray, min_extent: float):
        self.queue, self.n, self.min_extent = queue, len(keys), float(min_extent)
        self.keys = cla.to_device(queue, np.ascontiguousarray(keys.T))  # (6, n): one row per coordinate
        self.member = cla.to_device(queue, np.arange(self.n, dtype=np.int32))
        self.tmp = cla.empty(queue, (6, self.n), np.float64)
        self.tmp_member = cla.empty(queue, (self.n,), np.int32)
        self.start, self.stop, self.child = [0], [self.n], [self.UNKNOWN]

    def count(self, v: int) -> int:
        return self.stop[v] - self.start[v]

    def split(self, nodes: list) -> list:
        """Split ``nodes`` (disjoint ranges) in one launch; their children, in order."""
        a = np.array([self.start[v] for v in nodes], np.int32)
        b = np.array([self.stop[v] for v in nodes], np.int32)
        nl = cla.empty(self.queue, (len(nodes),), np.int32)
        # a work-group per cluster: the clusters of a level spread over the cores
        opencl.run(self.queue, "cluster", "cluster_split", len(nodes), len(nodes), self.n, a, b, self.keys,
                   self.member, self.tmp, self.tmp_member, self.min_extent, nl, local=(1,))
        children = []
        for v, lo, hi, k in zip(nodes, a.tolist(), b.tolist(), nl.get().tolist()):
            if k < 0:
                self.child[v] = self.LEAF
                continue
            self.child[v] = len(self.start)
            self.start += [lo, lo + k]
            self.stop += [lo + k, hi]
            self.child += [self.UNKNOWN, self.UNKNOWN]
            children += [self.child[v], self.child[v] + 1]
        return children

    def labels(self, final: list) -> np.ndarray:
        """Labels of the clusters ``final`` (nodes whose ranges cover every point once), in
        order of their smallest member."""
        member = self.member.get().astype(np.int64)
        return _labels(member, [(self.start[v], self.stop[v]) for v in final])


def _labels(member: np.ndarray, final: list) -> np.ndarray:
    """Labels of clusters ``member[a:b]`` for ``(a, b)`` in ``final``, in order of their smallest member."""
    # label clusters in order of their smallest member, so labels do not depend on the split order
    final = sorted(final)
    starts = np.array([a for a, _ in final], np.int64)
    sizes = np.array([b - a for a, b in final], np.int64)
    low = np.minimum.reduceat(member, starts) if len(starts) else np.zeros(0, np.int64)
    rank = np.empty(len(final), np.int64)
    rank[np.argsort(low, kind="stable")] = np.arange(len(final))
    labels = np.empty(len(member), np.int64)
    labels[member] = np.repeat(rank, sizes)
    return labels


def cluster_order(labels: np.ndarray) -> tuple:
    """What :func:`one_per_cluster` sorts ``labels`` into, for callers that draw from the same
    clusters again and again: the points by cluster (members in index order), the cluster of
    each position, each cluster's first position and whether it has a member."""
    labels = np.asarray(labels)
    k = int(labels.max()) + 1 if len(labels) else 0
    by = np.argsort(labels, kind="stable")        # by cluster, members in index order
    counts = np.bincount(labels, minlength=k)
    seg = np.repeat(np.arange(k), counts)          # cluster of each position of `by`
    starts = np.cumsum(counts) - counts
    return by, seg, starts, counts > 0


def one_per_cluster(labels: np.ndarray, rng: np.random.Generator, exclude: np.ndarray | None = None,
                    order: tuple | None = None) -> np.ndarray:
    """One random member per cluster (index (K,) into the points; -1 for a cluster with no
    member left when ``exclude`` (a bool mask of points already taken) is given).

    Every point gets a uniform key (``rng.random(n)``, excluded points +inf); a cluster's
    pick is its member with the smallest key, the lowest index among equal keys.
    ``order``: :func:`cluster_order` of ``labels`` (computed here when None)."""
    labels = np.asarray(labels)
    n = len(labels)
    k = int(labels.max()) + 1 if n else 0
    key = rng.random(n)
    if exclude is not None:
        key = np.where(exclude, np.inf, key)
    pick = np.full(k, -1, np.int64)
    if n == 0:
        return pick
    by, seg, starts, used = cluster_order(labels) if order is None else order
    ks = key[by]
    low = np.full(k, np.inf)
    low[used] = np.minimum.reduceat(ks, starts[used])
    at = np.flatnonzero(ks == low[seg])             # members holding their cluster's smallest key
    first = at[np.r_[True, seg[at[1:]] != seg[at[:-1]]]]
    pick[seg[first]] = by[first]
    return np.where((pick >= 0) & np.isfinite(key[np.maximum(pick, 0)]), pick, -1)

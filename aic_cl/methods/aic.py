"""Adaptive importance caching (Yoshida, Nabata, Iwasaki, Dobashi, Nishita), sections 4.1-4.3.

Shares every stage with :mod:`aic_cl.methods.ic` (the four distributions, alpha-max
partition, CDFs, lookup of M = 3 cache points, one-sample MIS) and replaces two parts:

* **placement** (``place``): shading points clustered in 6-D (:mod:`aic_cl.cache.cluster`;
  where splitting stops is ``cluster_stop``), one random point per cluster as the initial
  cache points, then rounds of *adaptive insertion*: a cache point whose normalised full
  distribution F differs from the one interpolated from its M nearest other cache points by
  more than ``delta`` in L1 (an OpenCL reduction over the contribution matrix,
  ``interpolation_l1``) gets a new cache point at another random shading point of its own
  cluster.  Contributions are computed only for new cache points.  Rounds stop when fewer
  than ``min_insert`` cache points were added or the budget is spent.
* **interpolation** (``interpolation_weights``): Clarberg weights (eqs. 2-4,
  :mod:`aic_cl.cache.weights`), also used for the insertion criterion.

The budget is ``cache_points``, the same count ``ic`` uses, so equal-count comparisons are
fair: ``initial_fraction`` of it goes to clusters, the rest to insertion.  If a round
inserts fewer than ``min_insert`` while budget remains, delta is halved (at most 4 times)
so that the budget is spent; the delta reached is reported (``aic_delta``).

Ablations (the paper's section 5): ``aic-insert-only`` (clusters + insertion, equal weights)
and ``aic-weights-only`` (random cache points as ``ic``, Clarberg weights).

``aic+`` (beyond the paper): aic's cache points and table, and *defensive* interpolation
weights (:func:`aic_cl.cache.weights.defensive_weights`): each receiver mixes the Clarberg
weights with equal weights in a share that grows with how much its cache points disagree
with their neighbours (the insertion criterion's L1 distance, once more over the final
cache points).  docs/DESIGN.md, "aic+", says why.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from ..cache import (cluster_keys, cluster_labels, cluster_order, nearest_cache_points, one_per_cluster,
                     cache_point_contributions)
from ..cache.lookup import equal_weights
from ..cache.cache_points import cache_point_radius
from ..cache.weights import clarberg_weights, defensive_weights, interpolation_l1
from .ic import ImportanceCaching, Placement

__all__ = ["AdaptiveImportanceCaching", "AicInsertOnly", "AicWeightsOnly", "AicPlus", "default_dmax"]


def default_dmax(cache_points_position: np.ndarray, neighbours: int, extent: float) -> float:
    """Twice the median distance from a cache point to its ``neighbours``-th nearest other cache point."""
    if len(cache_points_position) < 2:
        return max(float(extent), 1e-30)
    r = cache_point_radius(cache_points_position, neighbours, fallback=extent)
    return max(2.0 * float(np.median(r)), 1e-6 * extent, 1e-30)


def _normalise_rows(f: np.ndarray, rows: int = 64) -> np.ndarray:
    """Each row of ``f`` (R, m) over its float64 sum (0 where it sums to 0), float32; ``rows``
    rows at a time, so the float64 temporaries stay in cache (each row's sum and quotients are
    the same whatever the block)."""
    out = np.empty(f.shape, np.float32)
    for r0 in range(0, len(f), rows):
        b = f[r0:r0 + rows]
        s = b.astype(np.float64).sum(axis=1, keepdims=True)
        out[r0:r0 + rows] = np.where(s > 0, b / np.where(s > 0, s, 1.0), 0.0)
    return out


class AdaptiveImportanceCaching(ImportanceCaching):
    name = "aic"
    insert = True
    clarberg = True

    def d_max(self, frame, positions) -> float:
        s = frame.settings
        return s.d_max if s.d_max else default_dmax(positions, s.neighbours, frame.scene.extent)

    def interpolation_weights(self, frame, cache_points, rec, key_dist, stats):
        if not self.clarberg:
            return equal_weights(rec)
        d_max = self.d_max(frame, cache_points.receivers.position)
        stats["aic_d_max"] = d_max
        with frame.stage("weights"):
            return clarberg_weights(frame.queue, frame.receivers, cache_points.receivers, rec, d_max)

    def _neighbour_weights(self, frame, pts):
        """Each cache point's M nearest *other* cache points and their interpolation weights."""
        m = frame.settings.neighbours
        nb, dist = nearest_cache_points(pts, pts, m + 1, frame.scene.extent)
        own = np.arange(len(pts))[:, None]
        # drop the cache point itself (normally the first column); keep M others
        others = np.where(nb == own, -1, nb)
        order = np.argsort(others < 0, axis=1, kind="stable")
        nb = np.take_along_axis(others, order, axis=1)[:, :m]
        if self.clarberg:
            w = clarberg_weights(frame.queue, pts, pts, nb, self.d_max(frame, pts.position))
        else:
            w = equal_weights(nb)
            w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-30)
        return nb, w

    def clusters(self, frame, budget: int) -> np.ndarray:
        """Cluster label of every receiver under the ``cluster_stop`` rule."""
        s = frame.settings
        rec = frame.receivers
        initial = max(1, int(round(s.initial_fraction * budget)))
        keys = cluster_keys(rec.position, rec.normal)
        if s.cluster_stop == "target":
            return cluster_labels(frame.queue, keys, initial)
        # midpoint splits leave clusters of about half to all of the count threshold: twice the
        # target rule's mean cluster gives about as many clusters as that rule
        count = s.cluster_count or -(-2 * len(rec) // initial)
        return cluster_labels(frame.queue, keys, max_count=count, min_extent=s.cluster_extent)

    @staticmethod
    def _add(frame, pts, count: int, f: np.ndarray, u: np.ndarray, pdf) -> int:
        """Rows ``count ..`` of ``f``, ``u`` (host) and ``pdf`` (device): the new cache points
        ``pts``' F, U and normalised F.  Returns the rows filled."""
        f_new, u_new = cache_point_contributions(frame, pts)
        end = count + len(pts)
        f[count:end], u[count:end] = f_new, u_new
        if f_new.size:
            cl.enqueue_copy(frame.queue, pdf.data, _normalise_rows(f_new), dst_offset=count * f.itemsize * f.shape[1])
        return end

    def place(self, frame) -> Placement:
        if not self.insert:
            return super().place(frame)
        s = frame.settings
        rec = frame.receivers
        n = len(rec)
        budget = min(int(s.cache_points), n)
        rng = np.random.Generator(np.random.Philox(key=[int(s.seed), 0x41494349]))  # 'AICI'
        with frame.stage("cache_clusters"):
            labels = self.clusters(frame, budget)
            order = cluster_order(labels)
            idx = one_per_cluster(labels, rng, order=order)
            idx = idx[idx >= 0]
            if len(idx) > budget:  # thresholds gave more clusters than cache points: the biggest get one
                big = np.argsort(-np.bincount(labels)[labels[idx]], kind="stable")
                idx = idx[np.sort(big[:budget])]
        taken = np.zeros(n, bool)
        taken[idx] = True
        # the cache points' F, U and normalised F, filled as cache points come: sized for the
        # whole budget, so a round copies its own rows only; the pdf lives on the device,
        # where the insertion criterion reads it
        m = len(frame.vpls)
        f, u = np.empty((budget, m), np.float32), np.empty((budget, m), np.float32)
        pdf = cla.empty(frame.queue, (budget, m), np.float32)
        count = self._add(frame, rec.take(idx), 0, f, u, pdf)
        inserted = np.zeros(len(idx), bool)
        delta, halvings, rounds = float(s.delta), 0, 0
        min_insert = s.min_insert or max(1, budget // 100)
        while len(idx) < budget:
            rounds += 1
            with frame.stage("cache_insertion"):
                pts = rec.take(idx)
                nb, nw = self._neighbour_weights(frame, pts)
                diff = interpolation_l1(frame.queue, pdf, nb, nw)
                cand = np.flatnonzero(diff > delta)
                cand = cand[np.argsort(-diff[cand], kind="stable")]
                # one new cache point per cluster per round, for the most different cache point in it
                clusters = labels[idx[cand]]
                _, first = np.unique(clusters, return_index=True)
                cand = cand[np.sort(first)]
                new = one_per_cluster(labels, rng, exclude=taken, order=order)[labels[idx[cand]]]
                new = new[new >= 0][: budget - len(idx)]
            if len(new):
                taken[new] = True
                count = self._add(frame, rec.take(new), count, f, u, pdf)
                idx = np.concatenate([idx, new])
                inserted = np.concatenate([inserted, np.ones(len(new), bool)])
            if len(new) < min_insert:
                if halvings >= 4 or len(idx) >= budget:
                    break
                delta, halvings = delta / 2, halvings + 1
        f, u = f[:count], u[:count]
        stats = dict(aic_initial=int((~inserted).sum()), aic_inserted=int(inserted.sum()), aic_rounds=rounds,
                     aic_delta=delta, aic_clusters=int(labels.max()) + 1 if n else 0)
        with frame.stage("cache_points"):
            return Placement(self.make_cache_points(frame, idx, inserted), fu=(f, u), stats=stats, pdf=pdf)


class AicInsertOnly(AdaptiveImportanceCaching):
    """Ablation: clustered cache points and adaptive insertion, importance caching's equal weights."""

    name = "aic-insert-only"
    clarberg = False


class AicWeightsOnly(AdaptiveImportanceCaching):
    """Ablation: random cache points as importance caching, Clarberg weights."""

    name = "aic-weights-only"
    insert = False


class AicPlus(AdaptiveImportanceCaching):
    """aic's placement and table; interpolation weights that fall back towards equal weights
    where a receiver's cache points disagree with their neighbours (defensive weights)."""

    name = "aic+"

    def cache(self, frame):
        placed = self.place(frame)
        cp = placed.cache_points
        f = placed.fu[0] if placed.fu is not None else None
        with frame.stage("weights"):
            if len(cp) > 1 and f is not None and f.shape[1]:
                nb, nw = self._neighbour_weights(frame, cp.receivers)
                # the insertion's normalised rows on the device, else F normalised here (the same rows)
                pdf = placed.pdf if placed.pdf is not None else _normalise_rows(f)
                d = interpolation_l1(frame.queue, pdf, nb, nw)
            else:  # one cache point (or none): nothing to disagree with
                d = np.zeros(len(cp), np.float32)
        cp = dataclasses.replace(cp, disagreement=np.asarray(d, np.float32))
        table = self.tables(frame, cp, fu=placed.fu)
        stats = dict(placed.stats, aic_disagreement_median=float(np.median(d)) if len(d) else 0.0)
        return self.lookup(frame, cp, table, stats)

    def interpolation_weights(self, frame, cache_points, rec, key_dist, stats):
        w = super().interpolation_weights(frame, cache_points, rec, key_dist, stats)
        d = cache_points.disagreement
        if d is None:
            d = np.zeros(len(cache_points), np.float32)
        with frame.stage("weights"):
            return defensive_weights(w, rec, d)

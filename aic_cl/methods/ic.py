"""Importance caching (Georgiev, Krivanek, Popov, Slusallek 2012) as the baseline.

* Placement: ``cache_points`` cache points at receivers chosen uniformly at random (``--seed``).
* At each cache point: every VPL's unoccluded contribution (OpenCL), its visibility (Embree)
  and the four distributions F, U, B, C (:mod:`aic_cl.cache.distributions`), partitioned
  by the alpha-max heuristic and turned into CDFs on the device.
* Interpolation: the M = 3 nearest cache points in position and normal, equal weights.
* Sampling: one-sample MIS over the four techniques' mixtures (``cl/sample.cl``), or, with
  ``sampler="mixture"``, one distribution per cache point: its techniques summed with their
  fractions at cache generation.

Fallback: the table carries one extra cache point whose only row is the VPL power
distribution (:meth:`aic_cl.points.VPLs.power`); a receiver with no usable cache point (no cache points at all, or, for methods with
distance-limited weights, none in range) mixes that one, so it still gets an unbiased
estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..cache import (TECHNIQUES, CachePoints, alpha_max_mixture, alpha_max_premultiply, equal_weights,
                     nearest_cache_points, place_random, cache_point_radius, technique_weight_tiles)
from ..cdf import CdfTable, Table16, build_cdfs, build_table16
from ..sample import Mixture
from .base import Cache, SampledMethod

__all__ = ["ImportanceCaching", "Placement"]


@dataclass(frozen=True)
class Placement:
    """Where a method put its cache points: ``cache_points``; ``fu`` the cache points' ``(F, U)`` when the
    placement computed them already (adaptive insertion does), so the table reuses them;
    ``stats`` the sidecar entries of the placement; ``pdf`` the device rows of F normalised
    per cache point when the placement has them (at least as many rows as cache points, in
    their order), so a method that reads them again need not normalise and upload F again."""

    cache_points: CachePoints
    fu: tuple | None = None
    stats: dict = field(default_factory=dict)
    pdf: object = None


class ImportanceCaching(SampledMethod):
    name = "ic"
    uses_cache = True

    # {{{ the three parts a method variant may replace

    def place(self, frame) -> Placement:
        """Random cache points (importance caching)."""
        with frame.stage("cache_points"):
            idx = place_random(len(frame.receivers), frame.settings.cache_points, frame.settings.seed)
            placed = Placement(self.make_cache_points(frame, idx))
            frame.instruments.count_bytes(placed.cache_points.receivers, placed.cache_points.radius)
            return placed

    def interpolation_weights(self, frame, cache_points: CachePoints, rec: np.ndarray, key_dist: np.ndarray,
                              stats: dict) -> np.ndarray:
        """(n, M) weights of each receiver's cache points: equal, as in importance caching.
        ``stats``: the cache's sidecar entries, for a variant to add to."""
        return equal_weights(rec)

    # }}}

    def make_cache_points(self, frame, idx, inserted=None) -> CachePoints:
        rec = frame.receivers.take(idx)
        radius = cache_point_radius(rec.position, frame.settings.neighbours, fallback=0.1 * frame.scene.extent)
        ins = np.zeros(len(idx), bool) if inserted is None else np.asarray(inserted, bool)
        return CachePoints(index=np.asarray(idx, np.int64), receivers=rec, radius=radius, inserted=ins)

    def tables(self, frame, cache_points: CachePoints, fu=None) -> CdfTable:
        """The CDF table of every cache point and of the fallback cache point, built a tile of
        cache points at a time, so memory holds the table and one tile: the techniques,
        alpha-max partitioned and interleaved (``sampler="techniques"``), or each cache point's
        one mixture of them (``sampler="mixture"``), as float32 CDFs or, with
        ``table="fixed16"``, as a :class:`aic_cl.cdf_table.Table16`."""
        s = frame.settings
        v = frame.vpls
        R, T, m = len(cache_points), len(TECHNIQUES), len(v)
        mixture = s.sampler == "mixture"
        table16 = mixture and s.table == "fixed16"
        if table16:
            table = Table16.allocate(frame.queue, R + 1, m)
        else:
            table = CdfTable.allocate(frame.queue, R + 1, 1 if mixture else T, m)
        build = build_table16 if table16 else build_cdfs
        # compare sample densities alpha_t c_t p_t, as the kernel does at the receiver
        alpha = np.asarray(s.alpha) * np.asarray(s.technique_fractions)

        def add(r0, w):
            with frame.stage("cache_distributions"):
                if mixture:
                    rows = alpha_max_mixture(frame.queue, w, alpha, s.technique_fractions)
                else:
                    rows = alpha_max_premultiply(frame.queue, w, alpha).reshape(len(w) * T, m)
                table.set_cache_points(frame.queue, r0, build(frame.queue, rows))
                frame.instruments.count_bytes(w, w.nbytes // (T if mixture else 1))  # weights read, rows written

        for r0, w in technique_weight_tiles(frame, cache_points, fu):
            add(r0, w)
        fallback = np.zeros((1, T, m), np.float32)
        fallback[0, T - 1] = v.power()
        add(R, fallback)
        return table

    def cache(self, frame) -> Cache:
        placed = self.place(frame)  # times its own stages
        cache_points = placed.cache_points
        table = self.tables(frame, cache_points, fu=placed.fu)
        return self.lookup(frame, cache_points, table, dict(placed.stats))

    def lookup(self, frame, cache_points: CachePoints, table: CdfTable, stats: dict) -> Cache:
        """The cache for the frame's receivers: each one's M nearest cache points of
        ``cache_points`` and their weights, over the distributions ``table``."""
        s = frame.settings
        with frame.stage("lookup"):
            rec, dist = nearest_cache_points(frame.receivers, cache_points.receivers, s.neighbours, frame.scene.extent)
            w = self.interpolation_weights(frame, cache_points, rec, dist, stats)
            none = ~(w > 0).any(axis=1)
            rec[none, 0], w[none, 0] = len(cache_points), 1.0  # the fallback cache point
            frame.instruments.count_bytes(frame.receivers.position, frame.receivers.normal, rec, dist, w)
        stats.update(cache_points_used=len(cache_points), fallback_receivers=int(none.sum()), table=table.kind,
                     search=s.search)
        if table.techniques == 1:  # the mixture sampler: the fractions are in the table's rows
            mix = Mixture(table=table, techniques=1, rec=rec, weight=w, fractions=np.ones(1, np.float32),
                          alpha=np.ones(1, np.float32), search=s.search)
        else:
            mix = Mixture(table=table, techniques=len(TECHNIQUES), rec=rec, weight=w,
                          fractions=np.asarray(s.technique_fractions, np.float32),
                          alpha=np.asarray(s.alpha, np.float32), balance=(s.mis == "balance"), search=s.search)
        return Cache(mix, cache_points, stats)

    def remix(self, frame, cache: Cache) -> Cache:
        """The same cache points and table; the frame's new receivers look up their nearest."""
        return self.lookup(frame, cache.cache_points, cache.mixture.table, dict(cache.stats))

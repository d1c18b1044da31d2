"""Importance caching (Georgiev, Krivanek, Popov, Slusallek 2012) as the baseline.

* Placement: ``cache_points`` records at receivers chosen uniformly at random (``--seed``).
* At each record: every VPL's unoccluded contribution (OpenCL), its visibility (Embree)
  and the four distributions F, U, B, C (:mod:`aic_cl.cache.distributions`), partitioned
  by the alpha-max heuristic and turned into CDFs on the device.
* Interpolation: the M = 3 nearest records in position and normal, equal weights.
* Sampling: one-sample MIS over the four techniques' mixtures (``cl/sample.cl``).

Fallback: the table carries one extra record whose only row is the VPL power
distribution (:meth:`aic_cl.points.VPLs.power`); a receiver with no usable record (no records at all, or, for methods with
distance-limited weights, none in range) mixes that one, so it still gets an unbiased
estimate.
"""

from __future__ import annotations

import numpy as np

from ..cache import (TECHNIQUES, CacheRecords, alpha_max_premultiply, equal_weights, nearest_records, place_random,
                     record_radius, record_weight_tiles)
from ..cdf import CdfTable, build_cdfs
from ..sample import Mixture
from .base import SampledMethod

__all__ = ["ImportanceCaching"]


class ImportanceCaching(SampledMethod):
    name = "ic"
    uses_cache = True

    # {{{ the three parts a method variant may replace

    def place(self, job) -> CacheRecords:
        """Random records (importance caching)."""
        with job.stage("cache_points"):
            idx = place_random(len(job.receivers), job.settings.cache_points, job.settings.seed)
            return self.make_records(job, idx)

    def interpolation_weights(self, job, records: CacheRecords, rec: np.ndarray, key_dist: np.ndarray) -> np.ndarray:
        """(n, M) weights of each receiver's records: equal, as in importance caching."""
        return equal_weights(rec)

    # }}}

    def make_records(self, job, idx, inserted=None) -> CacheRecords:
        rec = job.receivers.take(idx)
        radius = record_radius(rec.position, job.settings.neighbours, fallback=0.1 * job.scene.extent)
        ins = np.zeros(len(idx), bool) if inserted is None else np.asarray(inserted, bool)
        return CacheRecords(index=np.asarray(idx, np.int64), receivers=rec, radius=radius, inserted=ins)

    def tables(self, job, records: CacheRecords, fu=None) -> CdfTable:
        """The interleaved CDF table of every record's techniques, alpha-max partitioned, and
        of the fallback record; built a tile of records at a time, so memory holds the table
        and one tile."""
        s = job.settings
        v = job.vpls
        R, T, m = len(records), len(TECHNIQUES), len(v)
        table = CdfTable.allocate(job.queue, R + 1, T, m)
        # compare sample densities alpha_t c_t p_t, as the kernel does at the receiver
        alpha = np.asarray(s.alpha) * np.asarray(s.technique_fractions)

        def add(r0, w):
            with job.stage("cache_distributions"):
                part = alpha_max_premultiply(job.queue, w, alpha)
                table.set_records(job.queue, r0, build_cdfs(job.queue, part.reshape(len(w) * T, m)))

        for r0, w in record_weight_tiles(job, records, fu):
            add(r0, w)
        fallback = np.zeros((1, T, m), np.float32)
        fallback[0, T - 1] = v.power()
        add(R, fallback)
        return table

    def prepare(self, job) -> Mixture:
        s = job.settings
        records = self.place(job)  # times its own stages
        table = self.tables(job, records, fu=getattr(self, "_fu", None))
        self._fu = None  # the table holds what is needed of them
        with job.stage("lookup"):
            rec, dist = nearest_records(job.receivers, records.receivers, s.neighbours, job.scene.extent)
            w = self.interpolation_weights(job, records, rec, dist)
            none = ~(w > 0).any(axis=1)
            rec[none, 0], w[none, 0] = len(records), 1.0  # the fallback record
        job.records = records
        job.extra["cache_points_used"] = len(records)
        job.extra["fallback_receivers"] = int(none.sum())
        return Mixture(table=table, techniques=len(TECHNIQUES), rec=rec, weight=w,
                       fractions=np.asarray(s.technique_fractions, np.float32),
                       alpha=np.asarray(s.alpha, np.float32), balance=(s.mis == "balance"))

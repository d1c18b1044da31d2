"""The naive baseline: every pixel draws VPLs from one global distribution.

``uniform`` draws VPLs in proportion to their power (:meth:`aic_cl.points.VPLs.power`:
``Y(W)`` times the kind's power scale, plus ``Y(S) / pi`` for a glossy lobe; the stronger of the two
classic choices; ``UniformMethod(by_power=False)`` draws them uniformly).  No cache,
no visibility knowledge: the yardstick the caching methods must beat.
"""

from __future__ import annotations

import numpy as np

from ..cdf import build_cdfs
from ..sample import Mixture
from .base import Cache, SampledMethod

__all__ = ["UniformMethod"]


class UniformMethod(SampledMethod):
    name = "uniform"

    def __init__(self, by_power: bool = True):
        self.by_power = by_power

    def __repr__(self):
        return f"UniformMethod(by_power={self.by_power})"

    def cache(self, frame) -> Cache:
        with frame.stage("cache_distributions"):
            v = frame.vpls
            w = v.power().astype(np.float32) if self.by_power else np.ones(len(v), np.float32)
            table = build_cdfs(frame.queue, w.reshape(1, -1))
        return self._for_receivers(table, len(frame.receivers))

    @staticmethod
    def _for_receivers(table, n: int) -> Cache:
        return Cache(Mixture(table=table, techniques=1, rec=np.zeros((n, 1), np.int32),
                             weight=np.ones((n, 1), np.float32), fractions=np.ones(1, np.float32),
                             alpha=np.ones(1, np.float32)))

    def remix(self, frame, cache: Cache) -> Cache:
        """One distribution for every receiver: the same table, new receivers."""
        return self._for_receivers(cache.mixture.table, len(frame.receivers))

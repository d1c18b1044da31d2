"""What sampled methods share: a method prepares a :class:`aic_cl.sample.Mixture` (its
table of distributions and which records each receiver mixes); the driver then runs the
progressive render passes with it (:meth:`aic_cl.render.RenderJob.render_passes`)."""

from __future__ import annotations

import numpy as np

__all__ = ["SampledMethod"]


class SampledMethod:
    """Base of every method that draws VPLs per pixel instead of summing all of them."""

    name = "sampled"
    uses_cache = False

    def __repr__(self):
        return f"{type(self).__name__}()"

    def prepare(self, job):  # pragma: no cover - interface
        raise NotImplementedError

    def run(self, job) -> np.ndarray:
        return job.render_passes(self.prepare(job))

"""The all-VPL reference: every receiver sums every VPL, with a shadow ray each.

Exact for the VPL set and the geometry-term bound, and the yardstick of every sampled
method.  Work is tiled over receivers so that a tile holds at most ``tile_entries``
(receiver, VPL) pairs whatever the resolution and VPL count.  Per tile:

1. unoccluded luminance contributions on the device (``contrib_lum``);
2. shadow rays only for pairs whose unoccluded contribution is positive (the others
   face away from each other and contribute nothing), traced by Embree;
3. the RGB sum of contribution x visibility on the device (``contrib_visible_sum``).

(:func:`aic_cl.tiles.reference_tile`; with a Dask client the tiles are its tasks.)
"""

from __future__ import annotations

import numpy as np

from ..tiles import reference_tile

__all__ = ["Reference"]


class Reference:
    name = "reference"
    uses_cache = False

    def __repr__(self):
        return "Reference()"

    def run(self, job) -> np.ndarray:
        n, m = len(job.receivers), len(job.vpls)
        if n == 0 or m == 0:
            return np.zeros((n, 3), np.float32)
        if job.client is not None:
            from ..distributed import reference_tiles
            return reference_tiles(job)
        work = job.tile_work()
        rows = max(1, job.settings.tile_entries // m)
        out = np.zeros((n, 3), np.float32)
        for s in job.progress(range(0, n, rows), desc="reference", unit="tile"):
            cnt = min(rows, n - s)
            out[s:s + cnt] = reference_tile(work, s, cnt)[0]
        return out

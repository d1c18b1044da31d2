"""The all-VPL reference: every receiver sums every VPL, with a shadow ray each.

Exact for the VPL set and the geometry-term bound, and the yardstick of every sampled
method.  Work is tiled over receivers so that a tile holds at most ``tile_entries``
(receiver, VPL) pairs whatever the resolution and VPL count.  Per tile:

1. unoccluded luminance contributions on the device (``contrib_lum``);
2. shadow rays only for pairs whose unoccluded contribution is positive (the others
   face away from each other and contribute nothing), traced by Embree;
3. the RGB sum of contribution x visibility on the device (``contrib_visible_sum``).
"""

from __future__ import annotations

import numpy as np

from ..contrib import contrib_lum, contrib_visible_sum

__all__ = ["Reference"]


class Reference:
    name = "reference"
    uses_cache = False

    def __repr__(self):
        return "Reference()"

    def run(self, job) -> np.ndarray:
        rec = job.receivers
        n, m = len(rec), len(job.vpls)
        out = np.zeros((n, 3), np.float32)
        if n == 0 or m == 0:
            return out
        rows = max(1, job.settings.tile_entries // m)
        starts = range(0, n, rows)
        for s in job.progress(starts, desc="reference", unit="tile"):
            tile = rec.take(slice(s, min(s + rows, n)))
            with job.stage("contributions"):
                lum = contrib_lum(job.queue, tile, job.device_vpls)
            with job.stage("shadow_rays"):
                vis = job.visibility(tile, lum)
            with job.stage("accumulate"):
                out[s:s + len(tile)] = contrib_visible_sum(job.queue, tile, job.device_vpls, vis)
        return out

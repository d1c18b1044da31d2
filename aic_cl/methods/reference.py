"""The all-VPL reference: every receiver sums every VPL, with a shadow ray each.

Exact for the VPL set and the geometry-term bound, and the yardstick of every sampled
method.  Work is tiled over receivers so that a tile holds at most ``tile_entries``
(receiver, VPL) pairs whatever the resolution and VPL count.  Per tile:

1. unoccluded luminance contributions on the device (``contrib_lum``);
2. shadow rays only for pairs whose unoccluded contribution is positive (the others
   face away from each other and contribute nothing), traced by Embree;
3. the RGB sum of contribution x visibility on the device (``contrib_visible_sum``).

(:func:`aic_cl.tiles.reference_tile`, run by the render's executor: here, or as Dask tasks.)
"""

from __future__ import annotations

__all__ = ["Reference"]


class Reference:
    """The all-VPL reference: no cache; the driver's executor sums the tiles
    (:meth:`aic_cl.executor.LocalExecutor.reference`)."""

    name = "reference"
    sampled = False
    uses_cache = False

    def __repr__(self):
        return "Reference()"

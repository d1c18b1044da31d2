"""What methods share.

A method is a class with a ``name`` and ``sampled``:

* the reference (``sampled = False``) sums every VPL at every receiver: the driver hands
  that work to its executor;
* a sampled method builds its cache, ``cache(frame) -> Cache``: the
  :class:`aic_cl.sample.Mixture` each receiver draws VPLs from (a table of distributions
  and which cache points each receiver mixes), the cache points, and the statistics of the cache's
  construction for the JSON sidecar; the driver then runs the render passes with the
  mixture (:func:`aic_cl.passes.render_passes`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Cache", "SampledMethod"]


@dataclass(frozen=True)
class Cache:
    """A sampled method's cache: ``mixture`` (:class:`aic_cl.sample.Mixture`), ``cache_points``
    (:class:`aic_cl.cache.CachePoints`, None without cache points) and ``stats`` (sidecar
    entries, e.g. ``cache_points_used``)."""

    mixture: object
    cache_points: object = None
    stats: dict = field(default_factory=dict)

    def __repr__(self):
        return f"Cache({self.mixture!r}, cache points={None if self.cache_points is None else len(self.cache_points)})"


class SampledMethod:
    """Base of every method that draws VPLs per pixel instead of summing all of them."""

    name = "sampled"
    sampled = True
    uses_cache = False

    def __repr__(self):
        return f"{type(self).__name__}()"

    def cache(self, frame) -> Cache:  # pragma: no cover - interface
        raise NotImplementedError

    def remix(self, frame, cache: Cache) -> Cache:
        """``cache`` for the frame's new receivers (a progressive render's next camera pass,
        same VPL set): the same distributions, each receiver's mixture looked up anew.  The
        default builds the cache again."""
        return self.cache(frame)

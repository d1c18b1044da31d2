"""The per-tile work of a render: a range of receivers in, their radiance sums out.

Both executors call these functions, the local one (:mod:`aic_cl.executor`) and the
distributed one (:mod:`aic_cl.distributed`, one task per receiver range), so a tile's
result cannot depend on which machine, process or tile split computed it:

* every random number is keyed by (seed, pixel, sample index, dimension)
  (``cl/rng.h``), never by the tile, worker or launch;
* every kernel computes a receiver's value from that receiver alone, so splitting a range
  into launches of ``tile_entries`` pairs changes nothing;
* sums over passes are float64 additions in pass order, starting from zero.

A :class:`TileWork` holds what the functions read: the queue, the tracer, the shadow-ray
builder and the device-resident receivers, VPLs and (for sampled methods) mixture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contrib import contrib_lum, contrib_visible_sum
from .instruments import Instruments
from .mask import crossing_budget, receiver_limits
from .sample import DeviceMixture, DeviceReceivers, accumulate, sample_pass

__all__ = ["TileWork", "visible_pairs", "reference_tile", "sampled_tile", "pass_plan"]

#: most samples per receiver drawn by one launch of the sampling kernel
PASS_SAMPLES = 8


@dataclass
class TileWork:
    """What a tile reads: ``queue``, ``tracer`` (:class:`aic_cl.embree.Tracer`), ``receivers``
    and ``vpls`` (host arrays), ``device_vpls``, ``device_receivers`` and ``device_mixture``
    (uploaded once per render; the latter two for sampled methods only), ``seed`` and
    ``tile_entries`` (receiver x sample or receiver x VPL pairs per launch), ``rays`` the
    :class:`aic_cl.rays.RayBuilder` towards the VPLs (with every receiver's origin set for
    sampled methods).  ``instruments`` (:class:`aic_cl.instruments.Instruments`, a fresh one
    by default) times the stages (``stage(name)``) and hears of the samples drawn."""

    queue: object
    tracer: object
    receivers: object
    vpls: object
    device_vpls: object
    seed: int
    tile_entries: int
    device_receivers: object = None
    device_mixture: object = None
    instruments: Instruments = None
    rays: object = None

    def __post_init__(self):
        if self.instruments is None:
            self.instruments = Instruments()
        if self.rays is None:
            from .rays import RayBuilder
            self.rays = RayBuilder.for_vpls(self.queue, self.vpls, self.tracer.eps, getattr(self.device_vpls, "features", None))

    def __repr__(self):
        return f"TileWork(receivers={len(self.receivers)}, vpls={len(self.vpls)}, seed={self.seed})"

    def stage(self, name: str):
        """Time a block as stage ``name`` (:mod:`aic_cl.stages`)."""
        return self.instruments.stage(name)

    def upload_mixture(self, mix):
        """Put on the device what the sampled passes read: the receivers, the
        :class:`aic_cl.sample.Mixture` ``mix`` and the receivers' ray origins."""
        self.device_receivers = DeviceReceivers(self.queue, self.receivers, glossy=self.device_vpls.glossy,
                                                depth_limit=self.device_vpls.depth_limit,
                                                aniso=self.device_vpls.aniso)
        self.device_mixture = DeviceMixture(self.queue, mix)
        self.rays.set_origins(self.receivers.ray_origin)


def visible_pairs(tracer, rays, origins: np.ndarray, lum: np.ndarray, kind: str = "shadow",
                  layers: np.ndarray | None = None) -> np.ndarray:
    """(n, m) uint8: 1 where ``origins[i]`` and the ``rays`` builder's target j see each other,
    traced only for the pairs with a positive unoccluded contribution ``lum`` (0 for the others).
    ``layers`` (n, m): the mask layers each pair's ray may pass (:func:`aic_cl.mask.crossing_budget`;
    None: no limit)."""
    b = rays.pairs(origins, lum)
    blocked = tracer.occluded(b.origin, b.direction, b.tfar, kind=kind, count=np.count_nonzero(b.wanted),
                              layers=layers)
    return (b.wanted & ~blocked).view(np.uint8).reshape(lum.shape)


def reference_tile(w: TileWork, i0: int, count: int) -> tuple[np.ndarray, int]:
    """The all-VPL sum at receivers ``[i0, i0 + count)``: ((count, 3) float32, shadow rays traced).

    Launches hold at most ``tile_entries`` (receiver, VPL) pairs."""
    m = len(w.vpls)
    out = np.zeros((count, 3), np.float32)
    rays = 0
    if count == 0 or m == 0:
        return out, rays
    rows = max(1, w.tile_entries // m)
    for s in range(i0, i0 + count, rows):
        tile = w.receivers.take(slice(s, min(s + rows, i0 + count)))
        with w.stage("contributions"):
            lum = contrib_lum(w.queue, tile, w.device_vpls)
        with w.stage("shadow_rays"):
            vis = visible_pairs(w.tracer, w.rays, tile.ray_origin, lum,
                                layers=crossing_budget(receiver_limits(getattr(w.tracer, "mask", None), tile), w.vpls.depth))
            rays += int((lum > 0).sum())
        with w.stage("accumulate"):
            out[s - i0:s - i0 + len(tile)] = contrib_visible_sum(w.queue, tile, w.device_vpls, vis)
    return out, rays


def pass_plan(base: int, spp: int) -> list[tuple[int, int]]:
    """The passes ``(first sample, samples)`` that take samples ``base .. spp - 1``, at most
    :data:`PASS_SAMPLES` each: the split every driver uses for a fixed sample count."""
    return [(b, min(PASS_SAMPLES, spp - b)) for b in range(base, spp, PASS_SAMPLES)]


def sampled_tile(w: TileWork, i0: int, count: int, passes) -> tuple[np.ndarray, int, np.ndarray]:
    """Sums of the visible estimates at receivers ``[i0, i0 + count)`` over ``passes``
    (``(first sample, samples)`` pairs, in order): ((count, 3) float64, shadow rays traced,
    (count,) float32 the largest visible estimate's luminance at each receiver).

    Each pass's float32 per-receiver sums are added to a float64 total that starts at zero,
    pass after pass, whatever the launches' split (``tile_entries`` pairs at most)."""
    total, rays = np.zeros((count, 3), np.float64), 0
    peak = np.zeros(count, np.float32)
    limits = receiver_limits(getattr(w.tracer, "mask", None), w.receivers)
    for base, k in passes:
        rows = max(1, w.tile_entries // k)
        for s in range(i0, i0 + count, rows):
            cnt = min(rows, i0 + count - s)
            with w.stage("sampling"):  # the samples and their shadow rays, in one launch
                p = sample_pass(w.queue, w.device_receivers, w.device_vpls, w.device_mixture, w.rays, s, cnt, k,
                                base, w.seed)
            w.instruments.sampled(cnt * k)
            with p, w.stage("shadow_rays"):
                b = p.rays
                wanted = int(np.count_nonzero(b.wanted))
                layers = None if limits is None else \
                    limits[s:s + cnt, None] - w.vpls.depth.astype(np.int32)[np.maximum(p.j, 0)]
                vis = (b.wanted & ~w.tracer.occluded(b.origin, b.direction, b.tfar, count=wanted,
                                                     layers=layers)).reshape(p.j.shape)
                rays += wanted
            with w.stage("accumulate"):
                sums, pk = accumulate(w.queue, vis, p.est, peak=True)
                total[s - i0:s - i0 + cnt] += sums
                np.maximum(peak[s - i0:s - i0 + cnt], pk, out=peak[s - i0:s - i0 + cnt])
    return total, rays, peak

"""Shadow-ray batches built on the device (kernels in ``cl/rays.cl``), traced by Embree.

A shadow ray joins a receiver's ``ray_origin`` to a VPL's ``ray_target`` and stops
``eps`` short of it (:meth:`aic_cl.embree.Tracer.visible`).  Building those rays on the
host costs as much as tracing them (a gather of both ends per ray, then a normalisation),
so the kernels here write them straight into the arrays embreex reads:

* :meth:`RayBuilder.pairs` -- every (receiver, VPL) pair of a tile, a ray where the
  unoccluded contribution is positive (the reference and the cache points);
* :meth:`RayBuilder.samples` -- one ray per drawn sample (the render passes).

A VPL at infinity (directional and environment lights, ``VPLs.directional``) has no
target point: its ray runs ``far`` (:attr:`aic_cl.points.VPLs.far`) along its normal from
the receiver; that code is built only for scenes that have such VPLs
(``-DAIC_DIRECTIONAL_VPLS``).

A pair that needs no ray gets ``tfar = -1``, which Embree rejects before traversal, so
batches stay dense: no compaction on the host and no scatter of the answers back.  The
float32 arithmetic is the one of ``Tracer.visible`` (same operations, same order, no
fused multiply-add), so the rays, and hence the images, are the same bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from . import opencl

__all__ = ["RayBatch", "RayBuilder", "mapped_batch", "map_array", "pair_rays_np", "sample_rays_np"]

_WG = 64


@dataclass(frozen=True, repr=False)
class RayBatch:
    """``origin``, ``direction`` (n, 3) float32 and ``tfar`` (n,) float32; ``wanted`` (n,)
    bool marks the rays that stand for a pair (the others have ``tfar = -1``)."""

    origin: np.ndarray
    direction: np.ndarray
    tfar: np.ndarray
    wanted: np.ndarray

    def __repr__(self):
        return f"RayBatch(n={self.tfar.size}, wanted={int(self.wanted.sum())})"


class RayBuilder:
    """Builds shadow-ray batches towards one set of VPL ``targets`` (uploaded once).

    Parameters
    ----------
    queue : the OpenCL queue
    targets : (m, 3) float32 VPL ray targets (``VPLs.ray_target``)
    eps : the tracer's offset (:attr:`aic_cl.embree.Tracer.eps`)
    directional : (m,) bool VPLs at infinity, or None; their rays end at ``origin + far *
        normal[j]`` (``normal``: (m, 3) float32 unit vectors towards the light)
    """

    def __init__(self, queue, targets: np.ndarray, eps: float, directional=None, normal=None, far: float = 0.0,
                 force_directional: bool = False):
        self.queue = queue
        self.m = len(targets)
        self.eps = np.float32(eps)
        self._targets = opencl.upload(queue, _rows(targets))
        self._origins = None
        self.flags = ()
        self._end = []
        if directional is not None and self.m and (np.any(directional) or force_directional):
            self.flags = ("-DAIC_DIRECTIONAL_VPLS",)
            self._end = [opencl.upload(queue, directional, np.uint8), opencl.upload(queue, _rows(normal)),
                         np.float32(far)]

    @classmethod
    def for_vpls(cls, queue, vpls, eps: float, features: dict | None = None) -> "RayBuilder":
        """The builder towards a :class:`aic_cl.points.VPLs` set (its targets, and its VPLs at infinity).

        ``features``: the render's kernel features (:mod:`aic_cl.features`); ``directional_vpls``
        on builds the VPLs-at-infinity code even if no VPL needs it (a general build)."""
        force = bool((features or {}).get("directional_vpls"))
        if getattr(vpls, "has_directional", False) or force:
            return cls(queue, vpls.ray_target, eps, vpls.directional, vpls.normal, vpls.far, force_directional=force)
        return cls(queue, vpls.ray_target, eps)

    def __repr__(self):
        return f"RayBuilder(m={self.m}, eps={float(self.eps):.3g})"

    @property
    def origins(self):
        """The receivers' ray origins on the device (:meth:`set_origins`), or None."""
        return self._origins

    @property
    def targets(self):
        """The VPLs' ray targets on the device."""
        return self._targets

    @property
    def end_args(self) -> list:
        """Kernel arguments of the VPLs at infinity (``RAY_END_ARGS`` in ``cl/rays.h``); empty
        when this builder has none."""
        return list(self._end)

    def out_buffers(self, n):
        """Device buffers for ``n`` rays: origins (3n), directions (3n), tfar (n)."""
        q = self.queue
        return (cla.empty(q, (max(3 * n, 3),), np.float32), cla.empty(q, (max(3 * n, 3),), np.float32),
                cla.empty(q, (max(n, 1),), np.float32))

    def pairs(self, origins: np.ndarray, lum: np.ndarray) -> RayBatch:
        """Rays for every pair of ``origins`` (n, 3) x the targets, row-major; wanted where ``lum`` (n, m) > 0."""
        n, m = lum.shape
        if m != self.m or len(origins) != n:
            raise ValueError(f"lum shape {lum.shape} does not match {len(origins)} origins x {self.m} targets")
        wanted = lum.reshape(-1) > 0
        org, dirs, tfar = self.out_buffers(n * m)
        opencl.run(self.queue, ("rays", self.flags), "pair_rays", (m, n), n, m, self.eps, origins, self._targets, lum,
                   org, dirs, tfar, *self._end, local=(_WG, 1))
        return mapped_batch(self.queue, (org, dirs, tfar), n * m, wanted)[0]

    def set_origins(self, origins: np.ndarray):
        """Upload every receiver's ray origin once, for :meth:`samples`."""
        self._origins = opencl.upload(self.queue, _rows(origins))

    def samples(self, i0: int, j: np.ndarray) -> RayBatch:
        """Rays for samples ``j`` (count, samples) of receivers ``i0 .. i0 + count - 1`` (``set_origins``
        first); wanted where ``j >= 0``."""
        count, samples = j.shape
        n = count * samples
        org, dirs, tfar = self.out_buffers(n)
        wanted = j.reshape(-1) >= 0
        opencl.run(self.queue, ("rays", self.flags), "sample_rays", n, i0, count, samples, self.eps, self._origins,
                   self._targets, j, org, dirs, tfar, *self._end, local=(_WG,))
        return mapped_batch(self.queue, (org, dirs, tfar), n, wanted)[0]


def mapped_batch(queue, buffers, n: int, wanted: np.ndarray) -> tuple[RayBatch, list]:
    """The batch of ``n`` rays over the device ``buffers`` (origins, directions, tfar; from
    :meth:`RayBuilder.out_buffers`), mapped rather than copied (on a CPU device the mapping
    is the buffer's own memory), and the mapped arrays: each mapping ends with its array, or
    at once with ``array.base.release()``."""
    maps = [map_array(queue, b) for b in buffers]
    org, dirs, tfar = maps
    return RayBatch(org[: 3 * n].reshape(n, 3), dirs[: 3 * n].reshape(n, 3), tfar[:n], wanted), maps


def map_array(queue, a: cla.Array) -> np.ndarray:
    """A host view of a float32 device array: mapped for reading (writable, as embreex wants),
    unmapped when the view and its slices are gone."""
    mf = cl.map_flags.READ | cl.map_flags.WRITE
    return cl.enqueue_map_buffer(queue, a.data, mf, 0, (a.size,), np.float32)[0]


def _rows(a) -> np.ndarray:
    a = np.ascontiguousarray(a, np.float32)
    return a.reshape(-1) if a.size else np.zeros(3, np.float32)


# {{{ numpy twins (float32 on purpose: the rays must match the device's bit for bit)

def _rays_np(a: np.ndarray, b: np.ndarray, eps: float, wanted: np.ndarray) -> RayBatch:
    a = np.asarray(a, np.float32)
    d = np.asarray(b, np.float32) - a
    dist = np.sqrt((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) + d[:, 2] * d[:, 2])
    e = np.float32(eps)
    ok = wanted & (dist > e)
    d = d / np.where(ok, dist, np.float32(1))[:, None]
    return RayBatch(a.copy(), d, np.where(ok, dist - e, np.float32(-1)).astype(np.float32), wanted)


def _ends_np(a, targets, jj, directional, normal, far):
    b = np.asarray(targets, np.float32)[jj]
    if directional is not None:
        d = np.asarray(directional, bool)[jj]
        b[d] = a[d] + np.float32(far) * np.asarray(normal, np.float32)[jj][d]
    return b


def pair_rays_np(origins, targets, lum, eps, directional=None, normal=None, far=0.0) -> RayBatch:
    """Twin of :meth:`RayBuilder.pairs`."""
    n, m = lum.shape
    a = np.repeat(np.asarray(origins, np.float32), m, axis=0)
    b = _ends_np(a, targets, np.tile(np.arange(m), n), directional, normal, far)
    return _rays_np(a, b, eps, np.asarray(lum).reshape(-1) > 0)


def sample_rays_np(origins, targets, i0, j, eps, directional=None, normal=None, far=0.0) -> RayBatch:
    """Twin of :meth:`RayBuilder.samples`."""
    count, samples = j.shape
    jj = np.asarray(j).reshape(-1)
    a = np.repeat(np.asarray(origins, np.float32)[i0:i0 + count], samples, axis=0)
    b = _ends_np(a, targets, np.maximum(jj, 0), directional, normal, far)
    return _rays_np(a, b, eps, jj >= 0)

# }}}

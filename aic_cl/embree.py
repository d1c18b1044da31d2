"""The ray tracer: Embree (through embreex) on the host, in batches, on every core.

This is the only module that imports embreex.  Rays are (n, 3) float32 arrays; large
batches are split into chunks traced on a thread pool (embreex releases the GIL while
Embree runs), so both cores of a small machine work on one batch.

Self-intersection: embreex has no ``tnear``, so ray origins are pushed off their
surface along the oriented geometric normal by :attr:`Tracer.eps`, a length that
scales with the scene: ``eps = 1e-5 * extent + 8 ulp(max |coordinate|)``.  The first
term keeps the offset a fixed fraction of the scene whatever its units (1e-3 or 1e4);
the second keeps it above float32 rounding for scenes far from the origin.
Shadow rays run between two such offset points and stop ``eps`` short of the target.

Cut-out masks (a :class:`aic_cl.mask.SurfaceMask`, only for scenes that have one): embreex
has no filter callbacks, so a closest hit on a masked triangle that the mask makes
transparent is re-traced from ``eps`` past it along the same ray, until an opaque hit, a
miss or ``MASK_LAYERS`` layers.  Occlusion queries use two more BVHs: the unmasked
triangles answer first, and only the rays they leave free walk the masked triangles'
layers (closest hits on that small BVH, each tested with the mask).  The extra rays are
counted in ``rays["mask"]``.  Without a mask, none of this runs.

A crossing is a path vertex, as in Mitsuba 3.9's path tracer (a mask's null transmission
counts towards ``max_depth``, and its next-event rays stop at masks): closest hits report
the layers each ray passed (``Hits.crossed``), and occlusion queries take the layers each
ray may pass (``layers``; one more blocks it).
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

__all__ = ["Tracer", "Hits", "offset_eps"]

_CHUNK = 1 << 16
#: most transparent layers a ray passes before it is taken as blocked by the next one
MASK_LAYERS = 64
#: Mitsuba 3's ``math::RayEpsilon`` for float (1500 x 2^-24): a ray leaving a surface starts
#: ``(1 + max |p|) x`` this along the normal, so a layer closer than that is not seen
MITSUBA_RAY_EPSILON = 1500.0 * 2.0 ** -24


def _buf(a, n=None) -> np.ndarray:
    """A C-contiguous, writable float32 array (embreex rejects read-only buffers)."""
    if n is not None:
        a = np.broadcast_to(np.asarray(a, np.float32), (n,))
    out = np.require(a, dtype=np.float32, requirements=("C", "W"))
    return out


def offset_eps(lo: np.ndarray, hi: np.ndarray) -> float:
    """Ray-offset length for a scene with bounding box ``lo, hi``."""
    extent = float(np.linalg.norm(np.asarray(hi, np.float64) - np.asarray(lo, np.float64)))
    mag = float(max(np.abs(lo).max(), np.abs(hi).max(), 1e-30))
    return 1e-5 * extent + 8.0 * float(np.spacing(np.float32(mag)))


@dataclass(frozen=True, repr=False)
class Hits:
    """Closest hits of a batch: ``prim`` (n,) int32 triangle index or -1 for a miss,
    barycentrics ``u, v`` (n,) float32 (p = (1-u-v) p0 + u p1 + v p2), distance ``t`` (n,) float32;
    ``crossed`` (n,) int32 the transparent mask layers each ray passed (None: a tracer without
    a mask)."""

    prim: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t: np.ndarray
    crossed: np.ndarray | None = None

    def __repr__(self):
        return f"Hits(n={self.prim.size}, hit={int((self.prim >= 0).sum())})"

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0


class Tracer:
    """Closest-hit and occlusion queries over one scene's triangles.

    Parameters
    ----------
    positions : (V, 3) float array, world space
    triangles : (T, 3) int array
    threads : worker threads for large batches (default: every core)
    mask : an :class:`aic_cl.mask.SurfaceMask` (None: every triangle is opaque)
    """

    def __init__(self, positions: np.ndarray, triangles: np.ndarray, threads: int | None = None, mask=None):
        pos = np.ascontiguousarray(positions, dtype=np.float32)
        tri = np.ascontiguousarray(triangles, dtype=np.int32)
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self._scene, pos, tri)
        lo = pos.min(axis=0) if len(pos) else np.zeros(3)
        hi = pos.max(axis=0) if len(pos) else np.ones(3)
        self.eps = offset_eps(lo, hi)
        self.threads = max(1, int(threads or os.cpu_count() or 1))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._lock = threading.Lock()
        self.rays = {"closest": 0, "shadow": 0}
        #: an :class:`aic_cl.instruments.Instruments` told of every batch (None: nobody)
        self.instruments = None
        self.mask = mask
        if mask is not None:
            self.rays["mask"] = 0
            masked = np.asarray(mask.masked, bool)
            self._opaque = self._sub_scene(pos, tri[~masked])
            self._masked_ids = np.flatnonzero(masked).astype(np.int32)
            self._masked = self._sub_scene(pos, tri[masked])
            self._pos, self._tri = pos, tri

    def __repr__(self):
        m = "" if self.mask is None else f", {self.mask!r}"
        return f"Tracer(eps={self.eps:.3g}, threads={self.threads}{m})"

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def map_chunks(self, fn, n: int):
        """Run ``fn(slice)`` over chunks of [0, n) on the tracer's threads, in parallel when
        worthwhile (numpy and Embree release the GIL); returns once every chunk is done."""
        if self._pool is None or n <= _CHUNK:
            fn(slice(0, n))
            return
        step = max(_CHUNK, -(-n // (self.threads * 4)))
        list(self._pool.map(fn, [slice(s, min(s + step, n)) for s in range(0, n, step)]))

    def intersect(self, origins: np.ndarray, directions: np.ndarray, tfar: np.ndarray | None = None) -> Hits:
        """Closest hits of rays ``origins + t * directions`` (directions need not be unit; t in their units)."""
        o, d = _buf(origins), _buf(directions)
        n = o.shape[0]
        prim = np.empty(n, np.int32)
        u = np.empty(n, np.float32)
        v = np.empty(n, np.float32)
        t = np.empty(n, np.float32)
        crossed = None if self.mask is None else np.zeros(n, np.int32)
        far = None if tfar is None else _buf(tfar, n)

        def run(s):
            # run(..., output=1) writes each hit's distance into ``dists``: give it a copy
            r = self._scene.run(o[s], d[s], dists=None if far is None else far[s].copy(), output=1)
            prim[s] = np.where(r["geomID"] >= 0, r["primID"], -1)
            u[s], v[s], t[s] = r["u"], r["v"], r["tfar"]
            if self.mask is not None:
                self._through_masks(o[s], d[s], None if far is None else far[s], prim[s], u[s], v[s], t[s],
                                    crossed[s])

        t0 = time.perf_counter()
        if n:
            self.map_chunks(run, n)
        with self._lock:
            self.rays["closest"] += n
        if self.instruments is not None:
            self.instruments.count_rays(n)
            self.instruments.traced("closest", o, d, far, n, time.perf_counter() - t0)
        return Hits(prim, u, v, t, crossed)

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tfar: np.ndarray, kind: str = "shadow",
                 count: int | None = None, layers: np.ndarray | None = None) -> np.ndarray:
        """(n,) bool: whether anything lies on ``origins + t * directions`` for 0 < t < tfar.

        A ray with ``tfar < 0`` is rejected by Embree before traversal and reported free.
        ``kind`` names the ray count this batch adds to (``rays[kind]``); ``count`` is the
        number to add (default: every ray of the batch; batches built by
        :class:`aic_cl.rays.RayBuilder` count only the rays that stand for a pair).
        ``layers`` (n,) int: the most transparent mask layers each ray may pass (a path's
        segments left for crossings; None: up to ``MASK_LAYERS``); ignored without a mask."""
        o, d = _buf(origins), _buf(directions)
        n = o.shape[0]
        far = _buf(tfar, n)
        out = np.empty(n, bool)
        if self.mask is not None and layers is not None:
            layers = np.broadcast_to(np.asarray(layers, np.int32).reshape(-1), (n,))

        def run(s):
            if self.mask is not None:
                out[s] = self._occluded_through_masks(o[s], d[s], far[s], None if layers is None else layers[s])
                return
            # embreex answers -1 where the ray is free, 0 where something blocks it
            out[s] = self._scene.run(o[s], d[s], dists=far[s], query="OCCLUDED") != -1

        t0 = time.perf_counter()
        if n:
            self.map_chunks(run, n)
        counted = n if count is None else int(count)
        with self._lock:
            self.rays[kind] = self.rays.get(kind, 0) + counted
        if self.instruments is not None:
            self.instruments.count_rays(counted)
            self.instruments.traced("occluded", o, d, far, counted, time.perf_counter() - t0)
        return out

    def visible(self, a: np.ndarray, b: np.ndarray, kind: str = "shadow") -> np.ndarray:
        """(n,) bool: whether the segment from offset point ``a`` to offset point ``b`` is free.

        Both ends are already pushed off their surfaces (``ray_origin`` / ``ray_target``);
        the ray stops ``eps`` short of ``b``.  Ends closer than ``eps`` count as visible.
        The rays are built chunk by chunk on the worker threads, next to their tracing.
        """
        a = _buf(a)
        b = _buf(b)
        n = a.shape[0]
        vis = np.empty(n, bool)
        eps = np.float32(self.eps)

        def run(s):
            d = b[s] - a[s]
            dist = np.sqrt((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) + d[:, 2] * d[:, 2])  # as cl/rays.cl
            ok = dist > eps
            d /= np.where(ok, dist, np.float32(1))[:, None]
            far = np.where(ok, dist - eps, np.float32(0))
            if self.mask is not None:
                hit = self._occluded_through_masks(a[s], d, far)
            else:
                hit = self._scene.run(a[s], d, dists=far, query="OCCLUDED") != -1
            vis[s] = ~hit | ~ok

        t0 = time.perf_counter()
        if n:
            self.map_chunks(run, n)
        with self._lock:
            self.rays[kind] = self.rays.get(kind, 0) + n
        if self.instruments is not None:
            self.instruments.count_rays(n)
            self.instruments.traced("visible", a, b, None, n, time.perf_counter() - t0)
        return vis

    # {{{ cut-out masks

    def _count_mask(self, n: int):
        with self._lock:
            self.rays["mask"] += int(n)

    def _through_masks(self, o, d, far, prim, u, v, t, crossed):
        """Continue the closest hits ``prim, u, v, t`` (views, updated in place) of rays
        ``o + t d`` past the hits the mask makes transparent, counting the layers passed
        into ``crossed``."""
        mask = self.mask
        todo = np.flatnonzero(prim >= 0)
        todo = todo[mask.masked[prim[todo]]]
        for _ in range(MASK_LAYERS):
            if todo.size == 0:
                return
            todo = todo[mask.transparent(prim[todo], u[todo], v[todo], d[todo])]
            if todo.size == 0:
                return
            crossed[todo] += 1
            dn = d[todo]
            start = self._past_layer(o[todo], dn, t[todo], prim[todo])
            o2 = _buf(o[todo] + start[:, None] * dn)
            far2 = None if far is None else _buf(far[todo] - start)
            r = self._scene.run(o2, _buf(dn), dists=None if far2 is None else far2.copy(), output=1)
            self._count_mask(todo.size)
            hit = r["geomID"] >= 0
            if far2 is not None:
                hit &= far2 > 0
            prim[todo] = np.where(hit, r["primID"], -1)
            u[todo], v[todo] = r["u"], r["v"]
            t[todo] = start + r["tfar"]
            todo = todo[hit]
            todo = todo[mask.masked[prim[todo]]]
        # rays still passing layers after MASK_LAYERS stop at their last hit

    def _past_layer(self, o, d, t, prim):
        """(n,) float32 ray parameter where rays ``o + t d`` that pass a transparent hit on
        ``prim`` at ``t`` go on: past the hit by ``eps`` along the ray, or further, as far
        as it takes to leave the triangle's plane by Mitsuba's ray offset
        ``(1 + max |p|) MITSUBA_RAY_EPSILON`` (so layers closer than that, e.g. the two
        faces of a blind's slat 0.3 mm thick, are one layer, as in Mitsuba)."""
        length = np.maximum(np.sqrt(np.einsum("ij,ij->i", d, d)), np.float32(1e-30))
        p = self._pos[self._tri[prim]]
        ng = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        ng /= np.maximum(np.linalg.norm(ng, axis=1), np.float32(1e-30))[:, None]
        hit = o + t[:, None] * d
        mag = (1.0 + np.abs(hit).max(axis=1)) * MITSUBA_RAY_EPSILON
        # |n . d| at least a hundredth of |d|: a grazing ray moves at most 100 mag along itself
        cos = np.maximum(np.abs(np.einsum("ij,ij->i", ng, d)), np.float32(0.01) * length)
        return (t + np.maximum(np.float32(self.eps) / length, mag / cos)).astype(np.float32)

    @staticmethod
    def _sub_scene(pos, tri):
        """A BVH of the triangles ``tri`` (None when there are none)."""
        if len(tri) == 0:
            return None
        sc = rtcore_scene.EmbreeScene()
        TriangleMesh(sc, pos, np.ascontiguousarray(tri, np.int32))
        return sc

    def _occluded_through_masks(self, o, d, far, layers=None):
        """(n,) bool: whether an unmasked triangle, or a masked one that its mask makes
        opaque for this ray, lies on ``o + t d`` for 0 < t < far; with ``layers`` (n,), also
        a transparent layer past the ray's ``layers`` first ones."""
        n = len(o)
        blocked = np.zeros(n, bool)
        if self._opaque is not None:
            blocked = self._opaque.run(o, d, dists=far, query="OCCLUDED") != -1
        if self._masked is None:
            return blocked
        idx = np.flatnonzero(~blocked & (far > 0))
        oi, di, fi = _buf(o[idx]), _buf(d[idx]), _buf(far[idx])
        mask = self.mask
        for passed in range(MASK_LAYERS):
            if idx.size == 0:
                return blocked
            r = self._masked.run(oi, di, dists=fi.copy(), output=1)  # run() overwrites dists
            self._count_mask(idx.size)
            hit = (r["geomID"] >= 0) & (fi > 0)
            h = np.flatnonzero(hit)
            prim = self._masked_ids[r["primID"][h]]
            through = mask.transparent(prim, np.asarray(r["u"])[h], np.asarray(r["v"])[h], di[h])
            if layers is not None:  # no segment left for this crossing
                through &= layers[idx[h]] > passed
            blocked[idx[h[~through]]] = True
            go = h[through]
            start = self._past_layer(oi[go], di[go], np.asarray(r["tfar"])[go], prim[through])
            idx = idx[go]
            oi = _buf(oi[go] + start[:, None] * di[go])
            di = _buf(di[go])
            fi = _buf(fi[go] - start)
        blocked[idx] = True  # still passing layers after MASK_LAYERS: taken as blocked
        return blocked

    # }}}

"""Cut-out masks (Mitsuba 3's ``mask``): which hits are transparent.

A hit on a masked material is transparent with probability ``1 - opacity`` (opacity a
constant or a texture's luminance at the hit's uv, looked up here on the host), as in
Mitsuba, for camera rays, shadow rays and light paths alike
(:class:`aic_cl.embree.Tracer` re-traces from just past a transparent hit).  The coin is
a hash of the hit (triangle, barycentrics) and the ray's direction, so it is fixed per
ray: a render does not depend on batch, chunk or tile splits, and a binary cut-out
(opacity 0 or 1) is deterministic.  Each ray draws its own coin, so the expected
transmission of a partly opaque surface is ``1 - opacity`` (unbiased).

A crossing is a path vertex, as in Mitsuba 3.9's ``path`` integrator (its null
transmission counts towards ``max_depth``; its next-event rays stop at a mask): a camera
ray or light path that passes k layers is k segments longer, and a shadow ray from a
receiver that takes VPLs of depth up to ``lim`` to a VPL of depth ``d`` may pass at most
``lim - d`` layers (:func:`crossing_budget`).  At ``max_depth`` 2 shadow rays therefore
stop at masks; with an unbounded ``max_depth`` nothing is limited.
"""

from __future__ import annotations

import numpy as np

from .scene import Scene

__all__ = ["SurfaceMask", "hash_uniform", "crossing_budget", "receiver_limits"]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser (uint64 in, uint64 out)."""
    x = (x ^ (x >> np.uint64(30))) * _M1
    x = (x ^ (x >> np.uint64(27))) * _M2
    return x ^ (x >> np.uint64(31))


def hash_uniform(*words: np.ndarray) -> np.ndarray:
    """(n,) float64 in [0, 1): a hash of the (n,) 32-bit words given (int32, uint32 or float32)."""
    h = np.full(np.shape(words[0]), 0x9E3779B97F4A7C15, np.uint64)
    for w in words:
        w = np.ascontiguousarray(w)
        bits = w.view(np.uint32) if w.dtype.itemsize == 4 else w.astype(np.uint32)
        h = _mix(h ^ bits.astype(np.uint64))
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


class SurfaceMask:
    """The masked triangles of a scene and their opacity.

    ``masked`` (T,) bool; :meth:`transparent` answers per hit.  Build with
    :meth:`from_scene`, which is None for a scene without a mask.
    """

    def __init__(self, scene: Scene):
        mats = scene.materials
        #: the scene's max_depth (-1: unbounded), which bounds the layers a path may pass
        self.max_depth = int(scene.max_depth)
        self._ops = {i: m.mask for i, m in enumerate(mats) if m.mask is not None}
        has = np.zeros(max(len(mats), 1), bool)
        has[list(self._ops)] = True
        self.tri_material = scene.tri_material
        self.masked = has[scene.tri_material]
        self.uvs = scene.uvs
        self.triangles = scene.triangles

    def __repr__(self):
        return f"SurfaceMask(materials={len(self._ops)}, triangles={int(self.masked.sum())})"

    @classmethod
    def from_scene(cls, scene: Scene) -> "SurfaceMask | None":
        return cls(scene) if any(m.mask is not None for m in scene.materials) else None

    def opacity(self, prim: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(n,) float64 opacity at hits ``prim, u, v`` (1 on triangles without a mask)."""
        out = np.ones(len(prim))
        mat = self.tri_material[prim]
        for mi, op in self._ops.items():
            sel = np.flatnonzero(mat == mi)
            if not sel.size:
                continue
            if op.texture is None:
                out[sel] = op.value
                continue
            tri = self.triangles[prim[sel]]
            uu, vv = u[sel].astype(np.float64)[:, None], v[sel].astype(np.float64)[:, None]
            uv = (1 - uu - vv) * self.uvs[tri[:, 0]] + uu * self.uvs[tri[:, 1]] + vv * self.uvs[tri[:, 2]]
            out[sel] = op.lookup(uv)
        return out

    def transparent(self, prim: np.ndarray, u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(n,) bool: whether the hits ``prim`` (>= 0), ``u, v`` of rays along ``d`` (n, 3)
        float32 pass through: the ray's coin is at least the opacity there."""
        d = np.ascontiguousarray(d, np.float32)
        coin = hash_uniform(prim.astype(np.int32), u.astype(np.float32), v.astype(np.float32),
                            d[:, 0], d[:, 1], d[:, 2])
        return coin >= self.opacity(prim, u, v)


def receiver_limits(mask: "SurfaceMask | None", pts) -> np.ndarray | None:
    """(n,) int32: the deepest VPL each of the :class:`aic_cl.points.Receivers` ``pts`` takes
    (its ``vpl_depth_max``, else ``max_depth - 2``), or None where no crossing is limited (no
    mask, or an unbounded ``max_depth``)."""
    if mask is None or mask.max_depth < 0:
        return None
    if pts.vpl_depth_max is not None:
        return np.asarray(pts.vpl_depth_max, np.int32)
    return np.full(len(pts), mask.max_depth - 2, np.int32)


def crossing_budget(limits: np.ndarray | None, vpl_depth: np.ndarray) -> np.ndarray | None:
    """(n, m) int32: the mask layers a shadow ray from receiver i (VPL depth limit
    ``limits[i]``, :func:`receiver_limits`) to VPL j (depth ``vpl_depth[j]``) may pass,
    ``limits[i] - vpl_depth[j]`` (negative: none, and the pair takes no light anyway), or
    None where ``limits`` is None."""
    if limits is None:
        return None
    return np.asarray(limits, np.int32)[:, None] - np.asarray(vpl_depth, np.int32)[None, :]

"""The four distributions of importance caching at each cache point, and their alpha-max partition.

At cache point r, over VPLs j (luminance of the RGB contribution):

* ``F`` full: ``Y(C_rj) V_rj`` -- the exact contribution at the cache point;
* ``U`` unoccluded: ``Y(C_rj)`` -- right where the cache point's visibility is wrong;
* ``B`` bounded: an upper bound of ``Y(C_xj)`` over the cache point's region (a sphere of the
  cache point's radius, normals within 45 degrees; ``contrib_bound_lum``);
* ``C`` conservative: uniform over **all** VPLs.  Receivers look cache points up without a
  distance limit, so "every VPL that can contribute" is every VPL: C keeps each VPL
  drawable at every receiver, which makes every estimator built on these tables unbiased.

Then :func:`alpha_max_premultiply` gives each VPL to the technique with the largest
``alpha_t p_t(j)`` at the cache point (Bonez's pre-multiplication), so techniques partition the
VPLs and no technique draws samples the alpha-max heuristic would weight by zero there.
Rows are finally normalised into CDFs by :func:`aic_cl.cdf.build_cdfs`.

The mixture sampler (``sampler="mixture"``) keeps one row per cache point instead:
:func:`alpha_max_mixture` sums the partitioned techniques with their fractions,
``sum_t c_t w'_t(j) / mass'_t`` (``w'`` the partitioned weights), on the device before the
CDF build.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from .. import opencl
from ..contrib import contrib_bound_lum, contrib_lum

if TYPE_CHECKING:  # annotations only: the cache stays below the frame in the import graph
    from ..frame import Frame

__all__ = ["TECHNIQUES", "cache_point_contributions", "technique_weight_tiles", "alpha_max_premultiply",
           "alpha_max_premultiply_np", "alpha_max_mixture", "alpha_max_mixture_np"]

TECHNIQUES = ("F", "U", "B", "C")
#: AIC_TMAX of cl/distributions.cl: the most techniques alpha_max_mixture takes
_TMAX = 8
#: VPLs per work-item of alpha_max_masses
_MASS_CHUNK = 256


def cache_point_contributions(frame: Frame, rec) -> tuple[np.ndarray, np.ndarray]:
    """``(F, U)``, each (R, m) float32, at the receivers ``rec`` (tiled; shadow rays on the host):
    ``frame``'s VPLs and tile size, its stages timing the work."""
    n, m = len(rec), len(frame.vpls)
    f_all = np.empty((n, m), np.float32)
    u_all = np.empty((n, m), np.float32)
    rows = max(1, frame.settings.tile_entries // max(m, 1))
    for s in range(0, n, rows):
        sl = slice(s, min(s + rows, n))
        tile = rec.take(sl)
        with frame.stage("cache_contributions"):
            u = contrib_lum(frame.queue, tile, frame.device_vpls)
            frame.instruments.count_bytes(u)
        with frame.stage("cache_shadow_rays"):
            f = u * frame.visibility(tile, u, kind="cache")
            frame.instruments.count_bytes(u, f)
        f_all[sl], u_all[sl] = f, u
    return f_all, u_all


def technique_weight_tiles(frame: Frame, cache_points, fu=None):
    """The weights of F, U, B, C at the cache points, a tile of cache points at a time.

    Yields ``(r0, w)``: ``w`` (R_tile, 4, m) float32 for cache points ``r0 .. r0 + R_tile - 1``, at
    most ``tile_entries`` entries per tile.  ``fu``: the cache points' ``(F, U)`` when already
    known (adaptive insertion computes them as it goes), so no cache point's shadow rays are
    traced twice; else they are computed tile by tile here, so no (R, m) array is ever
    whole.  The bound kernel runs in the ``cache_contributions`` stage.
    """
    rec = cache_points.receivers
    n, m = len(rec), len(frame.vpls)
    rows = max(1, frame.settings.tile_entries // max(len(TECHNIQUES) * m, 1))
    for s in range(0, n, rows):
        sl = slice(s, min(s + rows, n))
        tile = rec.take(sl)
        f, u = (fu[0][sl], fu[1][sl]) if fu is not None else cache_point_contributions(frame, tile)
        with frame.stage("cache_contributions"):
            out = np.empty((sl.stop - s, len(TECHNIQUES), m), np.float32)
            out[:, 0], out[:, 1], out[:, 3] = f, u, 1.0
            b = contrib_bound_lum(frame.queue, tile, cache_points.radius[sl], frame.device_vpls)
            out[:, 2] = np.maximum(b, u)  # a bound is never below the cache point's own value
            frame.instruments.count_bytes(f, u, out)  # F and U read, the four techniques written
        yield s, out


def _inv_mass(w: np.ndarray) -> np.ndarray:
    mass = w.astype(np.float64).sum(axis=2)
    return np.where(mass > 0, 1.0 / np.where(mass > 0, mass, 1.0), 0.0)


def alpha_max_premultiply(queue: cl.CommandQueue, w: np.ndarray, alpha) -> cla.Array:
    """Keep each (cache point, VPL) weight only in its alpha-max technique; ``w`` (R, T, m) -> device (R*T*m,)."""
    R, T, m = w.shape
    out = cla.empty(queue, (w.size,), np.float32)
    opencl.run(queue, "distributions", "alpha_max_premultiply", (m, R), R, T, m, w, _inv_mass(w), alpha, out)
    return out


def alpha_max_premultiply_np(w: np.ndarray, alpha) -> np.ndarray:
    """Twin of :func:`alpha_max_premultiply`: (R, T, m) float32."""
    w = np.asarray(w, np.float32)
    v = np.asarray(alpha, np.float32)[None, :, None] * w * _inv_mass(w).astype(np.float32)[:, :, None]
    best = np.argmax(v, axis=1)                               # first maximum
    keep = (np.arange(w.shape[1])[None, :, None] == best[:, None, :]) & (v.max(axis=1, keepdims=True) > 0)
    return np.where(keep, w, 0.0).astype(np.float32)


def _mixture_scale(part: np.ndarray, fractions) -> np.ndarray:
    """(R, T) float32 ``c_t / mass'_t`` from the chunk sums ``part`` (R, nc, T), summed in chunk order."""
    mass = np.zeros(part.shape[::2])
    for c in range(part.shape[1]):  # in order, as the twin sums
        mass += part[:, c]
    c_t = np.asarray(fractions, np.float64)[None, :]
    return np.where(mass > 0, c_t / np.where(mass > 0, mass, 1.0), 0.0).astype(np.float32)


def alpha_max_mixture(queue: cl.CommandQueue, w: np.ndarray, alpha, fractions) -> cla.Array:
    """Each cache point's techniques, alpha-max partitioned (as :func:`alpha_max_premultiply`), summed
    with their ``fractions`` into one row: ``w`` (R, T, m) -> device (R, m) float32,
    ``mix[r, j] = c_t* w[r, t*, j] / mass'[r, t*]`` where t* keeps j at r and ``mass'`` is the
    sum of what t keeps (a zero-mass technique adds nothing)."""
    R, T, m = w.shape
    if T > _TMAX:
        raise ValueError(f"{T} techniques: alpha_max_mixture takes at most {_TMAX}")
    out = cla.empty(queue, (R, m), np.float32)
    if not (R and m):
        return out
    wd = opencl.upload(queue, np.ascontiguousarray(w, np.float32))
    inv = opencl.upload(queue, _inv_mass(w).astype(np.float32))
    a = opencl.upload(queue, np.asarray(alpha, np.float32))
    nc = -(-m // _MASS_CHUNK)
    part = cla.empty(queue, (R, nc, T), np.float64)
    opencl.run(queue, "distributions", "alpha_max_masses", (nc, R), R, T, m, _MASS_CHUNK, nc, wd, inv, a, part)
    scale = opencl.upload(queue, _mixture_scale(part.get(), fractions))
    opencl.run(queue, "distributions", "alpha_max_mixture", (m, R), R, T, m, wd, inv, a, scale, out)
    return out


def alpha_max_mixture_np(w: np.ndarray, alpha, fractions) -> np.ndarray:
    """Twin of :func:`alpha_max_mixture`: (R, m) float32."""
    w = np.asarray(w, np.float32)
    R, T, m = w.shape
    part = alpha_max_premultiply_np(w, alpha).astype(np.float64)
    nc = -(-m // _MASS_CHUNK)
    pad = np.zeros((R, T, nc * _MASS_CHUNK))
    pad[:, :, :m] = part
    chunks = np.cumsum(pad.reshape(R, T, nc, _MASS_CHUNK), axis=3)[..., -1]   # in j order within a chunk
    scale = _mixture_scale(chunks.transpose(0, 2, 1), fractions)
    return (part.astype(np.float32) * scale[:, :, None]).sum(axis=1, dtype=np.float32)

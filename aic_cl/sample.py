"""Drawing VPLs for receivers from cached distributions, with MIS (kernels in ``cl/sample.cl``).

Every sampled method shares this stage; a method only decides the *table* (rows of
distributions over the VPLs, ``row = cache point * T + technique``), which cache points each
receiver uses (``M`` per receiver, with weights) and the technique fractions.  T = 1 for
``uniform`` and for the cache methods' mixture sampler (one row per cache point, its
techniques summed with their fractions: :func:`aic_cl.cache.alpha_max_mixture`), 4 for their
techniques sampler.  The
estimator, its MIS weights and the random-number layout are documented at the top of
``cl/sample.cl``.

Launchers take device-resident receivers and VPLs; each has a numpy twin.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from . import opencl
from .cdf import CdfTable, cdf_steps_np
from .cdf_table import TABLE16_BLOCK, Table16
from .contrib import DeviceVPLs, contrib_rgb_np, needs_anisotropic, point_args, vpl_term_np
from .points import LUMINANCE, Receivers, VPLs
from .rays import RayBatch, mapped_batch
from .rng import rng_words_np, uniform_from_bits

__all__ = ["Mixture", "SEARCHES", "mixture_flags", "sample_order", "mixture_to_host", "DeviceReceivers", "DeviceMixture", "sample_vpls",
           "sample_pass", "SampledPass", "accumulate", "sample_vpls_np", "accumulate_np", "mixture_np", "cdf_search_np",
           "table16_search_np"]


#: work-group size of the sampling kernel (one work-item per receiver)
_WG = 64


class DeviceReceivers:
    """Receiver arrays on the device (uploaded once per render); ``glossy``: the build has the
    glossy feature (None: when the receivers carry lobes), so their lobes are uploaded too;
    ``depth_limit`` likewise for their VPL depth limits (None: when they have some), ``aniso``
    for their tangents (the ``anisotropic`` feature; None: when their table has an
    anisotropic row).  ``args``: the sampling kernel's ``RECEIVER_ARGS`` (cl/args.h)."""

    def __init__(self, queue: cl.CommandQueue, rec: Receivers, glossy: bool | None = None,
                 depth_limit: bool | None = None, aniso: bool | None = None):
        self.n = len(rec)
        self.glossy = rec.glossy is not None if glossy is None else bool(glossy)
        self.depth_limit = rec.vpl_depth_max is not None if depth_limit is None else bool(depth_limit)
        self.aniso = needs_anisotropic(rec.glossy) if aniso is None else bool(aniso)
        self.args = opencl.device_args(queue, point_args(rec, self.glossy, self.depth_limit, self.aniso)
                                       + [rec.pixel.astype(np.uint32)])

    def __repr__(self):
        return f"DeviceReceivers(n={self.n}, glossy={self.glossy}, depth_limit={self.depth_limit})"


#: ``Mixture.search`` values: the float32 table's search (a 16-bit table has its own)
SEARCHES = ("guided", "fixed")


def mixture_flags(m: int, t: int, balance: bool, table: str = "float32", search: str = "guided") -> tuple[str, ...]:
    """The sampler's build flags for ``m`` cache points per receiver, ``t`` techniques, the MIS
    heuristic, the table's form (``"float32"``: :class:`aic_cl.cdf_table.CdfTable`,
    ``"fixed16"``: :class:`aic_cl.cdf_table.Table16`) and the float32 table's search
    (``"guided"`` or ``"fixed"``) (:attr:`Mixture.flags`; :mod:`aic_cl.kernel_builds` lists them all)."""
    flags = (f"-DAIC_M={m}", f"-DAIC_T={t}") + (("-DAIC_MIS_BALANCE",) if balance else ())
    if table == "fixed16":
        return flags + ("-DAIC_TABLE16",)
    return flags + (("-DAIC_SEARCH_FIXED",) if search == "fixed" else ())


@dataclass(frozen=True, repr=False)
class Mixture:
    """Which distributions each receiver mixes, and how.

    table : the :class:`aic_cl.cdf_table.CdfTable` of ``cache points x techniques`` rows over the VPLs,
        in either form, or a :class:`aic_cl.cdf_table.Table16` (one technique)
    techniques : T, number of techniques per cache point (the table's)
    rec : (n, M) int32 cache point of each receiver's k-th neighbour (-1: none)
    weight : (n, M) float32 interpolation weights (need not be normalised)
    fractions : (T,) probability of drawing with each technique (renormalised per receiver
        over the techniques it can use)
    alpha : (T,) confidence factors of the alpha-max heuristic
    balance : use the balance heuristic instead of alpha-max
    search : how the kernel searches a float32 table (:data:`SEARCHES`): ``"guided"`` (the
        guide tables) or ``"fixed"`` (a fixed-trip search of the whole row); the same draws
    """

    table: CdfTable | Table16
    techniques: int
    rec: np.ndarray
    weight: np.ndarray
    fractions: np.ndarray
    alpha: np.ndarray
    balance: bool = False
    search: str = "guided"

    def __post_init__(self):
        if self.search not in SEARCHES:
            raise ValueError(f"search {self.search!r} is not one of {', '.join(SEARCHES)}")
        if self.table.techniques != self.techniques:
            raise ValueError(f"a mixture of {self.techniques} techniques needs a table of as many, not {self.table!r}")

    def __repr__(self):
        return (f"Mixture(rows={self.table.rows}, T={self.techniques}, M={self.rec.shape[1]}, "
                f"fractions={np.round(self.fractions, 3).tolist()}, {'balance' if self.balance else 'alpha-max'}, "
                f"{self.table.kind}, {self.search})")

    @property
    def flags(self) -> tuple[str, ...]:
        return mixture_flags(self.rec.shape[1], self.techniques, self.balance, self.table.kind, self.search)

    def take(self, order: np.ndarray) -> "Mixture":
        """The same mixture for the receivers in ``order`` (their cache points and weights; the table is shared)."""
        return dataclasses.replace(self, rec=np.ascontiguousarray(self.rec[order]),
                                   weight=np.ascontiguousarray(self.weight[order]))


def sample_order(mix: Mixture) -> np.ndarray | None:
    """An order of the receivers for the render passes: grouped by their nearest cache point (the
    first of ``mix.rec``), in their own order within a group; None when that is the order
    they are in.  A group's samples read the same rows of the table, so a launch's rows stay
    in cache (docs/RESULTS.md, "Measured design choices", has the times of both orders)."""
    if mix.rec.ndim != 2 or not len(mix.rec):
        return None
    first = mix.rec[:, 0]
    if np.all(first[1:] >= first[:-1]):
        return None
    return np.argsort(first, kind="stable")


def mixture_to_host(mix: Mixture) -> Mixture:
    """The same mixture with its table in the host form (:meth:`aic_cl.cdf_table.CdfTable.to_host`):
    picklable, for other processes."""
    return Mixture(table=mix.table.to_host(), techniques=mix.techniques, rec=np.ascontiguousarray(mix.rec, np.int32),
                   weight=np.ascontiguousarray(mix.weight, np.float32), fractions=np.asarray(mix.fractions, np.float32),
                   alpha=np.asarray(mix.alpha, np.float32), balance=mix.balance, search=mix.search)


class DeviceMixture:
    """A :class:`Mixture`'s per-receiver arrays on the device, and its table in the device form
    (:meth:`aic_cl.cdf_table.CdfTable.to_device`: uploaded when the mixture came from another
    process).  ``args``: the sampling kernel's ``MIXTURE_ARGS`` (cl/args.h)."""

    def __init__(self, queue, mix: Mixture):
        self.mix = mix
        self.rec = opencl.upload(queue, mix.rec, np.int32)
        self.w = opencl.upload(queue, mix.weight, np.float32)
        self.table = mix.table.to_device(queue)
        self.args = (self.rec, self.w, *self.table.args, opencl.upload(queue, mix.fractions, np.float32),
                     opencl.upload(queue, mix.alpha, np.float32))

    def __repr__(self):
        return f"DeviceMixture({self.mix!r})"


_DIRECTIONAL = "-DAIC_DIRECTIONAL_VPLS"


def _launch_sampling(queue, dr: DeviceReceivers, dv: DeviceVPLs, dm: DeviceMixture, i0: int, count: int,
                     samples: int, base: int, seed: int, rays=None):
    """Enqueue ``sample_vpls`` for ``count * samples`` samples: ``(out_j, out_e, ray buffers or None)``."""
    n = count * samples
    if i0 < 0 or count < 0 or i0 + count > dr.n:
        raise ValueError(f"receivers {i0} .. {i0 + count - 1} of {dr.n}")
    out_j = cla.empty(queue, (count, samples), np.int32)
    out_e = cla.empty(queue, (3 * n,), np.float32)
    ray_out = None
    if n:
        if dr.glossy != dv.glossy:
            raise ValueError("receivers and VPLs were uploaded for different builds (glossy feature)")
        if dr.depth_limit != dv.depth_limit:
            raise ValueError("receivers and VPLs were uploaded for different builds (depth_limit feature)")
        if dr.aniso != dv.aniso:
            raise ValueError("receivers and VPLs were uploaded for different builds (anisotropic feature)")
        flags = dv.flags + dm.mix.flags
        directional = _DIRECTIONAL in flags
        if rays is not None:
            if rays.origins is None:
                raise ValueError("the ray builder has no receiver origins (RayBuilder.set_origins)")
            if directional != bool(rays.end_args):
                raise ValueError("the ray builder and the VPL build disagree on VPLs at infinity")
            ray_out = rays.out_buffers(n)
            ray_args = [1, rays.eps, rays.origins, rays.targets, *ray_out, *rays.end_args]
        else:  # no rays: the kernel reads none of these
            ray_args = [0, 0.0] + [None] * 5 + ([None, None, 0.0] if directional else [])
        opencl.run(queue, ("sample", flags), "sample_vpls", count, i0, count, samples, base, seed, *dr.args, *dv.args,
                   *dm.args, out_j, out_e, *ray_args, local=(_WG,))
    return out_j, out_e, ray_out


def sample_vpls(queue, dr: DeviceReceivers, dv: DeviceVPLs, dm: DeviceMixture, i0: int, count: int,
                samples: int, base: int, seed: int):
    """Draw ``samples`` VPLs for receivers ``[i0, i0 + count)``, samples ``base .. base + samples - 1``.

    Returns ``j`` (count, samples) int32 (-1: no estimate) and ``est`` (count, samples, 3) float32,
    the unoccluded estimate of each sample (contribution x MIS weight / pdf).
    """
    out_j, out_e, _ = _launch_sampling(queue, dr, dv, dm, i0, count, samples, base, seed)
    return out_j.get(), out_e.get().reshape(count, samples, 3)


class SampledPass:
    """One launch of :func:`sample_pass`: ``j`` (count, samples) int32 on the host, ``est`` the
    estimates on the device (for :func:`accumulate`), and ``rays`` the samples' shadow rays
    (:class:`aic_cl.rays.RayBatch`), read in place from the device buffers where the device
    shares host memory (mapped).  :meth:`release` (or leaving a ``with`` block) unmaps them;
    ``rays`` must not be used after."""

    def __init__(self, j, est, rays, maps):
        self.j, self.est, self.rays, self._maps = j, est, rays, maps

    def release(self):
        self.rays = None
        for m in self._maps:
            m.base.release()
        self._maps = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    def __repr__(self):
        return f"SampledPass(samples={self.j.size})"


def sample_pass(queue, dr: DeviceReceivers, dv: DeviceVPLs, dm: DeviceMixture, rays, i0: int, count: int,
                samples: int, base: int, seed: int) -> SampledPass:
    """:func:`sample_vpls` and :meth:`aic_cl.rays.RayBuilder.samples` in one launch: the same
    ``j`` and estimates, bit for bit, and the same ray batch, with no round trip of ``j``
    and no second kernel; ``rays`` is the :class:`aic_cl.rays.RayBuilder` (``set_origins``
    called) whose ends the rays take."""
    n = count * samples
    out_j, out_e, ray_out = _launch_sampling(queue, dr, dv, dm, i0, count, samples, base, seed, rays)
    j = out_j.get()
    if ray_out is None:
        empty = np.zeros((0, 3), np.float32)
        return SampledPass(j, out_e, RayBatch(empty, empty, np.zeros(0, np.float32), np.zeros(0, bool)), [])
    batch, maps = mapped_batch(queue, ray_out, n, j.reshape(-1) >= 0)
    return SampledPass(j, out_e, batch, maps)


def accumulate(queue, vis: np.ndarray, est, peak: bool = False):
    """Per-receiver sum of visible estimates: ``vis`` (n, samples) bool, ``est`` (n, samples, 3) -> (n, 3)
    float32; ``est`` may be the device array of a :class:`SampledPass` (not copied).  With
    ``peak``, also (n,) float32: each receiver's largest visible estimate's luminance (0 when
    none is visible)."""
    n, samples = vis.shape
    if isinstance(est, cla.Array) and est.size < 3 * n * samples:
        raise ValueError(f"{est.size} estimates on the device, {3 * n * samples} needed")
    out = cla.empty(queue, (n, 3), np.float32)
    pk = cla.empty(queue, (max(n, 1),), np.float32)
    opencl.run(queue, "sample", "accumulate", n, n, samples, vis, est, out, pk)
    if not peak:
        return out.get()
    return out.get(), pk.get()[:n]


# {{{ numpy twins

def cdf_search_np(cdf_row: np.ndarray, u: float) -> int:
    """Twin of ``cdf_search`` (cl/cdf.h): upper bound of u clamped to [0, 1 - 2^-24], index clamped."""
    u = min(max(float(u), 0.0), 1.0 - 2.0**-24)
    return min(int(np.searchsorted(cdf_row, np.float32(u), side="right")), len(cdf_row) - 1)


def table16_search_np(coarse_row: np.ndarray, fine_row: np.ndarray, wc: int, wf: int) -> int:
    """Twin of ``cdf16_search`` (cl/cdf.h): the first block with coarse > wc >> 8, then the
    first entry in it with fine > wf >> 17."""
    b = min(int(np.searchsorted(coarse_row, int(wc) >> 8, side="right")), len(coarse_row) - 1)
    block = fine_row[b * TABLE16_BLOCK:(b + 1) * TABLE16_BLOCK]
    return b * TABLE16_BLOCK + min(int(np.searchsorted(block, int(wf) >> 17, side="right")), TABLE16_BLOCK - 1)


def sample_vpls_np(rec: Receivers, vpls: VPLs, mix: Mixture, cdf: np.ndarray | None, clamp,
                   i0: int, count: int, samples: int, base: int, seed: int):
    """Twin of :func:`sample_vpls` (cdf: the table's (rows, nv) host CDFs, row-major; the pdf is
    their float32 steps; for a :class:`aic_cl.cdf_table.Table16` it is not read: the twin
    reads the table's levels and :meth:`~aic_cl.cdf_table.Table16.get`'s pdf); float64 arithmetic."""
    table16 = isinstance(mix.table, Table16)
    if table16:
        pdf = mix.table.get()[0]
        coarse, fine = mix.table.coarse_rows(), mix.table.fine_rows()
    else:
        pdf = cdf_steps_np(cdf)
    T, M = mix.techniques, mix.rec.shape[1]
    glossy = rec.glossy is not None or vpls.glossy is not None
    idx = np.arange(i0, i0 + count)
    r = mix.rec[idx]                                    # (count, M)
    flags = np.asarray(mix.table.flags)
    ok = np.zeros((count, T, M), bool)
    for t in range(T):
        ok[:, t] = (r >= 0) & (flags[np.maximum(r, 0) * T + t] == 0)
    w = np.where(ok, mix.weight[idx][:, None, :].astype(np.float64), 0.0)
    wsum = w.sum(axis=2, keepdims=True)
    wt = np.where(wsum > 0, w / np.where(wsum > 0, wsum, 1), 0.0)   # (count, T, M)
    c = np.where(wsum[..., 0] > 0, mix.fractions[None].astype(np.float64), 0.0)
    csum = c.sum(axis=1, keepdims=True)
    cn = np.where(csum > 0, c / np.where(csum > 0, csum, 1), 0.0)    # (count, T)

    pix = np.repeat(rec.pixel[idx].astype(np.uint64), samples)
    smp = np.tile(np.arange(base, base + samples, dtype=np.uint64), count)
    words = rng_words_np(seed, pix, smp, 0).reshape(count, samples, 4)
    u = uniform_from_bits(words).astype(np.float64)
    out_j = np.full((count, samples), -1, np.int32)
    est = np.zeros((count, samples, 3))
    for a in range(count):
        if csum[a, 0] <= 0:
            continue
        for s in range(samples):
            t = int(np.searchsorted(np.cumsum(cn[a]), u[a, s, 0], side="right"))
            t = min(t, T - 1)
            while cn[a, t] == 0:
                t -= 1
            k = min(int(np.searchsorted(np.cumsum(wt[a, t]), u[a, s, 1], side="right")), M - 1)
            while wt[a, t, k] == 0:
                k -= 1
            row = r[a, k] * T + t
            if table16:
                j = table16_search_np(coarse[row], fine[row], words[a, s, 2], words[a, s, 3])
            else:
                j = cdf_search_np(cdf[row], u[a, s, 2])
            p = np.array([sum(wt[a, q, m] * pdf[r[a, m] * T + q, j] for m in range(M) if wt[a, q, m] > 0)
                          for q in range(T)])
            if mix.balance:
                denom = (cn[a] * p).sum()
                factor = 1 / denom if denom > 0 else 0.0
            else:
                best = int(np.argmax(mix.alpha.astype(np.float32) * c[a].astype(np.float32) * p))  # first maximum
                factor = 1 / (cn[a, t] * p[t]) if best == t and p[t] > 0 else 0.0
            if factor == 0:
                continue
            i = idx[a]
            g = vpl_term_np(rec.position[i:i + 1], rec.normal[i:i + 1], vpls.take(slice(j, j + 1)), clamp)[0, 0]
            if rec.vpl_depth_max is not None and vpls.depth[j] > rec.vpl_depth_max[i]:
                g = 0.0  # past the receiver's depth limit (DEPTH_CUT)
            c_ij = contrib_rgb_np(rec.take(slice(i, i + 1)), vpls.take(slice(j, j + 1)), clamp)[0, 0]
            # a glossy build drops draws outside both lobes (no shadow ray for them)
            if g * factor > 0 and (not glossy or c_ij.sum() > 0):
                out_j[a, s] = j
                est[a, s] = c_ij * factor
    return out_j, est


def mixture_np(mix: Mixture, pdf: np.ndarray, i: int):
    """Technique probabilities ``c`` (T,), mixture pdfs ``p`` (T, nv) and MIS weights ``w`` (T, nv)
    of receiver ``i``, as the kernel defines them (for tests of the estimator's structure)."""
    T = mix.techniques
    r = mix.rec[i]
    flags = np.asarray(mix.table.flags)
    nv = pdf.shape[1]
    p = np.zeros((T, nv))
    c = np.zeros(T)
    for t in range(T):
        ok = (r >= 0) & (flags[np.maximum(r, 0) * T + t] == 0)
        wt = np.where(ok, mix.weight[i].astype(np.float64), 0.0)
        if wt.sum() > 0:
            c[t] = mix.fractions[t]
            p[t] = (wt / wt.sum()) @ pdf[np.maximum(r, 0) * T + t].astype(np.float64)
    c = c / c.sum()
    if mix.balance:
        denom = (c[:, None] * p).sum(axis=0)
        w = np.where(denom > 0, c[:, None] * p / np.where(denom > 0, denom, 1), 0.0)
    else:
        best = np.argmax((mix.alpha * c)[:, None] * p, axis=0)
        w = ((np.arange(T)[:, None] == best[None]) & (p > 0)).astype(np.float64)
    return c, p, w


def accumulate_np(vis: np.ndarray, est: np.ndarray, peak: bool = False):
    """Twin of :func:`accumulate`."""
    v = np.asarray(vis, bool)
    sums = (np.asarray(est, np.float64) * v[..., None]).sum(axis=1)
    if not peak:
        return sums
    e = np.asarray(est, np.float32)
    lum = LUMINANCE.astype(np.float32)
    y = lum[0] * e[..., 0] + lum[1] * e[..., 1] + lum[2] * e[..., 2]
    return sums, np.where(v, y, np.float32(0)).max(axis=1, initial=np.float32(0)).astype(np.float32)

# }}}

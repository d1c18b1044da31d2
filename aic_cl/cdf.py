"""Many discrete distributions in one flat buffer: building their CDFs and sampling them
(kernels in ``cl/cdf.cl``, device-side search in ``cl/cdf.h``, which other kernels include).
The table itself, in its host and device forms, is :class:`aic_cl.cdf_table.CdfTable`.

Conventions (the same as the header of ``cl/cdf.h``):

* :func:`build_cdfs` makes a table of ``rows`` distributions over ``n`` entries (VPLs),
  row-major (one technique, one bank).
* ``w`` (rows, n) float32 weights.  An entry that is NaN, +-Inf or negative is *invalid*:
  it is treated as 0 (pdf 0, no CDF step), its row is flagged :data:`CDF_INVALID`, and it
  reaches no other entry or row.  -0 is 0.  ``c`` denotes the cleaned weights in double.
* ``prefix``: inclusive prefix sums of ``c``, accumulated in double in blocks of ``B``
  entries: sequential within a block, ``off_b = off_{b-1} + (sum of block b-1)``
  sequentially over blocks, ``prefix = off_b + (partial sum within block b)``.  ``B = n``
  is the plain sequential ``np.cumsum``; :attr:`CdfTable.block` says which ``B`` a build
  used, and :func:`build_cdfs_np` with that ``block`` reproduces it bit for bit.
* ``mass``: the prefix of the row's last entry (the row sum of the cleaned weights), so
  every entry at or after the last non-zero weight has ``prefix == mass`` exactly.
* ``pdf = float32(c * (1 / mass))``: the normalised weights, rounded once.
* ``cdf = float32(prefix * (1 / mass))``: non-decreasing; the last entry of a non-zero row,
  and every entry at or after its last non-zero weight, is exactly 1.0f; an entry with
  zero weight has ``cdf[i] == cdf[i-1]`` (0 before the first non-zero weight).
* ``flags`` uint8 per row: 0 ok; :data:`CDF_ZERO_MASS` (1) every cleaned weight is 0
  (legitimate, e.g. every VPL occluded): pdf and cdf are all 0, the row is never divided
  by and must never be sampled; :data:`CDF_INVALID` (2) the row had invalid entries.
* The pdf :func:`sample_rows` returns with a sample is read from the stored pdf, never from
  CDF differences (the sampling kernel reads the CDF alone and uses its steps as the pdf:
  :mod:`aic_cl.cdf_table`).
* Sampling: ``u`` is clamped into ``[0, 1 - 2^-24]`` (NaN -> 0); the entry is the smallest
  ``i`` with ``cdf[i] > u`` (upper bound: ``u == cdf[i]`` goes to ``i + 1``), clamped to
  ``[0, n - 1]`` (pbrt-v4's clamped FindInterval).  So an entry with zero weight is never
  returned.  An entry whose weight is below about 2^-149 of its row's mass has pdf 0 in
  float32 and (almost always) no CDF step; that is the one limit of the float32 table.

* :func:`build_table16` makes the mixture sampler's 16-bit two-level table of the same
  weights (:class:`aic_cl.cdf_table.Table16`; its conventions are at the end of ``cl/cdf.h``).

Launchers take a queue and numpy or pyopencl arrays; the table stays on the device.  Each
has a float64-reasoned numpy twin (``*_np``); tests compare them.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from . import opencl
from .cdf_table import (CDF_INVALID, CDF_ZERO_MASS, TABLE16_BLOCK, TABLE16_COARSE_ONE, TABLE16_FINE_ONE, CdfTable,
                        Table16, cdf_steps_np, guide_size, table16_blocks)

__all__ = ["CdfTable", "Table16", "build_cdfs", "build_table16", "cdf_steps_np", "guide_size", "guide_np",
           "build_cdfs_np", "build_table16_np", "sample_rows", "sample_rows_np", "CDF_ZERO_MASS", "CDF_INVALID", "U_MAX",
           "WG_MAX"]

U_MAX = np.float32(1.0 - 2.0**-24)  # 0x1.fffffep-1f, the largest u a search sees
WG_MAX = 256  # CDF_WG_MAX of cl/cdf.cl: work-items per row in cdf_build_rows (8 blocks each)

# Build parameters, measured on PoCL's CPU device (docs/RESULTS.md, "CDF builds"): entries per
# block in cdf_build_rows and in the three-launch build for a few long rows.
_ROWS_BLOCK = 16
_LONG_BLOCK = 4096
_FEW_ROWS = 4  # fewer rows than this (and long ones) take the three-launch build
_LOCAL = 4     # work-items per group in the three-launch build
_SAMPLE_LOCAL = 64


def _device_weights(queue, w):
    """(rows, n) float32 C-contiguous weights on the device, without a copy when they are."""
    if isinstance(w, cla.Array):
        if w.dtype != np.float32:
            raise TypeError(f"weights must be float32 on the device, not {w.dtype}")
        if w.ndim == 1:
            w = w.reshape(1, w.shape[0])
        if w.ndim != 2 or not w.flags.c_contiguous:
            raise ValueError("device weights must be a C-contiguous (rows, n) array")
        return w.copy() if w.offset else w  # a slice of rows: the kernels take whole buffers
    a = np.asarray(w)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2:
        raise ValueError(f"weights must be (rows, n), not shape {a.shape}")
    return cla.to_device(queue, np.ascontiguousarray(a, dtype=np.float32))


def _choose(rows: int, n: int, method: str | None, block: int | None):
    if method is None:
        method = "blocks" if rows < _FEW_ROWS and n > 4 * _LONG_BLOCK else "rows"
    if block is not None and block < 1:
        raise ValueError(f"block must be >= 1, not {block}")
    if method == "rows":
        b = max(block or _ROWS_BLOCK, -(-n // (8 * WG_MAX)))  # at most WG_MAX work-items per row
        return method, max(min(b, n), 1)
    if method == "blocks":
        return method, max(min(block or _LONG_BLOCK, n), 1)
    raise ValueError(f"unknown build method {method!r} (rows, blocks)")


def _new_table(queue, rows, n, b) -> CdfTable:
    """A one-technique device table of ``rows`` rows in one (rows, n) bank, with the build's
    own outputs (stored pdf, masses)."""
    return CdfTable(cache_points=rows, techniques=1, n=n, banks=[cla.empty(queue, (rows, n), np.float32)],
                    bank_cache_points=max(rows, 1), guide=cla.empty(queue, (max(rows, 1), guide_size(n)), np.int32),
                    flags=np.zeros(rows, np.uint8), mass=np.zeros(rows), queue=queue,
                    flags_dev=cla.empty(queue, (rows,), np.uint8), pdf=cla.empty(queue, (rows, n), np.float32),
                    mass_dev=cla.empty(queue, (rows,), np.float32), mass64_dev=cla.empty(queue, (rows,), np.float64),
                    block=b)


def build_cdfs(queue: cl.CommandQueue, w, method: str | None = None, block: int | None = None,
               out: CdfTable | None = None) -> CdfTable:
    """The :class:`CdfTable` of the rows of ``w`` ((rows, n) float32, numpy or on the device).

    ``method``: ``"rows"`` (one work-group per row, ``cdf_build_rows``) or ``"blocks"``
    (three launches, for a few long rows); by default the faster for the shape.  ``block``
    overrides the entries per block (the ``B`` of the conventions).  ``out``: a table of the
    same shape to rebuild in place (saves allocating and first touching the outputs) and
    return.  Enqueued on ``queue``; returns once the per-row mass and flags are on the host.
    """
    wd = _device_weights(queue, w)
    rows, n = wd.shape
    if n > 2**30 or rows >= 2**31:
        raise ValueError(f"({rows}, {n}) does not fit the kernels' int indices (n <= 2^30)")
    method, b = _choose(rows, n, method, block)
    if out is None:
        t = _new_table(queue, rows, n, b)
    elif out.pdf is None or out.pdf.shape != (rows, n):
        raise ValueError(f"out table {out!r} is not a build_cdfs table of the weights' shape {(rows, n)}")
    else:
        t = out
        t.block = b
    if rows and n:
        common = (t.mass64_dev, t.mass_dev, t.flags_dev)
        if method == "rows":
            nt = -(-n // (8 * b))  # one work-group of nt work-items per row
            opencl.run(queue, "cdf", "cdf_build_rows", rows * nt, n, b, wd, t.pdf, t.cdf, *common, local=(nt,))
        else:
            nb = -(-n // b)
            bsum = cla.empty(queue, (rows * nb,), np.float64)
            bbad = cla.empty(queue, (rows * nb,), np.uint8)
            # explicit groups: PoCL may make one of a short dimension
            opencl.run(queue, "cdf", "cdf_block_sums", (nb, rows), n, b, nb, wd, bsum, bbad, local=(_LOCAL, 1))
            opencl.run(queue, "cdf", "cdf_block_offsets", rows, rows, nb, bsum, bbad, *common, local=(1,))
            opencl.run(queue, "cdf", "cdf_block_write", (nb, rows), n, b, nb, wd, bsum, t.mass64_dev, t.pdf, t.cdf,
                       local=(_LOCAL, 1))
        opencl.run(queue, "cdf", "cdf_guide", rows, rows, n, t.guide_size, t.cdf, t.guide)
        t.mass = t.mass64_dev.get()
        t.flags = t.flags_dev.get()
    elif rows:  # no entries: every row has zero mass
        t.mass = np.zeros(rows)
        t.flags = np.full(rows, CDF_ZERO_MASS, np.uint8)
        t.mass64_dev.set(t.mass)
        t.mass_dev.set(t.mass.astype(np.float32))
        t.flags_dev.set(t.flags)
    return t


def build_table16(queue: cl.CommandQueue, w) -> Table16:
    """The :class:`aic_cl.cdf_table.Table16` of the rows of ``w`` ((rows, n) float32, numpy or on
    the device; the weights' conventions of :func:`build_cdfs`: invalid entries count as 0 and
    flag their row), in one bank.  Enqueued on ``queue``; returns once the per-row mass and
    flags are on the host."""
    wd = _device_weights(queue, w)
    rows, n = wd.shape
    if n > 2**29 or rows >= 2**31:
        raise ValueError(f"({rows}, {n}) does not fit the 16-bit table (n <= 2^29)")
    nb = table16_blocks(n)
    t = Table16(cache_points=rows, n=n, banks=[cla.zeros(queue, (max(rows * nb * TABLE16_BLOCK, 1),), np.uint16)],
                bank_cache_points=max(rows, 1), coarse=cla.zeros(queue, (max(rows, 1), nb), np.uint32),
                flags=np.full(rows, CDF_ZERO_MASS, np.uint8), mass=np.zeros(rows), queue=queue,
                flags_dev=opencl.upload(queue, np.full(max(rows, 1), CDF_ZERO_MASS, np.uint8)))
    if rows and n:
        bsum = cla.empty(queue, (rows * nb,), np.float64)
        bbad = cla.empty(queue, (rows * nb,), np.uint8)
        mass = cla.empty(queue, (rows,), np.float64)
        opencl.run(queue, "cdf", "cdf16_blocks", (nb, rows), n, nb, wd, t.banks[0], bsum, bbad, local=(8, 1))
        opencl.run(queue, "cdf", "cdf16_coarse", rows, rows, nb, bsum, bbad, t.coarse, mass, t.flags_dev)
        t.mass = mass.get()
        t.flags = t.flags_dev.get()[:rows]
    return t


def sample_rows(queue: cl.CommandQueue, table: CdfTable, row, u):
    """One entry of row ``row[i]`` per uniform ``u[i]``: (index int32, pdf float32).

    ``table``: from :func:`build_cdfs`.  ``u``: float32, numpy or on the device; ``row``: an
    int (every sample) or an int32 array like ``u``.  The pdf is the stored pdf of the entry
    drawn.  A flagged zero row (or a
    row out of range) gives index -1 and pdf 0.  Returns device arrays when ``u`` is one.
    """
    if table.pdf is None:
        raise ValueError(f"{table!r} stores no pdf: sample_rows takes a table of build_cdfs")
    on_device = isinstance(u, cla.Array)
    ud = u if on_device else np.ravel(u)
    if on_device and ud.dtype != np.float32:
        raise TypeError(f"u must be float32, not {ud.dtype}")
    count = ud.size
    if isinstance(row, cla.Array):
        if row.dtype != np.int32 or row.size != count:
            raise ValueError("device rows must be int32, one per sample")
        rd = row
    else:
        rd = np.asarray(row)
        rd = np.broadcast_to(rd, (count,)) if rd.ndim == 0 else rd.ravel()
        if rd.size != count:
            raise ValueError(f"{rd.size} rows for {count} samples")
    index = cla.empty(queue, (count,), np.int32)
    pdf = cla.empty(queue, (count,), np.float32)
    if table.rows and table.n:
        opencl.run(queue, "cdf", "cdf_sample", count, table.rows, table.n, table.cdf, table.pdf, table.guide,
                   table.guide_size, table.flags_dev, count, rd, ud, index, pdf, local=(_SAMPLE_LOCAL,))
    elif count:
        index.set(np.full(count, -1, np.int32))
        pdf.set(np.zeros(count, np.float32))
    if on_device:
        return index, pdf
    shape = np.shape(u)
    return index.get().reshape(shape), pdf.get().reshape(shape)


# {{{ numpy twins

def guide_np(cdf_rows: np.ndarray, g: int) -> np.ndarray:
    """Twin of the ``cdf_guide`` kernel: (rows, g) int32, entry k of row r the search of u = k / g
    (the smallest i with cdf[i] > u, clamped to n - 1)."""
    cdf_rows = np.atleast_2d(np.asarray(cdf_rows, np.float32))
    n = cdf_rows.shape[1]
    u = np.arange(g, dtype=np.float32) / np.float32(g)
    out = [np.minimum(np.searchsorted(row, u, side="right"), max(n - 1, 0)) for row in cdf_rows]
    return np.asarray(out, np.int32).reshape(len(cdf_rows), g)


def build_cdfs_np(w, block: int | None = None):
    """Twin of :func:`build_cdfs`: (pdf float32, cdf float32, mass float64, flags uint8).

    Reasoned in float64 exactly as the conventions say; ``block=None`` is one block per
    row (``np.cumsum`` along rows).  With a table's ``block`` it equals that table bit for bit.
    """
    a = np.asarray(w, np.float32)
    if a.ndim == 1:
        a = a[None, :]
    rows, n = a.shape
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(a)
        invalid = ~finite | (a < 0)
        c = np.where(finite & (a > 0), a, np.float32(0)).astype(np.float64)
    flags = np.where(invalid.any(axis=1), CDF_INVALID, 0).astype(np.uint8)
    if n == 0:
        return (np.zeros((rows, 0), np.float32), np.zeros((rows, 0), np.float32), np.zeros(rows),
                flags | np.uint8(CDF_ZERO_MASS))
    b = min(block or n, n)
    nb = -(-n // b)
    cp = np.zeros((rows, nb * b))
    cp[:, :n] = c
    s = np.cumsum(cp.reshape(rows, nb, b), axis=2)      # sequential within each block
    ends = np.cumsum(s[:, :, -1], axis=1)               # off_{b+1} = off_b + sum of block b
    mass = ends[:, -1].copy()
    off = np.concatenate([np.zeros((rows, 1)), ends[:, :-1]], axis=1)
    prefix = (off[:, :, None] + s).reshape(rows, nb * b)[:, :n]
    inv = np.divide(1.0, mass, out=np.zeros(rows), where=mass > 0)[:, None]
    pdf = (c * inv).astype(np.float32)
    cdf = (prefix * inv).astype(np.float32)
    flags |= np.where(mass > 0, 0, CDF_ZERO_MASS).astype(np.uint8)
    return pdf, cdf, mass, flags


def _round16_np(weights: np.ndarray, one: int) -> np.ndarray:
    """Cumulative rounding with a floor along the last axis (cl/cdf.cl: ``cdf16_round``): the
    integer CDF of each run of non-negative float64 ``weights``, steps summing to ``one``."""
    pre = np.cumsum(weights, axis=-1)                   # sequential, as the kernels add
    last = pre[..., -1:]
    count = np.cumsum(weights > 0, axis=-1)
    one_less_k = (one - count[..., -1:]).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = pre / last
    y = one_less_k * t
    out = count + np.floor(y + 0.5)
    return np.where(last > 0, out, 0).astype(np.int64)


def build_table16_np(w):
    """Twin of :func:`build_table16`: (coarse (rows, nb) uint32, fine (rows, nb * TABLE16_BLOCK)
    uint16, mass float64, flags uint8), the same integers as the kernels (float64 steps in
    the kernels' order)."""
    a = np.asarray(w, np.float32)
    if a.ndim == 1:
        a = a[None, :]
    rows, n = a.shape
    nb = table16_blocks(n)
    with np.errstate(invalid="ignore"):
        invalid = ~np.isfinite(a) | (a < 0)
        c = np.where(np.isfinite(a) & (a > 0), a, np.float32(0)).astype(np.float64)
    cp = np.zeros((rows, nb * TABLE16_BLOCK))
    cp[:, :n] = c
    blocks = cp.reshape(rows, nb, TABLE16_BLOCK)
    fine = _round16_np(blocks, TABLE16_FINE_ONE).reshape(rows, nb * TABLE16_BLOCK).astype(np.uint16)
    bsum = np.cumsum(blocks, axis=2)[:, :, -1]
    coarse = _round16_np(bsum, TABLE16_COARSE_ONE).astype(np.uint32)
    mass = np.cumsum(bsum, axis=1)[:, -1] if nb else np.zeros(rows)
    flags = (np.where(invalid.any(axis=1), CDF_INVALID, 0) | np.where(mass > 0, 0, CDF_ZERO_MASS)).astype(np.uint8)
    return coarse, fine, mass, flags


def sample_rows_np(cdf, pdf, flags, row, u):
    """Twin of :func:`sample_rows` on a table's numpy arrays: upper bound by ``np.searchsorted``."""
    cdf, pdf, flags = np.asarray(cdf, np.float32), np.asarray(pdf, np.float32), np.asarray(flags)
    rows, n = cdf.shape
    u = np.asarray(u, np.float32)
    shape = u.shape
    u = u.ravel()
    row = np.broadcast_to(np.asarray(row, np.int64), shape).ravel()
    with np.errstate(invalid="ignore"):
        uc = np.where(u >= 0, np.minimum(u, U_MAX), np.float32(0)).astype(np.float32)
    index = np.full(u.size, -1, np.int32)
    out = np.zeros(u.size, np.float32)
    ok = (row >= 0) & (row < rows)
    ok[ok] = (flags[row[ok]] & CDF_ZERO_MASS) == 0
    if n:
        todo = np.nonzero(ok)[0]
        todo = todo[np.argsort(row[todo], kind="stable")]
        rs, starts = np.unique(row[todo], return_index=True)
        for r, sel in zip(rs, np.split(todo, starts[1:])):
            k = np.minimum(np.searchsorted(cdf[r], uc[sel], side="right"), n - 1)
            index[sel] = k
            out[sel] = pdf[r, k]
    return index.reshape(shape), out.reshape(shape)

# }}}

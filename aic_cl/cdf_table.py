"""The CDF table: ``cache points x techniques`` distributions over ``n`` entries in the layout the
sampling kernel reads, in a host form and a device form.

* **Rows**: row ``r * T + t`` is technique t of cache point r (T = ``techniques``); a table of one
  technique is a plain list of rows (what :func:`aic_cl.cdf.build_cdfs` returns).
* **CDF only, interleaved**: entry j of row (r, t) at ``cdf[(r * n + j) * T + t]``, so the
  sampler, which searches one row and then evaluates every technique of a cache point at the
  entry drawn, reads one cache line per cache point; with T = 1 that is row-major.  The pdf of
  entry j is its CDF step ``cdf[j] - cdf[j-1]`` (float32, :func:`cdf_steps_np`), the
  probability that the search returns j for u uniform on [0, 1): the density an estimate
  divides by is the one the sampler drew with, and 4 bytes per (cache point, technique, entry)
  suffice.  Conventions of each row: ``aic_cl/cdf.py`` and ``cl/cdf.h``.
* **Banks**: a device table larger than the device's largest buffer is split into up to
  :attr:`CdfTable.BANKS` buffers of ``bank_cache_points`` whole cache points each (the sampler picks
  a cache point's bank once per receiver).  The host form holds one flat array.
* **Forms**: the device form (``queue`` set) is what the kernels take (:attr:`CdfTable.args`);
  the host form (``queue`` None) is numpy arrays, picklable, for other processes.
  :meth:`CdfTable.to_host` and :meth:`CdfTable.to_device` convert between them.
* A table from :func:`aic_cl.cdf.build_cdfs` also keeps what its build wrote on the device:
  the stored pdf (``pdf``, what :func:`aic_cl.cdf.sample_rows` returns), the masses in both
  precisions and its block size; the host form carries what the sampler reads only.
* :class:`Table16` is the mixture sampler's other form (``RenderSettings.table="fixed16"``):
  one row per cache point in two levels, a uint32 CDF over blocks of 64 entries and a uint16
  CDF within each block, with the same banks, forms and flags.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from . import opencl

__all__ = ["CdfTable", "Table16", "CDF_ZERO_MASS", "CDF_INVALID", "guide_size", "cdf_steps_np", "table16_pdf_np",
           "table16_blocks", "TABLE16_BLOCK", "TABLE16_COARSE_ONE", "TABLE16_FINE_ONE"]

CDF_ZERO_MASS = 1
CDF_INVALID = 2


def guide_size(n: int) -> int:
    """Entries of a row's guide table: the power of two nearest n / 8, in [1, 4096]."""
    return int(min(4096, max(1, 2 ** round(np.log2(max(n, 1) / 8)))))


def cdf_steps_np(cdf) -> np.ndarray:
    """The pdf of each entry as its CDF step, ``cdf[j] - cdf[j-1]`` in float32 (``cl/cdf.h``)."""
    cdf = np.asarray(cdf, np.float32)
    out = cdf.copy()
    out[..., 1:] -= cdf[..., :-1]
    return out


class _DeviceForm:
    """The host-to-device conversion :class:`CdfTable` and :class:`Table16` share.  A table's host
    form holds its per-cache-point values in one flat bank (:attr:`_cache_point_values` a cache
    point); the device form splits them over the banks of a fresh table (:meth:`_allocate_like`),
    then takes the rows' lookup (:meth:`_upload_lookup`: the guide tables or the coarse level),
    flags and masses."""

    @property
    def on_device(self) -> bool:
        return self.queue is not None

    def to_device(self, queue, max_buffer: int | None = None):
        """The device form on ``queue``'s context, banked for its device; the table itself when it
        is one there already."""
        if self.on_device:
            if self.queue.context.int_ptr == queue.context.int_ptr:
                return self
            return self.to_host().to_device(queue, max_buffer)
        out = self._allocate_like(queue, max_buffer)
        per_bank = out.bank_cache_points * self._cache_point_values
        flat = np.ascontiguousarray(self.banks[0], out.banks[0].dtype).reshape(-1)
        for b, buf in enumerate(out.banks):
            part = flat[b * per_bank:(b + 1) * per_bank]
            if part.size:
                buf[: part.size].set(part)
        if self.rows:
            self._upload_lookup(out)
        out.flags = np.asarray(self.flags, np.uint8).copy()
        out.mass = np.asarray(self.mass, np.float64).copy()
        if self.rows:
            out.flags_dev.set(out.flags)
        return out


@dataclass(eq=False, repr=False, kw_only=True)
class CdfTable(_DeviceForm):
    """``cache points x techniques`` distributions over ``n`` entries (layout and forms: module doc).

    banks : the interleaved CDF, float32; device: 1 to :attr:`BANKS` arrays, cache point r in bank
        ``r // bank_cache_points``; host: one flat (cache points * n * T,) array
    guide : (rows, guide_size) int32, each row's guide table (``cl/cdf.h``); on the device
        at least one row
    flags : (rows,) uint8 host, :data:`CDF_ZERO_MASS` / :data:`CDF_INVALID` per row
    mass : (rows,) float64 host, each row's weight sum
    queue : the device form's queue, None for the host form
    flags_dev : the device form's flags
    pdf, mass_dev, mass64_dev, block : what :func:`aic_cl.cdf.build_cdfs` wrote on the device
        ((rows, n) stored pdf, float32 and float64 masses, the prefix sums' block size);
        None for other tables
    """

    cache_points: int
    techniques: int
    n: int
    banks: list
    bank_cache_points: int
    guide: object
    flags: np.ndarray
    mass: np.ndarray
    queue: object = None
    flags_dev: object = None
    pdf: object = None
    mass_dev: object = None
    mass64_dev: object = None
    block: int | None = None

    BANKS = 4
    #: largest buffer, in bytes (None: the device's ``max_mem_alloc_size``); tests set it low
    MAX_BUFFER = None
    #: the table's form for ``RenderSettings.table`` (:class:`Table16` is the other)
    kind = "float32"

    # {{{ making tables

    @classmethod
    def allocate(cls, queue, cache_points: int, techniques: int, n: int, max_buffer: int | None = None) -> "CdfTable":
        """A device table of zero-mass rows, banked for ``queue``'s device (filled by :meth:`set_cache_points`).

        ``max_buffer``: the largest buffer in bytes (default :attr:`MAX_BUFFER`, else the
        device's); a table that needs more than :attr:`BANKS` of them is refused."""
        R, T, n = int(cache_points), int(techniques), int(n)
        if n > 2**30:
            raise ValueError(f"{n} entries per row do not fit the kernels' int indices (n <= 2^30)")
        limit = int(max_buffer or cls.MAX_BUFFER or queue.device.max_mem_alloc_size)
        per_cache_point = max(n * T * 4, 4)
        bank_cache_points = max(1, min(R, limit // per_cache_point)) if R else 1
        count = -(-R // bank_cache_points) if R else 1
        if count > cls.BANKS:
            raise ValueError(f"a cache table of {R} cache points x {T} techniques x {n} VPLs needs "
                             f"{R * per_cache_point / 2**30:.1f} GiB, more than {cls.BANKS} device buffers of "
                             f"{limit / 2**30:.1f} GiB; use fewer cache points or VPLs")
        banks = [cla.empty(queue, (max(min(bank_cache_points, R - b * bank_cache_points) * n * T, 1),), np.float32)
                 for b in range(count)]
        flags = np.full(R * T, CDF_ZERO_MASS, np.uint8)
        return cls(cache_points=R, techniques=T, n=n, banks=banks, bank_cache_points=bank_cache_points,
                   guide=cla.empty(queue, (max(R * T, 1), guide_size(n)), np.int32), flags=flags,
                   mass=np.zeros(R * T), queue=queue, flags_dev=opencl.upload(queue, flags))

    @classmethod
    def from_rows(cls, queue, table: "CdfTable", techniques: int, max_buffer: int | None = None) -> "CdfTable":
        """The interleaved form of a one-technique table whose rows ``r * T + t`` are technique t
        of cache point r."""
        if table.rows % techniques:
            raise ValueError(f"{table.rows} rows are not whole cache points of {techniques} techniques")
        out = cls.allocate(queue, table.rows // techniques, techniques, table.n, max_buffer)
        out.set_cache_points(queue, 0, table)
        return out

    def set_cache_points(self, queue, r0: int, tile: "CdfTable"):
        """Rows of cache points ``r0 .. r0 + tile.rows / T - 1`` from the one-technique device table
        ``tile`` (rows ``r * T + t``), so that a table is built a tile of cache points at a time."""
        T, n = self.techniques, self.n
        R = tile.rows // T
        if tile.techniques != 1 or tile.rows % T or tile.n != n or r0 < 0 or r0 + R > self.cache_points:
            raise ValueError(f"tile of {tile.rows} x {tile.n} does not fit cache points {r0}.. of {self!r}")
        if R == 0:
            return
        if n:
            done = 0
            while done < R:  # the tile's cache points, split where they cross into the next bank
                bank, within = divmod(r0 + done, self.bank_cache_points)
                cnt = min(R - done, self.bank_cache_points - within)
                opencl.run(queue, "distributions", "interleave_into", (n, cnt), cnt, T, n, done, tile.cdf,
                           self.banks[bank], within)
                done += cnt
            g4 = self.guide_size * 4
            cl.enqueue_copy(queue, self.guide.data, tile.guide.data, byte_count=tile.rows * g4, dst_offset=r0 * T * g4)
        cl.enqueue_copy(queue, self.flags_dev.data, tile.flags_dev.data, byte_count=tile.rows, dst_offset=r0 * T)
        self.mass[r0 * T:(r0 + R) * T] = tile.mass
        self.flags[r0 * T:(r0 + R) * T] = tile.flags

    # }}}

    # {{{ the two forms

    def to_host(self) -> "CdfTable":
        """The host form: what the sampler reads (CDF, guide tables, flags, masses) as numpy
        arrays; the table itself when it is one."""
        if not self.on_device:
            return self
        R = max(self.cache_points, 1)
        return CdfTable(cache_points=self.cache_points, techniques=self.techniques, n=self.n, banks=[self.interleaved_cdf()],
                        bank_cache_points=R, guide=self.guide.get()[: self.rows], flags=self.flags.copy(),
                        mass=np.asarray(self.mass, np.float64).copy())

    def _allocate_like(self, queue, max_buffer):
        return CdfTable.allocate(queue, self.cache_points, self.techniques, self.n, max_buffer)

    @property
    def _cache_point_values(self) -> int:
        return self.n * self.techniques

    def _upload_lookup(self, out: "CdfTable"):
        if len(self.guide):
            out.guide[: self.rows].set(np.ascontiguousarray(self.guide, np.int32))

    # }}}

    def __repr__(self):
        form = f"banks={len(self.banks)}" if self.on_device else "host"
        return f"CdfTable(cache points={self.cache_points}, T={self.techniques}, n={self.n}, {form})"

    @property
    def rows(self) -> int:
        return self.cache_points * self.techniques

    @property
    def guide_size(self) -> int:
        return self.guide.shape[1]

    @property
    def nbytes(self) -> int:
        """Bytes of the CDF, guide tables, flags and masses."""
        return int(sum(b.nbytes for b in self.banks) + self.guide.nbytes + self.flags.nbytes + self.mass.nbytes)

    @property
    def args(self) -> tuple:
        """The sampling kernel's ``TABLE_ARGS`` (cl/args.h): :attr:`BANKS` bank buffers (unused
        ones repeat the first), ``bank_cache_points``, the guide tables and their size, the row
        flags.  Device form only."""
        if not self.on_device:
            raise ValueError("a host table has no kernel arguments: to_device(queue) first")
        banks = self.banks + [self.banks[0]] * (self.BANKS - len(self.banks))
        return (*banks, self.bank_cache_points, self.guide, self.guide_size, self.flags_dev)

    @property
    def cdf(self):
        """The CDF as (rows, n) rows, for a table of one technique in one bank (in its form)."""
        if self.techniques != 1 or len(self.banks) != 1:
            raise ValueError(f"{self!r} is interleaved or banked: its CDF has no row-major form (see get())")
        b = self.banks[0]
        return b if b.shape == (self.rows, self.n) else b[: self.rows * self.n].reshape(self.rows, self.n)

    def interleaved_cdf(self) -> np.ndarray:
        """The whole CDF on the host in the table's layout: (cache points * n * T,) float32."""
        size = self.cache_points * self.n * self.techniques
        if not self.on_device:
            return np.asarray(self.banks[0], np.float32).reshape(-1)[:size]
        return np.concatenate([b.get().reshape(-1) for b in self.banks])[:size]

    def get(self):
        """Host ``(pdf, cdf, mass, flags)``, row-major (rows, n) as :func:`aic_cl.cdf.build_cdfs_np`
        gives them: the pdf is the stored one where the table has it (``build_cdfs``' tables),
        else the CDF steps the sampler uses (:func:`cdf_steps_np`)."""
        R, T, n = self.cache_points, self.techniques, self.n
        cdf = np.ascontiguousarray(self.interleaved_cdf().reshape(R, n, T).transpose(0, 2, 1).reshape(R * T, n))
        pdf = self.pdf.get() if self.pdf is not None else cdf_steps_np(cdf)
        return pdf, cdf, np.asarray(self.mass).copy(), np.asarray(self.flags).copy()


# {{{ the 16-bit table

#: CDF16_BLOCK, CDF16_COARSE_ONE and CDF16_FINE_ONE of cl/cdf.h: entries per block and the
#: integer totals of the coarse (per block) and fine (within a block) levels
TABLE16_BLOCK = 64
TABLE16_COARSE_ONE = 1 << 24
TABLE16_FINE_ONE = 1 << 15


def table16_blocks(n: int) -> int:
    """Blocks of a 16-bit table's row of ``n`` entries."""
    return max(1, -(-int(n) // TABLE16_BLOCK))


def table16_pdf_np(coarse: np.ndarray, fine: np.ndarray, n: int) -> np.ndarray:
    """The probability of each entry of 16-bit rows as ``cdf16_pdf`` (cl/cdf.h) returns it:
    ``coarse`` (rows, nb) uint32 and ``fine`` (rows, nb * TABLE16_BLOCK) uint16 -> (rows, n)
    float32, ``float32(step_c * step_f) * 2^-39`` (exact steps, one rounding)."""
    coarse = np.asarray(coarse, np.int64)
    fine = np.asarray(fine, np.int64)
    rows, nb = coarse.shape
    cs = np.diff(coarse, axis=1, prepend=0).astype(np.float32)
    fs = np.diff(fine.reshape(rows, nb, TABLE16_BLOCK), axis=2, prepend=0).astype(np.float32)
    p = (cs[:, :, None] * fs) * np.float32(2.0**-39)
    return np.ascontiguousarray(p.reshape(rows, nb * TABLE16_BLOCK)[:, :n], np.float32)


@dataclass(eq=False, repr=False, kw_only=True)
class Table16(_DeviceForm):
    """The mixture sampler's table in 16-bit form: one distribution over ``n`` entries per
    cache point (T = 1), each row a coarse CDF over blocks of :data:`TABLE16_BLOCK` entries
    (uint32, integer steps summing to 2^24) and a fine CDF within each block (uint16, steps
    summing to 2^15).  An entry of weight > 0 keeps a step >= 1 at both levels, so it stays
    drawable; one of weight 0 has none.  The sampler draws with two random words and
    divides by ``P(j) = step_c * step_f / 2^39``, exactly the probability of its draw
    (rounded once to float32): ``cl/cdf.h``, "The 16-bit table", has the conventions and the
    rounding.  About 2 bytes per (cache point, entry) instead of :class:`CdfTable`'s 4.

    banks : the fine CDFs, uint16; device: 1 to :attr:`BANKS` arrays of whole cache points
        (cache point r in bank ``r // bank_cache_points``); host: one flat array
    coarse : (rows, nblocks) uint32, each row's block CDF (one array in both forms)
    flags, mass, queue, flags_dev : as :class:`CdfTable`'s
    """

    cache_points: int
    n: int
    banks: list
    bank_cache_points: int
    coarse: object
    flags: np.ndarray
    mass: np.ndarray
    queue: object = None
    flags_dev: object = None

    BANKS = 4
    #: largest buffer, in bytes (None: the device's ``max_mem_alloc_size``); tests set it low
    MAX_BUFFER = None
    techniques = 1
    kind = "fixed16"

    @property
    def nblocks(self) -> int:
        return table16_blocks(self.n)

    @property
    def row_entries(self) -> int:
        """Fine values per row (the last block padded)."""
        return self.nblocks * TABLE16_BLOCK

    @property
    def rows(self) -> int:
        return self.cache_points

    @classmethod
    def allocate(cls, queue, cache_points: int, n: int, max_buffer: int | None = None) -> "Table16":
        """A device table of zero-mass rows, banked for ``queue``'s device (filled by :meth:`set_cache_points`)."""
        R, n = int(cache_points), int(n)
        if n > 2**29:
            raise ValueError(f"{n} entries per row do not fit the 16-bit table's coarse level (n <= 2^29)")
        nb = table16_blocks(n)
        limit = int(max_buffer or cls.MAX_BUFFER or queue.device.max_mem_alloc_size)
        per_cache_point = nb * TABLE16_BLOCK * 2
        bank_cache_points = max(1, min(R, limit // per_cache_point)) if R else 1
        count = -(-R // bank_cache_points) if R else 1
        if count > cls.BANKS:
            raise ValueError(f"a 16-bit cache table of {R} cache points x {n} VPLs needs "
                             f"{R * per_cache_point / 2**30:.1f} GiB, more than {cls.BANKS} device buffers of "
                             f"{limit / 2**30:.1f} GiB; use fewer cache points or VPLs")
        banks = [cla.zeros(queue, (max(min(bank_cache_points, R - b * bank_cache_points) * nb * TABLE16_BLOCK, 1),),
                           np.uint16) for b in range(count)]
        flags = np.full(R, CDF_ZERO_MASS, np.uint8)
        return cls(cache_points=R, n=n, banks=banks, bank_cache_points=bank_cache_points,
                   coarse=cla.zeros(queue, (max(R, 1), nb), np.uint32), flags=flags, mass=np.zeros(R), queue=queue,
                   flags_dev=opencl.upload(queue, flags))

    def set_cache_points(self, queue, r0: int, tile: "Table16"):
        """Rows of cache points ``r0 .. r0 + tile.rows - 1`` from the one-bank device table
        ``tile`` (:func:`aic_cl.cdf.build_table16`), so that a table is built a tile at a time."""
        R, nb = tile.rows, self.nblocks
        if tile.n != self.n or r0 < 0 or r0 + R > self.cache_points or len(tile.banks) != 1:
            raise ValueError(f"tile {tile!r} does not fit cache points {r0}.. of {self!r}")
        if R == 0:
            return
        row_bytes = self.row_entries * 2
        done = 0
        while done < R:  # the tile's cache points, split where they cross into the next bank
            bank, within = divmod(r0 + done, self.bank_cache_points)
            cnt = min(R - done, self.bank_cache_points - within)
            cl.enqueue_copy(queue, self.banks[bank].data, tile.banks[0].data, byte_count=cnt * row_bytes,
                            src_offset=done * row_bytes, dst_offset=within * row_bytes)
            done += cnt
        cl.enqueue_copy(queue, self.coarse.data, tile.coarse.data, byte_count=R * nb * 4, dst_offset=r0 * nb * 4)
        cl.enqueue_copy(queue, self.flags_dev.data, tile.flags_dev.data, byte_count=R, dst_offset=r0)
        self.mass[r0:r0 + R] = tile.mass
        self.flags[r0:r0 + R] = tile.flags

    def fine_rows(self) -> np.ndarray:
        """Every row's fine values on the host: (rows, nblocks * TABLE16_BLOCK) uint16."""
        size = self.cache_points * self.row_entries
        if not self.on_device:
            flat = np.asarray(self.banks[0], np.uint16).reshape(-1)[:size]
        else:
            flat = np.concatenate([b.get().reshape(-1) for b in self.banks])[:size]
        return flat.reshape(self.cache_points, self.row_entries)

    def coarse_rows(self) -> np.ndarray:
        """Every row's coarse values on the host: (rows, nblocks) uint32."""
        c = self.coarse.get() if self.on_device else np.asarray(self.coarse, np.uint32)
        return c[: self.rows].reshape(self.rows, self.nblocks)

    def to_host(self) -> "Table16":
        """The host form (numpy arrays, picklable); the table itself when it is one."""
        if not self.on_device:
            return self
        return Table16(cache_points=self.cache_points, n=self.n, banks=[self.fine_rows().reshape(-1)],
                       bank_cache_points=max(self.cache_points, 1), coarse=self.coarse_rows(),
                       flags=self.flags.copy(), mass=np.asarray(self.mass, np.float64).copy())

    def _allocate_like(self, queue, max_buffer):
        return Table16.allocate(queue, self.cache_points, self.n, max_buffer)

    @property
    def _cache_point_values(self) -> int:
        return self.row_entries

    def _upload_lookup(self, out: "Table16"):
        out.coarse[: self.rows].set(np.ascontiguousarray(self.coarse, np.uint32).reshape(self.rows, -1))

    def __repr__(self):
        form = f"banks={len(self.banks)}" if self.on_device else "host"
        return f"Table16(cache points={self.cache_points}, n={self.n}, {form})"

    @property
    def nbytes(self) -> int:
        """Bytes of the fine and coarse CDFs, flags and masses."""
        return int(sum(b.nbytes for b in self.banks) + self.coarse.nbytes + self.flags.nbytes + self.mass.nbytes)

    @property
    def args(self) -> tuple:
        """The sampling kernel's ``TABLE_ARGS`` of an ``AIC_TABLE16`` build (cl/args.h): :attr:`BANKS`
        bank buffers (unused ones repeat the first), ``bank_cache_points``, the coarse CDFs and
        the blocks per row, the row flags.  Device form only."""
        if not self.on_device:
            raise ValueError("a host table has no kernel arguments: to_device(queue) first")
        banks = self.banks + [self.banks[0]] * (self.BANKS - len(self.banks))
        return (*banks, self.bank_cache_points, self.coarse, self.nblocks, self.flags_dev)

    def get(self):
        """Host ``(pdf, cdf, mass, flags)``, row-major (rows, n) as :meth:`CdfTable.get`: the pdf is
        the probability of each draw (:func:`table16_pdf_np`), the cdf its float64 running sum."""
        pdf = table16_pdf_np(self.coarse_rows(), self.fine_rows(), self.n)
        return pdf, np.cumsum(pdf, axis=1, dtype=np.float64), np.asarray(self.mass).copy(), np.asarray(self.flags).copy()

# }}}

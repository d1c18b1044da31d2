#!/usr/bin/env python
"""Building CDF tables on PoCL: aic_cl's row kernels against pyopencl's segmented scan and numpy.

    python scripts/bench_cdf.py [--shapes 3000x8000,12x100000,1x1000000] [--repeat 7]

For each shape (rows x n, random weights, 10% zeros, already on the device) it times
  (a) ``aic_cl.cdf.build_cdfs``: the default method for the shape, both methods ("rows",
      "blocks"), each into a fresh table and rebuilt in place (``out=``, no allocation);
  (b) ``pyopencl.scan.GenericScanKernel``, segmented (``is_segment_start_expr``) in float64
      over the flat buffer, then one elementwise kernel per row (mass) and one per entry
      (pdf, cdf), into preallocated buffers; it does not compute the invalid-entry flags;
  (c) the numpy twin ``build_cdfs_np`` (``np.cumsum`` in float64 along rows, host arrays).
Every timing is the best of ``--repeat`` runs, interleaved (the machine may be shared);
entries/s, GB/s (12 bytes an entry: the float32 weight read, pdf and cdf written) and the
speed-up over the numpy twin measured in the same run are printed.  (b) is also checked:
its CDF against the twin (float32 ulps) and the exact properties of the conventions
(zero-weight entries repeat the previous CDF value, last entry 1).
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import pyopencl.array as cla
from pyopencl.elementwise import ElementwiseKernel
from pyopencl.scan import GenericScanKernel

from aic_cl import cdf, opencl

from _bench import best_interleaved

BYTES_PER_ENTRY = 12


class SegScan:
    """Variant (b): pdf, cdf and mass by pyopencl's segmented GenericScanKernel in float64."""

    def __init__(self, ctx):
        pre = '#pragma OPENCL EXTENSION cl_khr_fp64 : enable\n#include "cdf.h"\n'
        opts = ["-I", opencl.cl_dir()]
        self.scan = GenericScanKernel(
            ctx, np.float64, arguments="__global const float *w, __global double *pre, const long n",
            input_expr="(double)cdf_clean_weight(w[i])", scan_expr="across_seg_boundary ? b : (a + b)",
            neutral="0", is_segment_start_expr="(i % n) == 0", output_statement="pre[i] = item;",
            preamble=pre, options=opts)
        self.rows = ElementwiseKernel(
            ctx, "__global double *mass, __global double *inv, __global uchar *flags, "
                 "__global const double *pre, const long len",
            "double m = pre[i * len + len - 1]; mass[i] = m; inv[i] = m > 0.0 ? 1.0 / m : 0.0; "
            "flags[i] = m > 0.0 ? 0 : CDF_ZERO_MASS;", "seg_rows", preamble=pre, options=opts)
        self.entries = ElementwiseKernel(
            ctx, "__global float *pdf, __global float *cdf, __global const float *w, "
                 "__global const double *pre, __global const double *inv, const long len",
            "double v = inv[i / len]; pdf[i] = (float)((double)cdf_clean_weight(w[i]) * v); "
            "cdf[i] = (float)(pre[i] * v);", "seg_entries", preamble=pre, options=opts)

    def buffers(self, queue, rows, n):
        return dict(pre=cla.empty(queue, rows * n, np.float64), inv=cla.empty(queue, rows, np.float64),
                    mass=cla.empty(queue, rows, np.float64), flags=cla.empty(queue, rows, np.uint8),
                    pdf=cla.empty(queue, rows * n, np.float32), cdf=cla.empty(queue, rows * n, np.float32))

    def __call__(self, queue, wd, b):
        rows, n = wd.shape
        flat = wd.reshape(rows * n)
        self.scan(flat, b["pre"], np.int64(n), queue=queue)
        self.rows(b["mass"], b["inv"], b["flags"], b["pre"], np.int64(n), queue=queue)  # over rows
        self.entries(b["pdf"], b["cdf"], flat, b["pre"], b["inv"], np.int64(n), queue=queue)  # over entries
        queue.finish()


def ulps(a, b):
    """|a - b| in float32 ulps (of the larger magnitude), float32 arrays."""
    sp = np.spacing(np.maximum(np.abs(a), np.abs(b)).astype(np.float32)).astype(np.float64)
    return np.abs(a.astype(np.float64) - b.astype(np.float64)) / sp


def check_segscan(w, pdf, cdf_, mass):
    pdf_t, cdf_t, mass_t, _ = cdf.build_cdfs_np(w)
    zero = ~(w > 0)
    zero[:, 0] = False
    steps_at_zero = int(np.count_nonzero((np.diff(cdf_, axis=1) != 0) & zero[:, 1:]))
    decreasing = int(np.count_nonzero(np.diff(cdf_, axis=1) < 0))
    last_one = bool(np.all(cdf_[mass > 0, -1] == 1.0))
    return (f"max {ulps(cdf_, cdf_t).max():.0f} ulp from the twin's cdf, {steps_at_zero} steps at zero weights, "
            f"{decreasing} decreasing, last entries 1: {last_one}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shapes", default="3000x8000,12x100000,1x1000000")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--numpy-repeat", type=int, default=3)
    args = ap.parse_args(argv)

    queue = opencl.get_queue()
    dev = queue.device
    print(f"device: {dev.name} ({dev.platform.name}), {dev.max_compute_units} compute units; "
          f"host: {os.cpu_count()} CPUs")
    seg = SegScan(queue.context)
    for shape in args.shapes.split(","):
        rows, n = (int(x) for x in shape.lower().split("x"))
        rng = np.random.default_rng(rows * 7919 + n)
        w = rng.random((rows, n), dtype=np.float32)
        w[rng.random((rows, n)) < 0.1] = 0
        wd = cla.to_device(queue, w)
        entries = rows * n

        fns = {}
        for method in (None, "rows", "blocks"):
            name = method or "default"
            table = cdf.build_cdfs(queue, wd, method=method)  # compiles, and the table to rebuild
            fns[f"(a) {name}, fresh"] = lambda m=method, wd=wd: cdf.build_cdfs(queue, wd, method=m)
            fns[f"(a) {name}, in place"] = lambda m=method, t=table, wd=wd: cdf.build_cdfs(queue, wd, method=m, out=t)
        default_method = cdf._choose(rows, n, None, None)
        bufs = seg.buffers(queue, rows, n)
        seg(queue, wd, bufs)
        fns["(b) segmented GenericScanKernel"] = lambda wd=wd, bufs=bufs: seg(queue, wd, bufs)
        times = best_interleaved(fns, args.repeat)
        times["(c) numpy twin"] = best_interleaved({"np": lambda: cdf.build_cdfs_np(w)}, args.numpy_repeat)["np"]

        t_np = times["(c) numpy twin"]
        print(f"\n{rows} x {n} ({entries / 1e6:.1f} M entries); default = {default_method[0]}, "
              f"block {default_method[1]}")
        for k, t in times.items():
            print(f"  {k:36s} {t * 1e3:9.2f} ms  {entries / t / 1e6:8.1f} M entries/s  "
                  f"{entries * BYTES_PER_ENTRY / t / 1e9:6.2f} GB/s  {t_np / t:6.2f}x numpy")
        print("  (b) check:", check_segscan(w, bufs["pdf"].get().reshape(rows, n),
                                           bufs["cdf"].get().reshape(rows, n), bufs["mass"].get()))
        del bufs, wd


if __name__ == "__main__":
    main()

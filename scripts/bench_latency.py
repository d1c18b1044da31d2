#!/usr/bin/env python
"""Random reads from device memory: the latency floor under the sampling kernel.

    python scripts/bench_latency.py [--sizes 1,8,32,180] [--loads 64]

Every sample of ``sample_vpls`` reads a cache table (records x VPLs x techniques floats:
about 180 MB for Sponza at the paper's counts) at places no cache can predict: a guide
entry, a few binary-search probes, then each neighbouring record's CDF step at the drawn
VPL.  This script times such reads alone, in an OpenCL kernel on the default device, for
arrays of each size in MiB:

* ``dependent``: each address depends on the value read before (a chain, as a search is);
* ``independent``: the addresses come from a hash, so reads can be in flight together.

It prints nanoseconds per read per work-item thread (the device's compute units all busy),
the figures that bound how many samples per second the sampler can draw.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import pyopencl as cl

from aic_cl import opencl

SRC = """
inline uint mix(uint h) { h ^= h >> 15; h *= 0x2C1B3C6Du; h ^= h >> 12; return h; }
__kernel void independent(__global const float *a, const uint n, const int loads, __global float *out)
{
    uint h = get_global_id(0) * 0x9E3779B1u + 12345u;
    float s = 0.0f;
    for (int k = 0; k < loads; ++k) { h = mix(h); s += a[h % n]; }
    out[get_global_id(0)] = s;
}
__kernel void dependent(__global const float *a, const uint n, const int loads, __global float *out)
{
    uint h = get_global_id(0) * 0x9E3779B1u + 12345u;
    float s = 0.0f;
    for (int k = 0; k < loads; ++k) { h = mix(h); const float v = a[h % n]; s += v; h += (uint)(v < 0.0f); }
    out[get_global_id(0)] = s;
}
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="1,8,32,180", help="array sizes in MiB, comma-separated")
    ap.add_argument("--loads", type=int, default=64, help="reads per work-item")
    ap.add_argument("--items", type=int, default=1 << 18, help="work-items per launch")
    args = ap.parse_args(argv)
    q = opencl.get_queue()
    ctx = q.context
    dev = ctx.devices[0]
    units = dev.max_compute_units
    prg = cl.Program(ctx, SRC).build()
    kernels = {name: cl.Kernel(prg, name) for name in ("dependent", "independent")}
    out = cl.Buffer(ctx, cl.mem_flags.WRITE_ONLY, 4 * args.items)
    print(f"device {dev.name.strip()}, {units} compute units; {args.items:,} work-items x {args.loads} reads")
    print(f"  {'MiB':>6}{'dependent ns':>14}{'independent ns':>16}{'ratio':>8}")
    for mib in (float(x) for x in args.sizes.split(",")):
        n = max(1, int(mib * 2**20) // 4)
        a = np.random.default_rng(0).random(n).astype(np.float32)  # >= 0: the chain never moves
        buf = cl.Buffer(ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=a)
        ns = {}
        for name, k in kernels.items():
            k.set_args(buf, np.uint32(n), np.int32(args.loads), out)
            opencl.launch(q, k, (args.items,)).wait()  # compile for this size, warm the pages
            best = float("inf")
            for _ in range(3):
                t0 = time.perf_counter()
                opencl.launch(q, k, (args.items,)).wait()
                best = min(best, time.perf_counter() - t0)
            ns[name] = best * units / (args.items * args.loads) * 1e9
        print(f"  {mib:6g}{ns['dependent']:14.1f}{ns['independent']:16.1f}{ns['dependent'] / ns['independent']:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

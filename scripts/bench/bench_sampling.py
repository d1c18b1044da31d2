#!/usr/bin/env python
"""The sampling kernel alone, on a real cache table, and with that table in cache.

    python scripts/bench/bench_sampling.py [SCENE] [--method aic] [--res 1024x768] [--repeat 3]

Builds ``SCENE``'s cache for ``--method`` as a render would (the scene's VPL and
cache-point counts), then times the render's sampling launches (``sample_pass``: the
samples and their shadow rays) over every receiver, one pass of 8 samples each (best of
``--repeat``):

* ``table``: as rendered, each receiver drawing from its own records' rows;
* ``hot``: every receiver given the records and weights of one receiver, so the rows the
  kernel reads stay in cache; the same instructions, the memory latency taken out.

The ratio of the two is the share of the kernel's time that is table reads.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

import aic_cl
from aic_cl import tiles
from aic_cl.sample import sample_pass
from _bench import scene_path


class _Captured(Exception):
    pass


def capture(scene, method, width, height):
    """The first pass's sampling arguments of a render (the render stops there)."""
    got = {}

    def hook(queue, dr, dv, dm, rays, i0, count, spp, base, seed):
        got.update(queue=queue, dr=dr, dv=dv, dm=dm, rays=rays, count=count)
        raise _Captured

    orig, tiles.sample_pass = tiles.sample_pass, hook
    try:
        aic_cl.render(scene, method=method, spp=tiles.PASS_SPP, width=width, height=height, quiet=True)
    except _Captured:
        pass
    finally:
        tiles.sample_pass = orig
    if not got:
        raise SystemExit(f"method {method!r} draws no samples")
    return got


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default="sponza", help="scene file or a name under scenes/ (default: sponza)")
    ap.add_argument("--method", default="aic")
    ap.add_argument("--res", default="1024x768")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    path = scene_path(args.scene)
    w, h = (int(x) for x in args.res.lower().split("x"))
    scene = aic_cl.load_scene(path)
    c = capture(scene, args.method, w, h)
    q, dr, dv, dm, rays, step = c["queue"], c["dr"], c["dv"], c["dm"], c["rays"], c["count"]
    M = dm.rec.shape[0] // dr.n if dr.n else 1
    n, spp = dr.n, tiles.PASS_SPP

    def run():
        for i0 in range(0, n, step):
            sample_pass(q, dr, dv, dm, rays, i0, min(step, n - i0), spp, 0, 1).release()

    def best():
        run()
        t = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            run()
            t = min(t, time.perf_counter() - t0)
        return t

    table = dm.table
    print(f"{os.path.basename(os.path.dirname(path))} {w}x{h}, method {args.method}: {n:,} receivers x {spp} samples, "
          f"{table.records:,} records x {table.n:,} VPLs x {table.techniques} techniques "
          f"({table.nbytes / 2**20:,.0f} MiB with the guide), {M} records per receiver")
    t_table = best()
    rec, wt = dm.rec.get().reshape(n, M), dm.w.get().reshape(n, M)
    one = int(np.argmax((rec >= 0).all(axis=1)))
    dm.rec.set(np.ascontiguousarray(np.broadcast_to(rec[one], rec.shape)).reshape(-1))
    dm.w.set(np.ascontiguousarray(np.broadcast_to(wt[one], wt.shape)).reshape(-1))
    t_hot = best()
    dm.rec.set(rec.reshape(-1))
    dm.w.set(wt.reshape(-1))
    for name, t in (("table", t_table), ("hot", t_hot)):
        print(f"  {name:6s} {t:8.4f} s  {n * spp / t / 1e6:6.2f} M samples/s")
    print(f"  table reads: {1 - t_hot / t_table:.0%} of the kernel's time (hot / table {t_hot / t_table:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

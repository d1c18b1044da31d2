#!/usr/bin/env python
"""A local Dask cluster against the plain local render, and the scatter volume at paper size.

    python scripts/bench/bench_distributed.py [--scene cornell-box] [--res 256x256] [--method aic]
        [--spp 16] [--vpls N] [--cache-points N] [--workers 2] [--repeats 1]

1. Kernels are built first, here and on every worker (tiny renders, not timed).
2. The local render and the distributed one (``render(..., client=client)`` on a local
   cluster of ``--workers`` processes, one thread each) with the same seed, ``--repeats``
   times each, interleaved; the best time of each, their ratio, and whether the images are
   bitwise identical; the render stages (:data:`aic_cl.stages.RENDER`, timed by an
   :class:`aic_cl.instruments.Instruments` per render) of each: locally the passes, with
   the cluster the scatter and the wait for the tile tasks.
3. What the distributed render scattered to each worker (bytes, seconds, share of the time).
4. The same data layout at the paper's size (10^5 VPLs, 10^4 cache points, 1024 x 768
   receivers, 4 techniques): bytes per worker, from :func:`aic_cl.distributed.cache_scatter_nbytes`.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import aic_cl
from aic_cl import distributed as ad
from aic_cl.instruments import Instruments
from aic_cl.stages import RENDER
from _bench import parse_res, scene_path, smoke


def gib(n: float) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**28 else f"{n / 2**20:.2f} MiB"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scene", default="cornell-box")
    p.add_argument("--res", default="256x256")
    p.add_argument("--method", default="aic")
    p.add_argument("--spp", type=int, default=16)
    p.add_argument("--vpls", type=int, default=None)
    p.add_argument("--cache-points", type=int, default=None)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeats", type=int, default=1)
    a = p.parse_args(argv)
    w, h = parse_res(a.res)
    scene = aic_cl.load_scene(scene_path(a.scene), resx=w, resy=h)
    kw = dict(vpls=a.vpls, cache_points=a.cache_points, spp=a.spp, seed=0)
    tiny = dict(kw, width=16, height=16, cache_points=16, spp=1)

    with ad.connect(workers=a.workers) as client:
        aic_cl.render(scene, a.method, **tiny)
        aic_cl.render(scene, a.method, client=client, **tiny)
        local, dist = [], []
        for _ in range(a.repeats):
            for runs, kwc in ((local, {}), (dist, {"client": client})):
                inst = Instruments()
                runs.append((aic_cl.render(scene, a.method, instruments=inst, **kwc, **kw), inst))
    lo, lo_inst = min(local, key=lambda r: r[0].stats["time_s"])
    di, di_inst = min(dist, key=lambda r: r[0].stats["time_s"])
    d = di.stats["distributed"]
    t_lo, t_di = lo.stats["time_s"], di.stats["time_s"]
    same = all(np.array_equal(r.image, lo.image) for r, _ in local + dist)
    print(f"scene {a.scene} {w}x{h}, {a.method}, {lo.stats['vpls']} VPLs, {lo.stats['cache_points']} cache points, "
          f"{lo.stats['spp']} spp; {a.workers} worker processes x 1 thread; {os.cpu_count()} cores here")
    print(f"local render        {t_lo:8.3f} s  (best of {a.repeats})")
    print(f"distributed render  {t_di:8.3f} s  (best of {a.repeats}; {d['tasks']} tile tasks)")
    print(f"ratio distributed / local  {t_di / t_lo:.3f}")
    print(f"images bitwise identical: {same}")

    def stages(inst):
        return ", ".join(f"{k} {inst.seconds[k]:.3f}" for k in RENDER if k in inst.seconds)

    print(f"render stages: local {sum(lo_inst.seconds.get(k, 0.0) for k in RENDER):.3f} s ({stages(lo_inst)})")
    print(f"               distributed {sum(di_inst.seconds.get(k, 0.0) for k in RENDER):.3f} s ({stages(di_inst)})")
    print(f"scatter: {d['scatter_bytes']:,} bytes per worker in {d['scatter_s']:.3f} s "
          f"({100 * d['scatter_s'] / t_di:.1f} % of the distributed render)")

    R, V, N = 10**4, 10**5, 1024 * 768
    cache = ad.cache_scatter_nbytes(R, V, N)
    table = ad.cache_scatter_nbytes(R, V, 0)
    pts = N * (4 * 3 * 4 + 8)  # receivers: position, normal, ray origin, BRDF (float32 xyz), int64 pixel
    vpls = V * (3 * 4 * 4 + 1 + 1)  # position, normal, ray target, weight (float32 xyz), omni, depth
    print(f"paper size ({V:,} VPLs x {R:,} cache points, {N:,} receivers, 4 techniques): "
          f"CDF table {gib(table)} + mixtures {gib(cache - table)} + receivers {gib(pts)} + VPLs {gib(vpls)} "
          f"= {gib(cache + pts + vpls)} per worker")
    if d["scatter_s"] > 0:
        rate = d["scatter_bytes"] * d["workers"] / d["scatter_s"]
        print(f"  at this run's broadcast rate ({gib(rate)}/s over {d['workers']} workers): "
              f"{(cache + pts + vpls) * d['workers'] / rate:.0f} s to scatter to {d['workers']} workers")
    return 0


def test_smoke(capsys):
    smoke(main, ["--res", "16x16", "--spp", "2", "--vpls", "32", "--cache-points", "8", "--workers", "1"], capsys,
          "ratio distributed / local", "images bitwise identical: True", "render stages", "scatter:", "paper size")


if __name__ == "__main__":
    sys.exit(main())

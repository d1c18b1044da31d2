#!/usr/bin/env python
"""Shadow-ray throughput of aic_cl's tracer against raw embreex, and reference render times.

    python scripts/bench/bench_rays.py [SCENE] [--rays N] [--sizes 256x256,1024x768] [--vpls N]
        [--repeat 3]

1. Builds the reference's real shadow rays (camera shading points x VPLs, the pairs with a
   positive unoccluded contribution) for the scene, then traces the same rays with
   (a) raw embreex, one ``run`` call on one thread, (b) raw embreex split over two threads
   by hand, (c) ``aic_cl.embree.Tracer.visible`` (offsets, threads).  Prints rays/s and
   the ratios, measured in this one run.
2. Renders the all-VPL reference at each size (kernels built first by a tiny render) and
   prints the seconds of every stage, its shadow rays and their rate in the stage, against
   raw embreex on 2 threads above (an :class:`aic_cl.instruments.Instruments` times the
   stages and counts their rays).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading

import numpy as np

import aic_cl
from aic_cl.contrib import contrib_lum
from aic_cl.embree import Tracer
from aic_cl.frame import prepare_frame
from aic_cl.instruments import Instruments
from aic_cl.settings import RenderSettings
from _bench import best, parse_res, scene_path, smoke


def shadow_rays(scene, n_rays, vpls_count):
    """Origins, unit directions and lengths of the reference's first ``n_rays`` shadow rays."""
    job = prepare_frame(scene, RenderSettings(vpls=vpls_count))
    rec, vpls, dv, tracer = job.receivers, job.vpls, job.device_vpls, job.tracer
    rng = np.random.default_rng(0)
    a_list, b_list, have = [], [], 0
    order = rng.permutation(len(rec))
    step = max(1, (1 << 20) // len(vpls))
    for s0 in range(0, len(rec), step):
        tile = rec.take(order[s0:s0 + step])
        ii, jj = np.nonzero(contrib_lum(job.queue, tile, dv) > 0)
        a_list.append(tile.ray_origin[ii])
        b_list.append(vpls.ray_target[jj])
        have += ii.size
        if have >= n_rays:
            break
    a = np.concatenate(a_list)[:n_rays]
    b = np.concatenate(b_list)[:n_rays]
    d = b - a
    dist = np.linalg.norm(d, axis=1)
    job.close()
    return a, b, np.ascontiguousarray(d / dist[:, None], np.float32), (dist - tracer.eps).astype(np.float32)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default=None, help="scene file or a name under scenes/ (default: Cornell box)")
    ap.add_argument("--rays", type=int, default=2_000_000)
    ap.add_argument("--vpls", type=int, default=None, help="VPLs (default: the scene's)")
    ap.add_argument("--sizes", default="256x256,1024x768")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    path = scene_path(args.scene)
    scene = aic_cl.load_scene(path)
    vpls = args.vpls or RenderSettings().resolve(scene).vpls
    print(f"scene {path}: {scene.triangle_count} triangles, {vpls} VPLs, {os.cpu_count()} cores")

    a, b, d, far = shadow_rays(scene, args.rays, vpls)
    n = len(a)
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    raw = rtcore_scene.EmbreeScene()
    TriangleMesh(raw, np.ascontiguousarray(scene.positions, np.float32), np.ascontiguousarray(scene.triangles, np.int32))
    a32 = np.ascontiguousarray(a, np.float32)

    def raw1():
        raw.run(a32, d, dists=far, query="OCCLUDED")

    def raw2():
        h = n // 2
        ts = [threading.Thread(target=raw.run, args=(a32[s], d[s]), kwargs={"dists": far[s], "query": "OCCLUDED"})
              for s in (slice(0, h), slice(h, n))]
        [t.start() for t in ts]
        [t.join() for t in ts]

    tracer = Tracer(scene.positions, scene.triangles)

    def ours():
        tracer.visible(a, b)

    raw1()  # warm up (BVH build is lazy in embreex)
    t1, t2, t3 = best(raw1, args.repeat), best(raw2, args.repeat), best(ours, args.repeat)
    blocked = 1 - tracer.visible(a, b).mean()
    print(f"\nshadow rays: {n:,} (reference pairs, {100 * blocked:.1f}% blocked)")
    print(f"  raw embreex, 1 thread   {n / t1 / 1e6:7.2f} M rays/s")
    print(f"  raw embreex, 2 threads  {n / t2 / 1e6:7.2f} M rays/s")
    print(f"  aic_cl Tracer.visible   {n / t3 / 1e6:7.2f} M rays/s   ratio to raw 1 thread {t1 / t3:.2f}, "
          f"to raw 2 threads {t2 / t3:.2f}")
    tracer.close()

    print("\nreference render (seconds per stage)")
    aic_cl.render(scene, method="reference", width=16, height=16, vpls=vpls, quiet=True)  # build kernels
    for size in args.sizes.split(","):
        w, h = parse_res(size)
        inst = Instruments()
        res = aic_cl.render(scene, method="reference", width=w, height=h, vpls=vpls, quiet=True, instruments=inst)
        rays, secs = inst.rays.get("shadow_rays", 0), inst.seconds.get("shadow_rays", 0.0)
        rate = rays / secs if secs > 0 else float("nan")
        stages = "  ".join(f"{k} {v:.2f}" for k, v in inst.seconds.items())
        print(f"  {w}x{h}: total {res.stats['time_s']:.2f} s, {rays:,} shadow rays "
              f"({rate / 1e6:.2f} M rays/s in that stage, {rate * t2 / n:.2f} of raw on 2 threads)\n    {stages}")
    return 0


def test_smoke(capsys):
    smoke(main, ["--rays", "20000", "--vpls", "64", "--sizes", "24x16", "--repeat", "1"], capsys,
          "raw embreex, 1 thread", "Tracer.visible", "ratio to raw", "24x16: total", "of raw on 2 threads")


if __name__ == "__main__":
    sys.exit(main())

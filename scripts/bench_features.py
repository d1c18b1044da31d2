#!/usr/bin/env python
"""What feature specialisation saves: one diffuse scene, its specialised build against the
general build (every kernel feature on: glossy lobes, point-light VPLs), in one run.

    python scripts/bench_features.py [SCENE] [--size 128] [--vpls 1024] [--cache-points 256] [--spp 8]

1. Kernel times: each VPL kernel (contrib_lum, contrib_visible_sum, contrib_bound_lum,
   sample_vpls) on the same receivers and VPLs with both builds, best of ``--repeat``
   after a warm-up launch (compilation not counted).
2. Whole renders (``ic``): seconds of every stage and in total with both builds
   (``AIC_FORCE_FEATURES=all`` for the general one), and whether the images are equal.

Prints the ratios general / specialised, measured in this one run.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import aic_cl
from aic_cl.contrib import DeviceVPLs, contrib_bound_lum, contrib_lum, contrib_visible_sum
from aic_cl.features import FORCE_ENV, KERNEL_FEATURES
from aic_cl.methods import get_method
from aic_cl.render import start_job
from aic_cl.sample import DeviceMixture, DeviceReceivers, sample_vpls
from aic_cl.settings import RenderSettings


def best_of(fn, repeat):
    fn()  # warm-up: builds the program
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def kernel_times(scene, args):
    s = RenderSettings(vpls=args.vpls, cache_points=args.cache_points, spp=1, width=args.size, height=args.size)
    job = start_job(scene, s)
    try:
        q, rec, vpls = job.queue, job.receivers, job.vpls
        feats = job.features.kernel
        builds = {"specialised": DeviceVPLs(q, vpls, job.clamp, feats),
                  "general": DeviceVPLs(q, vpls, job.clamp, {**feats, **{k: True for k in KERNEL_FEATURES}})}
        tile = rec.take(slice(0, min(len(rec), max(1, (1 << 20) // len(vpls)))))
        vis = np.random.default_rng(0).random((len(tile), len(vpls))) < 0.5
        radius = np.full(len(tile), 0.05 * scene.extent)
        mix = get_method("ic").prepare(job)
        dm = DeviceMixture(q, mix)
        out = {}
        for name, dv in builds.items():
            dr = DeviceReceivers(q, rec, glossy=dv.glossy)
            out[name] = {
                "contrib_lum": best_of(lambda: contrib_lum(q, tile, dv), args.repeat),
                "contrib_visible_sum": best_of(lambda: contrib_visible_sum(q, tile, dv, vis), args.repeat),
                "contrib_bound_lum": best_of(lambda: contrib_bound_lum(q, tile, radius, dv), args.repeat),
                "sample_vpls": best_of(lambda: sample_vpls(q, dr, dv, dm, 0, len(rec), args.spp, 0, 0), args.repeat),
            }
        return out, len(tile), len(vpls), builds
    finally:
        job.tracer.close()


def render_times(scene, args):
    kw = dict(method="ic", vpls=args.vpls, cache_points=args.cache_points, spp=args.spp, width=args.size,
              height=args.size)
    out = {}
    old = os.environ.pop(FORCE_ENV, None)
    try:
        aic_cl.render(scene, **kw)  # warm-up: programs of both
        out["specialised"] = aic_cl.render(scene, **kw)
        os.environ[FORCE_ENV] = "all"
        aic_cl.render(scene, **kw)
        out["general"] = aic_cl.render(scene, **kw)
    finally:
        os.environ.pop(FORCE_ENV, None)
        if old is not None:
            os.environ[FORCE_ENV] = old
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default=aic_cl.bundled_scene())
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--vpls", type=int, default=1024)
    ap.add_argument("--cache-points", type=int, default=256)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    scene = aic_cl.load_scene(args.scene)
    kt, n_tile, n_vpls, builds = kernel_times(scene, args)
    print(f"scene {args.scene} at {args.size}x{args.size}, {n_vpls} VPLs; device {aic_cl.opencl.get_queue().device.name.strip()}")
    for name, dv in builds.items():
        print(f"  {name:12s} flags: {' '.join(dv.flags)}")
    print(f"\nkernel times (best of {args.repeat}, {n_tile} receivers x {n_vpls} VPLs; sample_vpls: every receiver, "
          f"{args.spp} spp)")
    print(f"  {'kernel':22s} {'specialised':>12s} {'general':>12s} {'general/spec':>13s}")
    for k in kt["specialised"]:
        a, b = kt["specialised"][k], kt["general"][k]
        print(f"  {k:22s} {a * 1e3:10.2f}ms {b * 1e3:10.2f}ms {b / a:12.2f}x")
    rt = render_times(scene, args)
    sp, ge = rt["specialised"].stats, rt["general"].stats
    print(f"\nrender (ic, {args.cache_points} records, {args.spp} spp): stage seconds")
    print(f"  {'stage':22s} {'specialised':>12s} {'general':>12s} {'general/spec':>13s}")
    for k in sp["stages"]:
        a, b = sp["stages"][k], ge["stages"].get(k, 0.0)
        ratio = f"{b / a:12.2f}x" if a > 0 else f"{'-':>13s}"
        print(f"  {k:22s} {a:11.3f}s {b:11.3f}s {ratio}")
    print(f"  {'total (time_s)':22s} {sp['time_s']:11.3f}s {ge['time_s']:11.3f}s {ge['time_s'] / sp['time_s']:12.2f}x")
    same = np.array_equal(rt["specialised"].image, rt["general"].image)
    print(f"\nimages bitwise equal: {same}")


if __name__ == "__main__":
    main()

#!/usr/bin/env python
"""What feature specialisation saves: one diffuse scene, its specialised build against the
general build (every kernel feature on: glossy lobes, point-light VPLs), in one run.

    python scripts/bench_features.py [SCENE] [--size 128] [--vpls 1024] [--cache-points 256] [--spp 8]

1. Kernel times: each VPL kernel (contrib_lum, contrib_visible_sum, contrib_bound_lum,
   sample_vpls) on the same receivers and VPLs with both builds, after a warm-up launch
   (compilation not counted); the builds alternate ``--repeat`` times and the best of each
   is kept, so a load that comes and goes on a shared machine hits both alike.
2. Whole renders (``ic``): seconds of every stage and in total with both builds
   (``AIC_FORCE_FEATURES=all`` for the general one), alternating ``--repeat`` times, best
   of each; and whether the images are equal.

Prints the ratios general / specialised, measured in this one run.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import aic_cl
from aic_cl.contrib import DeviceVPLs, contrib_bound_lum, contrib_lum, contrib_visible_sum
from aic_cl.features import FORCE_ENV, KERNEL_FEATURES
from aic_cl.methods import get_method
from aic_cl.frame import prepare_frame
from aic_cl.sample import DeviceMixture, DeviceReceivers, sample_vpls
from aic_cl.settings import RenderSettings

from _bench import best_interleaved


def best_of_alternating(fns: dict, repeat: int) -> dict:
    """Best seconds of each callable, calling them in turn ``repeat`` times after a warm-up."""
    for fn in fns.values():
        fn()  # warm-up: builds the program
    return best_interleaved(fns, repeat)


def kernel_times(scene, args):
    s = RenderSettings(vpls=args.vpls, cache_points=args.cache_points, spp=1, width=args.size, height=args.size)
    job = prepare_frame(scene, s)
    try:
        q, rec, vpls = job.queue, job.receivers, job.vpls
        feats = job.features.kernel
        builds = {"specialised": DeviceVPLs(q, vpls, job.clamp, feats),
                  "general": DeviceVPLs(q, vpls, job.clamp, {**feats, **{k: True for k in KERNEL_FEATURES}})}
        tile = rec.take(slice(0, min(len(rec), max(1, (1 << 20) // len(vpls)))))
        vis = np.random.default_rng(0).random((len(tile), len(vpls))) < 0.5
        radius = np.full(len(tile), 0.05 * scene.extent)
        mix = get_method("ic").cache(job).mixture
        dm = DeviceMixture(q, mix)
        drs = {name: DeviceReceivers(q, rec, glossy=dv.glossy) for name, dv in builds.items()}
        kernels = {
            "contrib_lum": lambda dv, dr: contrib_lum(q, tile, dv),
            "contrib_visible_sum": lambda dv, dr: contrib_visible_sum(q, tile, dv, vis),
            "contrib_bound_lum": lambda dv, dr: contrib_bound_lum(q, tile, radius, dv),
            "sample_vpls": lambda dv, dr: sample_vpls(q, dr, dv, dm, 0, len(rec), args.spp, 0, 0),
        }
        out = {name: {} for name in builds}
        for k, fn in kernels.items():
            best = best_of_alternating({name: (lambda dv=dv, dr=drs[name]: fn(dv, dr)) for name, dv in builds.items()},
                                       args.repeat)
            for name in builds:
                out[name][k] = best[name]
        return out, len(tile), len(vpls), builds
    finally:
        job.tracer.close()


def render_times(scene, args):
    kw = dict(method="ic", vpls=args.vpls, cache_points=args.cache_points, spp=args.spp, width=args.size,
              height=args.size)
    old = os.environ.pop(FORCE_ENV, None)

    def run(name):
        if name == "general":
            os.environ[FORCE_ENV] = "all"
        try:
            return aic_cl.render(scene, **kw)
        finally:
            os.environ.pop(FORCE_ENV, None)

    runs = {"specialised": [], "general": []}
    try:
        for name in runs:
            run(name)  # warm-up: programs of both
        for _ in range(args.repeat):
            for name in runs:
                runs[name].append(run(name))
    finally:
        if old is not None:
            os.environ[FORCE_ENV] = old
    out = {}
    for name, rs in runs.items():
        stages = {k: min(r.stats["stages"].get(k, 0.0) for r in rs) for k in rs[0].stats["stages"]}
        out[name] = (rs[0].image, stages, min(r.stats["time_s"] for r in rs))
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
    (img_s, sp, ts), (img_g, ge, tg) = rt["specialised"], rt["general"]
    print(f"\nrender (ic, {args.cache_points} records, {args.spp} spp): stage seconds, best of {args.repeat}")
    print(f"  {'stage':22s} {'specialised':>12s} {'general':>12s} {'general/spec':>13s}")
    for k in sp:
        a, b = sp[k], ge.get(k, 0.0)
        ratio = f"{b / a:12.2f}x" if a > 0 else f"{'-':>13s}"
        print(f"  {k:22s} {a:11.3f}s {b:11.3f}s {ratio}")
    print(f"  {'total (time_s)':22s} {ts:11.3f}s {tg:11.3f}s {tg / ts:12.2f}x")
    same = np.array_equal(img_s, img_g)
    print(f"\nimages bitwise equal: {same}")


if __name__ == "__main__":
    main()

#!/usr/bin/env python
"""aic's cache generation against ic's, at the same cache-point count, on one frame.

    python scripts/bench/bench_cache.py [SCENE] [--res WxH] [--vpls N] [--cache-points N]
        [--methods ic,aic] [--repeat 3]

Prepares one frame (BVH, shading points, VPLs: ``--paper`` sizes by default, 1024 x 768 and
the scene's VPL and cache-point counts), then calls each method's ``cache(frame)``
(placement, the cache points' contributions and shadow rays, the CDF table, the receivers'
lookup and weights) in turn, ``--repeat`` times, so the machine's drifts touch every method
alike.  Prints each call's wall seconds, its cache shadow rays and stage seconds, and per
method the median of its time over the first method's in the same round: the ratio that
holds across machines.  Target (issue: aic's cache at most 1.15x ic's at the same count).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import aic_cl
from aic_cl.frame import prepare_frame
from aic_cl.methods import get_method
from aic_cl.settings import RenderSettings
from _bench import parse_res, scene_path, smoke


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default=None, help="scene file or a name under scenes/ (default: Cornell box)")
    ap.add_argument("--res", default="1024x768", help="WxH (default 1024x768, the paper's)")
    ap.add_argument("--vpls", type=int, default=None)
    ap.add_argument("--cache-points", type=int, default=None)
    ap.add_argument("--methods", default="ic,aic", help="the first is the baseline of the ratios")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    w, h = parse_res(args.res)
    over = {k: v for k, v in dict(vpls=args.vpls, cache_points=args.cache_points).items() if v is not None}
    scene = aic_cl.load_scene(scene_path(args.scene))
    frame = prepare_frame(scene, RenderSettings(width=w, height=h, spp=1, quiet=True, **over))
    try:
        names = [m.strip() for m in args.methods.split(",") if m.strip()]
        methods = {m: get_method(m) for m in names}
        print(f"{scene_path(args.scene)}: {len(frame.receivers):,} receivers, {len(frame.vpls):,} VPLs, "
              f"{frame.settings.cache_points:,} cache points")
        for meth in methods.values():
            meth.cache(frame)  # kernels built outside the timed calls
        times = {m: [] for m in names}
        for r in range(max(1, args.repeat)):
            for m, meth in methods.items():
                before = dict(frame.instruments.seconds)
                rays = frame.tracer.rays.get("cache", 0)
                t0 = time.perf_counter()
                meth.cache(frame)
                times[m].append(time.perf_counter() - t0)
                stages = {k: round(v - before.get(k, 0.0), 3) for k, v in frame.instruments.seconds.items()
                          if v - before.get(k, 0.0) > 0}
                print(f"  round {r} {m:<18}{times[m][-1]:8.3f} s  {frame.tracer.rays.get('cache', 0) - rays:>12,} "
                      f"cache rays  {stages}")
        base = np.asarray(times[names[0]])
        for m in names[1:]:
            ratio = np.asarray(times[m]) / base
            print(f"  {m} / {names[0]} cache time: {', '.join(f'{x:.2f}' for x in ratio)}; "
                  f"median {float(np.median(ratio)):.2f}")
    finally:
        frame.close()
    return 0


def test_smoke(capsys):
    smoke(main, ["--res", "32x24", "--vpls", "64", "--cache-points", "16", "--repeat", "2"], capsys,
          "cache rays", "aic / ic cache time", "median")


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""RMSE against the all-VPL reference, and wall time per stage, for the sampled methods.

    python scripts/bench_methods.py [--scenes cornell-box,two-rooms] [--res 256x256]
        [--methods uniform,ic,aic,aic-insert-only,aic-weights-only]
        [--spp 4,16,64] [--budgets 1,2,4] [--seeds 3] [--vpls N] [--cache-points N]

For each scene, the reference (every VPL) first, then:

1. at every ``--spp``: each method's RMSE (mean and spread over seeds), total seconds and
   the split cache generation / rendering, and the slowest stages;
2. at every ``--budgets`` wall time (seconds, cache generation included): each method
   rendered with ``time_budget`` -- the equal-time comparison -- with the spp it reached
   and the ratios RMSE(method) / RMSE(ic) and RMSE(method) / RMSE(uniform).

Kernels are built once before anything is timed, so compile time is not counted.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import aic_cl
from aic_cl.stages import CACHE
from _bench import scene_path


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - b) ** 2)))


def cache_seconds(stats) -> float:
    return sum(v for k, v in stats["stages"].items() if k in CACHE)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="cornell-box,two-rooms")
    ap.add_argument("--res", default="256x256")
    ap.add_argument("--vpls", type=int, default=None)
    ap.add_argument("--cache-points", type=int, default=None)
    ap.add_argument("--spp", default="4,16,64")
    ap.add_argument("--budgets", default="1,2,4")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--methods", default="uniform,ic,aic,aic-insert-only,aic-weights-only")
    args = ap.parse_args(argv)
    w, h = (int(x) for x in args.res.lower().split("x"))
    spps = [int(x) for x in args.spp.split(",") if x]
    budgets = [float(x) for x in args.budgets.split(",") if x]
    methods = args.methods.split(",")
    seeds = range(args.seeds)

    for name in args.scenes.split(","):
        scene = aic_cl.load_scene(scene_path(name))
        common = dict(width=w, height=h, vpls=args.vpls, cache_points=args.cache_points)
        ref = aic_cl.render(scene, **common)
        st = ref.stats
        for m in methods:  # build every kernel variant before timing
            aic_cl.render(scene, method=m, spp=1, **{**common, "width": 16, "height": 16})
        n_cache = aic_cl.RenderSettings(**common).resolve(scene).cache_points
        print(f"\n## {name}: {w}x{h}, {st['vpls']} VPLs, {n_cache} cache points, {st['triangles']} triangles; "
              f"reference {st['time_s']:.2f} s ({sum(st['rays'].values()):,} rays)")

        if spps:
            print(f"\n{'method':>17} {'spp':>5} {'RMSE':>9} {'+-':>8} {'total s':>8} {'cache s':>8} {'render s':>8}  "
                  "slowest stages")
            for m in methods:
                for spp in spps:
                    runs = [aic_cl.render(scene, method=m, spp=spp, seed=s, **common) for s in seeds]
                    e = np.array([rmse(r.image, ref.image) for r in runs])
                    t = np.mean([r.stats["time_s"] for r in runs])
                    c = np.mean([cache_seconds(r.stats) for r in runs])
                    stages = {k: np.mean([r.stats["stages"].get(k, 0.0) for r in runs]) for k in runs[0].stats["stages"]}
                    top = ", ".join(f"{k} {v:.2f}" for k, v in sorted(stages.items(), key=lambda kv: -kv[1])[:3])
                    print(f"{m:>17} {spp:>5} {e.mean():>9.5f} {e.std():>8.5f} {t:>8.2f} {c:>8.2f} {t - c:>8.2f}  {top}")

        if budgets:
            print(f"\nequal time (time_budget, cache generation included), mean over {args.seeds} seeds:")
            print(f"{'method':>17} {'budget s':>8} {'RMSE':>9} {'+-':>8} {'spp':>6} {'cache s':>8} {'/ ic':>7} "
                  f"{'/ uniform':>9}")
            for b in budgets:
                res = {}
                for m in methods:
                    runs = [aic_cl.render(scene, method=m, time_budget=b, seed=s, **common) for s in seeds]
                    e = np.array([rmse(r.image, ref.image) for r in runs])
                    res[m] = (e, np.mean([r.stats["spp"] for r in runs]), np.mean([cache_seconds(r.stats) for r in runs]),
                              np.mean([r.stats["time_s"] for r in runs]))
                for m, (e, spp, c, t) in res.items():
                    vs_ic = e.mean() / res["ic"][0].mean() if "ic" in res else float("nan")
                    vs_un = e.mean() / res["uniform"][0].mean() if "uniform" in res else float("nan")
                    print(f"{m:>17} {b:>8.2f} {e.mean():>9.5f} {e.std():>8.5f} {spp:>6.0f} {c:>8.2f} {vs_ic:>7.3f} "
                          f"{vs_un:>9.3f}   (wall {t:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

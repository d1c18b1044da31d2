#!/usr/bin/env python
"""RMSE against the all-VPL reference, and wall time per stage, for the sampled methods.

    python scripts/bench_methods.py [--scenes cornell-box,two-rooms] [--res 128x128]
                                    [--spp 1,2,4,8,16,32] [--seeds 2] [--methods uniform,ic]

For each scene: the reference (every VPL), then every method at every spp over a few
seeds; prints RMSE (mean over seeds), total seconds and the split cache generation /
rendering, and the equal-time ratio RMSE(method) / RMSE(uniform) at uniform's times,
interpolated on the log-log RMSE-time curve of each method (measured in the same run).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import aic_cl

CACHE_STAGES = ("cache_points", "cache_contributions", "cache_shadow_rays", "cache_distributions", "lookup")


def scene_path(name: str) -> str:
    if os.path.isfile(name):
        return name
    here = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenes", name, "scene.xml")
    return here if os.path.isfile(here) else aic_cl.bundled_scene(name)


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - b) ** 2)))


def loglog_at(times, errs, t):
    """RMSE of a curve at time t, by log-log interpolation (clamped to the measured range)."""
    lt, le = np.log(times), np.log(errs)
    order = np.argsort(lt)
    return float(np.exp(np.interp(np.log(t), lt[order], le[order])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="cornell-box,two-rooms")
    ap.add_argument("--res", default="128x128")
    ap.add_argument("--vpls", type=int, default=None)
    ap.add_argument("--cache-points", type=int, default=None)
    ap.add_argument("--spp", default="1,2,4,8,16,32")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--methods", default="uniform,ic")
    args = ap.parse_args(argv)
    w, h = (int(x) for x in args.res.lower().split("x"))
    spps = [int(x) for x in args.spp.split(",")]
    methods = args.methods.split(",")

    for name in args.scenes.split(","):
        scene = aic_cl.load_scene(scene_path(name))
        common = dict(width=w, height=h, vpls=args.vpls, cache_points=args.cache_points)
        ref = aic_cl.render(scene, **common)
        st = ref.stats
        print(f"\n## {name}: {w}x{h}, {st['vpls']} VPLs, {st['triangles']} triangles; reference {st['time_s']:.2f} s "
              f"({sum(st['rays'].values()):,} rays)")
        print(f"{'method':>10} {'spp':>5} {'RMSE':>10} {'total s':>8} {'cache s':>8} {'render s':>8}  stages")
        curves = {}
        for m in methods:
            pts = []
            for spp in spps:
                runs = [aic_cl.render(scene, method=m, spp=spp, seed=s, **common) for s in range(args.seeds)]
                e = np.mean([rmse(r.image, ref.image) for r in runs])
                t = np.mean([r.stats["time_s"] for r in runs])
                stages = {k: np.mean([r.stats["stages"].get(k, 0.0) for r in runs]) for k in runs[0].stats["stages"]}
                cache = sum(v for k, v in stages.items() if k in CACHE_STAGES)
                pts.append((t, e))
                top = ", ".join(f"{k} {v:.2f}" for k, v in sorted(stages.items(), key=lambda kv: -kv[1])[:4])
                print(f"{m:>10} {spp:>5} {e:>10.5f} {t:>8.2f} {cache:>8.2f} {t - cache:>8.2f}  {top}")
            curves[m] = np.array(pts)
        if "uniform" in curves:
            base = curves["uniform"]
            print("\nequal-time RMSE ratio against uniform (at uniform's times; clamped to each curve's range):")
            for m in methods:
                if m == "uniform":
                    continue
                ratios = [loglog_at(curves[m][:, 0], curves[m][:, 1], t) / e for t, e in base]
                print(f"  {m}: " + "  ".join(f"{t:.2f}s: {r:.3f}" for (t, _), r in zip(base, ratios)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

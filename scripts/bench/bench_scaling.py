#!/usr/bin/env python
"""How a render's cost grows: pixels, VPLs, cache points and triangles, each doubled.

    python scripts/bench/bench_scaling.py [SCENE] [--method aic] [--res 256x192] [--vpls 2048]
        [--cache-points 400] [--spp 16] [--repeat 2]

From a base configuration, each factor is doubled alone (triangles by splitting every
triangle in two at the midpoint of its longest edge: the same surfaces, twice the
triangles) and the render is timed at a fixed sample count (``--spp``).  Printed per
factor: total seconds, the ratio to the base, the ratio the algorithm predicts, and the
stages that grew the most.  Predictions (this method at fixed spp):

* pixels x2: shading points, lookup, sampling and shadow rays scale with pixels; cache
  generation with its records only (fixed), clustering (aic) with pixels: ~2x;
* VPLs x2: every record's contributions, shadow rays and table grow 2x; the render
  passes draw the same number of samples (a CDF search grows by one step): between
  1x and 2x, the base's share of cache generation decides;
* cache points x2: cache generation 2x, render passes unchanged;
* triangles x2: Embree's traversal grows with log(triangles): ~1x.

Best of ``--repeat`` runs each (kernels are built by a warm-up render first).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import aic_cl
from aic_cl.settings import RenderSettings
from _bench import scene_path

CACHE = ("cache_points", "cache_clusters", "cache_contributions", "cache_shadow_rays", "cache_insertion",
         "cache_distributions", "weights", "lookup")


def split_triangles(scene):
    """Every triangle split in two at its longest edge's midpoint: same surfaces, 2x triangles."""
    P = scene.positions.astype(np.float64)
    tri = scene.triangles
    v = P[tri]                                                     # (T, 3, 3)
    edge = np.stack([np.linalg.norm(v[:, (k + 1) % 3] - v[:, k], axis=1) for k in range(3)], axis=1)
    k = np.argmax(edge, axis=1)                                    # longest edge k -> k + 1
    t = np.arange(len(tri))
    a, b, c = tri[t, k], tri[t, (k + 1) % 3], tri[t, (k + 2) % 3]
    new = len(P) + t
    pos = np.concatenate([scene.positions, (0.5 * (P[a] + P[b])).astype(np.float32)])
    nrm = 0.5 * (scene.normals[a].astype(np.float64) + scene.normals[b])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
    nrm = np.concatenate([scene.normals, nrm.astype(np.float32)])
    uvs = np.concatenate([scene.uvs, (0.5 * (scene.uvs[a] + scene.uvs[b])).astype(np.float32)])
    tris = np.concatenate([np.stack([a, new, c], axis=1), np.stack([new, b, c], axis=1)]).astype(np.int32)
    return scene.replace(positions=pos, normals=nrm, uvs=uvs, triangles=tris,
                         tri_material=np.concatenate([scene.tri_material] * 2),
                         tri_emission=np.concatenate([scene.tri_emission] * 2))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default="sponza")
    ap.add_argument("--method", default="aic")
    ap.add_argument("--res", default="256x192")
    ap.add_argument("--vpls", type=int, default=2048)
    ap.add_argument("--cache-points", type=int, default=400)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)

    path = scene_path(args.scene)
    scene = aic_cl.load_scene(path)
    w, h = (int(x) for x in args.res.lower().split("x"))
    base = RenderSettings(width=w, height=h, vpls=args.vpls, cache_points=args.cache_points, spp=args.spp, quiet=True)
    cases = [
        ("base", scene, base, 1.0),
        ("pixels x2", scene, base.replace(width=w * 2, height=h), 2.0),
        ("VPLs x2", scene, base.replace(vpls=args.vpls * 2), None),
        ("cache points x2", scene, base.replace(cache_points=args.cache_points * 2), None),
        ("triangles x2", split_triangles(scene), base, 1.0),
    ]
    aic_cl.render(scene, method=args.method, settings=base.replace(width=32, height=24, spp=1))  # build kernels

    def run(sc, s):
        best = None
        for _ in range(args.repeat):
            r = aic_cl.render(sc, method=args.method, settings=s)
            if best is None or r.stats["time_s"] < best.stats["time_s"]:
                best = r
        return best.stats

    print(f"scene {path}: {scene.triangle_count:,} triangles; base {w}x{h}, {args.vpls} VPLs, "
          f"{args.cache_points} cache points, {args.spp} spp, method {args.method}; best of {args.repeat}")
    print(f"  {'case':<17}{'total s':>9}{'ratio':>7}{'predicted':>11}{'cache s':>9}{'render s':>10}  grew most")
    base_st = None
    for name, sc, s, pred in cases:
        st = run(sc, s)
        cache = sum(v for k, v in st["stages"].items() if k in CACHE)
        if base_st is None:
            base_st, base_cache = st, cache
        if pred is None:
            # VPLs: cache generation doubles, the passes stay; cache points: the same, passes fixed
            pred = (2 * base_cache + (base_st["time_s"] - base_cache)) / base_st["time_s"]
        grew = sorted(((v - base_st["stages"].get(k, 0.0), k) for k, v in st["stages"].items()), reverse=True)[:2]
        grew_txt = ", ".join(f"{k} +{d:.2f} s" for d, k in grew if d > 0.005) if name != "base" else ""
        print(f"  {name:<17}{st['time_s']:9.2f}{st['time_s'] / base_st['time_s']:7.2f}{pred:11.2f}{cache:9.2f}"
              f"{st['time_s'] - cache:10.2f}  {grew_txt}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

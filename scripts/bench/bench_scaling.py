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
  generation with its cache points only (fixed), clustering (aic) with pixels: ~2x;
* VPLs x2: every cache point's contributions, shadow rays and table grow 2x; the render
  passes draw the same number of samples (a CDF search grows by one step): between
  1x and 2x, the base's share of cache generation decides;
* cache points x2: cache generation 2x, render passes unchanged;
* triangles x2: Embree's traversal grows with log(triangles): ~1x.

Best of ``--repeat`` runs each (kernels are built by a warm-up render first); the stage
seconds come from an :class:`aic_cl.instruments.Instruments` per render, summed by the
groups of :mod:`aic_cl.stages` (shared: BVH, shading points, VPLs; cache; render passes).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import aic_cl
from aic_cl.instruments import Instruments
from aic_cl.settings import RenderSettings
from aic_cl.stages import CACHE, RENDER, SHARED
from _bench import parse_res, scene_path, smoke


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
    w, h = parse_res(args.res)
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
        """(total seconds, stage seconds) of the fastest of ``--repeat`` renders."""
        best = None
        for _ in range(args.repeat):
            inst = Instruments()
            total = aic_cl.render(sc, method=args.method, settings=s, instruments=inst).stats["time_s"]
            if best is None or total < best[0]:
                best = total, dict(inst.seconds)
        return best

    def group(stages, names):
        return sum(stages.get(k, 0.0) for k in names)

    print(f"scene {path}: {scene.triangle_count:,} triangles; base {w}x{h}, {args.vpls} VPLs, "
          f"{args.cache_points} cache points, {args.spp} spp, method {args.method}; best of {args.repeat}")
    print(f"  {'case':<17}{'total s':>9}{'ratio':>7}{'predicted':>11}{'shared s':>10}{'cache s':>9}{'render s':>10}"
          f"  grew most")
    base_total = base_stages = base_cache = None
    for name, sc, s, pred in cases:
        total, stages = run(sc, s)
        cache = group(stages, CACHE)
        if base_total is None:
            base_total, base_stages, base_cache = total, stages, cache
        if pred is None:
            # VPLs: cache generation doubles, the passes stay; cache points: the same, passes fixed
            pred = (2 * base_cache + (base_total - base_cache)) / base_total
        grew = sorted(((v - base_stages.get(k, 0.0), k) for k, v in stages.items()), reverse=True)[:2]
        grew_txt = ", ".join(f"{k} +{d:.2f} s" for d, k in grew if d > 0.005) if name != "base" else ""
        print(f"  {name:<17}{total:9.2f}{total / base_total:7.2f}{pred:11.2f}{group(stages, SHARED):10.2f}"
              f"{cache:9.2f}{group(stages, RENDER):10.2f}  {grew_txt}")
    return 0


def test_smoke(capsys):
    smoke(main, ["cornell-box", "--res", "24x16", "--vpls", "32", "--cache-points", "8", "--spp", "1",
                 "--repeat", "1"], capsys, "base", "pixels x2", "VPLs x2", "cache points x2", "triangles x2")


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""The pictures in docs/: equal-time renders side by side, and the cache-point picture.

    python scripts/figures.py [--budget 10] [--out docs/images]

* ``two-rooms-equal-time.png``: scenes/two-rooms at its default 320 x 240, uniform | ic | aic,
  each given ``--budget`` seconds of wall time (cache generation included), seed 0;
* ``cache-points-<scene>.png``: aic's cache points over the image (initial red, inserted
  cyan), the paper's Fig. 3, for the bundled Cornell box and two-rooms.
Prints each render's RMSE against the reference and the spp it reached.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import aic_cl
from aic_cl.film import cache_points_picture, srgb_encode, write_srgb_png

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--budget", type=float, default=10.0)
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "images"))
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)

    scene = aic_cl.load_scene(os.path.join(ROOT, "scenes", "two-rooms", "scene.xml"))
    ref = aic_cl.render(scene).image
    tiles = []
    for m in ("uniform", "ic", "aic"):
        r = aic_cl.render(scene, method=m, time_budget=args.budget, seed=0)
        e = float(np.sqrt(np.mean((r.image.astype(np.float64) - ref) ** 2)))
        print(f"two-rooms {m:8s} {args.budget:g} s budget: {r.stats['spp']} spp, RMSE {e:.5f}, "
              f"wall {r.stats['time_s']:.2f} s")
        tiles.append(srgb_encode(r.image))
    path = os.path.join(args.out, "two-rooms-equal-time.png")
    write_srgb_png(path, np.concatenate(tiles, axis=1))
    print("wrote", path)

    for name, path_in in (("cornell-box", aic_cl.bundled_scene()),
                          ("two-rooms", os.path.join(ROOT, "scenes", "two-rooms", "scene.xml"))):
        sc = aic_cl.load_scene(path_in)
        r = aic_cl.render(sc, method="aic", spp=64, seed=0)
        rec = r.cache_points
        out = os.path.join(args.out, f"cache-points-{name}.png")
        write_srgb_png(out, cache_points_picture(r.image, rec.receivers.pixel, rec.inserted))
        print(f"wrote {out}: {r.stats['aic_initial']} initial, {r.stats['aic_inserted']} inserted cache points")
    return 0


if __name__ == "__main__":
    sys.exit(main())

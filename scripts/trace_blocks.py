#!/usr/bin/env python
"""Which materials a validation's gaps sit on: aic_cl / Mitsuba per material and per block.

For an image ``scripts/validate_mitsuba.py --save DIR`` wrote and the Mitsuba truth it was
compared with (``--truth``), label each pixel with the BSDF that Mitsuba's camera ray
through the pixel centre hits first (its ``id`` in the scene file; ``<miss>`` where the
ray leaves the scene), then print

* per material: its share of Mitsuba's light over the kept pixels (those that see no
  emitter, as in the validation), the luminance ratio aic_cl / Mitsuba over its pixels and
  its pixel count;
* the ``--worst`` 8 x 8 blocks farthest from 1 (log ratio), each with the materials that
  carry its Mitsuba light, their share of it and their own ratio.

    python scripts/trace_blocks.py kitchen 2 /tmp/save/kitchen_md2_160x90_aic.exr \\
        --truth /work/truth

Needs Mitsuba (``pip install ".[test]"``); the scene is the staged copy under
``<truth>/<scene>/stage``.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def material_labels(mi, scene, width: int, height: int):
    """(H, W) int label of the first BSDF hit at each pixel centre (-1: a miss) and the
    label names."""
    sensor = scene.sensors()[0]
    ys, xs = np.mgrid[0:height, 0:width]
    pos = mi.Point2f((xs.ravel() + 0.5) / width, (ys.ravel() + 0.5) / height)
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(ray)
    valid = np.asarray(si.is_valid())
    bsdfs = {}
    for shape in scene.shapes():
        bsdfs.setdefault(shape.bsdf().id() or f"<unnamed {len(bsdfs)}>", shape.bsdf())
    names = sorted(bsdfs)
    hit = si.bsdf()
    lab = np.full(width * height, -1)
    for i, k in enumerate(names):
        lab[np.asarray(hit == mi.BSDFPtr(bsdfs[k])) & valid] = i
    return lab.reshape(height, width), names


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", help="scene name (the folder under --truth)")
    ap.add_argument("max_depth", type=int)
    ap.add_argument("image", help="aic_cl's image (validate_mitsuba.py --save)")
    ap.add_argument("--truth", required=True)
    ap.add_argument("--size", default="160x90", help="W x H of the truth (default 160x90)")
    ap.add_argument("--worst", type=int, default=12, help="blocks to list (default 12)")
    a = ap.parse_args(argv)
    from aic_cl import groundtruth as gt
    from aic_cl.film import read_image
    mi, _ = gt.setup_mitsuba(None)
    folder = os.path.join(a.truth, a.scene)
    key = f"md{a.max_depth}_{a.size}"
    w, h = (int(x) for x in a.size.split("x"))
    lab, names = material_labels(mi, mi.load_file(os.path.join(folder, "stage", key + ".xml")), w, h)
    names = names + ["<miss>"]
    lab = np.where(lab < 0, len(names) - 1, lab)
    mit = read_image(os.path.join(folder, key + ".exr"))[..., :3].astype(np.float64)
    aic = read_image(a.image)[..., :3].astype(np.float64)
    light = read_image(os.path.join(folder, f"md1_{a.size}.exr"))[..., :3]
    keep = ~gt.dilate(light.max(axis=-1) > 0)
    ya, ym = aic @ gt.LUMINANCE, mit @ gt.LUMINANCE
    total = ym[keep].sum()
    print(f"{a.scene} md{a.max_depth}: aic_cl / Mitsuba luminance {ya[keep].sum() / total:.3f} "
          f"over {int(keep.sum())} kept pixels")
    print("| material | share of Mitsuba's light | aic_cl / Mitsuba | pixels |")
    print("|---|---|---|---|")
    for i, name in enumerate(names):
        sel = keep & (lab == i)
        if sel.any():
            print(f"| {name} | {ym[sel].sum() / total:.3f} | {ya[sel].sum() / max(ym[sel].sum(), 1e-30):.3f} "
                  f"| {int(sel.sum())} |")
    sa, cnt = gt.block_sums(aic, keep)
    sm, _ = gt.block_sums(mit, keep)
    use = (cnt >= 32) & (sm > 0)
    ratio = np.where(use, sa / np.where(use, sm, 1.0), 1.0)
    far = np.where(use, np.abs(np.log(np.maximum(ratio, 1e-6))), -1.0)
    print("worst blocks (row, column): ratio; materials by share of the block's Mitsuba light (their ratio)")
    for o in np.argsort(far.ravel())[::-1][:a.worst]:
        by, bx = divmod(int(o), ratio.shape[1])
        if not use[by, bx]:
            break
        blk = (slice(by * 8, by * 8 + 8), slice(bx * 8, bx * 8 + 8))
        kb, lb, mb, ab = keep[blk], lab[blk], ym[blk], ya[blk]
        parts = sorted(((mb[kb & (lb == i)].sum() / max(mb[kb].sum(), 1e-30), names[i],
                         ab[kb & (lb == i)].sum() / max(mb[kb & (lb == i)].sum(), 1e-30))
                        for i in np.unique(lb[kb])), reverse=True)
        print(f"  ({by}, {bx}): {ratio[by, bx]:.2f}; "
              + ", ".join(f"{n} {sh:.2f} ({r:.2f})" for sh, n, r in parts[:4]) +
              f"; Mitsuba mean luminance {mb[kb].mean():.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

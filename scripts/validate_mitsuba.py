#!/usr/bin/env python
"""Validate aic_cl's all-VPL reference on a real Mitsuba scene against Mitsuba 3's path tracer.

For a Mitsuba XML scene (0.5 or 3.0) and a list of max_depths: stage an edited copy (the
film at ``--width`` x ``--height`` with a box filter, the integrator's max_depth set; the
original is untouched, see ``aic_cl.groundtruth.stage_scene``), render Mitsuba to
``--spp`` samples per pixel (cached under ``--truth``: ``<scene>/md<D>_<W>x<H>.exr`` with its
per-pixel variance ``.var.exr`` and ``.json`` holding spp, seconds and variant; a later run
with the same or fewer spp reads them back), render aic_cl's reference with ``--vpls``
VPLs and ``--passes`` camera passes jittered within the pixel and box-filtered like
Mitsuba's film (1: pixel centres, which weigh edges one or two pixels wide unlike
Mitsuba's area-averaged pixels) and the bound's loss paid back by ``--compensate`` levels
of gathering (default 1 under a bound: the validation asks how close the reference comes
to the scene's solution, and the bound's loss is a bias by design; docs/DESIGN.md,
"Ground truth"), leave out the pixels that see an emitter (nonzero in Mitsuba's max_depth 1 image,
dilated by one pixel), and print one table row per depth: the mean radiance ratio aic_cl /
Mitsuba per channel, and the 10th / 50th / 90th percentile of the 8 x 8 block luminance
ratios (blocks at least half kept).  Also printed: Mitsuba's relative s.e. of the mean.

    python scripts/validate_mitsuba.py /work/shared/scenes/staircase2/scene.xml \\
        --depths 2,3,5 --width 160 --height 90 --spp 1024 --truth /work/truth

``--json FILE`` appends the rows as JSON lines; ``--save DIR`` writes aic_cl's images.
Mitsuba: ``pip install ".[test]"``; the variant is ``llvm_ad_rgb`` where an LLVM 17-19
library works, else ``scalar_rgb`` (``--variant`` forces one).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def scene_name(path: str) -> str:
    base = os.path.splitext(os.path.basename(path))[0]
    parent = os.path.basename(os.path.dirname(os.path.abspath(path)))
    return parent if base == "scene" else f"{parent}-{base}"


def run(path: str, depths, width: int, height: int, spp: int, truth_dir: str, vpls: int = 4000,
        vpl_seed: int = 0, variant: str | None = None, save: str | None = None, log=print,
        clamp_mode: str = "rmin", passes: int = 4, compensate: int | None = None):
    from aic_cl import groundtruth as gt
    if compensate is None:  # the bound's loss paid back one level deep, where there is a bound
        compensate = 0 if clamp_mode == "none" else 1
    mi, variant = gt.setup_mitsuba(variant)
    name = scene_name(path)
    folder = os.path.join(truth_dir, name)
    stage = os.path.join(folder, "stage")
    size = f"{width}x{height}"
    files = {d: gt.stage_scene(path, stage, f"md{d}_{size}.xml", width=width, height=height, max_depth=d)
             for d in sorted(set(depths) | {1})}
    lm, _, _ = gt.cached_truth(gt.MitsubaTruth(mi, files[1]), folder, f"md1_{size}", 16, batches=1, log=log)
    light = gt.dilate(lm.max(axis=-1) > 0)
    keep = ~light
    rows = []
    for d in depths:
        mit, var, meta = gt.cached_truth(gt.MitsubaTruth(mi, files[d]), folder, f"md{d}_{size}", spp, log=log)
        rel_se = gt.mean_se(var, keep) / gt.channel_means(mit, keep)
        t0 = time.perf_counter()
        aic, stats = gt.aic_reference(files[d], vpls, vpl_seed, clamp_mode, passes=passes,
                                         compensate=compensate)
        secs = time.perf_counter() - t0
        if save:
            from aic_cl.film import write_image
            os.makedirs(save, exist_ok=True)
            write_image(os.path.join(save, f"{name}_md{d}_{size}_aic.exr"), aic.astype(np.float32))
        row = gt.table_row(aic, mit, keep)
        row.update(scene=name, max_depth=d, size=size, vpls=vpls, vpl_seed=vpl_seed, clamp_mode=clamp_mode,
                   passes=passes, compensate=compensate, mitsuba_spp=meta["spp"],
                   mitsuba_seconds=meta["seconds"], mitsuba_variant=meta["variant"], mitsuba_rel_se=rel_se.tolist(),
                   aic_seconds=round(secs, 1), features=stats.get("features"))
        log(f"aic_cl {name} md{d}: {secs:.1f} s")
        rows.append(row)
    return rows


def format_row(r: dict) -> str:
    m = ", ".join(f"{x:.2f}" for x in r["mean_ratio"])
    p = " / ".join(f"{x:.2f}" for x in r["block_pct"])
    return f"| {r['scene']} | {r['max_depth']} | {m} | {p} |"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", help="Mitsuba XML scene file")
    ap.add_argument("--depths", default="2,3,5", help="max_depths, comma separated (default 2,3,5)")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=90)
    ap.add_argument("--spp", type=int, default=1024, help="Mitsuba samples per pixel (default 1024)")
    ap.add_argument("--truth", required=True, help="folder caching Mitsuba's images (outside the repository)")
    ap.add_argument("--vpls", type=int, default=4000, help="aic_cl VPLs (default 4000)")
    ap.add_argument("--vpl-seed", type=int, default=0)
    ap.add_argument("--passes", type=int, default=4,
                    help="aic_cl camera passes, jittered and box-filtered as Mitsuba's film "
                         "(default 4; 1: pixel centres)")
    ap.add_argument("--clamp-mode", default="rmin", choices=("rmin", "gmax", "none"),
                    help="aic_cl's geometry-term bound (default rmin, the renderer's default)")
    ap.add_argument("--compensate", type=int, default=None, metavar="K",
                    help="aic_cl pays the bound's loss back by K levels of gathering (aic-render --compensate; "
                         "default 1 under a bound, 0 with --clamp-mode none; 0: off)")
    ap.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb, else scalar_rgb)")
    ap.add_argument("--save", default=None, help="folder for aic_cl's images")
    ap.add_argument("--json", default=None, help="append the rows to this file as JSON lines")
    a = ap.parse_args(argv)
    depths = [int(x) for x in a.depths.split(",")]
    if a.passes < 1:
        ap.error("--passes: at least 1")
    if any(d < 2 for d in depths):
        ap.error("--depths: each max_depth must be at least 2 (1 sees only the emitters)")
    err = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    rows = run(a.scene, depths, a.width, a.height, a.spp, a.truth, a.vpls, a.vpl_seed, a.variant, a.save, log=err,
               clamp_mode=a.clamp_mode, passes=a.passes, compensate=a.compensate)
    print("| scene | max_depth | mean radiance aic_cl / Mitsuba (R, G, B) "
          "| 8 x 8 block luminance ratio, 10th / 50th / 90th percentile |")
    print("|---|---|---|---|")
    for r in rows:
        print(format_row(r))
    for r in rows:
        print(f"{r['scene']} md{r['max_depth']}: kept {r['kept']} of {r['pixels']} pixels, {r['blocks']} blocks; "
              f"Mitsuba {r['mitsuba_spp']} spp {r['mitsuba_seconds']} s ({r['mitsuba_variant']}), rel. s.e. "
              + " ".join(f"{100 * x:.2f}%" for x in r["mitsuba_rel_se"]) + f"; aic_cl {r['aic_seconds']} s")
    if a.json:
        with open(a.json, "a", encoding="utf-8") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Render a Mitsuba 3 path-traced ground truth of a scene, for ``aic-compare --ground-truth``.

    python scripts/groundtruth.py scenes/sponza/scene.xml -o sponza-truth.exr --width 256 --height 192 \\
        --max-depth 5 --spp 8192

Mitsuba loads the same scene file (``$`` parameters as ``--set name=value``; ``resx``,
``resy`` and ``max_depth`` from ``--width``, ``--height``, ``--max-depth``) and renders it
with the file's integrator and film (its ``rfilter``) in rounds of ``--chunk`` samples per
pixel with independent seeds, until ``--spp`` samples or ``--time-budget`` seconds.  The
EXR is the mean of the rounds; the JSON beside it gives the spp, the time, the variant and
the standard error of the image mean estimated from the spread of the rounds.

Mitsuba comes with the ``test`` extra; the ``llvm_ad_rgb`` variant is used where a working
LLVM 17-19 library is found (:func:`aic_cl.groundtruth.find_llvm`), else ``scalar_rgb``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

def setup_mitsuba(variant: str | None = None):
    """Import mitsuba with ``variant`` (default: llvm_ad_rgb where a working LLVM is found,
    else scalar_rgb): :func:`aic_cl.groundtruth.setup_mitsuba`, with a message for the user."""
    from aic_cl.groundtruth import setup_mitsuba as setup
    try:
        return setup(variant)
    except (ImportError, RuntimeError, ValueError) as e:
        raise SystemExit(f"groundtruth: {e}") from None


def render_truth(scene_path: str, width: int | None, height: int | None, max_depth: int | None, spp: int | None,
                 time_budget: float | None, chunk: int = 64, params: dict | None = None, variant: str | None = None,
                 seed: int = 0):
    """The mean of rounds of ``chunk`` spp; returns ``(image (H, W, 3) float32, info dict)``."""
    mi, name = setup_mitsuba(variant)
    kw = dict(params or {})
    for key, value in (("resx", width), ("resy", height), ("max_depth", max_depth)):
        if value is not None:
            kw[key] = value
    scene = mi.load_file(scene_path, **kw)
    from aic_cl.groundtruth import render_rounds
    acc, run = render_rounds(mi, scene, chunk=chunk, spp=spp, time_budget=time_budget, seed=seed)
    means, rounds = run["round_means"], run["rounds"]
    image = acc.astype(np.float32)
    se = float(np.std(means, ddof=1) / np.sqrt(rounds)) if rounds > 1 else float("nan")
    info = {"scene": os.path.abspath(scene_path), "variant": name, "spp": rounds * chunk, "rounds": rounds,
            "time_s": run["time_s"], "mean": float(image.mean()), "mean_standard_error": se,
            "params": {k: str(v) for k, v in kw.items()}}
    return image, info


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="groundtruth", description=__doc__.split("\n\n")[0])
    p.add_argument("scene")
    p.add_argument("-o", "--output", required=True, metavar="OUT.exr")
    p.add_argument("--width", type=int)
    p.add_argument("--height", type=int)
    p.add_argument("--max-depth", type=int)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--spp", type=int)
    g.add_argument("--time-budget", type=float, metavar="SECONDS")
    p.add_argument("--chunk", type=int, default=64, help="spp per round (default 64)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", default=None)
    p.add_argument("--set", dest="params", action="append", default=[], metavar="NAME=VALUE")
    args = p.parse_args(argv)
    if not args.output.endswith(".exr"):
        print("groundtruth: error: the output name must end in .exr", file=sys.stderr)
        return 2
    if not os.path.isfile(args.scene):
        print(f"groundtruth: error: scene file {args.scene!r} not found", file=sys.stderr)
        return 2
    params = dict(kv.split("=", 1) for kv in args.params)
    spp = args.spp if args.spp or args.time_budget else 4096
    image, info = render_truth(args.scene, args.width, args.height, args.max_depth, spp, args.time_budget,
                               args.chunk, params, args.variant, args.seed)
    import aic_cl
    aic_cl.write_image(args.output, image)
    with open(os.path.splitext(args.output)[0] + ".json", "w", encoding="utf-8") as fh:
        json.dump(info, fh, indent=2, sort_keys=True)
        fh.write("\n")
    print(f"{args.output}: {info['spp']} spp, {info['time_s']:.1f} s, mean {info['mean']:.4f} "
          f"(standard error {info['mean_standard_error']:.2g}), {info['variant']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python
"""The receiver order of the render passes: grouped by nearest record against pixel order.

    python scripts/bench_order.py [SCENE] [--rounds 6] [--spp 16] [--method aic]

Renders ``SCENE`` at 1024 x 768 (its VPL and cache-point counts) ``--rounds`` times in each
order, alternating which goes first, so that the machine's drift falls on both alike.  It
prints the ``sampling`` stage of every render and the ratio of the means.  The images are
the same bits in both orders (``tests/test_tiles.py``); only the time may differ.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

import numpy as np

import aic_cl
from aic_cl.sample import sample_order
from _bench import scene_path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default="sponza", help="scene file or a name under scenes/ (default: sponza)")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--method", default="aic")
    args = ap.parse_args(argv)
    path = scene_path(args.scene)
    render_mod = importlib.import_module("aic_cl.passes")
    scene = aic_cl.load_scene(path)
    aic_cl.render(scene, args.method, width=64, height=48, spp=1)  # build the kernels
    orders = {"grouped": sample_order, "pixel": lambda mix: None}
    times = {name: [] for name in orders}
    try:
        for r in range(args.rounds):
            for name in (("grouped", "pixel") if r % 2 == 0 else ("pixel", "grouped")):
                render_mod.sample_order = orders[name]
                out = aic_cl.render(scene, args.method, width=1024, height=768, spp=args.spp)
                times[name].append(out.stats["stages"]["sampling"])
    finally:
        render_mod.sample_order = sample_order
    print(f"{os.path.basename(os.path.dirname(path))} 1024x768, {args.method}, {args.spp} spp, {args.rounds} rounds")
    for name, t in times.items():
        print(f"  {name:8s} sampling stage s: {' '.join(f'{x:.3f}' for x in t)}  mean {np.mean(t):.3f}")
    print(f"  grouped / pixel order: {np.mean(times['grouped']) / np.mean(times['pixel']):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""The sampling kernel alone, on a real cache table, and with that table in cache.

    python scripts/bench/bench_sampling.py [SCENE] [--method aic] [--res 1024x768] [--repeat 3]

Builds ``SCENE``'s cache for ``--method`` as a render would (the scene's VPL and
cache-point counts), then times the render's sampling launches (``sample_pass``: the
samples and their shadow rays) over every receiver, one pass of 8 samples each (best of
``--repeat``):

* ``table``: as rendered, each receiver drawing from its own cache points' rows;
* ``hot``: every receiver given the cache points and weights of one receiver, so the rows the
  kernel reads stay in cache; the same instructions, the memory latency taken out.

The ratio of the two is the share of the kernel's time that is table reads.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import aic_cl
from aic_cl.frame import prepare_frame
from aic_cl.methods import get_method
from aic_cl.sample import sample_order, sample_pass
from aic_cl.settings import RenderSettings
from aic_cl.tiles import PASS_SAMPLES
from _bench import best, parse_res, scene_path, smoke


def render_inputs(scene, method, width, height):
    """What a render's passes hand the sampling kernel: the frame, and the device
    receivers and mixture in the passes' order (grouped by nearest cache point, as
    :func:`aic_cl.passes.render_passes` takes them)."""
    frame = prepare_frame(scene, RenderSettings(width=width, height=height, spp=PASS_SAMPLES, quiet=True))
    meth = get_method(method)
    if not meth.sampled:
        frame.close()
        raise SystemExit(f"method {method!r} draws no samples")
    mix = meth.cache(frame).mixture
    order = sample_order(mix)
    receivers = frame.receivers if order is None else frame.receivers.take(order)
    work = frame.tile_work(mix if order is None else mix.take(order), receivers)
    return frame, work


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default="sponza", help="scene file or a name under scenes/ (default: sponza)")
    ap.add_argument("--method", default="aic")
    ap.add_argument("--res", default="1024x768")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    path = scene_path(args.scene)
    w, h = parse_res(args.res)
    scene = aic_cl.load_scene(path)
    frame, work = render_inputs(scene, args.method, w, h)
    q, dr, dv, dm, rays = work.queue, work.device_receivers, work.device_vpls, work.device_mixture, work.rays
    n, spp = dr.n, PASS_SAMPLES
    step = max(1, work.tile_entries // spp)  # receivers per launch, as the passes split them
    M = dm.rec.shape[0] // n if n else 1

    def run():
        for i0 in range(0, n, step):
            sample_pass(q, dr, dv, dm, rays, i0, min(step, n - i0), spp, 0, 1).release()

    run()  # build and warm

    table = dm.table
    print(f"{os.path.basename(os.path.dirname(path))} {w}x{h}, method {args.method}: {n:,} receivers x {spp} samples, "
          f"{table.cache_points:,} cache points x {table.n:,} VPLs x {table.techniques} techniques "
          f"({table.nbytes / 2**20:,.0f} MiB with the guide), {M} cache points per receiver")
    t_table = best(run, args.repeat)
    rec, wt = dm.rec.get().reshape(n, M), dm.w.get().reshape(n, M)
    one = int(np.argmax((rec >= 0).all(axis=1)))
    dm.rec.set(np.ascontiguousarray(np.broadcast_to(rec[one], rec.shape)).reshape(-1))
    dm.w.set(np.ascontiguousarray(np.broadcast_to(wt[one], wt.shape)).reshape(-1))
    t_hot = best(run, args.repeat)
    dm.rec.set(rec.reshape(-1))
    dm.w.set(wt.reshape(-1))
    for name, t in (("table", t_table), ("hot", t_hot)):
        print(f"  {name:6s} {t:8.4f} s  {n * spp / t / 1e6:6.2f} M samples/s")
    print(f"  table reads: {1 - t_hot / t_table:.0%} of the kernel's time (hot / table {t_hot / t_table:.2f})")
    frame.close()
    return 0


def test_smoke(capsys):
    smoke(main, ["cornell-box", "--res", "32x24", "--repeat", "1"], capsys, "cache points per receiver", "table ",
          "hot ", "M samples/s", "table reads:")


if __name__ == "__main__":
    sys.exit(main())

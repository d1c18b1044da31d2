#!/usr/bin/env python
"""The sampling kernel alone, on a real cache table, and with that table in cache, for each sampler variant.

    python scripts/bench/bench_sampling.py [SCENE] [--method aic] [--res 1024x768] [--repeat 3]
        [--variants techniques,mixture]

Builds ``SCENE``'s cache for ``--method`` as a render would (the scene's VPL and
cache-point counts), and, over the same cache points, the table of each variant
(:data:`VARIANTS`: ``techniques``, four interleaved CDFs per cache point; ``mixture``, one;
``mixture-fixed``, the same table searched by the fixed-trip search; ``mixture-fixed16``,
the mixture sampler's 16-bit table), then times the render's sampling launches
(``sample_pass``: the samples and their shadow rays) over every receiver, one pass of 8
samples each, the variants in turn within each of ``--repeat`` rounds (best of each):

* ``table``: as rendered, each receiver drawing from its own cache points' rows;
* ``hot``: every receiver given the cache points and weights of one receiver, so the rows the
  kernel reads stay in cache; the same instructions, the memory latency taken out.

The ratio of the two is the share of the kernel's time that is table reads.  Printed per
variant besides: the table's bytes (with the guide tables or the coarse level) and the
seconds of the ``cache_distributions`` stage that built it; then each variant against the
first.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

import aic_cl
from aic_cl.frame import prepare_frame
from aic_cl.methods import get_method
from aic_cl.sample import sample_order, sample_pass
from aic_cl.settings import RenderSettings
from aic_cl.tiles import PASS_SAMPLES
from _bench import parse_res, scene_path, smoke

#: the settings of each variant
VARIANTS = {"techniques": dict(sampler="techniques"), "mixture": dict(sampler="mixture"),
            "mixture-fixed": dict(sampler="mixture", search="fixed"),
            "mixture-fixed16": dict(sampler="mixture", table="fixed16")}


def render_inputs(scene, method, width, height, variants=("techniques",)):
    """What a render's passes hand the sampling kernel, for each variant (:data:`VARIANTS`) over
    the same cache points: the frame, and per variant ``(work, table seconds)``: the device
    receivers and mixture in the passes' order (grouped by nearest cache point, as
    :func:`aic_cl.passes.render_passes` takes them) and the seconds of the
    ``cache_distributions`` stage that built its table."""
    frame = prepare_frame(scene, RenderSettings(width=width, height=height, spp=PASS_SAMPLES, quiet=True))
    meth = get_method(method)
    if not meth.sampled:
        frame.close()
        raise SystemExit(f"method {method!r} draws no samples")
    seconds = frame.instruments.seconds
    out = {}
    cache = meth.cache(frame)  # the cache points (and the kernels built)
    for variant in variants:
        f = dataclasses.replace(frame, settings=frame.settings.replace(
            **{"sampler": "mixture", "table": "float32", "search": "guided", **VARIANTS[variant]}, mis=None))
        before = seconds.get("cache_distributions", 0.0)
        if meth.uses_cache:  # the same cache points, this sampler's table
            mix = meth.lookup(f, cache.cache_points, meth.tables(f, cache.cache_points), {}).mixture
        else:
            mix = meth.cache(f).mixture
        built = seconds.get("cache_distributions", 0.0) - before
        order = sample_order(mix)
        receivers = frame.receivers if order is None else frame.receivers.take(order)
        out[variant] = (frame.tile_work(mix if order is None else mix.take(order), receivers), built)
    return frame, out


def _runner(work):
    q, dr, dv, dm, rays = work.queue, work.device_receivers, work.device_vpls, work.device_mixture, work.rays
    n, spp = dr.n, PASS_SAMPLES
    step = max(1, work.tile_entries // spp)  # receivers per launch, as the passes split them

    def run():
        for i0 in range(0, n, step):
            sample_pass(q, dr, dv, dm, rays, i0, min(step, n - i0), spp, 0, 1).release()
    return run


def _hot(dm, n, on: bool, saved=None):
    """Give every receiver one receiver's cache points and weights (``on``), or put ``saved`` back."""
    M = dm.rec.shape[0] // n if n else 1
    if not on:
        dm.rec.set(saved[0].reshape(-1))
        dm.w.set(saved[1].reshape(-1))
        return None
    rec, wt = dm.rec.get().reshape(n, M), dm.w.get().reshape(n, M)
    one = int(np.argmax((rec >= 0).all(axis=1)))
    dm.rec.set(np.ascontiguousarray(np.broadcast_to(rec[one], rec.shape)).reshape(-1))
    dm.w.set(np.ascontiguousarray(np.broadcast_to(wt[one], wt.shape)).reshape(-1))
    return rec, wt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default="sponza", help="scene file or a name under scenes/ (default: sponza)")
    ap.add_argument("--method", default="aic")
    ap.add_argument("--res", default="1024x768")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--variants", default="techniques,mixture",
                    help=f"comma-separated, of {', '.join(VARIANTS)} (default: techniques,mixture)")
    args = ap.parse_args(argv)
    samplers = tuple(args.variants.split(","))
    for v in samplers:
        if v not in VARIANTS:
            raise SystemExit(f"unknown variant {v!r}: one of {', '.join(VARIANTS)}")
    path = scene_path(args.scene)
    w, h = parse_res(args.res)
    scene = aic_cl.load_scene(path)
    frame, works = render_inputs(scene, args.method, w, h, samplers)
    runs = {k: _runner(work) for k, (work, _) in works.items()}
    for run in runs.values():
        run()  # build and warm
    first = next(iter(works.values()))[0]
    n, spp = first.device_receivers.n, PASS_SAMPLES
    M = first.device_mixture.rec.shape[0] // n if n else 1
    print(f"{os.path.basename(os.path.dirname(path))} {w}x{h}, method {args.method}: {n:,} receivers x {spp} samples, "
          f"{first.device_mixture.table.cache_points:,} cache points x {first.device_mixture.table.n:,} VPLs, "
          f"{M} cache points per receiver; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    best = {(k, mode): float("inf") for k in runs for mode in ("table", "hot")}
    for _ in range(max(1, args.repeat)):  # the samplers in turn within each round, so drifts touch both alike
        for mode in ("table", "hot"):
            for k, run in runs.items():
                dm = works[k][0].device_mixture
                saved = _hot(dm, n, True) if mode == "hot" else None
                t0 = time.perf_counter()
                run()
                best[k, mode] = min(best[k, mode], time.perf_counter() - t0)
                if saved is not None:
                    _hot(dm, n, False, saved)
    for k, (work, built) in works.items():
        table = work.device_mixture.table
        t_table, t_hot = best[k, "table"], best[k, "hot"]
        print(f" {k}: {table.techniques} row(s) per cache point, {table.kind} table, "
              f"{table.nbytes / 2**20:,.1f} MiB with the guide or coarse level, built in {built:.3f} s (cache_distributions)")
        for name, t in (("table", t_table), ("hot", t_hot)):
            print(f"  {name:6s} {t:8.4f} s  {n * spp / t / 1e6:6.2f} M samples/s")
        print(f"  table reads: {1 - t_hot / t_table:.0%} of the kernel's time (hot / table {t_hot / t_table:.2f})")
    a = samplers[0]
    for b in samplers[1:]:
        print(f" {b} / {a}: samples/s x{best[a, 'table'] / best[b, 'table']:.2f} (table), "
              f"x{best[a, 'hot'] / best[b, 'hot']:.2f} (hot); table bytes "
              f"x{works[b][0].device_mixture.table.nbytes / works[a][0].device_mixture.table.nbytes:.3f}")
    frame.close()
    return 0


def test_smoke(capsys):
    smoke(main, ["cornell-box", "--res", "32x24", "--repeat", "1", "--variants", ",".join(VARIANTS)], capsys,
          "cache points per receiver", "table ", "hot ", "M samples/s", "table reads:", " techniques: 4 row(s)",
          " mixture: 1 row(s)", "mixture / techniques", "mixture-fixed16: 1 row(s) per cache point, fixed16 table",
          "mixture-fixed / techniques")


if __name__ == "__main__":
    sys.exit(main())

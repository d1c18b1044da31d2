#!/usr/bin/env python
"""Where a render's time goes: per stage wall seconds, rays, and the distance to the ray limit.

    python scripts/bench/profile_render.py [SCENE] [--method aic] [--res WxH] [--spp N]
        [--vpls N] [--cache-points N] [--raw-rays N] [--paper] [--repeat N]

Renders ``SCENE`` (default: the bundled Cornell box) once with ``--method`` and prints,
per stage: wall seconds, rays traced in it, their rate, and the share of the stage spent
outside Embree (ray building, gathers, kernels, Python).  In the same run it re-traces a
sample of the very rays the render traced (every batch contributes an evenly strided
share, up to ``--raw-rays`` in all) with raw embreex -- one ``run`` call per thread, no
offsets, no gathers -- on 1 and on all threads, which gives this machine's raw rate on
these rays.  The rate is measured per stage on that stage's own rays (``raw M/s``): the
cache points' pair rays (to every VPL) are longer than the passes' sampled ones and cost more.

Targets, each printed as a ratio measured in this run:

* total wall time / ray-bound limit (the sum over stages of rays traced / raw embreex
  rays/s on all threads on those rays);
  target <= 1.25;
* total wall time / the paper's total for its method on this scene (``--paper``: the
  scene's Table 1 settings at 1024 x 768, ``--spp`` VPL samples per pixel); target < 1;
* peak resident memory (the OpenCL device is the CPU, so it includes device buffers).

Then where the distance to the ray limit comes from: the sampling kernel's rate, with the
ratio it alone would give if every other stage took no time, and the time of the stages
before the render passes (cache generation, shading points) outside Embree.

``--paper`` takes the paper's resolution and the VPL / cache-point counts the scene file
carries as defaults (the paper's Table 1 counts for the bundled paper scenes).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import threading
import time

import numpy as np

import aic_cl
from aic_cl.embree import offset_eps
from aic_cl.instruments import Instruments
from aic_cl.settings import RenderSettings
from aic_cl.stages import PASSES, STAGES
from _bench import parse_res, scene_path, smoke

#: the paper's total times (s) of its method at 1024 x 768 on a 4-core, 8-thread Xeon E3 1270
PAPER_TIME = {"sibenik": 36.6, "sponza": 24.7, "conference": 18.7}


class RayLog(Instruments):
    """The render's instrumentation hook: rays and seconds inside the tracer per stage, a
    sample of the rays themselves, and the VPL samples drawn."""

    def __init__(self, limit: int, eps: float):
        super().__init__()
        self.limit, self.eps = limit, eps  # eps: the tracer's offset (Tracer.visible stops that short)
        self.per_stage: dict[str, list] = {}   # stage -> [rays, seconds in tracer calls]
        self.samples: dict[str, list] = {"occluded": [], "closest": []}
        self.kept = 0
        self.drawn = 0  # VPL samples drawn by the sampling kernel
        self.lock = threading.Lock()

    def keep(self, kind, *arrays):
        """Keep an evenly strided share of a batch's rays, so the sample spreads over every
        batch and over every part of each batch (image rows differ in cost)."""
        n = len(arrays[0])
        share = max(1, self.limit // 64)
        take = min(n, share, self.limit - self.kept)
        if take > 0:
            step = max(1, n // take)
            self.samples[kind].append((self.current or "other", tuple(np.array(a[::step][:take]) for a in arrays)))
            self.kept += take

    def traced(self, query, origins, directions, tfar, count, seconds):
        with self.lock:
            r = self.per_stage.setdefault(self.current or "other", [0, 0.0])
            r[0] += count
            r[1] += seconds
        if self.kept >= self.limit:
            return
        if query == "closest":
            self.keep("closest", np.asarray(origins, np.float32), np.asarray(directions, np.float32))
        elif query == "visible":  # segments between offset ends: the rays Tracer.visible traces
            a32, b32 = np.asarray(origins, np.float32), np.asarray(directions, np.float32)
            d = b32 - a32
            dist = np.sqrt(np.einsum("ij,ij->i", d, d))
            ok = dist > self.eps
            self.keep("occluded", a32[ok], d[ok] / dist[ok, None], dist[ok] - np.float32(self.eps))
        else:
            o, d = np.asarray(origins, np.float32), np.asarray(directions, np.float32)
            far = np.broadcast_to(np.asarray(tfar, np.float32), (len(o),))
            ok = np.flatnonzero(far >= 0)  # the rays that stand for a pair (RayBuilder batches)
            step = max(1, len(ok) // max(1, self.limit // 64))
            ok = ok[::step]
            self.keep("occluded", o[ok], d[ok], far[ok])

    def sampled(self, samples):
        self.drawn += samples


def raw_rates(scene, samples, threads: int) -> dict:
    """Raw embreex rays/s on the kept rays, per (kind, stage): a stage's own rays, since
    stages trace rays of different lengths (the cache points' pair rays against the passes'
    sampled ones).  Also ``(kind, None)``: the rate over all of that kind's kept rays."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    raw = rtcore_scene.EmbreeScene()
    TriangleMesh(raw, np.ascontiguousarray(scene.positions, np.float32), np.ascontiguousarray(scene.triangles, np.int32))

    def seconds(batches, query):
        cols = [np.ascontiguousarray(np.concatenate(c)) for c in zip(*batches)]
        n = len(cols[0])
        raw.run(cols[0][:1024], cols[1][:1024], query=query)  # lazy BVH build

        def run(s):
            kw = {"dists": cols[2][s]} if len(cols) > 2 else {}
            raw.run(cols[0][s], cols[1][s], query=query, **kw)

        best = float("inf")
        for _ in range(3):
            parts = [slice(i * n // threads, (i + 1) * n // threads) for i in range(threads)]
            ts = [threading.Thread(target=run, args=(p,)) for p in parts]
            t0 = time.perf_counter()
            [t.start() for t in ts]
            [t.join() for t in ts]
            best = min(best, time.perf_counter() - t0)
        return n, best

    out = {}
    for kind, query in (("occluded", "OCCLUDED"), ("closest", "INTERSECT")):
        stages = {}
        for stage, arrays in samples[kind]:
            stages.setdefault(stage, []).append(arrays)
        n_all, t_all = 0, 0.0
        for stage, batches in stages.items():
            n, t = seconds(batches, query)
            out[(kind, stage)] = n / t
            n_all, t_all = n_all + n, t_all + t
        out[(kind, None)] = n_all / t_all if t_all > 0 else float("nan")
    return out


def stage_limits(per_stage: dict, rates: dict) -> dict:
    """Each stage's ray-bound seconds: its rays over raw embreex's rate on its own kept rays
    (``raw_rates``), or over the rate of all rays of that kind when none of its were kept."""
    out = {}
    for name, (rays, _) in per_stage.items():
        if rays:
            kind = "closest" if STAGES.get(name) is not None and STAGES[name].rays == "closest" else "occluded"
            out[name] = rays / rates.get((kind, name), rates[(kind, None)])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default=None, help="scene file or a name under scenes/ (default: Cornell box)")
    ap.add_argument("--method", default="aic")
    ap.add_argument("--res", default=None, help="WxH (default: the scene's, or 1024x768 with --paper)")
    ap.add_argument("--spp", type=int, default=64, help="VPL samples per pixel for sampled methods (default 64)")
    ap.add_argument("--vpls", type=int, default=None)
    ap.add_argument("--cache-points", type=int, default=None)
    ap.add_argument("--raw-rays", type=int, default=4_000_000, help="rays kept for the raw embreex rate")
    ap.add_argument("--paper", action="store_true", help="the paper's resolution (1024x768)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=1,
                    help="renders in all; every one is followed by its own raw measurement, and the ratio "
                         "total / ray-bound limit is printed for each and as their median (the machine drifts)")
    args = ap.parse_args(argv)

    path = scene_path(args.scene)
    scene = aic_cl.load_scene(path)
    over = {"spp": args.spp, "quiet": True}
    res = args.res or ("1024x768" if args.paper else None)
    if res:
        w, h = parse_res(res)
        over.update(width=w, height=h)
    if args.vpls:
        over["vpls"] = args.vpls
    if args.cache_points:
        over["cache_points"] = args.cache_points
    if args.threads:
        over["threads"] = args.threads
    settings = RenderSettings(**over)
    threads = args.threads or os.cpu_count() or 1

    aic_cl.render(scene, method=args.method, settings=settings.replace(width=32, height=24, spp=1))  # warm kernels
    eps = offset_eps(scene.positions.min(axis=0), scene.positions.max(axis=0))  # as the render's Tracer
    log = RayLog(args.raw_rays, eps)
    t0 = time.perf_counter()
    result = aic_cl.render(scene, method=args.method, settings=settings, instruments=log)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # MiB (Linux: KiB)
    st = result.stats

    rates1 = raw_rates(scene, log.samples, 1)
    rates = raw_rates(scene, log.samples, threads)
    occ1, clo1 = rates1[("occluded", None)], rates1[("closest", None)]
    occ, clo = rates[("occluded", None)], rates[("closest", None)]

    print(f"scene {path}")
    print(f"  {st['triangles']:,} triangles, {st['width']}x{st['height']}, {st['vpls']:,} VPLs, "
          f"{st['cache_points']:,} cache points, method {st['method']}, {st['spp']} spp, {threads} threads")
    print(f"  raw embreex on {log.kept:,} of this run's rays: occlusion {occ1 / 1e6:.2f} M rays/s on 1 thread, "
          f"{occ / 1e6:.2f} M on {threads}; closest hit {clo1 / 1e6:.2f} / {clo / 1e6:.2f} M")
    print()
    print(f"  {'stage':<22}{'wall s':>9}{'share':>7}{'rays':>14}{'M rays/s':>10}{'raw M/s':>9}{'vs raw':>8}"
          f"{'outside Embree':>16}")
    total_rays, bound = 0, 0.0
    stage_limit = stage_limits(log.per_stage, rates)
    for name, secs in log.seconds.items():
        rays, in_tracer = log.per_stage.get(name, (0, 0.0))
        line = f"  {name:<22}{secs:9.3f}{secs / st['time_s']:7.1%}"
        if rays:
            limit = stage_limit[name]
            raw = rays / limit
            total_rays += rays
            bound += limit
            outside = max(0.0, secs - limit) / secs if secs > 0 else 0.0
            line += f"{rays:14,}{rays / secs / 1e6:10.2f}{raw / 1e6:9.2f}{limit / secs:8.2f}{outside:16.1%}"
        else:
            line += f"{'':14}{'':10}{'':9}{'':8}{1:16.1%}"
        print(line)
    print()
    print(f"  total {st['time_s']:.3f} s (driver wall {wall:.3f} s), {total_rays:,} rays; "
          f"ray-bound limit {bound:.3f} s")
    print(f"  target total / ray-bound limit <= 1.25: {st['time_s'] / bound:.2f}" if bound else "  no rays traced")
    samp = log.seconds.get("sampling", 0.0)
    if bound and log.drawn and samp > 0:
        fixed = sum(v for k, v in log.seconds.items() if k not in PASSES)
        fixed_rays = sum(v for k, v in stage_limit.items() if k not in PASSES)
        print(f"  sampling kernel: {log.drawn:,} samples at {log.drawn / samp / 1e6:.2f} M samples/s, "
              f"{rates.get(('occluded', 'shadow_rays'), occ) / (log.drawn / samp):.2f} x the time raw Embree takes "
              f"per shadow ray of the passes; "
              f"alone it puts total / limit at {(bound + samp) / bound:.2f}")
        print(f"  stages before the passes: {fixed:.3f} s, of which {max(0.0, fixed - fixed_rays):.3f} s outside "
              f"Embree ({max(0.0, fixed - fixed_rays) / bound:.2f} x the limit)")
    key = os.path.basename(os.path.dirname(os.path.abspath(path)))
    if key in PAPER_TIME and (st["width"], st["height"]) == (1024, 768):
        print(f"  target total / paper's total ({PAPER_TIME[key]} s on 4 cores / 8 threads) < 1: "
              f"{st['time_s'] / PAPER_TIME[key]:.2f}")
    print(f"  peak resident memory {peak:,.0f} MiB")
    if args.repeat > 1 and bound:
        ratios = [st["time_s"] / bound]
        for _ in range(args.repeat - 1):
            log = RayLog(args.raw_rays, eps)
            again = aic_cl.render(scene, method=args.method, settings=settings, instruments=log).stats
            limit = sum(stage_limits(log.per_stage, raw_rates(scene, log.samples, threads)).values())
            ratios.append(again["time_s"] / limit)
        print(f"  total / ray-bound limit over {len(ratios)} renders, each with its own raw measurement: "
              f"{', '.join(f'{x:.2f}' for x in ratios)}; median {float(np.median(ratios)):.2f}")
    return 0


def test_smoke(capsys):
    smoke(main, ["--res", "32x24", "--spp", "8", "--vpls", "64", "--cache-points", "16", "--raw-rays", "20000",
                 "--repeat", "2"], capsys, "raw embreex on", "cache_shadow_rays", "ray-bound limit",
          "target total / ray-bound limit", "sampling kernel:", "stages before the passes", "median")


if __name__ == "__main__":
    sys.exit(main())

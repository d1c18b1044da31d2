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
ratio it alone would give if every other stage took no time, and the stages before the
render passes (shading points, VPLs, cache generation, lookup, upload) one by one, each
against its own bound measured in this run: its rays (``Instruments.rays``) over raw
embreex's rate on its own rays, plus the bytes it moves (``Instruments.bytes``: the arrays
it reads from earlier stages and writes for later ones) over this machine's copy bandwidth
(``np.copyto`` of 64 MiB on every thread, read plus write bytes per second).  Seconds are
each stage's own (``Instruments.own``: nested stages left out), so they sum; their sum
over the whole render's ray-bound limit is the figure whose target is 0.1.  A stage that
neither traces rays nor counts bytes has no bound (``-``).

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
        self.first_pass = None  # perf_counter when the first pass stage began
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

    def stage(self, name):
        if name in PASSES and self.first_pass is None:
            self.first_pass = time.perf_counter()
        return super().stage(name)


def copy_bandwidth(threads: int, mib: int = 64) -> float:
    """Bytes per second (read plus written) that ``np.copyto`` moves on ``threads`` threads
    at once, each copying its slice of a ``mib`` MiB array; best of 3."""
    n = mib * (1 << 20) // 4
    src = np.ones(n, np.float32)
    dst = np.zeros(n, np.float32)
    parts = [slice(i * n // threads, (i + 1) * n // threads) for i in range(threads)]
    best = float("inf")
    for _ in range(3):
        ts = [threading.Thread(target=np.copyto, args=(dst[p], src[p])) for p in parts]
        t0 = time.perf_counter()
        [t.start() for t in ts]
        [t.join() for t in ts]
        best = min(best, time.perf_counter() - t0)
    return 2.0 * src.nbytes / best


def stage_bounds(own: dict, rays: dict, nbytes: dict, rates: dict, bandwidth: float,
                 stages=None) -> dict:
    """Each stage's own bound: ``{name: {"seconds", "rays", "bytes", "ray_s", "byte_s", "bound",
    "ratio"}}`` over the stages of ``own`` (its own seconds, :attr:`Instruments.own`) or of
    ``stages``.  ``ray_s``: its ``rays`` over raw embreex's rate on its own kept rays
    (:func:`raw_rates`, as :func:`stage_limits`); ``byte_s``: its ``nbytes`` over
    ``bandwidth``; ``bound`` their sum, None when the stage has neither (then ``ratio`` is
    None too); ``ratio`` seconds / bound."""
    out = {}
    for name in (stages if stages is not None else own):
        r, b = int(rays.get(name, 0)), int(nbytes.get(name, 0))
        ray_s = stage_limits({name: (r, 0.0)}, rates).get(name, 0.0) if r else 0.0
        byte_s = b / bandwidth if b else 0.0
        bound = ray_s + byte_s if (r or b) else None
        secs = float(own.get(name, 0.0))
        out[name] = dict(seconds=secs, rays=r, bytes=b, ray_s=ray_s, byte_s=byte_s, bound=bound,
                         ratio=secs / bound if bound else None)
    return out


def prepass_summary(bounds: dict, limit: float) -> dict:
    """Sums over the stages before the passes (every stage of ``bounds`` not in
    :data:`aic_cl.stages.PASSES`): ``seconds``, ``bound`` (of the stages that have one),
    ``unbounded`` (seconds of the stages without), and ``seconds / limit``, ``limit`` being
    the whole render's ray-bound limit."""
    pre = {k: v for k, v in bounds.items() if k not in PASSES}
    secs = sum(v["seconds"] for v in pre.values())
    return dict(stages=tuple(pre), seconds=secs, bound=sum(v["bound"] for v in pre.values() if v["bound"]),
                unbounded=sum(v["seconds"] for v in pre.values() if v["bound"] is None),
                of_limit=secs / limit if limit else float("nan"))


def print_prepass(bounds: dict, limit: float, wall: float | None = None) -> dict:
    """Print the stages before the passes against their own bounds (:func:`stage_bounds`) and
    their sum over the ray-bound ``limit``; ``wall``: the render's seconds from its start to
    its first pass (the stages' own seconds plus the time between stages).  Returns
    :func:`prepass_summary`."""
    sm = prepass_summary(bounds, limit)
    print(f"  stages before the passes, each against its own bound (rays at raw embreex's rate on them, plus "
          f"bytes at the copy bandwidth):")
    print(f"  {'stage':<22}{'own s':>8}{'rays':>12}{'MiB':>9}{'ray s':>8}{'byte s':>8}{'bound s':>9}"
          f"{'s / bound':>10}{'/ limit':>9}")
    for name in sm["stages"]:
        v = bounds[name]
        b = "-" if v["bound"] is None else f"{v['bound']:.3f}"
        ratio = "-" if v["ratio"] is None else f"{v['ratio']:.2f}"
        print(f"  {name:<22}{v['seconds']:8.3f}{v['rays']:12,}{v['bytes'] / 2 ** 20:9.1f}{v['ray_s']:8.3f}"
              f"{v['byte_s']:8.3f}{b:>9}{ratio:>10}{v['seconds'] / limit:9.3f}")
    print(f"  {'sum':<22}{sm['seconds']:8.3f}{'':12}{'':9}{'':8}{'':8}{sm['bound']:9.3f}"
          f"{sm['seconds'] / sm['bound'] if sm['bound'] else float('nan'):10.2f}{sm['of_limit']:9.3f}")
    tail = f"; from the render's start to its first pass {wall:.3f} s ({wall / limit:.2f} x)" if wall else ""
    print(f"  target stages before the passes / ray-bound limit <= 0.1: {sm['of_limit']:.2f} "
          f"({sm['unbounded']:.3f} s in stages without a bound){tail}")
    return sm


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
    bw1, bw = copy_bandwidth(1), copy_bandwidth(threads)
    occ1, clo1 = rates1[("occluded", None)], rates1[("closest", None)]
    occ, clo = rates[("occluded", None)], rates[("closest", None)]

    print(f"scene {path}")
    print(f"  {st['triangles']:,} triangles, {st['width']}x{st['height']}, {st['vpls']:,} VPLs, "
          f"{st['cache_points']:,} cache points, method {st['method']}, {st['spp']} spp, {threads} threads")
    print(f"  raw embreex on {log.kept:,} of this run's rays: occlusion {occ1 / 1e6:.2f} M rays/s on 1 thread, "
          f"{occ / 1e6:.2f} M on {threads}; closest hit {clo1 / 1e6:.2f} / {clo / 1e6:.2f} M")
    print(f"  copy bandwidth (np.copyto, read + write): {bw1 / 1e9:.2f} GB/s on 1 thread, {bw / 1e9:.2f} on {threads}")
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
        print(f"  the stages before the passes took {fixed:.3f} s, of which {max(0.0, fixed - fixed_rays):.3f} s "
              f"outside Embree ({max(0.0, fixed - fixed_rays) / bound:.2f} x the limit)")
    pre = None
    if bound:
        print()
        pre = print_prepass(stage_bounds(log.own, log.rays, log.bytes, rates, bw, stages=list(log.seconds)), bound,
                            None if log.first_pass is None else log.first_pass - t0)
        print()
    key = os.path.basename(os.path.dirname(os.path.abspath(path)))
    if key in PAPER_TIME and (st["width"], st["height"]) == (1024, 768):
        print(f"  target total / paper's total ({PAPER_TIME[key]} s on 4 cores / 8 threads) < 1: "
              f"{st['time_s'] / PAPER_TIME[key]:.2f}")
    print(f"  peak resident memory {peak:,.0f} MiB")
    if args.repeat > 1 and bound:
        ratios, pres = [st["time_s"] / bound], [pre["of_limit"]]
        for _ in range(args.repeat - 1):
            log = RayLog(args.raw_rays, eps)
            again = aic_cl.render(scene, method=args.method, settings=settings, instruments=log).stats
            rates = raw_rates(scene, log.samples, threads)
            limit = sum(stage_limits(log.per_stage, rates).values())
            ratios.append(again["time_s"] / limit)
            bounds = stage_bounds(log.own, log.rays, log.bytes, rates, copy_bandwidth(threads), stages=list(log.seconds))
            pres.append(prepass_summary(bounds, limit)["of_limit"])
        print(f"  total / ray-bound limit over {len(ratios)} renders, each with its own raw measurement: "
              f"{', '.join(f'{x:.2f}' for x in ratios)}; median {float(np.median(ratios)):.2f}")
        print(f"  stages before the passes / ray-bound limit over the same renders: "
              f"{', '.join(f'{x:.2f}' for x in pres)}; median {float(np.median(pres)):.2f}")
    return 0


def test_smoke(capsys):
    smoke(main, ["--res", "32x24", "--spp", "8", "--vpls", "64", "--cache-points", "16", "--raw-rays", "20000",
                 "--repeat", "2"], capsys, "raw embreex on", "cache_shadow_rays", "ray-bound limit",
          "target total / ray-bound limit", "sampling kernel:", "stages before the passes", "median",
          "copy bandwidth", "target stages before the passes / ray-bound limit <= 0.1")


def test_stage_bounds():
    """Each stage's bound is its own rays over the raw rate on its own rays plus its own bytes
    over the bandwidth; the pre-pass sums leave the passes out and add up the listed stages."""
    rates = {("closest", "shading_points"): 2e6, ("closest", None): 1e6, ("occluded", "cache_shadow_rays"): 4e6,
             ("occluded", "shadow_rays"): 8e6, ("occluded", None): 5e6}
    own = {"bvh": 0.1, "shading_points": 0.5, "vpls": 0.2, "cache_contributions": 0.3, "cache_shadow_rays": 1.0,
           "lookup": 0.25, "sampling": 3.0, "shadow_rays": 2.0}
    rays = {"shading_points": 1_000_000, "vpls": 10_000, "cache_shadow_rays": 2_000_000, "shadow_rays": 8_000_000}
    nbytes = {"shading_points": 3_000_000_000, "cache_contributions": 1_500_000_000, "lookup": 600_000_000}
    b = stage_bounds(own, rays, nbytes, rates, 3e9)
    assert b["shading_points"]["ray_s"] == 0.5 and b["shading_points"]["byte_s"] == 1.0
    assert b["shading_points"]["bound"] == 1.5 and abs(b["shading_points"]["ratio"] - 0.5 / 1.5) < 1e-12
    assert b["vpls"]["bound"] == 10_000 / 1e6  # no kept rays of its own: the rate of all closest-hit rays
    assert b["cache_shadow_rays"]["bound"] == 0.5 and b["cache_shadow_rays"]["byte_s"] == 0.0
    assert b["cache_contributions"]["bound"] == 0.5 and b["cache_contributions"]["ray_s"] == 0.0
    assert b["bvh"]["bound"] is None and b["bvh"]["ratio"] is None
    sm = prepass_summary(b, limit=2.0)
    assert "sampling" not in sm["stages"] and "shadow_rays" not in sm["stages"]
    assert abs(sm["seconds"] - 2.35) < 1e-12 and abs(sm["of_limit"] - 2.35 / 2.0) < 1e-12
    assert abs(sm["bound"] - (1.5 + 0.01 + 0.5 + 0.5 + 0.2)) < 1e-12 and sm["unbounded"] == 0.1
    assert copy_bandwidth(1, mib=4) > 1e8  # a copy moves more than 100 MB/s on any machine


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""The two samplers' error at equal samples and at equal time, against the all-VPL reference.

    python scripts/bench/bench_samplers.py [SCENE ...] [--method aic] [--res 256x192] [--spp 16]
        [--seeds 8] [--variants techniques,mixture] [--refs DIR]

For each scene (default: sponza, sibenik, conference, at the scenes' VPL and cache-point
counts): the reference (cached as ``DIR/SCENE-WxH.npy``), a tiny render per variant (its
kernels built), then ``--seeds`` renders of ``--method`` per variant, the variants in turn
for each seed.  A variant is a sampler,
``techniques`` (with its default alpha-max heuristic), ``techniques-balance`` or
``mixture``, or the mixture sampler with its 16-bit table (``mixture-fixed16``) or with
the fixed-trip search (``mixture-fixed``).  Printed per variant: the mean RMSE, the mean seconds of the passes
(``sampling`` + ``shadow_rays`` + ``accumulate``) and of the whole render, the passes'
shadow rays; then, against the first variant, the ratio of the mean MSE at equal samples
and of the mean MSE x passes' seconds (the MSE at equal passes' time, the error falling as
one over the samples), each with its 95 % bootstrap interval over seeds
(:func:`aic_cl.protocol.mse_ratio`).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import aic_cl
from aic_cl.protocol import mse_ratio
from _bench import parse_res, scene_path, smoke

PASS_STAGES = ("sampling", "shadow_rays", "accumulate")
VARIANTS = {"techniques": dict(sampler="techniques"), "techniques-balance": dict(sampler="techniques", mis="balance"),
            "mixture": dict(sampler="mixture"), "mixture-fixed16": dict(sampler="mixture", table="fixed16"),
            "mixture-fixed": dict(sampler="mixture", search="fixed")}


def reference(scene, name: str, w: int, h: int, refs: str | None) -> np.ndarray:
    path = os.path.join(refs, f"{name}-{w}x{h}.npy") if refs else None
    if path and os.path.isfile(path):
        return np.load(path)
    img = aic_cl.render(scene, method="reference", width=w, height=h, quiet=True).image
    if path:
        os.makedirs(refs, exist_ok=True)
        np.save(path, img)
    return img


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="*", default=["sponza", "sibenik", "conference"])
    ap.add_argument("--method", default="aic")
    ap.add_argument("--res", default="256x192")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--variants", default="techniques,mixture")
    ap.add_argument("--refs", default=None, help="folder caching the references (default: none)")
    args = ap.parse_args(argv)
    w, h = parse_res(args.res)
    variants = args.variants.split(",")
    for v in variants:
        if v not in VARIANTS:
            raise SystemExit(f"unknown variant {v!r}: one of {', '.join(VARIANTS)}")
    for name in args.scenes:
        path = scene_path(name)
        label = os.path.basename(os.path.dirname(path)) if os.path.basename(path) == "scene.xml" else name
        scene = aic_cl.load_scene(path)
        ref = reference(scene, label, w, h, args.refs)
        for v in variants:  # build each variant's kernels before the timed renders
            aic_cl.render(scene, method=args.method, width=16, height=12, cache_points=8, spp=1, quiet=True,
                          **VARIANTS[v])
        mse = {v: [] for v in variants}
        t_pass = {v: [] for v in variants}
        t_all = {v: [] for v in variants}
        rays = {v: [] for v in variants}
        for seed in range(args.seeds):
            for v in variants:
                r = aic_cl.render(scene, method=args.method, width=w, height=h, spp=args.spp, seed=seed, quiet=True,
                                  **VARIANTS[v])
                mse[v].append(float(((r.image.astype(np.float64) - ref) ** 2).mean()))
                t_pass[v].append(sum(r.stats["stages"].get(k, 0.0) for k in PASS_STAGES))
                t_all[v].append(r.stats["time_s"])
                rays[v].append(r.stats["rays"].get("shadow", 0))
        print(f"{label} {w}x{h}, {args.method}, {args.spp} spp, {args.seeds} seeds "
              f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores):")
        for v in variants:
            print(f"  {v:18s} RMSE {np.mean(np.sqrt(mse[v])):.5f}  passes {np.mean(t_pass[v]):7.3f} s  "
                  f"render {np.mean(t_all[v]):7.3f} s  passes' rays {np.mean(rays[v]):,.0f}")
        a = variants[0]
        for v in variants[1:]:
            eq = mse_ratio(mse[v], mse[a])
            et = mse_ratio(np.multiply(mse[v], t_pass[v]), np.multiply(mse[a], t_pass[a]))
            print(f"  {v} / {a}: MSE at equal samples {eq}, at equal passes' time {et}, "
                  f"passes' time {np.mean(t_pass[v]) / np.mean(t_pass[a]):.3f}")
    return 0


def test_smoke(capsys):
    smoke(main, ["cornell-box", "--res", "16x12", "--spp", "2", "--seeds", "2", "--method", "ic"], capsys,
          "RMSE", "mixture / techniques: MSE at equal samples", "at equal passes' time")


if __name__ == "__main__":
    sys.exit(main())

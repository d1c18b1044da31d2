#!/usr/bin/env python
"""Float32 device kernels against their float64 numpy twins, stage by stage, on a real scene.

    python scripts/precision_study.py [SCENE] [--res 64x64] [--vpls 2048] [--cache-points 128]

Per stage it prints the largest and the typical (median) relative difference:

* contributions: ``contrib_lum`` against ``contrib_lum_np`` (relative to each entry's
  magnitude with both cosines set to one, the scale of float32 rounding);
* visible sums (the reference image): ``contrib_visible_sum`` against its twin, same
  visibility, and the final reference image's RMSE relative to its mean;
* CDFs: ``build_cdfs`` on the real importance-caching table against float64 cumsums
  (CDF error in float32 ulps, pdf relative error);
* interpolation weights: ``clarberg_weights`` against its twin (absolute);
* sampling: ``sample_vpls`` against its twin on a subset of receivers (the share of
  identical draws and the relative difference of the estimates).

The fixes chosen where float32 lost accuracy are written in the kernels' comments
(double accumulation of visible sums and CDF prefix sums; atan2 for normal angles and
sin^2 / (1 + |cos|) for 1 - |cos| in the Clarberg weights).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import aic_cl
from aic_cl.cache.weights import clarberg_weights, clarberg_weights_np
from aic_cl.cdf import build_cdfs
from aic_cl.contrib import LUMINANCE, contrib_lum, contrib_lum_np, contrib_visible_sum, contrib_visible_sum_np
from aic_cl.methods import get_method
from aic_cl.frame import prepare_frame
from aic_cl.sample import DeviceMixture, DeviceReceivers, sample_vpls, sample_vpls_np
from aic_cl.settings import RenderSettings


def rel(a, b, scale):
    d = np.abs(np.asarray(a, np.float64) - b) / np.maximum(scale, 1e-300)
    return float(d.max()), float(np.median(d))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default=None)
    ap.add_argument("--res", default="64x64")
    ap.add_argument("--vpls", type=int, default=2048)
    ap.add_argument("--cache-points", type=int, default=128)
    args = ap.parse_args(argv)
    w, h = (int(x) for x in args.res.lower().split("x"))
    scene = aic_cl.load_scene(args.scene or aic_cl.bundled_scene())
    settings = RenderSettings(width=w, height=h, vpls=args.vpls, cache_points=args.cache_points, spp=4)
    job = prepare_frame(scene, settings)
    q, rec, vpls, clamp = job.queue, job.receivers, job.vpls, job.clamp
    print(f"scene {scene.path}: {w}x{h}, {len(vpls)} VPLs, clamp {clamp.mode} {clamp.value:.4g}\n")
    print(f"{'stage':<28} {'max rel. diff':>14} {'median':>12}")

    # contributions, on a tile of receivers
    tile = rec.take(slice(0, min(len(rec), max(1, (1 << 20) // len(vpls)))))
    lum = contrib_lum(q, tile, job.device_vpls)
    lum64 = contrib_lum_np(tile, vpls, clamp)
    d = vpls.position[None].astype(np.float64) - tile.position[:, None]
    r2 = (d * d).sum(-1)
    floor2 = clamp.value**2 if clamp.mode == "rmin" else np.finfo(np.float32).tiny
    mag = np.einsum("jc,ic,c->ij", vpls.weight.astype(np.float64), tile.brdf.astype(np.float64), LUMINANCE) \
        / np.maximum(r2, floor2)  # |C_ij| with both cosines 1: the scale of float32 rounding
    mx, md = rel(lum, lum64, mag)
    print(f"{'contributions (lum)':<28} {mx:>14.3e} {md:>12.3e}")

    # visible sums with the real visibility, traced as the renderer traces it
    vis = job.visibility(tile, lum)
    s32 = contrib_visible_sum(q, tile, job.device_vpls, vis)
    s64 = contrib_visible_sum_np(tile, vpls, clamp, vis)
    mx, md = rel(s32, s64, np.abs(s64))
    print(f"{'visible sums (pixels)':<28} {mx:>14.3e} {md:>12.3e}")
    ref = aic_cl.render(scene, settings=settings.replace(spp=None))
    print(f"{'  reference image RMSE/mean':<28} {np.sqrt(np.mean((s32 - s64) ** 2)) / s64.mean():>14.3e}"
          f"   (tile of {len(tile)} pixels; image mean {ref.image.mean():.4g})")

    # CDFs of the real ic table
    meth = get_method("ic")
    cache = meth.cache(job)
    mix = cache.mixture
    pdf, cdf, mass, flags = mix.table.get()
    w64 = pdf.astype(np.float64) * mass[:, None]  # the table's weights, up to the pdf's rounding
    ok = flags == 0
    c64 = np.cumsum(w64[ok], axis=1) / np.where(mass[ok] > 0, mass[ok], 1)[:, None]
    ulp = np.abs(cdf[ok].astype(np.float64) - c64) / np.spacing(np.maximum(c64, 1e-38).astype(np.float32))
    print(f"{'CDF (float32 ulps)':<28} {ulp.max():>14.3g} {np.median(ulp):>12.3g}   ({ok.sum()} rows of {cdf.shape[1]})")
    t2 = build_cdfs(q, w64.astype(np.float32))
    p2 = t2.get()[0]
    mx, md = rel(p2[ok], w64[ok] / mass[ok][:, None], np.abs(w64[ok] / mass[ok][:, None]) + 1e-300)
    print(f"{'pdf':<28} {mx:>14.3e} {md:>12.3e}")

    # interpolation weights on the real records
    recs = cache.records.receivers
    d_max = 2.0 * float(np.median(cache.records.radius))
    wk = clarberg_weights(q, rec, recs, mix.rec, d_max)
    wk64 = clarberg_weights_np(rec, recs, np.where(mix.rec < len(recs), mix.rec, -1), d_max)
    print(f"{'Clarberg weights (abs)':<28} {np.abs(wk - wk64).max():>14.3e} {np.median(np.abs(wk - wk64)):>12.3e}")

    # sampling on a subset of receivers
    dr, dm = DeviceReceivers(q, rec), DeviceMixture(q, mix)
    cnt = min(200, len(rec))
    j32, e32 = sample_vpls(q, dr, job.device_vpls, dm, 0, cnt, 4, 0, 1)
    j64, e64 = sample_vpls_np(rec, vpls, mix, cdf, clamp, 0, cnt, 4, 0, 1)
    same = j32 == j64
    mx, md = rel(e32[same], e64[same], np.abs(e64[same]) + 1e-300)
    print(f"{'sampling: same draws':<28} {same.mean():>14.4%}")
    print(f"{'sampling: estimates':<28} {mx:>14.3e} {md:>12.3e}")
    job.tracer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

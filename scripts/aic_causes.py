#!/usr/bin/env python
"""Why a cache method loses or wins against ic, per pixel and without sampling noise.

    python scripts/aic_causes.py SCENE [--width W --height H] [--vpls N] [--cache-points C]
        [--seeds 8] [--methods ic,aic,aic-insert-only,aic-weights-only] [--spp 16] [--out DIR]

For each method and seed the cache is built as a render builds it, and the variance of the
one-sample estimator at every receiver is computed **exactly** from the luminance
contributions ``F_ij`` (with visibility) of every VPL at every receiver and the pdf ``p_ij``
the sampler draws with (the CDF steps of the receiver's rows, mixed with its weights):

    V_i = sum_j F_ij^2 / p_ij - (sum_j F_ij)^2

so that a 16-spp image's expected luminance MSE at pixel i is ``V_i / 16``, free of the
pixel-sampling noise that makes 8 rendered seeds undecided (only cache placement varies
between seeds).  Per method the report gives the mean expected MSE over seeds with its
bootstrap ratio to ic (``aic_cl.protocol.mse_ratio``), the share of the expected squared
error in the worst 0.1 % of pixels, the largest possible sample weight ``F_ij / (p_ij L_i)``
(the spike a rare draw makes), where the cache points go (initial, inserted; pixels served),
and whether the receivers where aic loses are served by inserted cache points; ``--out``
writes the per-pixel maps (``.npy``: each method's mean V over seeds; aic minus ic).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(HERE, "scripts"))


def receiver_contributions(frame) -> np.ndarray:
    """(n, m) float32: every VPL's luminance contribution with visibility at every receiver."""
    from aic_cl.cache import cache_point_contributions
    return cache_point_contributions(frame, frame.receivers)[0]


def mixture_pdf(mix, steps: np.ndarray, rows: slice) -> np.ndarray:
    """(len(rows), m) float64: the pdf with which the mixture sampler (one technique) draws
    each VPL at receivers ``rows``: weights renormalised over rows of mass, as the kernel."""
    flags = np.asarray(mix.table.flags)
    rec = mix.rec[rows]
    ok = (rec >= 0) & (flags[np.maximum(rec, 0)] == 0)
    w = np.where(ok, mix.weight[rows].astype(np.float64), 0.0)
    w /= np.where(w.sum(axis=1, keepdims=True) > 0, w.sum(axis=1, keepdims=True), 1.0)
    p = np.zeros((len(rec), steps.shape[1]))
    for k in range(rec.shape[1]):
        p += w[:, k, None] * steps[np.maximum(rec[:, k], 0)]
    return p


def exact_variance(mix, F: np.ndarray, chunk: int = 512):
    """Per receiver: ``(V, L, peak)`` of the one-sample luminance estimator of ``mix``
    (mixture sampler): variance, mean (= the reference's luminance) and the largest sample
    weight ``F / (p L)``.  A VPL with ``F > 0`` and ``p = 0`` would be bias: counted in
    ``undrawable`` (must be 0)."""
    if mix.techniques != 1:
        raise SystemExit("aic_causes: the exact variance is written for the mixture sampler (the default)")
    from aic_cl.cdf_table import cdf_steps_np
    _, cdf, _, _ = mix.table.get()
    steps = cdf_steps_np(cdf).astype(np.float64)
    n = len(F)
    V, L, peak = np.zeros(n), np.zeros(n), np.zeros(n)
    undrawable = 0
    for s in range(0, n, chunk):
        sl = slice(s, min(s + chunk, n))
        f = F[sl].astype(np.float64)
        p = mixture_pdf(mix, steps, sl)
        bad = (f > 0) & (p <= 0)
        undrawable += int(bad.sum())
        q = np.where(p > 0, f / np.where(p > 0, p, 1.0), 0.0)
        L[sl] = f.sum(axis=1)
        V[sl] = (f * q).sum(axis=1) - L[sl] ** 2
        peak[sl] = np.where(L[sl] > 0, q.max(axis=1) / np.where(L[sl] > 0, L[sl], 1.0), 0.0)
    return np.maximum(V, 0.0), L, peak, undrawable


def served(mix, count: int) -> np.ndarray:
    """(count,) the interpolation weight each cache point carries, summed over receivers."""
    w = mix.weight.astype(np.float64)
    w = w / np.where(w.sum(axis=1, keepdims=True) > 0, w.sum(axis=1, keepdims=True), 1.0)
    out = np.zeros(count + 1)
    np.add.at(out, np.where(mix.rec >= 0, mix.rec, count).reshape(-1), w.reshape(-1))
    return out[:count]


def figure(path: str, diffs: dict, pixel: np.ndarray, w: int, h: int, spp: int, title: str) -> None:
    """Each map of ``diffs`` (per receiver) as an image, blue where the method wins against ic,
    red where it loses, on one symmetric scale (the 99.5th percentile of |difference|)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    imgs = {}
    for m, d in diffs.items():
        img = np.zeros(h * w)
        np.add.at(img, pixel, d / spp)
        imgs[m] = img.reshape(h, w)
    vmax = max(float(np.percentile(np.abs(np.concatenate([i.ravel() for i in imgs.values()])), 99.5)), 1e-30)
    fig, axes = plt.subplots(1, len(imgs), figsize=(3.2 * len(imgs), 2.9), squeeze=False)
    for ax, (m, img) in zip(axes[0], imgs.items()):
        im = ax.imshow(img, cmap="RdBu_r", vmin=-vmax, vmax=vmax)
        ax.set_title(f"{m} minus ic", fontsize=9)
        ax.axis("off")
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label=f"expected MSE at {spp} spp (luminance)")
    fig.suptitle(f"{title}: per-pixel expected MSE difference (blue: the method wins)", fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=120)
    ap.add_argument("--vpls", type=int)
    ap.add_argument("--cache-points", type=int, default=64)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--spp", type=int, default=16, help="the expected MSE is reported at this sample count")
    ap.add_argument("--methods", default="ic,aic,aic-insert-only,aic-weights-only")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a RenderSettings field for every method (e.g. neighbours=5)")
    ap.add_argument("--out", help="folder for the per-pixel maps (.npy)")
    ap.add_argument("--figure", help="a PNG of the difference maps (each method's expected MSE minus ic's)")
    ap.add_argument("--contributions", help="an .npy file keeping the (receivers, VPLs) contributions between runs "
                    "(written when absent; the same scene, size and VPL count are the caller's to keep)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    import aic_cl
    from aic_cl.frame import prepare_frame
    from aic_cl.methods import get_method
    from aic_cl.protocol import mse_ratio
    from aic_cl.settings import RenderSettings
    from sweep_aic import scene_file

    extra = {}
    for kv in args.set:
        k, _, v = kv.partition("=")
        extra[k] = type(getattr(RenderSettings(), k))(v) if getattr(RenderSettings(), k) is not None else float(v)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    scene = aic_cl.load_scene(scene_file(args.scene), resx=args.width, resy=args.height)
    base = {k: v for k, v in dict(width=args.width, height=args.height, vpls=args.vpls,
                                  cache_points=args.cache_points).items() if v is not None}
    settings = RenderSettings(quiet=True, **base, **extra)
    frame = prepare_frame(scene, settings)
    t0 = time.perf_counter()
    if args.contributions and os.path.exists(args.contributions):
        F = np.load(args.contributions, mmap_mode="r")
        if F.shape != (len(frame.receivers), len(frame.vpls)):
            raise SystemExit(f"aic_causes: {args.contributions} holds {F.shape}, not this frame's contributions")
    else:
        F = receiver_contributions(frame)
        if args.contributions:
            np.save(args.contributions, F)
    print(f"# {args.scene}: {len(frame.receivers)} receivers x {F.shape[1]} VPLs, contributions in "
          f"{time.perf_counter() - t0:.1f} s; expected luminance MSE at {args.spp} spp, {args.seeds} seeds", flush=True)
    res = {}
    for m in methods:
        meth = get_method(m)
        per = []
        for seed in range(args.seeds):
            frame.settings = frame.settings.replace(seed=seed)
            cache = meth.cache(frame)
            V, L, peak, bad = exact_variance(cache.mixture, F)
            cp = cache.cache_points
            sv = served(cache.mixture, len(cp)) if cp is not None else np.zeros(0)
            per.append(dict(V=V, L=L, peak=peak, bad=bad, cp=cp, served=sv, rec=cache.mixture.rec,
                            stats=cache.stats))
        res[m] = per
    frame.close()
    n = len(F)
    k = max(1, int(np.ceil(1e-3 * n)))
    mse = {m: [float(r["V"].mean() / args.spp) for r in per] for m, per in res.items()}
    Vmean = {m: np.mean([r["V"] for r in per], axis=0) for m, per in res.items()}
    print("\n| method | expected MSE (luminance) | ratio to ic [95 %] | tail 0.1 % | largest weight (median seed) "
          "| undrawable | initial / inserted | weight served by inserted |")
    print("|---|---|---|---|---|---|---|---|")
    for m, per in res.items():
        r = mse_ratio(mse[m], mse.get("ic", mse[m]))
        tail = np.mean([np.sort(x["V"])[-k:].sum() / max(x["V"].sum(), 1e-300) for x in per])
        peaks = np.median([x["peak"].max() for x in per])
        bad = sum(x["bad"] for x in per)
        ins = [(int((~x["cp"].inserted).sum()), int(x["cp"].inserted.sum())) if x["cp"] is not None else (0, 0)
               for x in per]
        share = np.mean([x["served"][x["cp"].inserted].sum() / max(x["served"].sum(), 1e-300)
                         for x in per if x["cp"] is not None]) if per[0]["cp"] is not None else 0.0
        print(f"| {m} | {np.mean(mse[m]):.4g} | {r} | {tail:.2f} | {peaks:.3g} | {bad} | "
              f"{np.mean([a for a, _ in ins]):.0f} / {np.mean([b for _, b in ins]):.0f} | {share:.2f} |")
    if "ic" in res:
        for m in res:
            if m == "ic":
                continue
            d = Vmean[m] - Vmean["ic"]
            lose = d > 0
            order = np.argsort(-d)
            top = order[: max(1, n // 100)]
            print(f"\n{m} minus ic, per-pixel expected variance (mean over seeds): loses at {lose.mean():.2%} of "
                  f"receivers, carrying {d[lose].sum() / max(Vmean['ic'].sum(), 1e-300):.3f} of ic's total; "
                  f"wins {-d[~lose].sum() / max(Vmean['ic'].sum(), 1e-300):.3f}; net {d.sum() / Vmean['ic'].sum():+.3f}")
            print(f"  the worst 1 % of receivers carry {d[top].sum() / max(Vmean['ic'].sum(), 1e-300):.3f} of ic's "
                  f"total; their mean relative variance V/L^2 {m} "
                  f"{np.mean(Vmean[m][top] / np.maximum(res[m][0]['L'][top], 1e-30) ** 2):.3g} against ic "
                  f"{np.mean(Vmean['ic'][top] / np.maximum(res['ic'][0]['L'][top], 1e-30) ** 2):.3g}")
            if res[m][0]["cp"] is not None:
                # are the losing receivers served by inserted cache points?
                fr = []
                for x in res[m]:
                    ins = np.append(x["cp"].inserted, False)
                    r0 = np.where(x["rec"] >= 0, x["rec"], len(x["cp"]))[top]
                    fr.append(ins[r0].any(axis=1).mean())
                all_ = []
                for x in res[m]:
                    ins = np.append(x["cp"].inserted, False)
                    r0 = np.where(x["rec"] >= 0, x["rec"], len(x["cp"]))
                    all_.append(ins[r0].any(axis=1).mean())
                print(f"  share of those receivers with an inserted cache point among their M: {np.mean(fr):.2f} "
                      f"(all receivers: {np.mean(all_):.2f})")
    if args.figure and "ic" in res and len(res) > 1:
        figure(args.figure, {m: Vmean[m] - Vmean["ic"] for m in res if m != "ic"}, frame.receivers.pixel,
               args.width, args.height, args.spp, args.scene)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        h, w = args.height, args.width
        pix = None
        for m in res:
            img = np.zeros(h * w)
            np.add.at(img, frame.receivers.pixel, Vmean[m] / args.spp)
            np.save(os.path.join(args.out, f"{m}_mse.npy"), img.reshape(h, w))
            if pix is None:
                pix = frame.receivers.pixel
        if "ic" in res:
            for m in res:
                if m != "ic":
                    np.save(os.path.join(args.out, f"{m}_minus_ic.npy"),
                            np.load(os.path.join(args.out, f"{m}_mse.npy")) - np.load(os.path.join(args.out, "ic_mse.npy")))
    return 0


if __name__ == "__main__":
    sys.exit(main())

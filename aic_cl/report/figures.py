"""The report's pictures and plots: each method's image and its false-colour error map, the
close-ups beside the reference (regions chosen where the methods differ most), RMSE against
wall time, and RMSE against each accuracy knob.  Matplotlib through its object API (no
pyplot, no global backend); every file written under a temporary name, then renamed."""

from __future__ import annotations

import os

import numpy as np

from ..film import atomic_path
from ..metrics import error_map
from .plan import Plan


def _choose_crops(maps: dict, n: int, width: int, height: int) -> list[tuple]:
    """``n`` non-overlapping square regions where the methods' mean errors differ most
    (max minus min over methods of the window's mean per-pixel RMSE; with one method,
    where its error is largest).  Windows of a fifth of the shorter side (at least 4 px)."""
    stack = np.stack([maps[m] for m in maps])  # (M, H, W)
    side = max(4, min(width, height) // 5)
    side = min(side, width, height)
    integ = np.zeros((stack.shape[0], height + 1, width + 1))
    integ[:, 1:, 1:] = stack.cumsum(1).cumsum(2)
    step = max(1, side // 4)
    ys = list(range(0, height - side + 1, step))
    xs = list(range(0, width - side + 1, step))
    if ys[-1] != height - side:
        ys.append(height - side)
    if xs[-1] != width - side:
        xs.append(width - side)
    cand = []
    for y in ys:
        for x in xs:
            means = (integ[:, y + side, x + side] - integ[:, y, x + side] - integ[:, y + side, x] + integ[:, y, x]) \
                / (side * side)
            score = float(means.max() - means.min()) if len(means) > 1 else float(means[0])
            cand.append((score, y, x))
    cand.sort(key=lambda t: (-t[0], t[1], t[2]))
    chosen = []
    for score, y, x in cand:
        if all(x + side <= cx or cx + cw <= x or y + side <= cy or cy + ch <= y for cx, cy, cw, ch in chosen):
            chosen.append((x, y, side, side))
            if len(chosen) == n:
                break
    return chosen


def _pictures(plan: Plan, ref: np.ndarray, kept: dict, mean_rmse: dict) -> dict:
    from ..film import (BOX_COLOURS, crop, outline_boxes, srgb_encode, write_crop_sheet, write_error_image, write_image,
                       write_srgb_png)

    c, res = plan.config, plan.resolved
    maps = {m: error_map(np.stack(kept[m]), ref) for m in plan.methods}
    allv = np.concatenate([v.ravel() for v in maps.values()])
    vmax = float(np.percentile(allv, 99)) if allv.size else 0.0
    if not vmax > 0:
        vmax = float(allv.max()) if allv.size and allv.max() > 0 else 1.0
    write_image(os.path.join(plan.out, "reference.png"), ref)
    info = {"budget": plan.crop_budget, "error_scale_max": vmax, "error_scale": "per-pixel RMSE over channels and seeds, "
            "0 to the 99th percentile of every method's map", "reference": "reference.png", "methods": {}}
    if plan.ground_truth is not None:
        write_image(os.path.join(plan.out, "ground_truth.png"), plan.ground_truth)
        info["ground_truth"] = "ground_truth.png"
    for m in plan.methods:
        img_name, err_name = f"image_{m}.png", f"error_{m}.png"
        write_image(os.path.join(plan.out, img_name), kept[m][0])
        e = maps[m]
        write_error_image(os.path.join(plan.out, err_name), e, vmax,
                          title=f"{m}, {plan.crop_budget:g} s: RMSE {mean_rmse[m]:.4g}")
        info["methods"][m] = {"image": img_name, "error": err_name, "mean_pixel_rmse": float(e.mean()),
                              "max_pixel_rmse": float(e.max())}
    boxes = list(c.crops) if c.crops else _choose_crops(maps, c.n_crops, res.width, res.height)
    info["crops_chosen"] = "given (--crops)" if c.crops else "where the methods' mean errors differ most"
    info["crops"] = []
    for i, (x, y, w, h) in enumerate(boxes):
        reg = {"box": [x, y, w, h], "colour": ["red", "blue", "green", "yellow", "purple"][i % 5],
               "mean_pixel_rmse": {m: float(maps[m][y:y + h, x:x + w].mean()) for m in plan.methods}}
        info["crops"].append(reg)
    ref_srgb = srgb_encode(ref)
    thick = max(1, min(res.width, res.height) // 200)
    write_srgb_png(os.path.join(plan.out, "overview.png"), outline_boxes(ref_srgb, boxes, BOX_COLOURS, thick))
    info["overview"] = "overview.png"
    if boxes:
        cols = ["reference"] + list(plan.methods)
        rows = []
        for i, box in enumerate(boxes):
            tiles = [crop(ref_srgb, box)] + [crop(srgb_encode(kept[m][0]), box) for m in plan.methods]
            rows.append((f"{info['crops'][i]['colour']} {box[0]},{box[1]} {box[2]}x{box[3]}", tiles))
        write_crop_sheet(os.path.join(plan.out, "crops.png"), cols, rows)
        info["crop_sheet"] = "crops.png"
    return info


def _plot_accuracy_time(plan: Plan, results: dict, path: str):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.6), dpi=120)
    ax = fig.add_subplot()
    colours = {}
    for i, m in enumerate(plan.methods):
        rows = results["summary"][m]
        t = np.array([r["time_s"]["mean"] for r in rows])
        e = np.array([r["rmse"]["mean"] for r in rows])
        sd = np.array([r["rmse"]["std"] for r in rows])
        lo, hi = np.array([r["rmse"]["min"] for r in rows]), np.array([r["rmse"]["max"] for r in rows])
        line = ax.errorbar(t, e, yerr=np.vstack([np.minimum(sd, e * 0.999), sd]), marker="o", ms=4, capsize=3,
                           label=m, lw=1.5)
        col = line[0].get_color()
        colours[m] = col
        ax.fill_between(t, lo, hi, color=col, alpha=0.15, lw=0)
        pts = [(r["time_s"], r["rmse"]) for r in results["runs"] if r["method"] == m]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=6, color=col, alpha=0.5, lw=0)
        if results["ground_truth"] is not None:
            eg = np.array([r["rmse_gt"]["mean"] for r in rows])
            ax.plot(t, eg, ls="--", color=col, lw=1, label=f"{m} vs ground truth")
    if results["ground_truth"] is not None:
        ax.axhline(results["ground_truth"]["reference_rmse"], color="k", ls=":", lw=1,
                   label="reference vs ground truth (bias)")
    # a t^-1/2 guide through the baseline's first point
    rows = results["summary"][plan.baseline]
    t0, e0 = rows[0]["time_s"]["mean"], rows[0]["rmse"]["mean"]
    if t0 > 0 and e0 > 0:
        tt = np.array([t0, rows[-1]["time_s"]["mean"]])
        if tt[1] > tt[0]:
            ax.plot(tt, e0 * (tt / t0) ** -0.5, color="0.6", lw=0.8, ls="-.", label=r"$\propto t^{-1/2}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per image (s, cache generation included)")
    ax.set_ylabel("RMSE against the reference")
    ax.set_title(f"{plan.scene_name}: {plan.resolved.width}x{plan.resolved.height}, "
                 f"{results['statistics']['vpls']} VPLs, {len(results['settings']['seeds'])} seeds", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def _plot_knob(plan: Plan, knob: dict, name: str, path: str):
    from matplotlib.figure import Figure

    two = name == "spp"
    fig = Figure(figsize=(6.4 * (1.6 if two else 1), 4.4), dpi=120)
    axes = fig.subplots(1, 2) if two else [fig.add_subplot()]
    for m in knob["methods"]:
        rows = knob["rows"][m]
        v = np.array([r["value"] for r in rows], np.float64)
        e = np.array([r["rmse"]["mean"] for r in rows])
        sd = np.array([r["rmse"]["std"] for r in rows])
        axes[0].errorbar(v, e, yerr=np.vstack([np.minimum(sd, e * 0.999), sd]), marker="o", ms=4, capsize=3, label=m)
        if two:
            axes[1].plot([r["time_s"]["mean"] for r in rows], e, marker="o", ms=4, label=m)
            for r in rows:
                axes[1].annotate(f"{int(r['value'])}", (r["time_s"]["mean"], r["rmse"]["mean"]), fontsize=7,
                                 textcoords="offset points", xytext=(3, 3))
    ax = axes[0]
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel(knob["label"])
    ax.set_ylabel("RMSE against the reference")
    where = "" if name == "spp" else f" at {plan.sweep_budget:g} s"
    ax.set_title(f"{plan.scene_name}: RMSE against {knob['label']}{where}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if two:
        axes[1].set_xscale("log")
        axes[1].set_yscale("log")
        axes[1].set_xlabel("wall time per image (s)")
        axes[1].set_ylabel("RMSE against the reference")
        axes[1].set_title("the same runs against their time (labels: spp)", fontsize=10)
        axes[1].grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")

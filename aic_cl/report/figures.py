"""The report's pictures and plots: each method's image and its false-colour error map, the
close-ups beside the reference (regions chosen where the methods differ most), RMSE against
wall time, and RMSE against each accuracy knob.  Matplotlib through its object API (no
pyplot, no global backend); every file written under a temporary name, then renamed."""

from __future__ import annotations

import os

import numpy as np

from ..film import atomic_path, srgb_encode, write_image, write_srgb_png
from ..metrics import error_map
from ..protocol import mse_difference
from .plan import Plan

__all__ = ["crop", "upscale_nearest", "outline_boxes", "false_colour", "write_error_image", "write_crop_sheet",
           "ERROR_COLOURMAP", "BOX_COLOURS"]

#: colour map of the false-colour error images (perceptually uniform: dark = small error)
ERROR_COLOURMAP = "inferno"
#: outline colours of close-up regions, in order (sRGB): red, blue, then more
BOX_COLOURS = ((0.9, 0.1, 0.1), (0.15, 0.35, 1.0), (0.1, 0.8, 0.2), (1.0, 0.8, 0.1), (0.8, 0.2, 0.9))


def crop(image: np.ndarray, box) -> np.ndarray:
    """The region ``box = (x, y, w, h)`` (pixels, x to the right, y down from the top-left
    corner) of an (H, W, ...) image; a ``ValueError`` when it leaves the image or is empty."""
    x, y, w, h = (int(v) for v in box)
    ih, iw = np.asarray(image).shape[:2]
    if w < 1 or h < 1 or x < 0 or y < 0 or x + w > iw or y + h > ih:
        raise ValueError(f"crop {x},{y},{w},{h} does not lie inside the {iw}x{ih} image")
    return np.asarray(image)[y:y + h, x:x + w]


def upscale_nearest(image: np.ndarray, factor: int) -> np.ndarray:
    """Each pixel repeated ``factor`` x ``factor`` times (close-ups stay sharp)."""
    f = max(1, int(factor))
    return np.repeat(np.repeat(np.asarray(image), f, axis=0), f, axis=1)


def outline_boxes(srgb: np.ndarray, boxes, colours=BOX_COLOURS, thickness: int = 1) -> np.ndarray:
    """A copy of the sRGB picture (H, W, 3) with each ``(x, y, w, h)`` box outlined, the
    i-th in ``colours[i % len(colours)]`` (as the paper's figs. 4-6 mark their close-ups)."""
    pic = np.array(srgb, np.float64, copy=True)
    ih, iw = pic.shape[:2]
    t = max(1, int(thickness))
    for i, (x, y, w, h) in enumerate(boxes):
        c = colours[i % len(colours)]
        x0, y0 = max(0, int(x) - t), max(0, int(y) - t)
        x1, y1 = min(iw, int(x) + int(w) + t), min(ih, int(y) + int(h) + t)
        pic[y0:min(y0 + t, y1), x0:x1] = c
        pic[max(y1 - t, y0):y1, x0:x1] = c
        pic[y0:y1, x0:min(x0 + t, x1)] = c
        pic[y0:y1, max(x1 - t, x0):x1] = c
    return pic


def false_colour(values: np.ndarray, vmax: float, cmap: str = ERROR_COLOURMAP) -> np.ndarray:
    """(H, W) values -> (H, W, 3) sRGB colours in [0, 1] on the scale [0, vmax] (clipped)."""
    from matplotlib import colormaps

    v = np.nan_to_num(np.asarray(values, np.float64), nan=0.0, posinf=vmax, neginf=0.0)
    scale = vmax if vmax > 0 else 1.0
    return np.asarray(colormaps[cmap](np.clip(v / scale, 0.0, 1.0)))[..., :3]


def _save_figure(fig, path: str) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=os.path.splitext(path)[1].lstrip(".").lower() or "png")


def _figure(width_in: float, height_in: float, dpi: float):
    from matplotlib.figure import Figure  # the object API: no pyplot, no global backend (Agg)

    return Figure(figsize=(width_in, height_in), dpi=dpi)


def write_error_image(path: str, values: np.ndarray, vmax: float, title: str | None = None,
                      label: str = "per-pixel RMSE", cmap: str = ERROR_COLOURMAP, vmin: float = 0.0) -> None:
    """A false-colour picture of the (H, W) ``values`` with a colour bar (the paper's
    figs. 7-9), on the fixed scale [vmin, vmax] so that pictures of several methods compare;
    values beyond it show in the end colours.  PNG, written under a temporary name."""
    v = np.asarray(values, np.float64)
    h, w = v.shape
    img_w = 4.0
    img_h = img_w * h / w
    dpi = max(100.0, w / img_w)  # at least one figure pixel per image pixel
    fig = _figure(img_w + 1.3, img_h + (0.45 if title else 0.15), dpi)
    ax = fig.add_axes((0.02, 0.02, img_w / (img_w + 1.3) - 0.02, img_h / (img_h + (0.45 if title else 0.15))))
    im = ax.imshow(v, cmap=cmap, vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1.0, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=10)
    cax = fig.add_axes((img_w / (img_w + 1.3) + 0.02, 0.06, 0.04, 0.86 * img_h / (img_h + (0.45 if title else 0.15))))
    bar = fig.colorbar(im, cax=cax, extend="max" if vmin == 0 else "both")
    bar.set_label(label, fontsize=8)
    bar.ax.tick_params(labelsize=7)
    _save_figure(fig, path)


def write_crop_sheet(path: str, columns: list[str], rows: list[tuple[str, list[np.ndarray]]],
                     row_colours=BOX_COLOURS) -> None:
    """Close-ups side by side: one row per region (``(label, [sRGB tile per column])``),
    one column per image (``columns``: their titles, e.g. the reference then each method).
    Each row's label is drawn in the colour that outlines its region on the overview."""
    n_rows, n_cols = len(rows), len(columns)
    if n_rows == 0 or n_cols == 0:
        raise ValueError("write_crop_sheet needs at least one row and one column")
    cell = 2.0
    fig = _figure(cell * n_cols + 0.4, cell * n_rows + 0.35, 150)
    for r, (label, tiles) in enumerate(rows):
        if len(tiles) != n_cols:
            raise ValueError(f"crop row {label!r} has {len(tiles)} tiles for {n_cols} columns")
        for c, tile in enumerate(tiles):
            ax = fig.add_axes(((0.4 + c * cell + 0.05) / (cell * n_cols + 0.4),
                               (cell * (n_rows - 1 - r) + 0.05) / (cell * n_rows + 0.35),
                               (cell - 0.1) / (cell * n_cols + 0.4), (cell - 0.1) / (cell * n_rows + 0.35)))
            ax.imshow(np.clip(tile, 0, 1), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            colour = row_colours[r % len(row_colours)]
            for side in ax.spines.values():
                side.set_edgecolor(colour)
                side.set_linewidth(1.5)
            if r == 0:
                ax.set_title(columns[c], fontsize=9)
        fig.text(0.2 / (cell * n_cols + 0.4), (cell * (n_rows - 0.5 - r)) / (cell * n_rows + 0.35), label,
                 rotation=90, ha="center", va="center", fontsize=8, color=row_colours[r % len(row_colours)])
    _save_figure(fig, path)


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
    info["differences"] = {}
    base = plan.baseline
    for m in plan.methods:
        if m == base or not kept.get(base):
            continue
        d = mse_difference(kept[m], kept[base], ref)
        lim = float(np.percentile(np.abs(d), 99)) if d.size else 0.0
        lim = lim if lim > 0 else (float(np.abs(d).max()) if d.size and np.abs(d).max() > 0 else 1.0)
        name = f"difference_{m}.png"
        write_error_image(os.path.join(plan.out, name), d, lim, vmin=-lim, cmap="RdBu_r",
                          label=f"MSE {m} - MSE {base}",
                          title=f"{m} - {base}, {plan.crop_budget:g} s, {len(kept[m])} seeds: blue where {m} wins")
        info["differences"][m] = {"image": name, "scale": lim, "wins": float(np.mean(d < 0)),
                                  "losses": float(np.mean(d > 0))}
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
    fig = _figure(6.4, 4.6, 120)
    ax = fig.add_subplot()
    colours = {}
    for i, m in enumerate(plan.methods):
        rows = results["summary"][m]
        t = np.array([r["time_s"]["mean"] for r in rows])
        e = np.array([r["rmse"]["mean"] for r in rows])
        sd = np.array([r["rmse"]["std"] for r in rows])
        band = np.array([r["rmse_interval"] for r in rows], np.float64)  # 95 % interval of the mean over seeds
        lo, hi = band[:, 0], band[:, 1]
        line = ax.errorbar(t, e, yerr=np.vstack([np.minimum(sd, e * 0.999), sd]), marker="o", ms=4, capsize=3,
                           label=m, lw=1.5)
        col = line[0].get_color()
        colours[m] = col
        if np.isfinite(band).all():
            ax.fill_between(t, lo, hi, color=col, alpha=0.15, lw=0)
        pts = [(r["time_s"], r["rmse"]) for r in results["runs"] if r["method"] == m]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=6, color=col, alpha=0.5, lw=0)
        if results["ground_truth"] is not None:
            eg = np.array([r["rmse_gt"]["mean"] for r in rows])
            ax.plot(t, eg, ls="--", color=col, lw=1, label=f"{m} vs ground truth")
    if results["ground_truth"] is not None:
        ax.axhline(results["ground_truth"]["reference_rmse"], color="k", ls=":", lw=1,
                   label="reference vs ground truth (bias)")
    if results.get("mitsuba"):
        rows = results["mitsuba"]["summary"]
        t = np.array([r["time_s"]["mean"] for r in rows])
        e = np.array([r["rmse_gt"]["mean"] for r in rows])
        band = np.array([r["rmse_gt_interval"] for r in rows], np.float64)
        ax.plot(t, e, color="k", marker="s", ms=4, lw=1.2, ls="--",
                label=f"Mitsuba 3 path tracer vs ground truth ({results['mitsuba']['variant']})")
        if np.isfinite(band).all():
            ax.fill_between(t, band[:, 0], band[:, 1], color="k", alpha=0.1, lw=0)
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
    ax.set_ylabel("RMSE against the reference" if results["ground_truth"] is None
                  else "RMSE (solid: reference; dashed: ground truth)")
    ax.set_title(f"{plan.scene_name}: {plan.resolved.width}x{plan.resolved.height}, "
                 f"{results['statistics']['vpls']} VPLs, {len(results['settings']['seeds'])} seeds", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if results["ground_truth"] is None:
        ax.legend(fontsize=8)
    else:  # twice the curves: the legend goes beside the plot
        fig.set_size_inches(9.6, 4.6)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.tight_layout()
    _save_figure(fig, path)


def _plot_knob(plan: Plan, knob: dict, name: str, path: str):
    two = name == "spp"
    fig = _figure(6.4 * (1.6 if two else 1), 4.4, 120)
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
    _save_figure(fig, path)

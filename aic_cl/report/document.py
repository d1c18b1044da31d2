"""The report: ``report.md`` and ``report.html`` (one document, two renderings) and
``results.json``, written from the results of :mod:`aic_cl.report.run`; the plots first,
the reports last."""

from __future__ import annotations

import html
import json
import math
import os
import re

import numpy as np

from ..film import atomic_path
from ..metrics import RELMSE_EPS
from ..protocol import MIN_SEEDS
from ..stages import CACHE, STAGES
from .figures import _plot_accuracy_time, _plot_knob
from .plan import OVER_BUDGET, Plan, _same


def _g(x, digits=6) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


def _ci(c: dict) -> str:
    """A ratio with its interval, and **decided** where the interval excludes 1."""
    if not math.isfinite(c["lo"]):
        return _g(c["ratio"], 4)
    return f"{_g(c['ratio'], 4)} [{_g(c['lo'], 3)}, {_g(c['hi'], 3)}]" + (" **decided**" if c["decided"] else "")


def _pm(s: dict, digits=6) -> str:
    return f"{_g(s['mean'], digits)} ± {_g(s['std'], 2)}"


def _t(x) -> str:
    return "–" if x is None else f"{x:.3f}"


class _Doc:
    """Blocks written out as Markdown and as plain HTML with the same content."""

    def __init__(self):
        self.blocks = []

    def h(self, level, text):
        self.blocks.append(("h", level, text))

    def p(self, text):
        self.blocks.append(("p", text))

    def table(self, header, rows):
        self.blocks.append(("table", list(header), [list(r) for r in rows]))

    def images(self, items, width=None):
        """A row of pictures: ``[(path, caption), ...]``."""
        self.blocks.append(("images", list(items), width))

    def markdown(self) -> str:
        out = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("#" * b[1] + " " + b[2])
            elif b[0] == "p":
                out.append(b[1])
            elif b[0] == "table":
                out.append("| " + " | ".join(b[1]) + " |")
                out.append("|" + "|".join("---" for _ in b[1]) + "|")
                out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in b[2]]
            else:
                out.append("| " + " | ".join(cap for _, cap in b[1]) + " |")
                out.append("|" + "|".join("---" for _ in b[1]) + "|")
                out.append("| " + " | ".join(f"![{cap}]({path})" for path, cap in b[1]) + " |")
            out.append("")
        return "\n".join(out)

    @staticmethod
    def _inline(text):
        t = html.escape(str(text), quote=False)
        t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
        return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)

    def html(self, title) -> str:
        out = ["<!DOCTYPE html>", "<html><head><meta charset=\"utf-8\">", f"<title>{html.escape(title)}</title>",
               "<style>body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em}"
               "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 6px;"
               "text-align:right}th{background:#eee}td:first-child{text-align:left}"
               "img.pic{image-rendering:pixelated}figure{display:inline-block;margin:4px}</style>",
               "</head><body>"]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{self._inline(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{self._inline(b[1])}</p>")
            elif b[0] == "table":
                out.append("<table><tr>" + "".join(f"<th>{self._inline(c)}</th>" for c in b[1]) + "</tr>")
                out += ["<tr>" + "".join(f"<td>{self._inline(c)}</td>" for c in r) + "</tr>" for r in b[2]]
                out.append("</table>")
            else:
                w = f' width="{b[2]}"' if b[2] else ""
                out.append("<div>" + "".join(
                    f'<figure><img class="pic" src="{html.escape(path)}" alt="{html.escape(cap)}"{w}>'
                    f"<figcaption>{self._inline(cap)}</figcaption></figure>" for path, cap in b[1]) + "</div>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def _convergence(st: dict) -> str:
    """The settings' convergence options in words ("–" when none is on)."""
    parts = ["consistent (a new VPL set every pass)"] if st.get("consistent") else []
    comp = st.get("compensate") or {}
    if comp.get("levels"):
        parts.append(f"compensate {comp['levels']} ({comp['samples']} sample(s), {comp['vpls'] or 'all'} gather VPLs; "
                     f"the reference averages {comp['reference_passes']} passes)")
    imp = st.get("vpl_importance") or {}
    if imp.get("factor"):
        parts.append(f"vpl-importance {imp['factor']:g} in {imp['rounds']} round(s)")
    return ", ".join(parts) or "–"


def _write_report(plan: Plan, results: dict):
    c, st = plan.config, results["settings"]
    budgets, methods, base = plan.budgets, plan.methods, plan.baseline
    summ = results["summary"]
    bh = [f"{b:g} s" for b in budgets]
    d = _Doc()
    d.h(1, f"aic-compare: {plan.scene_name}")
    if c.command:
        d.p(f"Command: `{c.command}`")
    d.h(2, "Settings")
    ref = results["reference"]
    rows = [["scene", f"`{plan.scene_path}`"],
            ["scene parameters (--set)", ", ".join(f"{k}={v}" for k, v in results["scene"]["params"].items()) or "–"],
            ["resolution", f"{st['width']} x {st['height']}"],
            ["VPLs / VPL seed", f"{st['vpls']} / {st['vpl_seed']}"],
            ["cache points", str(st["cache_points"])],
            ["max_depth", str(results["scene"]["max_depth"])],
            ["geometry-term bound", f"{st['clamp']['mode']} {_g(st['clamp']['value'], 4)}"],
            ["sampler / MIS / delta / initial fraction",
             f"{st.get('sampler', 'techniques')} / {st['mis']} / {st['delta']:g} / {st['initial_fraction']:g}"],
            ["convergence options", _convergence(st)],
            ["methods", ", ".join(methods)],
            ["time budgets (s)", ", ".join(f"{b:g}" for b in budgets)],
            ["seeds", ", ".join(map(str, st["seeds"]))],
            ["baseline of the ratios", base],
            ["reference", f"`{ref['path']}` ({'read from the cache' if ref['cached'] else 'rendered now'}; "
                          f"rendered in {_g(ref['time_s'], 4)} s, {ref['rays']:,} rays)"],
            ["measured against", ref.get("measured_against", "the all-VPL reference")],
            ["ground truth", f"`{results['ground_truth']['path']}`" if results["ground_truth"] else "–"],
            ["device / threads", f"{st['device']} / {st['threads']}"],
            ["aic_cl", st["version"]],
            ["relMSE eps", _g(st["relmse_eps"])]]
    d.table(["setting", "value"], rows)
    d.h(2, "Statistics")
    s = results["statistics"]
    d.p("As the paper's Table 1: N_T triangles, N VPLs, N_c cache points.")
    d.table(["Scene", "N_T", "N", "N_c"], [[plan.scene_name, f"{s['triangles']:,}", f"{s['vpls']:,}",
                                            f"{s['cache_points']:,}"]])

    d.h(2, "Accuracy at equal time")
    d.p(f"Each method renders with a time budget (progressive passes until the wall time, cache generation "
        f"included, is spent), {len(st['seeds'])} seeds; mean ± standard deviation over the seeds.")
    d.h(3, "RMSE against the reference")
    d.table(["method"] + bh, [[m] + [_pm(r["rmse"]) for r in summ[m]] for m in methods])
    d.h(3, "Relative MSE against the reference")
    d.p(f"mean of (a - b)^2 / (b^2 + eps), eps = {_g(RELMSE_EPS)}")
    d.table(["method"] + bh, [[m] + [_pm(r["relmse"]) for r in summ[m]] for m in methods])
    if results["ground_truth"] is not None:
        g = results["ground_truth"]
        d.h(3, "RMSE against the ground truth")
        d.p(f"Against `{g['path']}`. The reference's own error is the bias of the VPL approximation and of the "
            f"geometry-term bound; a method's error against the reference is its noise.")
        mit = results.get("mitsuba")

        def mit_rows(key):
            return [[f"Mitsuba 3 path tracer ({mit['variant']})"] + [_pm(r[key]) for r in mit["summary"]]] if mit else []
        d.table(["method"] + bh, [[m] + [_pm(r["rmse_gt"]) for r in summ[m]] for m in methods]
                + [["reference (bias)"] + [_g(g["reference_rmse"])] * len(budgets)] + mit_rows("rmse_gt"))
        d.h(3, "Relative MSE against the ground truth")
        d.table(["method"] + bh, [[m] + [_pm(r["relmse_gt"]) for r in summ[m]] for m in methods]
                + [["reference (bias)"] + [_g(g["reference_relmse"])] * len(budgets)] + mit_rows("relmse_gt"))
        if mit:
            d.p(f"Mitsuba 3's path tracer renders the same scene file (its own film filter, the same size and "
                f"integrator depth) on this machine for each budget and seed, in rounds of {mit['chunk']} spp "
                f"until one more round would pass the budget; its kernel compilation is left out, as aic_cl's "
                f"kernel builds are. Samples per pixel reached: "
                + ", ".join(f"{r['spp']['mean']:.0f} at {r['budget']:g} s" for r in mit["summary"]) + ".")
    d.h(3, f"Equal-time ratio RMSE(method) / RMSE({base})")
    d.p("At the same budget. Below 1: the method is more accurate than the baseline in the same time.")
    d.table(["method"] + bh, [[m] + [_g(r["ratio"], 4) for r in summ[m]] for m in methods])
    d.h(3, f"Equal-time ratio MSE(method) / MSE({base}), with its 95 % interval")
    n_seeds = len(st["seeds"])
    d.p(f"Mean MSE over the seeds against {base}'s, and the percentile-bootstrap interval over seeds "
        f"(each method's seeds resampled independently). **decided** where the interval excludes 1; a ratio "
        f"whose interval includes 1 decides nothing."
        + (f" Only {n_seeds} seeds: a comparison of methods needs at least {MIN_SEEDS}." if n_seeds < MIN_SEEDS
           else ""))

    d.table(["method"] + bh, [[m] + [_ci(r["mse_ratio"]) for r in summ[m]] for m in methods])
    d.h(3, "Tail: share of the squared error in the worst 0.1 % of pixels")
    d.p("Mean over seeds. Near 1, a few spikes (single samples of rare VPLs) make the error, and the mean of "
        "few seeds is decided by how many spikes each run drew.")
    d.table(["method"] + bh, [[m] + [_pm(r["tail_share"]) for r in summ[m]] for m in methods])
    d.h(3, "Largest sample weight")
    d.p("The largest single sample's estimate over its pixel's mean (luminance), mean and largest over seeds: "
        "where it is high, one draw of a VPL the interpolated distribution makes rare carries the pixel.")
    def weight(r):
        w = r["max_sample_weight"]
        return f"{_g(w['mean'], 4)} (max {_g(w['max'], 4)})"
    d.table(["method"] + bh, [[m] + [weight(r) for r in summ[m]] for m in methods])
    d.h(3, "Ratio at the same measured time, and speed-up at equal error")
    d.p(f"A method's measured time is not exactly its budget (one pass at least, cache generation may "
        f"overrun a small budget). Ratio: RMSE(method) over {base}'s RMSE interpolated in log-log at the "
        f"method's mean time. Speed-up: the time {base} needs for the method's RMSE (log-log interpolation on "
        f"its curve) over the method's time; above 1 the method reaches that error faster. * marks values "
        f"beyond {base}'s measured times, extrapolated at the Monte Carlo rate (RMSE ~ t^-1/2).")

    def star(r, k):
        return _g(r[k], 4) + ("*" if r[k + "_extrapolated"] and math.isfinite(r[k]) else "")
    d.table(["method"] + [f"{h} ratio" for h in bh] + [f"{h} speed-up" for h in bh],
            [[m] + [star(r, "ratio_at_time") for r in summ[m]] + [star(r, "speedup") for r in summ[m]]
             for m in methods])
    d.images([("accuracy_time.png", "RMSE against wall time (log-log; bars: standard deviation over seeds, "
                                    "band: 95 % bootstrap interval of the mean, dots: single runs)")])

    d.h(2, "Time split")
    d.p("Mean wall seconds per image: cache generation (stages " + ", ".join(CACHE) + ") and rendering "
        "(everything else: BVH, shading points, VPLs, sampling, shadow rays, accumulation, film).")
    trows = []
    for m in methods:
        for r in summ[m]:
            used = r.get("cache_points_used")
            trows.append([m, f"{r['budget']:g}", _t(r["time_s"]["mean"]), _t(r["cache_s"]["mean"]),
                          _t(r["render_s"]["mean"]), _g(r["spp"]["mean"], 5), "–" if used is None else _g(used, 5)])
    d.table(["method", "budget s", "total s", "cache generation s", "rendering s", "spp reached",
             "cache points used"], trows)
    over = [(m, r) for m in methods for r in summ[m] if r["over_budget"]]
    if over:
        d.p(f"**Over budget** (mean time more than {round(100 * (OVER_BUDGET - 1))} % above the budget: cache "
            f"generation or the first pass alone took longer, so these are not equal-time results): "
            + ", ".join(f"{m} at {r['budget']:g} s ({_g(r['time_s']['mean'], 3)} s, {_g(r['spp']['mean'], 4)} spp)"
                        for m, r in over) + ".")
    d.h(3, f"Per stage at {plan.crop_budget:g} s")
    at = {m: next(r for r in summ[m] if _same(r["budget"], plan.crop_budget)) for m in methods}
    stages = []
    for m in methods:
        stages += [k for k in at[m]["stages"] if k not in stages]
    kind = {k: STAGES[k].group if k in STAGES else "render" for k in stages}
    stages.sort(key=lambda k: ("shared", "cache", "render").index(kind[k]))
    d.table(["stage", "part"] + list(methods),
            [[k, kind[k]] + [_t(at[m]["stages"][k]) if k in at[m]["stages"] else "–" for m in methods]
             for k in stages])
    aic_rows = [[m, _g(at[m].get("aic_initial"), 5), _g(at[m].get("aic_inserted"), 5), _g(at[m].get("aic_delta"), 4),
                 _g(at[m].get("aic_rounds"), 3)] for m in methods if "aic_initial" in at[m]]
    if aic_rows:
        d.p("Adaptive cache points (mean over seeds): initial (clustered), inserted, the final threshold delta "
            "and the insertion rounds.")
        d.table(["method", "initial", "inserted", "final delta", "rounds"], aic_rows)

    pic = results["pictures"]
    d.h(2, f"Images at {plan.crop_budget:g} s")
    d.p(f"Seed 0 of each method and the reference. Error pictures: per-pixel RMSE over the channels and the "
        f"{len(st['seeds'])} seeds, one colour scale for every method: 0 to {_g(pic['error_scale_max'], 4)} "
        f"(the 99th percentile of all of them; brighter values clip).")
    w = max(160, min(plan.resolved.width, 384))
    d.images([("reference.png", "reference")] + ([("ground_truth.png", "ground truth")] if "ground_truth" in pic else [])
             + [(pic["methods"][m]["image"], m) for m in methods], width=w)
    d.images([(pic["methods"][m]["error"], f"{m}: per-pixel RMSE") for m in methods], width=w + 110)
    d.table(["method", "mean per-pixel RMSE", "max per-pixel RMSE"],
            [[m, _g(pic["methods"][m]["mean_pixel_rmse"]), _g(pic["methods"][m]["max_pixel_rmse"])] for m in methods])
    diffs = pic.get("differences") or {}
    if diffs:
        d.p(f"Where each method wins: per-pixel MSE (over channels, averaged over the seeds) of the method minus "
            f"{base}'s; blue where the method's error is lower, red where {base}'s is, symmetric scale to the 99th "
            f"percentile of the magnitude.")
        d.images([(v["image"], f"{m} - {base}") for m, v in diffs.items()], width=w + 110)
        d.table(["method", f"pixels where it beats {base}", f"pixels where {base} wins"],
                [[m, f"{100 * v['wins']:.1f} %", f"{100 * v['losses']:.1f} %"] for m, v in diffs.items()])
    if pic.get("crops"):
        d.h(3, "Close-ups")
        d.p(f"Regions {pic['crops_chosen']}, outlined on the reference (overview); each row: the reference, "
            f"then each method (seed 0).")
        d.images([("overview.png", "regions on the reference"), ("crops.png", "close-ups")])
        d.table(["region", "x, y, w, h"] + [f"{m} mean pixel RMSE" for m in methods],
                [[r["colour"], ", ".join(map(str, r["box"]))] + [_g(r["mean_pixel_rmse"][m]) for m in methods]
                 for r in pic["crops"]])

    sw = results["sweep"]
    if sw is not None:
        d.h(2, "Accuracy knobs")
        d.p(f"What a setting buys: RMSE against the number of cache points and the insertion threshold at a "
            f"fixed budget of {sw['budget']:g} s, and against VPL samples per pixel at the fixed cache "
            f"({st['cache_points']} cache points; there the time varies). Mean ± standard deviation over "
            f"{len(st['seeds'])} seeds.")
        for name, kn in sw["knobs"].items():
            d.h(3, f"{kn['label']}")
            if not kn["methods"]:
                d.p(f"Skipped: {kn['note']}.")
                continue
            hdr = ["method"] + [f"{kn['label'].split(' (')[0]} = {v:g}" for v in kn["values"]]
            d.table(hdr, [[m] + [_pm(r["rmse"]) for r in kn["rows"][m]] for m in kn["methods"]])
            d.table(["method"] + [f"{v:g}: time s / spp" for v in kn["values"]],
                    [[m] + [f"{_t(r['time_s']['mean'])} / {_g(r['spp']['mean'], 5)}" for r in kn["rows"][m]]
                     for m in kn["methods"]])
            if name == "spp":
                d.p(f"Equal samples (quality per sample, cost left out): MSE ratio to {base} with its 95 % "
                    f"interval over seeds.")
                d.table(["method"] + [f"{v:g} spp" for v in kn["values"]],
                        [[m] + [_ci(r["mse_ratio"]) for r in kn["rows"][m]] for m in kn["methods"]])
            d.images([(f"knob_{name}.png", f"RMSE against {kn['label']}")])

    # write: plots and results.json first, reports last
    _plot_accuracy_time(plan, results, os.path.join(plan.out, "accuracy_time.png"))
    if sw is not None:
        for name, kn in sw["knobs"].items():
            if kn["methods"]:
                _plot_knob(plan, kn, name, os.path.join(plan.out, f"knob_{name}.png"))
    with atomic_path(os.path.join(plan.out, "results.json")) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(_jsonable(results), fh, indent=1, sort_keys=False, allow_nan=True)
            fh.write("\n")
    with atomic_path(os.path.join(plan.out, "report.md")) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(d.markdown())
    with atomic_path(os.path.join(plan.out, "report.html")) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(d.html(f"aic-compare: {plan.scene_name}"))


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating,)):
        x = float(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x

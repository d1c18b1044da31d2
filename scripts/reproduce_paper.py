#!/usr/bin/env python
"""Reproduce the paper's equal-time comparison (Yoshida et al., section 5, Table 1, figs. 4-9).

    python scripts/reproduce_paper.py [--quick] [--scenes sibenik,sponza,conference] [--out DIR]
        [--methods ic,aic,aic+,aic-insert-only] [--seeds N] [--budgets T,T,...] [--sweep]

For each scene (a name under ``scenes/NAME/scene.xml``, or a path to a scene file) this runs
:mod:`aic_cl.report` (the ``aic-compare`` report, in ``DIR/NAME/``) and then writes
``DIR/paper_table.md``: the paper's Table 1 next to this run's counts, and per scene the
times (total and cache generation), RMSE of ours (``aic``) and importance caching (``ic``)
against the all-VPL reference and their ratio, next to the paper's numbers; the
``aic-insert-only`` ablation where the paper has it (Sibenik).

Settings
--------
* full (default): the paper's 1024 x 768, the VPL and cache-point counts the scene files
  carry as defaults (the paper's), budgets ``t/2, t, 2t`` with ``t`` the paper's total time
  of its method for that scene; the table compares at ``t``.  The all-VPL reference at this
  size takes a long time on a small machine (about 6 x 10^9 pairs for Sibenik).
* ``--quick``: 128 x 96, the paper's VPL counts, cache points scaled with the pixel count
  (the paper's pixels per cache point, at least 32), budgets 2, 4, 8 s; the table compares
  at the middle budget.

Absolute RMSE depends on each scene's light levels, exposure and VPL set, which the paper
does not give exactly, so the ratio RMSE(aic) / RMSE(ic) is the number to compare; times
depend on the machine (the paper: a 4-core Xeon E3 1270 at 3.4 GHz).

A scene that is missing is reported and skipped; the exit status is 1 when no scene ran.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: the paper's numbers (section 5 and Table 1): times in seconds (total, cache generation, rendering)
PAPER = {
    "sibenik": {"label": "Sibenik (Fig. 4)", "triangles": 75284, "vpls": 7785, "cache_points": 2950,
                "aic": {"time": 36.6, "cache": 17.8, "render": 18.8, "rmse": 0.0486773},
                "ic": {"time": 33.7, "cache": 15.2, "render": 18.5, "rmse": 0.0662813},
                "aic-insert-only": {"rmse": 0.0516844}, "ratio": 0.734},
    "sponza": {"label": "Sponza (Fig. 5)", "triangles": 66450, "vpls": 6479, "cache_points": 1728,
               "aic": {"time": 24.7, "cache": 7.5, "render": 17.2, "rmse": 0.146164},
               "ic": {"time": 23.3, "cache": 5.9, "render": 17.3, "rmse": 0.207015}, "ratio": 0.706},
    "conference": {"label": "Conference (Fig. 6)", "triangles": 331179, "vpls": 5133, "cache_points": 2478,
                   "aic": {"time": 18.7, "cache": 6.5, "render": 12.2, "rmse": 0.0294903},
                   "ic": {"time": 18.2, "cache": 6.4, "render": 11.9, "rmse": 0.032524}, "ratio": 0.907},
}
PAPER_RES = (1024, 768)
QUICK_RES = (128, 96)
QUICK_BUDGETS = (2.0, 4.0, 8.0)


def scene_file(name: str) -> str:
    """``name`` as a path, else ``scenes/NAME/scene.xml`` of this checkout, else a bundled scene."""
    if os.path.isfile(name):
        return name
    path = os.path.join(HERE, "scenes", name, "scene.xml")
    if os.path.isfile(path):
        return path
    try:
        import aic_cl
        return aic_cl.bundled_scene(name)
    except Exception:  # noqa: BLE001 - reported as missing below
        return path


def _g(x, digits=4):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


def _pair(a, b, digits=3):
    return f"{_g(a, digits)} / {_g(b, digits)}"


def _mean(values):
    values = [float(v) for v in values or ()]
    return sum(values) / len(values) if values else None


def _spread_stat(spread, key="mean"):
    """The ``key`` (mean, max, ...) of a summary's spread entry (None when absent)."""
    return spread.get(key) if isinstance(spread, dict) else None


def main(argv=None) -> int:
    from aic_cl.report import CompareConfig, prepare, run_comparison
    from aic_cl.report.plan import _scene_name
    from aic_cl.errors import AicError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--quick", action="store_true", help="small resolution and budgets (see above)")
    ap.add_argument("--scenes", default="sibenik,sponza,conference",
                    help="comma-separated scene names (scenes/NAME/scene.xml) or scene files")
    ap.add_argument("--out", default="paper-reproduction", help="output folder (default paper-reproduction)")
    ap.add_argument("--methods", default="ic,aic,aic+,aic-insert-only", help="must include ic and aic")
    ap.add_argument("--seeds", type=int, default=8, help="seeds per method and budget (default 8: fewer decide nothing)")
    ap.add_argument("--budgets", default=None, help="override the budgets (seconds, comma-separated)")
    ap.add_argument("--width", type=int, default=None)
    ap.add_argument("--height", type=int, default=None)
    ap.add_argument("--sweep", action="store_true", help="also sweep the accuracy knobs (off by default here)")
    ap.add_argument("-q", "--quiet", action="store_true")
    args = ap.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if "ic" not in methods or "aic" not in methods:
        print("reproduce_paper: error: --methods must include ic and aic (the paper's pair)", file=sys.stderr)
        return 2
    w, h = QUICK_RES if args.quick else PAPER_RES
    w, h = args.width or w, args.height or h
    os.makedirs(args.out, exist_ok=True)

    rows = []
    for name in [s.strip() for s in args.scenes.split(",") if s.strip()]:
        path = scene_file(name)
        key = _scene_name(path).lower()
        paper = PAPER.get(key)
        if not os.path.isfile(path):
            print(f"reproduce_paper: scene {name!r}: {path} not found; skipped", file=sys.stderr)
            rows.append({"name": name, "paper": paper, "missing": path})
            continue
        import aic_cl
        from aic_cl.settings import RenderSettings
        try:
            scene = aic_cl.load_scene(path)
            res = RenderSettings().resolve(scene)
        except AicError as exc:
            print(f"reproduce_paper: scene {name!r}: {exc}; skipped", file=sys.stderr)
            rows.append({"name": name, "paper": paper, "missing": f"{path} ({exc})"})
            continue
        cache_points = None
        if args.quick:  # the paper's pixels per cache point, at least 32
            cache_points = max(32, round(res.cache_points * (w * h) / (PAPER_RES[0] * PAPER_RES[1])))
        if args.budgets:
            budgets = tuple(float(b) for b in args.budgets.split(","))
            at = budgets[(len(budgets) - 1) // 2]
        elif args.quick or not paper:
            budgets, at = QUICK_BUDGETS if args.quick else (4.0, 8.0, 16.0), (QUICK_BUDGETS[1] if args.quick else 8.0)
        else:
            t = paper["aic"]["time"]
            budgets, at = (t / 2, t, 2 * t), t
        config = CompareConfig(scene=path, out=os.path.join(args.out, key), methods=tuple(methods), budgets=budgets,
                               seeds=args.seeds, width=w, height=h, cache_points=cache_points, sweep=args.sweep,
                               crop_budget=at, quiet=args.quiet,
                               command=f"python scripts/reproduce_paper.py {' '.join(argv if argv is not None else sys.argv[1:])}")
        t0 = time.perf_counter()
        try:
            plan = prepare(config)
        except AicError as exc:
            print(f"reproduce_paper: scene {name!r}: {exc}; skipped", file=sys.stderr)
            rows.append({"name": name, "paper": paper, "missing": f"{path} ({exc})"})
            continue
        results = run_comparison(plan)
        summ = {m: next(r for r in results["summary"][m] if abs(r["budget"] - at) < 1e-9) for m in methods}
        rows.append({"name": key, "paper": paper, "results": results, "at": at, "summary": summ,
                     "wall": time.perf_counter() - t0, "report": os.path.join(key, "report.md")})

    text = _table(rows, args, (w, h), methods)
    out = os.path.join(args.out, "paper_table.md")
    with open(out, "w", encoding="utf-8") as fh:
        fh.write(text)
    print(text)
    print(f"reproduce_paper: wrote {out}", file=sys.stderr)
    return 0 if any("results" in r for r in rows) else 1


def _table(rows, args, res, methods) -> str:
    w, h = res
    lines = [f"Paper reproduction ({'--quick' if args.quick else 'full'}): {w} x {h}, methods {', '.join(methods)}, "
             f"{args.seeds} seeds; the paper: 1024 x 768.", ""]
    lines += ["Statistics (Table 1): here / paper.", "",
              "| scene | N_T | N | N_c |", "|---|---|---|---|"]
    for r in rows:
        p = r["paper"] or {}
        if "results" in r:
            s = r["results"]["statistics"]
            lines.append(f"| {r['name']} | {s['triangles']:,} / {p.get('triangles', '–'):,} | {s['vpls']:,} / "
                         f"{p.get('vpls', '–'):,} | {s['cache_points']:,} / {p.get('cache_points', '–'):,} |"
                         if p else f"| {r['name']} | {s['triangles']:,} / – | {s['vpls']:,} / – | "
                                   f"{s['cache_points']:,} / – |")
        else:
            lines.append(f"| {r['name']} | missing: `{r['missing']}` | | |")
    lines += ["", "Equal time: ours = `aic`, IC = `ic`; times are mean wall seconds per image (cache generation in "
              "brackets), RMSE against the all-VPL reference, mean over seeds; ratio = RMSE(ours) / RMSE(IC).", "",
              "| scene | budget s | time ours / IC (here) | time ours / IC (paper) | RMSE ours (here / paper) | "
              "RMSE IC (here / paper) | ratio here | ratio paper | RMSE insert-only (here / paper) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        p = r["paper"] or {}
        if "results" not in r:
            lines.append(f"| {r['name']} | – | not run | | | | | {_g(p.get('ratio'), 3)} | |")
            continue
        s = r["summary"]
        a, i = s["aic"], s["ic"]
        pa, pi = p.get("aic", {}), p.get("ic", {})
        ratio = a["rmse"]["mean"] / i["rmse"]["mean"] if i["rmse"]["mean"] > 0 else float("nan")
        here_t = f"{_g(a['time_s']['mean'], 3)} ({_g(a['cache_s']['mean'], 2)}) / " \
                 f"{_g(i['time_s']['mean'], 3)} ({_g(i['cache_s']['mean'], 2)})"
        paper_t = f"{pa['time']} ({pa['cache']}) / {pi['time']} ({pi['cache']})" if pa else "–"
        ins = s.get("aic-insert-only")
        ins_txt = f"{_g(ins['rmse']['mean'])} / {_g(p.get('aic-insert-only', {}).get('rmse'))}" if ins else "–"
        lines.append(f"| {r['name']} | {r['at']:g} | {here_t} | {paper_t} | {_g(a['rmse']['mean'])} ± "
                     f"{_g(a['rmse']['std'], 2)} / {_g(pa.get('rmse'))} | {_g(i['rmse']['mean'])} ± "
                     f"{_g(i['rmse']['std'], 2)} / {_g(pi.get('rmse'))} | {ratio:.3f} | {_g(p.get('ratio'), 3)} | "
                     f"{ins_txt} |")
    lines += ["", "MSE against the all-VPL reference at the compared budget, mean over seeds, and its ratio to "
              "IC's with the 95 % bootstrap interval over seeds (decided: the interval excludes 1); tail: the "
              "share of the squared error in the worst 0.1 % of pixels; peak: the largest sample weight drawn.", "",
              "| scene | budget s | method | MSE | MSE / IC [95 %] | decided | tail 0.1 % | peak weight | spp |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "results" not in r:
            continue
        for m in methods:
            x = r["summary"][m]
            q = x.get("mse_ratio") or {}
            ci = f"{q['ratio']:.3f} [{q['lo']:.3f}, {q['hi']:.3f}]" if q else "–"
            lines.append(f"| {r['name']} | {r['at']:g} | {m} | {_g(_mean(x.get('mse_values')))} | {ci} | "
                         f"{('yes' if q.get('decided') else 'no') if m != 'ic' else ''} | "
                         f"{_g(_spread_stat(x.get('tail_share')), 2)} | {_g(_spread_stat(x.get('max_sample_weight'), 'max'), 3)} | "
                         f"{_g(_spread_stat(x.get('spp')), 3)} |")
    lines += ["", "Ratio RMSE(ours) / RMSE(IC) at every budget (here):", "",
              "| scene | " + " | ".join("budget s: ratio" for _ in range(1)) + " |", "|---|---|"]
    for r in rows:
        if "results" in r:
            cells = ", ".join(f"{x['budget']:g}: {x['ratio']:.3f}" for x in r["results"]["summary"]["aic"])
            lines.append(f"| {r['name']} | {cells} |")
    lines += ["", "Reports: " + ", ".join(f"`{r['report']}`" for r in rows if "results" in r) + ".", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())

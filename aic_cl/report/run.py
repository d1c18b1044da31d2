"""Carrying out a :class:`~aic_cl.report.plan.Plan`: the all-VPL reference (read from its
cache or rendered and cached), the kernels built before anything is timed, the timed renders
(budgets x seeds x methods, interleaved; then the knob sweeps) and their statistics (RMSE,
relative MSE, the time split, equal-time ratios and equal-error speed-ups).  The pictures and
the report are written last (:mod:`aic_cl.report.figures`, :mod:`aic_cl.report.document`)."""

from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np

from .. import __version__
from ..errors import AicError
from ..metrics import MC_SLOPE, RELMSE_EPS, loglog_interp, rel_mse, rmse, spread, time_to_error
from ..protocol import mean_interval, mse_ratio, tail_share
from ..stages import CACHE
from .document import _write_report
from .figures import _pictures
from .plan import INSERTING_METHODS, OVER_BUDGET, REFERENCE_COMPENSATE_SEED, CompareConfig, Plan, _same, prepare

__all__ = ["run_comparison", "compare", "REFERENCE_RENDERS"]

#: how many all-VPL references this process has rendered (the cache's reads do not count)
REFERENCE_RENDERS = 0


def _log(plan: Plan, msg: str):
    if plan.log is not None:
        plan.log(msg)
    elif not plan.config.quiet:
        print(f"aic-compare: {msg}", file=sys.stderr, flush=True)


def _stage_split(stats: dict) -> tuple[float, float]:
    cache = sum(v for k, v in stats["stages"].items() if k in CACHE)
    return cache, stats["time_s"] - cache


def _reference(plan: Plan, client=None):
    """The all-VPL reference: read from the cache when its key matches, else rendered and cached."""
    global REFERENCE_RENDERS
    from .. import render
    from ..film import read_image, write_outputs

    exr = os.path.join(plan.cache_dir, f"reference-{plan.key_hash}.exr")
    meta = exr[:-4] + ".json"
    if os.path.isfile(exr) and os.path.isfile(meta):
        try:
            with open(meta, encoding="utf-8") as fh:
                doc = json.load(fh)
            img = read_image(exr)[..., :3]
            if doc.get("key") == plan.key and img.shape == (plan.resolved.height, plan.resolved.width, 3):
                _log(plan, f"reference read from the cache ({os.path.relpath(exr, plan.out)})")
                return img.astype(np.float32), doc["stats"], exr, True
        except (OSError, ValueError, KeyError, AicError):
            pass  # unreadable or stale: render it again
    _log(plan, f"rendering the reference ({plan.resolved.width}x{plan.resolved.height}, {plan.resolved.vpls} VPLs)")
    # the reference is one VPL set's at pixel centres, also when the timed renders are consistent; with
    # vpl_importance the same kept set as every timed render's (a function of the VPL seed and the pixel centres)
    settings = plan.settings.replace(seed=0, consistent=False, compensate=0)
    r = render(plan.scene, method="reference", settings=settings, client=client)
    image, stats = r.image, r.stats
    if plan.resolved.compensate:
        image, stats = _compensated(plan, image, stats)
    REFERENCE_RENDERS += 1
    os.makedirs(plan.cache_dir, exist_ok=True)
    write_outputs(exr, image, {"key": plan.key, "stats": stats})
    _log(plan, f"reference: {stats['time_s']:.2f} s, cached as {os.path.relpath(exr, plan.out)}")
    return image, stats, exr, False


def _compensated(plan: Plan, image: np.ndarray, stats: dict) -> tuple[np.ndarray, dict]:
    """The reference ``image`` plus the bias compensation (:mod:`aic_cl.compensate`) with the
    timed renders' levels, samples and gather VPLs, averaged over ``reference_compensate_passes``
    independent passes (their own rays and gather subsets; seed ``REFERENCE_COMPENSATE_SEED``,
    which no timed render uses), on the same shading points and VPL set; ``stats`` gains the
    ``compensation`` record (with ``passes`` and ``seed``), its stage seconds and rays."""
    from ..compensate import Compensation, compensation
    from ..frame import prepare_frame

    passes = plan.config.reference_compensate_passes
    s = plan.settings.replace(seed=REFERENCE_COMPENSATE_SEED, consistent=False)
    t0 = time.perf_counter()
    frame = prepare_frame(plan.scene, s)  # the reference's shading points and VPL set again
    try:
        rec = Compensation(s.compensate, s.compensate_samples, s.compensate_vpls)
        comp = np.zeros((len(frame.receivers), 3), np.float64)
        if frame.vpls is not None:
            for k in range(passes):
                comp += compensation(frame, k, record=rec)
        pixels = np.zeros((plan.resolved.width * plan.resolved.height, 3), np.float64)
        np.add.at(pixels, frame.receivers.pixel, comp / passes)
        seconds = dict(frame.instruments.seconds)
        rays = dict(frame.tracer.rays)
    finally:
        frame.close()
    stats = dict(stats)
    stats["compensation"] = {**rec.stats(), "passes": passes, "seed": REFERENCE_COMPENSATE_SEED}
    stats["features"] = {**stats["features"], "compensation": s.compensate}
    stats["stages"] = {**stats["stages"], **{k: round(v, 6) for k, v in seconds.items() if k.startswith("compensate")}}
    stats["rays"] = {**stats["rays"], **{k: v for k, v in rays.items() if k.startswith("compensate")}}
    stats["time_s"] = stats["time_s"] + time.perf_counter() - t0
    out = (image.astype(np.float64) + pixels.reshape(image.shape)).astype(np.float32)
    return out, stats


def _warm_up(plan: Plan, methods, client=None):
    """Build every kernel variant the timed renders use, on a tiny film, before timing
    (in this process, and in every worker process of a Dask ``client``)."""
    s = plan.settings.replace(width=min(16, plan.resolved.width), height=min(16, plan.resolved.height),
                              cache_points=min(16, plan.resolved.cache_points), spp=1, time_budget=None)
    if client is not None:
        client.run(_warm_up_here, plan.scene, tuple(methods), s)
    _warm_up_here(plan.scene, methods, s)


def _warm_up_here(scene, methods, settings):
    from .. import render

    for m in methods:
        render(scene, method=m, settings=settings)


class _Runner:
    def __init__(self, plan: Plan, ref: np.ndarray, client=None):
        self.plan, self.ref = plan, ref.astype(np.float64)
        self.gt = plan.ground_truth
        self.client = client
        self.count = 0
        self.total = 0

    def run(self, method: str, seed: int, keep: bool = False, **changes) -> tuple[dict, np.ndarray | None]:
        return self.run_many([(method, seed, keep, changes)])[0]

    def run_many(self, items) -> list[tuple[dict, np.ndarray | None]]:
        """``(method, seed, keep, changes)`` renders: one after the other here, or all at once as
        tasks of the Dask client (one render per task)."""
        from .. import render

        items = list(items)
        runs = [(m, self.plan.settings.replace(seed=seed, **changes)) for m, seed, _, changes in items]
        if self.client is not None:
            from ..distributed import render_many
            results = render_many(self.client, self.plan.scene, runs)
        else:
            results = (render(self.plan.scene, method=m, settings=s) for m, s in runs)
        return [self._record(m, seed, keep, changes, s, r)
                for (m, seed, keep, changes), (_, s), r in zip(items, runs, results)]

    def _record(self, method, seed, keep, changes, s, r):
        st = r.stats
        if st.get("interrupted"):  # Ctrl-C ends the pass in hand inside render; here it ends the comparison
            raise KeyboardInterrupt
        cache_s, render_s = _stage_split(st)
        rec = {"method": method, "seed": seed, "time_budget": s.time_budget, "spp_setting": s.spp,
               "cache_points_setting": s.cache_points or self.plan.resolved.cache_points, "delta": s.delta,
               "rmse": rmse(r.image, self.ref), "relmse": rel_mse(r.image, self.ref),
               "tail_share": tail_share(r.image, self.ref),
               "time_s": st["time_s"], "cache_s": cache_s, "render_s": render_s, "spp": st["spp"],
               "passes": st.get("passes"), "cache_points_used": st.get("cache_points_used"),
               "max_sample_weight": st.get("max_sample_weight", 0.0),
               "stages": dict(st["stages"]), "rays": int(sum(st["rays"].values()))}
        rec.update({k: v for k, v in st.items() if k.startswith("aic_")})
        rec["features"] = dict(st.get("features", {}))  # the optional paths the render ran (compensation, ...)
        for k in ("compensation", "vpl_importance"):
            if k in st:
                rec[k] = st[k]
        if self.gt is not None:
            rec["rmse_gt"] = rmse(r.image, self.gt)
            rec["relmse_gt"] = rel_mse(r.image, self.gt)
        self.count += 1
        what = ", ".join(f"{k} {v:g}" for k, v in changes.items() if v is not None)
        _log(self.plan, f"[{self.count}/{self.total}] {method} {what} seed {seed}: RMSE {rec['rmse']:.5g}, "
                        f"{rec['spp']} spp, {rec['time_s']:.2f} s (cache {cache_s:.2f} s)")
        return rec, (r.image if keep else None)


def _summarise(runs: list[dict], with_gt: bool) -> dict:
    out = {"rmse": spread(r["rmse"] for r in runs), "relmse": spread(r["relmse"] for r in runs),
           "mse_values": [r["rmse"] ** 2 for r in runs], "tail_share": spread(r["tail_share"] for r in runs),
           "rmse_interval": list(mean_interval(r["rmse"] for r in runs)),
           "max_sample_weight": spread(r["max_sample_weight"] for r in runs),
           "time_s": spread(r["time_s"] for r in runs), "cache_s": spread(r["cache_s"] for r in runs),
           "render_s": spread(r["render_s"] for r in runs), "spp": spread(r["spp"] for r in runs),
           "seeds": [r["seed"] for r in runs]}
    if with_gt:
        out["rmse_gt"] = spread(r["rmse_gt"] for r in runs)
        out["relmse_gt"] = spread(r["relmse_gt"] for r in runs)
    used = [r["cache_points_used"] for r in runs if r.get("cache_points_used") is not None]
    out["cache_points_used"] = float(np.mean(used)) if used else None
    for k in ("aic_initial", "aic_inserted", "aic_delta", "aic_rounds"):
        vals = [r[k] for r in runs if k in r]
        if vals:
            out[k] = float(np.mean(vals))
    names = []
    for r in runs:
        names += [k for k in r["stages"] if k not in names]
    out["stages"] = {k: float(np.mean([r["stages"].get(k, 0.0) for r in runs])) for k in names}
    return out


def _default_spp_values(summary: dict, baseline: str, methods, budget: float) -> tuple:
    row = summary.get(baseline, {}).get(budget) or next((summary[m][budget] for m in methods if budget in summary[m]),
                                                        None)
    s = row["spp"]["mean"] if row else 16
    p = 2 ** max(1, int(round(math.log2(max(s, 2)))))
    return tuple(sorted({max(1, p // 2), p, 2 * p}))


def run_comparison(plan: Plan) -> dict:
    """Render everything the plan asks for and write the report; returns ``results.json``'s dict.

    With ``scheduler`` or ``workers`` in the config, the reference's tiles and every timed
    render are Dask tasks (:mod:`aic_cl.distributed`); each timed render runs on one worker,
    so concurrent renders share that machine and a budget is a worker's wall time."""
    os.makedirs(plan.out, exist_ok=True)
    t_all = time.perf_counter()
    with _cluster(plan.config) as client:
        return _run_comparison(plan, t_all, client)


def _cluster(c: CompareConfig):
    import contextlib

    if c.scheduler is None and c.workers is None:
        return contextlib.nullcontext()
    from ..distributed import connect
    return connect(c.scheduler, c.workers)


def _run_comparison(plan: Plan, t_all: float, client) -> dict:
    from ..methods import get_method

    c, res = plan.config, plan.resolved
    ref, ref_stats, ref_path, cached = _reference(plan, client)
    _log(plan, "building kernels (not timed)")
    _warm_up(plan, plan.methods, client)
    runner = _Runner(plan, ref, client)
    with_gt = plan.ground_truth is not None

    cache_methods = [m for m in plan.methods if getattr(get_method(m), "uses_cache", False)]
    insert_methods = [m for m in plan.methods if m in INSERTING_METHODS]
    sweep_cp = c.sweep_cache_points or tuple(sorted({max(1, res.cache_points // 2), res.cache_points,
                                                     2 * res.cache_points}))
    sweep_delta = c.sweep_delta or tuple(sorted({res.delta / 2, res.delta, min(2.0, 2 * res.delta)}))
    seeds = list(range(c.seeds))
    n_main = len(plan.budgets) * len(seeds) * len(plan.methods)
    runner.total = n_main
    if c.sweep:
        reuse = any(_same(plan.sweep_budget, b) for b in plan.budgets)
        runner.total += len(seeds) * (
            len(cache_methods) * (len(sweep_cp) - (reuse and res.cache_points in sweep_cp))
            + len(plan.methods) * len(c.sweep_spp or (0, 0, 0))
            + len(insert_methods) * (len(sweep_delta) - (reuse and any(_same(res.delta, d) for d in sweep_delta))))

    # equal time: budgets x seeds x methods, interleaved
    runs, kept = [], {m: [] for m in plan.methods}
    grid = [(m, s, _same(b, plan.crop_budget), {"time_budget": b})
            for b in plan.budgets for s in seeds for m in plan.methods]
    for (m, _, _, changes), (rec, img) in zip(grid, runner.run_many(grid)):
        rec["budget"] = changes["time_budget"]
        runs.append(rec)
        if img is not None:
            kept[m].append(img)
    summary = {m: {b: _summarise([r for r in runs if r["method"] == m and r["budget"] == b], with_gt)
                   for b in plan.budgets} for m in plan.methods}
    _ratios(summary, plan.baseline, plan.budgets)
    for m in plan.methods:
        for b in plan.budgets:  # one pass at least, and the cache first: a small budget can be overrun
            summary[m][b]["over_budget"] = summary[m][b]["time_s"]["mean"] > OVER_BUDGET * b

    mitsuba = _mitsuba_runs(plan, seeds)

    # knobs
    sweep = None
    if c.sweep:
        sweep = {"budget": plan.sweep_budget, "knobs": {}}
        main_at = {(r["method"], r["seed"]): r for r in runs if _same(r["budget"], plan.sweep_budget)}

        def knob(name, label, methods, values, changes, reuse_value=None):
            if not methods:
                sweep["knobs"][name] = {"label": label, "values": list(values), "methods": [], "rows": {},
                                        "note": "no selected method has this knob"}
                return
            rows = {m: [] for m in methods}
            for v in values:
                recs = {m: [] for m in methods}
                todo = []
                for s in seeds:
                    for m in methods:
                        if reuse_value is not None and reuse_value(v) and (m, s) in main_at:
                            recs[m].append(main_at[(m, s)])
                        else:
                            todo.append((m, s, False, changes(v)))
                for (m, _, _, _), (rec, _) in zip(todo, runner.run_many(todo)):
                    recs[m].append(rec)
                for m in methods:
                    sm = _summarise(recs[m], with_gt)
                    sm["value"] = v
                    sm["runs"] = recs[m]
                    rows[m].append(sm)
            sweep["knobs"][name] = {"label": label, "values": list(values), "methods": list(methods), "rows": rows}

        tb = plan.sweep_budget
        knob("cache_points", "cache points", cache_methods, sweep_cp,
             lambda v: {"time_budget": tb, "cache_points": int(v)}, lambda v: v == res.cache_points)
        if c.sweep_spp:
            spp_values = c.sweep_spp
        elif tb in plan.budgets:
            spp_values = _default_spp_values(summary, plan.baseline, plan.methods, tb)
        else:
            spp_values = (8, 16, 32)
        knob("spp", "VPL samples per pixel (fixed cache)", list(plan.methods), spp_values,
             lambda v: {"spp": int(v), "time_budget": None})
        spp_knob = sweep["knobs"]["spp"]
        for m in spp_knob["methods"]:  # equal samples: quality per sample, the cost left out
            for row, base_row in zip(spp_knob["rows"][m], spp_knob["rows"][plan.baseline]):
                row["mse_ratio"] = mse_ratio(row["mse_values"], base_row["mse_values"]).as_dict()
        knob("delta", "insertion threshold delta", insert_methods, sweep_delta,
             lambda v: {"time_budget": tb, "delta": float(v)}, lambda v: _same(v, res.delta))

    # pictures at the crop budget
    pictures = _pictures(plan, ref, kept, {m: summary[m][plan.crop_budget]["rmse"]["mean"] for m in plan.methods})
    gt_info = None
    if with_gt:
        gt_info = {"path": os.path.abspath(c.ground_truth), "reference_rmse": rmse(ref, plan.ground_truth),
                   "reference_relmse": rel_mse(ref, plan.ground_truth)}
    results = {
        "format": "aic-compare/1",
        "command": c.command,
        "scene": {"path": plan.scene_path, "name": plan.scene_name, "params": {str(k): str(v) for k, v in c.params.items()},
                  "triangles": plan.scene.triangle_count, "max_depth": plan.scene.max_depth},
        "settings": {"width": res.width, "height": res.height, "vpls": int(ref_stats.get("vpls", res.vpls)),
                     "cache_points": res.cache_points, "vpl_seed": res.vpl_seed, "seeds": seeds,
                     "budgets": list(plan.budgets), "methods": list(plan.methods), "baseline": plan.baseline,
                     "clamp": {"mode": res.clamp_mode, "value": res.clamp}, "sampler": res.sampler, "mis": res.mis,
                     "delta": res.delta,
                     "consistent": res.consistent,
                     "compensate": {"levels": res.compensate, "samples": res.compensate_samples,
                                    "vpls": res.compensate_vpls,
                                    "reference_passes": c.reference_compensate_passes if res.compensate else None},
                     "vpl_importance": {"factor": res.vpl_importance, "rounds": res.vpl_importance_rounds},
                     "initial_fraction": res.initial_fraction, "crop_budget": plan.crop_budget,
                     "sweep_budget": plan.sweep_budget if c.sweep else None, "threads": res.threads,
                     "relmse_eps": RELMSE_EPS, "device": ref_stats.get("device"), "version": __version__},
        "statistics": {"triangles": plan.scene.triangle_count, "vpls": int(ref_stats.get("vpls", res.vpls)),
                       "cache_points": res.cache_points},
        "reference": {"path": os.path.relpath(ref_path, plan.out), "cached": cached, "key": plan.key,
                      "key_hash": plan.key_hash, "time_s": ref_stats.get("time_s"),
                      "rays": int(sum(ref_stats.get("rays", {}).values())),
                      "features": ref_stats.get("features"), "compensation": ref_stats.get("compensation"),
                      "vpl_importance": ref_stats.get("vpl_importance"), "measured_against": _reference_rule(res)},
        "ground_truth": gt_info,
        "mitsuba": mitsuba,
        "summary": {m: [{"budget": b, **summary[m][b]} for b in plan.budgets] for m in plan.methods},
        "runs": runs,
        "sweep": sweep,
        "pictures": pictures,
        "total_s": time.perf_counter() - t_all,
    }
    _write_report(plan, results)
    _log(plan, f"done in {results['total_s']:.1f} s: {os.path.join(plan.out, 'report.md')}")
    return results


def _reference_rule(res) -> str:
    """What every run's error is measured against (DESIGN.md, "Comparing methods")."""
    parts = ["the all-VPL sum of VPL set vpl_seed at pixel centres, with the same geometry-term bound"]
    if res.vpl_importance:
        parts.append(f"the same VPLs where the camera looks (factor {res.vpl_importance:g}, "
                     f"{res.vpl_importance_rounds} round(s): the timed fixed-set renders' own kept set)")
    if res.compensate:
        parts.append(f"plus the same bias compensation ({res.compensate} level(s)), averaged over independent passes")
    if res.consistent:
        parts.append("one VPL set's, while the timed renders average new sets: their error includes the set's "
                     "difference; against the truth see --ground-truth")
    return "; ".join(parts)


def _mitsuba_runs(plan: Plan, seeds: list) -> dict | None:
    """Mitsuba's path tracer at every budget and seed (:class:`aic_cl.groundtruth.MitsubaCurve`),
    its error against the ground truth summarised as the methods' is; ``None`` without a curve."""
    curve = plan.mitsuba
    if curve is None:
        return None
    runs = []
    for b in plan.budgets:
        for s in seeds:
            img, info = curve.render(b, seed=s)
            rec = {"budget": b, "seed": s, "spp": info["spp"], "rounds": info["rounds"], "time_s": info["time_s"],
                   "rmse_gt": rmse(img, plan.ground_truth), "relmse_gt": rel_mse(img, plan.ground_truth)}
            runs.append(rec)
            _log(plan, f"Mitsuba {curve.variant} budget {b:g} seed {s}: RMSE against the truth "
                       f"{rec['rmse_gt']:.5g}, {rec['spp']} spp, {rec['time_s']:.2f} s")
    summary = []
    for b in plan.budgets:
        rs = [r for r in runs if r["budget"] == b]
        summary.append({"budget": b, "rmse_gt": spread(r["rmse_gt"] for r in rs),
                        "relmse_gt": spread(r["relmse_gt"] for r in rs),
                        "rmse_gt_interval": list(mean_interval(r["rmse_gt"] for r in rs)),
                        "spp": spread(r["spp"] for r in rs), "time_s": spread(r["time_s"] for r in rs)})
    return {"variant": curve.variant, "chunk": curve.chunk, "round_s": curve.round_s, "summary": summary,
            "runs": runs}


def _ratios(summary: dict, baseline: str, budgets):
    """Equal-time ratios and equal-error speed-ups of every method against the baseline.

    ``ratio``: mean RMSE over the baseline's at the same budget.  ``mse_ratio``: mean MSE over
    the baseline's, with its 95 % bootstrap interval over seeds (:func:`aic_cl.protocol.mse_ratio`)
    and whether it excludes 1.  ``ratio_at_time``: over the
    baseline's curve (log-log) at the method's mean measured time.  ``speedup``: the time the
    baseline's curve needs for the method's mean RMSE over the method's mean time.  Beyond
    the baseline's measurements both are extrapolated at the Monte Carlo rate (error ~
    t^-1/2) and flagged ``*_extrapolated``."""
    bt = [summary[baseline][b]["time_s"]["mean"] for b in budgets]
    be = [summary[baseline][b]["rmse"]["mean"] for b in budgets]
    lo, hi = min(bt), max(bt)
    for m in summary:
        for b in budgets:
            row = summary[m][b]
            e, t = row["rmse"]["mean"], row["time_s"]["mean"]
            base = summary[baseline][b]["rmse"]["mean"]
            row["ratio"] = e / base if base > 0 else float("nan")
            row["mse_ratio"] = mse_ratio(row["mse_values"], summary[baseline][b]["mse_values"]).as_dict()
            at = loglog_interp(bt, be, t, slope=MC_SLOPE)
            row["ratio_at_time"] = e / at if at > 0 else float("nan")
            row["ratio_at_time_extrapolated"] = not (lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9))
            tb = time_to_error(bt, be, e, slope=MC_SLOPE)
            row["speedup"] = tb / t if t > 0 else float("nan")
            row["speedup_extrapolated"] = not (lo * (1 - 1e-9) <= tb <= hi * (1 + 1e-9))


def compare(config: CompareConfig, log=None) -> dict:
    """:func:`prepare` then :func:`run_comparison`."""
    return run_comparison(prepare(config, log=log))

#!/usr/bin/env python
"""Sweep the choices adaptive importance caching leaves open, each against importance caching.

    python scripts/sweep_aic.py SCENE [--width W --height H] [--vpls N] [--cache-points C]
        [--spp S | --budget SECONDS] [--seeds 8] [--methods aic,aic-insert-only,aic-weights-only]
        [--sweep initial_fraction=0.3,0.6,0.9] [--sweep delta=0.1,0.25,0.5] [--sweep neighbours=2,3,5]
        [--sweep d_max=0.5,1,2] [--clamps 0.03,0.01,0.003] [--json OUT.json] [--maps DIR]
        [--reference-cache DIR]

Every row is one configuration of one method, rendered with ``--seeds`` seeds (cache placement
and pixel sampling; the VPL set is fixed) and compared with ``ic`` rendered with the same seeds
and settings (``ic`` is rendered once per clamp: the swept knobs are aic's own).  Errors are
against the all-VPL reference of the same VPL set and clamp.  A row reports the mean MSE over
seeds, the ratio mean MSE(method) / mean MSE(ic) with its 95 % bootstrap interval
(:func:`aic_cl.protocol.mse_ratio`; "decided" when it excludes 1), the share of the squared
error in the worst 0.1 % of pixels, the largest sample weight, the mean samples per pixel
and the mean time per render with the cache's share.  Within each seed the configurations
(``ic`` first) render one after another, so a change in the machine's load touches them alike.

``--spp`` compares at equal samples (quality per sample), ``--budget`` at equal wall time
(cost included; each configuration's kernels are built by a 1-spp render first, outside the
timed renders).  ``--clamps`` gives r_min as fractions of the scene's diagonal (the default
0.03 is the renderer's); each clamp gets its own reference.  ``d_max`` values are multiples of
the default search range (twice the median M-th neighbour distance of the cache points);
``cluster_count`` and ``cluster_extent`` rows use ``cluster_stop=thresholds``, the rule they belong to.
``--sweep`` names a setting of :class:`aic_cl.settings.RenderSettings`; ``default`` rows use
the renderer's defaults.  ``--maps`` writes, per row, the per-pixel MSE of the method minus
``ic``'s over the seeds (:func:`aic_cl.protocol.mse_difference`; negative where the method
wins) as ``DIR/<clamp>_<method>_<setting>_minus_ic.npy``.  ``--reference-cache`` keeps each
reference in ``DIR`` (a ``.npy`` with a ``.json`` holding its key: the scene file, its size and
modification time, the resolution, the VPL count, the clamp, and aic_cl's version with a
digest of its sources), so an equal-samples run and an
equal-time run of the same scene render it once; a file whose key differs is rendered again.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWEEPABLE = {"initial_fraction": float, "delta": float, "neighbours": int, "d_max": float, "min_insert": int,
             "cluster_stop": str, "cluster_count": int, "cluster_extent": float}
#: knobs of the "thresholds" clustering rule: their rows use that rule
THRESHOLD_KNOBS = ("cluster_count", "cluster_extent")
CACHE_STAGES = ("cache_clusters", "cache_contributions", "cache_shadow_rays", "cache_insertion", "cache_points",
                "cache_distributions", "weights", "lookup")


def scene_file(name: str) -> str:
    if os.path.exists(name):
        return name
    path = os.path.join(HERE, "scenes", name, "scene.xml")
    if os.path.exists(path):
        return path
    raise SystemExit(f"sweep_aic: no scene {name!r} (a path, or a name under scenes/)")


def parse_sweep(text: str) -> tuple[str, list]:
    name, _, values = text.partition("=")
    name = name.strip()
    if name not in SWEEPABLE or not values:
        raise SystemExit(f"sweep_aic: --sweep {text!r}: expected NAME=V1,V2,... with NAME one of "
                         f"{', '.join(SWEEPABLE)}")
    try:
        vals = [SWEEPABLE[name](v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"sweep_aic: --sweep {text!r}: values must be {SWEEPABLE[name].__name__}s") from None
    return name, vals


def mse(image, reference) -> float:
    return float(np.mean((np.asarray(image, np.float64) - reference) ** 2))


def renderer_hash(aic_cl) -> str:
    """The version and a digest of the package's Python and kernel sources: a reference made
    by other code is not reused."""
    root = os.path.dirname(os.path.abspath(aic_cl.__file__))
    h = hashlib.sha256(aic_cl.__version__.encode())
    for folder in (root, aic_cl.opencl.cl_dir()):
        for dirpath, dirnames, files in os.walk(folder):
            dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
            for f in sorted(files):
                if f.endswith((".py", ".cl", ".h")):
                    with open(os.path.join(dirpath, f), "rb") as fh:
                        h.update(f.encode() + fh.read())
    return h.hexdigest()[:16]


def reference(aic_cl, scene, args, base, clamp) -> tuple[np.ndarray, float]:
    """The all-VPL reference of ``scene`` at ``base`` and ``clamp`` (float64), and the seconds it
    took to render (read from ``--reference-cache`` when a file there has the same key)."""
    if args.reference_cache:
        path = scene_file(args.scene)
        st = os.stat(path)
        key = dict(scene=os.path.abspath(path), size=st.st_size, mtime=st.st_mtime,
                   width=args.width or scene.camera.width, height=args.height or scene.camera.height, vpls=args.vpls,
                   clamp=clamp["clamp"], renderer=renderer_hash(aic_cl))
        stem = os.path.join(args.reference_cache, "reference-%s-%dx%d-%s-%.6g" % (
            os.path.basename(os.path.dirname(path)), key["width"], key["height"], args.vpls or "default", clamp["clamp"]))
        try:
            with open(stem + ".json") as fh:
                doc = json.load(fh)
            if doc["key"] == key:
                return np.load(stem + ".npy").astype(np.float64), float(doc["seconds"])
        except (OSError, ValueError, KeyError, EOFError):
            pass  # absent, unreadable or stale: render it
    t0 = time.perf_counter()
    ref = aic_cl.render(scene, method="reference", **base, **clamp).image.astype(np.float32)
    seconds = time.perf_counter() - t0
    if args.reference_cache:
        os.makedirs(args.reference_cache, exist_ok=True)
        np.save(stem + ".npy", ref)
        with open(stem + ".json", "w") as fh:  # the key last: a half-written cache entry is never read
            json.dump(dict(key=key, seconds=seconds), fh)
    return ref.astype(np.float64), seconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--vpls", type=int)
    ap.add_argument("--cache-points", type=int)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--spp", type=int)
    g.add_argument("--budget", type=float, help="seconds per render (equal time)")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--methods", default="aic")
    ap.add_argument("--sweep", action="append", default=[], type=parse_sweep)
    ap.add_argument("--clamps", default="0.03", help="r_min / scene diagonal, comma-separated")
    ap.add_argument("--json", help="write every row here")
    ap.add_argument("--maps", help="write each row's per-pixel MSE difference to ic here (.npy)")
    ap.add_argument("--reference-cache", metavar="DIR", help="keep the all-VPL references here and reuse them")
    args = ap.parse_args(argv)
    if args.seeds < 2:
        raise SystemExit("sweep_aic: --seeds must be at least 2 for an interval (8 to decide)")
    warnings.simplefilter("ignore")
    import aic_cl
    from aic_cl.protocol import mse_difference, mse_ratio, tail_share

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    clamps = [float(c) for c in args.clamps.split(",")]
    size = {k: v for k, v in dict(resx=args.width, resy=args.height).items() if v is not None}
    scene = aic_cl.load_scene(scene_file(args.scene), **size)
    base = {k: v for k, v in dict(width=args.width, height=args.height, vpls=args.vpls,
                                  cache_points=args.cache_points).items() if v is not None}
    budget = dict(time_budget=args.budget) if args.budget else dict(spp=args.spp or 16)
    rows = []

    def runs(configs, reference):
        """Every configuration ``(method, changes)`` at every seed, the configurations alternating
        within a seed, so that a change of the machine's load touches all of them alike."""
        # kernels are built per clamp and method (the bound is a build flag): build them outside
        # the timed renders, so a time budget buys samples, not compilation
        for method, changes in configs:
            aic_cl.render(scene, method=method, seed=0, **base, spp=1, **changes)
        out = [dict(mse=[], tail=[], peak=[], time_s=[], cache_s=[], spp=[], images=[]) for _ in configs]
        for seed in range(args.seeds):
            for (method, changes), acc in zip(configs, out):
                r = aic_cl.render(scene, method=method, seed=seed, **base, **budget, **changes)
                acc["mse"].append(mse(r.image, reference))
                if args.maps:
                    acc["images"].append(r.image)
                acc["tail"].append(tail_share(r.image, reference))
                acc["peak"].append(float(r.stats.get("max_sample_weight") or 0.0))
                acc["time_s"].append(float(r.stats["time_s"]))
                acc["cache_s"].append(sum(float(r.stats["stages"].get(k, 0.0)) for k in CACHE_STAGES))
                acc["spp"].append(float(r.stats.get("spp") or 0))
        return [dict(mse=a["mse"], tail=float(np.mean(a["tail"])), peak=float(np.max(a["peak"])),
                     time_s=float(np.mean(a["time_s"])), cache_s=float(np.mean(a["cache_s"])),
                     spp=float(np.mean(a["spp"])), images=a["images"]) for a in out]

    print(f"# {os.path.basename(os.path.dirname(scene_file(args.scene)))}  {len(scene.triangles)} triangles, "
          f"{args.seeds} seeds, {'budget %g s' % args.budget if args.budget else 'spp %d' % budget['spp']}")
    header = ("| clamp | method | setting | MSE | ratio to ic [95 %] | decided | tail 0.1 % | peak weight "
              "| mean spp | time s | cache s |")
    print(header)
    print("|---" * (header.count("|") - 1) + "|")
    for c in clamps:
        clamp = dict(clamp_mode="rmin", clamp=c * scene.extent)
        ref, t_ref = reference(aic_cl, scene, args, base, clamp)
        configs = [(m, "default", {}) for m in methods]
        for name, vals in args.sweep:
            for v in vals:
                ch = {name: v}
                if name == "d_max":
                    ch = {"d_max": None, "_dmax_scale": v}
                if name in THRESHOLD_KNOBS:
                    ch["cluster_stop"] = "thresholds"
                label = f"{name}={v}" if isinstance(v, str) else f"{name}={v:g}"
                configs += [(m, label, ch) for m in methods]
        runs_of = [("ic", dict(clamp))]
        for m, label, ch in configs:
            ch = dict(ch)
            scale = ch.pop("_dmax_scale", None)
            if scale is not None:
                # the default range of this method's cache points (seed 0), scaled
                probe = aic_cl.render(scene, method=m, seed=0, **base, spp=1, **clamp)
                ch["d_max"] = scale * float(probe.stats.get("aic_d_max") or scene.extent)
            runs_of.append((m, {**clamp, **ch}))
        measured = runs(runs_of, ref)
        ic = measured[0]
        results = [("ic", "default", ic)] + [(m, label, res) for (m, label, _), res in zip(configs, measured[1:])]
        for m, label, res in results:
            r = mse_ratio(res["mse"], ic["mse"])
            row = dict(clamp=c, method=m, setting=label, mse=float(np.mean(res["mse"])), ratio=r.as_dict(),
                       tail=res["tail"], peak=res["peak"], time_s=res["time_s"], cache_s=res["cache_s"],
                       spp=res["spp"], reference_s=t_ref, mse_seeds=res["mse"])
            rows.append(row)
            if args.maps and m != "ic":
                os.makedirs(args.maps, exist_ok=True)
                name = f"{c:g}_{m}_{label}_minus_ic.npy".replace("=", "-").replace("+", "plus")
                np.save(os.path.join(args.maps, name), mse_difference(res["images"], ic["images"], ref))
            print(f"| {c:g} | {m} | {label} | {row['mse']:.4g} | {r} | {'yes' if r.decided else 'no'} | "
                  f"{res['tail']:.2f} | {res['peak']:.3g} | {res['spp']:.0f} | {res['time_s']:.2f} | "
                  f"{res['cache_s']:.2f} |", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(command=" ".join(sys.argv), rows=rows), fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

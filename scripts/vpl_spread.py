#!/usr/bin/env python
"""How VPLs where the camera looks spread over the image, and their error against a truth.

    python scripts/vpl_spread.py scenes/sponza/scene.xml TRUTH.exr --width 160 --height 120 --max-depth 5 \\
        --factor 4 --rounds 0,1,2,3 --seeds 0,1,2 [--box NAME=X0:X1,Y0:Y1 ...] [--json OUT.json]

For each ``--rounds`` value R (0: a plain set, no importance; R >= 1: ``vpl_importance``
``--factor`` in R rounds) and VPL seed, at the scene's VPL count: the fixed-set reference's
mean over the truth's, its RMSE per pixel and in 16 x 16 blocks (of the truth's mean), the
mean over the truth's in each ``--box``, and the spread of the VPLs' light over the image:
at every ``--stride``-th pixel in both directions, the effective number of VPLs that light
it, ``n_eff = (sum_i c_i)^2 / sum_i c_i^2`` with ``c_i`` the luminance of VPL i's bounded,
visible contribution there (a pixel lit by one VPL has 1, by n equal ones n).  Printed: the
median and 10th percentile of n_eff over the lit sampled pixels and the share of them with
n_eff < 4, per run and as the mean over seeds.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import aic_cl
from aic_cl.frame import prepare_frame
from aic_cl.settings import RenderSettings
from aic_cl.vpl_importance import pair_light


def spread(frame, stride: int) -> dict:
    """n_eff's median, 10th percentile and share under 4 over the lit receivers of every
    ``stride``-th pixel row and column."""
    s = frame.settings
    px = frame.receivers.pixel
    sel = np.flatnonzero(((px % s.width) % stride == 0) & ((px // s.width) % stride == 0))
    pts = frame.receivers.take(sel)
    tot, sq = np.zeros(len(pts)), np.zeros(len(pts))
    for first, light in pair_light(frame, frame.vpls, pts):
        tot[first:first + len(light)] = light.sum(axis=1)
        sq[first:first + len(light)] = (light ** 2).sum(axis=1)
    lit = sq > 0
    n_eff = tot[lit] ** 2 / sq[lit]
    return {"pixels": int(len(pts)), "lit": int(lit.sum()), "n_eff_median": float(np.median(n_eff)),
            "n_eff_p10": float(np.percentile(n_eff, 10)), "under_4": float((n_eff < 4).mean())}


def errors(img: np.ndarray, truth: np.ndarray, boxes: dict, block: int = 16) -> dict:
    a, t = img[..., :3].astype(np.float64), truth[..., :3].astype(np.float64)
    m = t.mean()
    d = a - t
    h, w = (d.shape[0] // block) * block, (d.shape[1] // block) * block
    b = d[:h, :w].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    out = {"mean_ratio": a.mean() / m, "rmse": float(np.sqrt((d ** 2).mean()) / m),
           "block_rmse": float(np.sqrt((b ** 2).mean()) / m)}
    for name, (x0, x1, y0, y1) in boxes.items():
        out[name] = float(a[y0:y1, x0:x1].mean() / t[y0:y1, x0:x1].mean())
    return out


def _box(text: str):
    name, rest = text.split("=")
    xs, ys = rest.split(",")
    x0, x1 = (int(v) for v in xs.split(":"))
    y0, y1 = (int(v) for v in ys.split(":"))
    return name, (x0, x1, y0, y1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="vpl_spread", description=__doc__.split("\n\n")[0])
    p.add_argument("scene")
    p.add_argument("truth")
    p.add_argument("--width", type=int, default=160)
    p.add_argument("--height", type=int, default=120)
    p.add_argument("--max-depth", type=int, default=None)
    p.add_argument("--vpls", type=int, default=None)
    p.add_argument("--factor", type=float, default=4.0)
    p.add_argument("--rounds", default="0,1,2,3")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--stride", type=int, default=4)
    p.add_argument("--box", type=_box, action="append", default=[], metavar="NAME=X0:X1,Y0:Y1")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    scene = aic_cl.load_scene(args.scene, resx=args.width, resy=args.height)
    if args.max_depth is not None:
        scene = scene.replace(max_depth=args.max_depth)
    truth = aic_cl.read_image(args.truth)[..., :3]
    boxes = dict(args.box)
    rows = []
    for rounds in (int(r) for r in args.rounds.split(",")):
        for seed in (int(v) for v in args.seeds.split(",")):
            imp = dict(vpl_importance=args.factor, vpl_importance_rounds=rounds) if rounds else {}
            settings = RenderSettings(width=args.width, height=args.height, vpls=args.vpls, vpl_seed=seed, quiet=True,
                                      **imp)
            t0 = time.perf_counter()
            r = aic_cl.render(scene, "reference", settings=settings)
            t = time.perf_counter() - t0
            frame = prepare_frame(scene, settings)  # the same VPL set, for the pairs' terms
            try:
                row = {"rounds": rounds, "seed": seed, "time_s": t, "vpls": r.stats["vpls"],
                       **errors(r.image, truth, boxes), **spread(frame, args.stride)}
            finally:
                frame.close()
            rows.append(row)
            print(json.dumps(row), flush=True)
    print("rounds | mean / truth | RMSE / mean | 16x16 blocks / mean | " + " | ".join(boxes)
          + " | n_eff median | n_eff p10 | n_eff < 4 | time s")
    for rounds in sorted({r["rounds"] for r in rows}):
        rs = [r for r in rows if r["rounds"] == rounds]
        keys = ["mean_ratio", "rmse", "block_rmse", *boxes, "n_eff_median", "n_eff_p10", "under_4", "time_s"]
        print(f"{rounds} | " + " | ".join(f"{np.mean([r[k] for r in rs]):.3f} ({min(r[k] for r in rs):.3f}-"
                                           f"{max(r[k] for r in rs):.3f})" for k in keys))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

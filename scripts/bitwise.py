"""Bitwise regression check: the images and CDF tables a change must leave exactly as they are.

    python scripts/bitwise.py capture DIR [--sampler S]   # render the fixed set below, save each output as DIR/NAME.npy
    python scripts/bitwise.py compare A B                 # byte-for-byte comparison; exit 1 on any difference

Capture once on the code before a change and once after, on the same machine (floating-point
results may differ between CPUs, so captures are compared on one machine, not stored).  The set
covers the diffuse code paths that specialised builds must keep: the Cornell box (area light;
reference, uniform, ic, aic), Sponza (textures, sun and sky; ic, aic), two rooms (occlusion;
reference, aic, ic), and CDF tables at awkward sizes with both build methods.  ``--sampler``
renders the cache methods with that sampler (default: the settings' default).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = os.path.join(ROOT, "scenes")

RENDERS = ([("cornell-box", m, dict(width=64, height=64, vpls=256, spp=8))
            for m in ("reference", "uniform", "ic", "aic")]
           + [("sponza", m, dict(width=96, height=72, vpls=512, spp=8, cache_points=64)) for m in ("ic", "aic")]
           + [("two-rooms", m, dict(width=64, height=48, vpls=256, spp=8, cache_points=64))
              for m in ("reference", "aic", "ic")])
CDF_SIZES = ((3, 1), (7, 1000), (2, 70001), (33, 4097))
SEED = 3


def capture(out: str, sampler: str | None = None) -> None:
    import aic_cl
    from aic_cl import cdf, opencl
    from aic_cl.methods import get_method

    os.makedirs(out, exist_ok=True)
    for name, method, kw in RENDERS:
        scene = aic_cl.load_scene(os.path.join(SCENES, name, "scene.xml"), resx=kw["width"], resy=kw["height"])
        if sampler is not None and get_method(method).uses_cache:
            kw = dict(kw, sampler=sampler)
        r = aic_cl.render(scene, method=method, seed=SEED, quiet=True, **kw)
        np.save(os.path.join(out, f"{name}-{method}.npy"), r.image)
        print(f"{name:12s} {method:10s} mean {float(r.image.mean()):.6f}")
    queue = opencl.get_queue()
    rng = np.random.default_rng(5)
    for rows, n in CDF_SIZES:
        w = rng.random((rows, n)).astype(np.float32) ** 3
        w[0, : n // 3] = 0
        for method in ("rows", "blocks"):
            t = cdf.build_cdfs(queue, w, method=method)
            for attr in ("cdf", "pdf", "mass", "flags", "guide"):
                v = getattr(t, attr, None)
                if v is not None:
                    v = v.get() if hasattr(v, "get") else np.asarray(v)
                    np.save(os.path.join(out, f"cdf-{rows}x{n}-{method}-{attr}.npy"), v)
    print(f"captured {len(os.listdir(out))} outputs in {out}")


def compare(a: str, b: str) -> int:
    names = sorted(set(os.listdir(a)) | set(os.listdir(b)))
    bad = 0
    for name in names:
        pa, pb = os.path.join(a, name), os.path.join(b, name)
        if not (os.path.exists(pa) and os.path.exists(pb)):
            print(f"{name}: only in {a if os.path.exists(pa) else b}")
            bad += 1
            continue
        x, y = np.load(pa), np.load(pb)
        if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
            diff = (float(np.max(np.abs(x.astype(np.float64) - y.astype(np.float64))))
                    if x.shape == y.shape else float("nan"))
            print(f"{name}: DIFFERS (max abs difference {diff:.3g})")
            bad += 1
    print(f"{len(names) - bad} of {len(names)} outputs bitwise equal")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture", help="render the fixed set into DIR")
    c.add_argument("dir")
    c.add_argument("--sampler", default=None, help="the cache methods' sampler (default: the settings' default)")
    k = sub.add_parser("compare", help="compare two captures byte for byte")
    k.add_argument("a")
    k.add_argument("b")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.cmd == "capture":
        capture(args.dir, args.sampler)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())

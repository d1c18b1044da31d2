#!/usr/bin/env python
"""Check aic_cl's all-VPL reference renderer against Mitsuba 3's path tracer.

Both render the bundled Cornell box (``scenes/cornell-box/scene.xml``, which Mitsuba
loads as it is) at max_depth 2 (direct light only), 3 (one indirect bounce) and 6 (full
global illumination), and the means per RGB channel over the *kept* pixels are compared:

* pixels that see the light (nonzero in Mitsuba's max_depth 1 image, dilated by one
  pixel) are left out: they hold over half of the image's mean radiance and differ only
  by anti-aliasing (aic_cl traces one ray through each pixel centre, Mitsuba box-filters);
* pixels at geometric edges are left out too (``--keep-edges`` keeps them): a pixel
  whose 4 x 4 sub-pixel camera rays do not all hit one plane (same normal and offset)
  averages two surfaces in Mitsuba but not in aic_cl.

Mitsuba renders with a box pixel filter (the scene's tent filter is swapped for it) in
two independent halves of ``--spp``; the spread between the halves gives the standard
error of its per-channel means.  aic_cl renders with ``clamp_mode="rmin"`` (its
default bound, r_min = 0.03 x the scene diagonal) and ``"none"`` for ``--seeds`` VPL
seeds; the spread over seeds is the VPL noise, and rmin / none on the same VPL set is
the energy lost to the bound.  ``indirect`` is the max_depth 3 image minus the max_depth 2
image (one bounce of indirect light alone).

Mitsuba is optional (``pip install mitsuba``).  The ``llvm_ad_rgb`` variant is used when
it loads (it needs LLVM 17-19, e.g. Debian's ``libllvm19``; ``DRJIT_LIBLLVM_PATH`` is set
to that library when unset), else ``scalar_rgb``.  ``tests/test_mitsuba_compare.py``
(marked slow) imports this file and runs the same comparison with a tolerance.

    python scripts/compare_mitsuba.py --res 128 --vpls 2:4096,3:16384,6:16384 --spp 1024 --seeds 4

(the defaults; about 15 minutes on two cores, most of it aic_cl's 24 reference renders).
"""

from __future__ import annotations

import argparse
import glob
import os
import re
import sys
import time

import numpy as np

#: max_depth values rendered by both; "indirect" is derived (3 minus 2)
DEPTHS = (2, 3, 6)
CASES = ("direct", "one_bounce", "indirect", "full")
CASE_LABEL = {"direct": "direct (md 2)", "one_bounce": "one bounce (md 3)",
              "indirect": "indirect only (md 3 - md 2)", "full": "full GI (md 6)"}
CHANNELS = "RGB"
#: where Debian's libllvm19 puts the library drjit's LLVM backend loads
LLVM_CANDIDATES = ("/usr/lib/x86_64-linux-gnu/libLLVM-19.so*", "/usr/lib/*-linux-gnu/libLLVM-19.so*",
                   "/usr/lib/llvm-19/lib/libLLVM*.so*")
#: camera rays per render call (res^2 * spp of one pass): bounds the LLVM variant's memory
MAX_LANES = 1 << 22


def default_scene_path() -> str:
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.join(here, "scenes", "cornell-box", "scene.xml")
    if os.path.isfile(path):
        return path
    import aic_cl
    return aic_cl.bundled_scene("cornell-box")


# {{{ Mitsuba side

def setup_mitsuba(variant: str | None = None):
    """Import mitsuba and pick a variant: ``variant`` if given, else ``llvm_ad_rgb`` when it
    loads, else ``scalar_rgb``.  Returns ``(mi, variant_name)``."""
    if not os.environ.get("DRJIT_LIBLLVM_PATH"):
        for pattern in LLVM_CANDIDATES:
            found = sorted(p for p in glob.glob(pattern) if os.path.isfile(p))
            if found:
                os.environ["DRJIT_LIBLLVM_PATH"] = found[0]
                break
    import mitsuba as mi
    tries = [variant] if variant else ["llvm_ad_rgb", "scalar_rgb"]
    errors = []
    for name in tries:
        try:
            mi.set_variant(name)
            if name.startswith("llvm"):
                # The backend is only really exercised by a first kernel: run a trivial one
                import drjit as dr
                dr.eval(mi.Float(np.arange(4, dtype=np.float32)) * 2)
            return mi, name
        except Exception as exc:  # no LLVM library, or one drjit refuses
            errors.append(f"{name}: {exc}")
    raise RuntimeError("no usable Mitsuba variant: " + "; ".join(errors))


def box_filter_xml(path: str) -> str:
    """The scene file's text with its film's reconstruction filter replaced by a box."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    new, n = re.subn(r"<rfilter\b[^>]*?(/>|>.*?</rfilter>)", '<rfilter type="box"/>', text, flags=re.S)
    if n == 0:  # no filter given: Mitsuba's default is a Gaussian, so add a box to the film
        new, n = re.subn(r"(<film\b[^>]*>)", r'\1<rfilter type="box"/>', text, count=1)
    if n == 0:
        raise ValueError(f"{path}: no <film> to give a box filter")
    return new


class MitsubaScenes:
    """Mitsuba renders of one scene file with a box filter, per max_depth."""

    def __init__(self, mi, path: str, res: int):
        self.mi = mi
        self.path = path
        self.res = int(res)
        self.xml = box_filter_xml(path)
        resolver = mi.file_resolver() if hasattr(mi, "file_resolver") else mi.Thread.thread().file_resolver()
        resolver.prepend(os.path.dirname(os.path.abspath(path)))

    def load(self, max_depth: int, spp: int):
        return self.mi.load_string(self.xml, resx=self.res, resy=self.res, max_depth=max_depth, spp=spp)

    def render(self, max_depth: int, spp: int, seed: int) -> np.ndarray:
        """(H, W, 3) float64, ``spp`` samples per pixel in passes of at most MAX_LANES rays."""
        per_pass = max(1, min(spp, MAX_LANES // (self.res * self.res)))
        total = np.zeros((self.res, self.res, 3))
        done, k = 0, 0
        while done < spp:
            n = min(per_pass, spp - done)
            scene = self.load(max_depth, n)
            img = np.asarray(self.mi.render(scene, seed=seed * 1000 + k), dtype=np.float64)[..., :3]
            total += img * n
            done += n
            k += 1
        return total / spp

    def render_halves(self, max_depth: int, spp: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Two independent renders of ``spp // 2`` samples each (their mean is the estimate)."""
        half = max(1, spp // 2)
        return self.render(max_depth, half, 2 * seed), self.render(max_depth, half, 2 * seed + 1)

    def light_mask(self, spp: int = 64) -> np.ndarray:
        """Pixels that see an emitter (max_depth 1 image nonzero), dilated by one pixel."""
        img = self.render(1, spp, seed=7)
        return dilate(img.max(axis=-1) > 0)

    def edge_mask(self, n: int = 4) -> np.ndarray:
        """Pixels whose n x n sub-pixel camera rays do not all hit one plane (or all miss)."""
        mi = self.mi
        scene = self.load(1, 1)
        sensor = scene.sensors()[0]
        res = self.res
        off = (np.arange(n) + 0.5) / n
        ys, xs, oy, ox = np.meshgrid(np.arange(res), np.arange(res), off, off, indexing="ij")
        fx = ((xs + ox) / res).ravel()
        fy = ((ys + oy) / res).ravel()
        if mi.variant().startswith("scalar"):
            pos = np.zeros((fx.size, 3))
            nrm = np.zeros((fx.size, 3))
            valid = np.zeros(fx.size, bool)
            for i in range(fx.size):
                ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(fx[i], fy[i]), mi.Point2f(0.5, 0.5))
                si = scene.ray_intersect(ray)
                valid[i] = bool(si.is_valid())
                if valid[i]:
                    pos[i], nrm[i] = np.array(si.p), np.array(si.n)
        else:
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(fx.astype(np.float32), fy.astype(np.float32)),
                                       mi.Point2f(0.5, 0.5))
            si = scene.ray_intersect(ray)
            valid = np.asarray(si.is_valid(), bool)
            pos = np.asarray(si.p, np.float64).reshape(3, -1).T
            nrm = np.asarray(si.n, np.float64).reshape(3, -1).T
            pos = np.where(valid[:, None], pos, 0.0)
            nrm = np.where(valid[:, None], nrm, 0.0)
        s = n * n
        valid = valid.reshape(res, res, s)
        pos = pos.reshape(res, res, s, 3)
        nrm = nrm.reshape(res, res, s, 3)
        lo, hi = pos[valid].min(axis=0), pos[valid].max(axis=0)
        tol = 1e-4 * float(np.linalg.norm(hi - lo))
        n0, p0 = nrm[:, :, :1], pos[:, :, :1]
        same_normal = np.einsum("hwsk,hwsk->hws", nrm, np.broadcast_to(n0, nrm.shape)) > 0.999
        same_plane = np.abs(np.einsum("hwsk,hwsk->hws", pos - p0, np.broadcast_to(n0, pos.shape))) < tol
        all_miss = ~valid.any(axis=-1)
        one_plane = (valid.all(axis=-1) & (same_normal & same_plane).all(axis=-1)) | all_miss
        return ~one_plane

# }}}


def dilate(mask: np.ndarray, r: int = 1) -> np.ndarray:
    """Binary dilation of a 2-D mask by a (2r+1)^2 square."""
    out = mask.copy()
    h, w = mask.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            src = mask[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)]
            out[max(0, dy):h - max(0, -dy), max(0, dx):w - max(0, -dx)] |= src
    return out


# {{{ aic_cl side

def aic_render(path: str, res: int, max_depth: int, vpls: int, vpl_seed: int, clamp_mode: str):
    """aic_cl's reference image (H, W, 3) float64 and its stats."""
    import aic_cl
    scene = aic_cl.load_scene(path, resx=res, resy=res, max_depth=max_depth)
    r = aic_cl.render(scene, method="reference", vpls=vpls, vpl_seed=vpl_seed, clamp_mode=clamp_mode,
                      clamp=None, quiet=True)
    return np.asarray(r.image, np.float64), r.stats


def cases(images: dict) -> dict:
    """{max_depth: image} -> {case: image} (``indirect`` = md 3 - md 2)."""
    out = {}
    if 2 in images:
        out["direct"] = images[2]
    if 3 in images:
        out["one_bounce"] = images[3]
    if 2 in images and 3 in images:
        out["indirect"] = images[3] - images[2]
    if 6 in images:
        out["full"] = images[6]
    return out


def channel_means(img: np.ndarray, keep: np.ndarray) -> np.ndarray:
    return img[keep].mean(axis=0)


def mean_stderr(a: np.ndarray, b: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Standard error per channel of the kept-pixel mean of (a + b) / 2, for two independent
    renders a, b with independent pixels: sqrt(sum_p ((a_p - b_p) / 2)^2) / K."""
    d = (a[keep] - b[keep]) / 2
    return np.sqrt((d * d).sum(axis=0)) / d.shape[0]


def rel_diff(aic: dict, ref: dict, keep: np.ndarray) -> dict:
    """{case: (3,) mean relative difference aic / ref - 1 of the kept-pixel channel means}."""
    return {c: channel_means(aic[c], keep) / channel_means(ref[c], keep) - 1 for c in ref if c in aic}

# }}}


def vpls_by_depth(vpls) -> dict:
    """``4096`` or ``{2: 4096, 3: 16384}`` or ``"2:4096,3:16384,6:16384"`` -> {max_depth: count}."""
    if isinstance(vpls, dict):
        return {d: int(vpls[d]) for d in DEPTHS}
    if isinstance(vpls, str) and ":" in vpls:
        pairs = dict(item.split(":") for item in vpls.split(","))
        return {d: int(pairs[str(d)]) for d in DEPTHS}
    return {d: int(vpls) for d in DEPTHS}


def aic_cases(path: str, res: int, vpls, vpl_seed: int, clamp_mode: str):
    """aic_cl's images per case for one VPL seed, and the render seconds (all depths)."""
    imgs, t = {}, 0.0
    for d, n in vpls_by_depth(vpls).items():
        imgs[d], st = aic_render(path, res, d, n, vpl_seed, clamp_mode)
        t += st["time_s"]
    return cases(imgs), t


def mitsuba_reference(path: str, res: int, spp: int, keep_edges: bool = False, variant: str | None = None):
    """Mitsuba's side: ``(variant, masks, images, means, rel_se)``; masks has light, edge, keep;
    images / means / rel_se are per case (see :data:`CASES`)."""
    mi, variant = setup_mitsuba(variant)
    ms = MitsubaScenes(mi, path, res)
    light = ms.light_mask()
    edge = ms.edge_mask() if not keep_edges else np.zeros_like(light)
    keep = ~light & ~edge
    halves = {d: ms.render_halves(d, spp) for d in DEPTHS}
    mit_a, mit_b = cases({d: h[0] for d, h in halves.items()}), cases({d: h[1] for d, h in halves.items()})
    mit = {c: (mit_a[c] + mit_b[c]) / 2 for c in mit_a}
    means = {c: channel_means(mit[c], keep) for c in mit}
    rel_se = {c: mean_stderr(mit_a[c], mit_b[c], keep) / means[c] for c in mit}
    return variant, {"light": light, "edge": edge, "keep": keep}, mit, means, rel_se


def run(path: str | None = None, res: int = 128, vpls=4096, spp: int = 1024, seeds: int = 4,
        clamp_modes=("rmin", "none"), keep_edges: bool = False, variant: str | None = None,
        log=print) -> dict:
    """The whole comparison; returns every number the table prints (see :func:`table`).
    ``vpls``: one count for every max_depth, or per max_depth (see :func:`vpls_by_depth`)."""
    path = path or default_scene_path()
    vpls = vpls_by_depth(vpls)
    out = {"res": res, "vpls": vpls, "spp": spp, "seeds": seeds, "scene": path}
    t0 = time.perf_counter()
    out["variant"], out["masks"], mit, out["mitsuba_mean"], out["mitsuba_rel_se"] = mitsuba_reference(
        path, res, spp, keep_edges, variant)
    light, edge, keep = out["masks"]["light"], out["masks"]["edge"], out["masks"]["keep"]
    out["pixels"] = {"total": int(light.size), "light": int(light.sum()), "edge": int((edge & ~light).sum()),
                     "kept": int(keep.sum())}
    out["mitsuba_time_s"] = time.perf_counter() - t0
    out["mitsuba_images"] = mit
    log(f"mitsuba {out['variant']}: {out['mitsuba_time_s']:.1f} s ({res}x{res}, {spp} spp x {len(DEPTHS)} depths)")

    diffs = {m: [] for m in clamp_modes}   # per clamp mode, per seed: {case: (3,)}
    aic_images = {m: [] for m in clamp_modes}
    times = {m: [] for m in clamp_modes}
    for mode in clamp_modes:
        for s in range(seeds):
            c, t = aic_cases(path, res, vpls, s, mode)
            aic_images[mode].append(c)
            diffs[mode].append(rel_diff(c, mit, keep))
            times[mode].append(t)
            log(f"aic_cl clamp={mode} vpl_seed={s}: {t:.1f} s for max_depth {DEPTHS}, VPLs {tuple(vpls.values())}")
    out["aic_time_s"] = times
    out["aic_images"] = aic_images
    out["rel_diff"] = diffs
    # Seed spread of the relative difference: the VPL noise of one render
    out["seed_std"] = {m: {c: np.std([d[c] for d in diffs[m]], axis=0, ddof=1) if seeds > 1 else np.full(3, np.nan)
                           for c in mit} for m in clamp_modes}
    out["seed_mean"] = {m: {c: np.mean([d[c] for d in diffs[m]], axis=0) for c in mit} for m in clamp_modes}
    if "rmin" in clamp_modes and "none" in clamp_modes:
        # Paired (same VPL set): the energy the r_min bound removes, per seed, averaged
        out["clamp_effect"] = {c: np.mean([channel_means(aic_images["rmin"][s][c], keep)
                                           / channel_means(aic_images["none"][s][c], keep) - 1
                                           for s in range(seeds)], axis=0) for c in mit}
    out["time_s"] = time.perf_counter() - t0
    return out


def _pct(v) -> str:
    return " ".join(f"{100 * x:+6.2f}" for x in v)


def table(r: dict) -> str:
    """The numbers of :func:`run` as a Markdown table (percent, per channel R G B)."""
    modes = list(r["rel_diff"])
    px = r["pixels"]
    counts, depths = "/".join(map(str, r["vpls"].values())), "/".join(map(str, r["vpls"]))
    lines = [f"scene {os.path.basename(os.path.dirname(r['scene']))}, {r['res']}x{r['res']}, aic_cl reference "
             f"with {counts} VPLs (max_depth {depths}) x {r['seeds']} vpl_seeds, Mitsuba {r['variant']} path tracer "
             f"{r['spp']} spp (box filter)",
             f"pixels kept {px['kept']} of {px['total']} (light {px['light']} incl. 1-px dilation, "
             f"geometric edges {px['edge']})", "",
             "relative differences in %, per channel R G B; aic_cl vs Mitsuba means over the kept pixels", ""]
    head = ["case", "Mitsuba mean (R G B)", "Mitsuba s.e."]
    for m in modes:
        head += [f"{m}: seed 0", f"{m}: mean of seeds", f"{m}: seed s.d."]
    if "clamp_effect" in r:
        head.append("rmin / none - 1")
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for c in r["mitsuba_mean"]:
        row = [CASE_LABEL[c], " ".join(f"{x:.4f}" for x in r["mitsuba_mean"][c]), _pct(r["mitsuba_rel_se"][c])]
        for m in modes:
            row += [_pct(r["rel_diff"][m][0][c]), _pct(r["seed_mean"][m][c]), _pct(r["seed_std"][m][c])]
        if "clamp_effect" in r:
            row.append(_pct(r["clamp_effect"][c]))
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append(f"times: Mitsuba {r['mitsuba_time_s']:.1f} s (all depths, masks); aic_cl per seed (3 depths) "
                 + ", ".join(f"{m} {np.mean(t):.1f} s" for m, t in r["aic_time_s"].items())
                 + f"; total {r['time_s']:.1f} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=None, help="Mitsuba 3 XML scene (default: the bundled Cornell box)")
    ap.add_argument("--res", type=int, default=128, help="image side in pixels (default 128)")
    ap.add_argument("--vpls", default="2:4096,3:16384,6:16384",
                    help="aic_cl VPL count, or per max_depth as 2:4096,3:16384,6:16384 (the default)")
    ap.add_argument("--spp", type=int, default=1024, help="Mitsuba samples per pixel, both halves (default 1024)")
    ap.add_argument("--seeds", type=int, default=4, help="aic_cl vpl_seeds 0..N-1 (default 4)")
    ap.add_argument("--clamp", default="rmin,none", help="aic_cl clamp modes, comma separated (default rmin,none)")
    ap.add_argument("--keep-edges", action="store_true", help="keep pixels at geometric edges")
    ap.add_argument("--variant", default=None, help="Mitsuba variant (default llvm_ad_rgb, else scalar_rgb)")
    ap.add_argument("--save", default=None, help="write the images and masks to this .npz")
    a = ap.parse_args(argv)
    r = run(a.scene, a.res, a.vpls, a.spp, a.seeds, tuple(a.clamp.split(",")), a.keep_edges, a.variant,
            log=lambda s: print(s, file=sys.stderr, flush=True))
    print(table(r))
    if a.save:
        arrays = {f"mask_{k}": v for k, v in r["masks"].items()}
        arrays.update({f"mitsuba_{c}": v for c, v in r["mitsuba_images"].items()})
        for m, per_seed in r["aic_images"].items():
            for s, imgs in enumerate(per_seed):
                arrays.update({f"aic_{m}_{s}_{c}": v for c, v in imgs.items()})
        np.savez_compressed(a.save, **arrays)
    return 0


if __name__ == "__main__":
    sys.exit(main())

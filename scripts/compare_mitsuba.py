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

Mitsuba comes with the ``test`` extra.  The ``llvm_ad_rgb`` variant is used where an LLVM
17-19 library works (``aic_cl.groundtruth.setup_mitsuba`` probes it), else ``scalar_rgb``;
the masks, filter and variant code are ``aic_cl.groundtruth``'s.  ``tests/test_mitsuba_compare.py``
(marked slow) imports this file and runs the same comparison with a tolerance.

    python scripts/compare_mitsuba.py --res 128 --vpls 2:4096,3:16384,6:16384 --spp 1024 --seeds 4

(the defaults; about 15 minutes on two cores, most of it aic_cl's 24 reference renders).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from aic_cl.groundtruth import dilate, edge_mask, edit_xml, setup_mitsuba  # noqa: F401 (re-exported)

#: max_depth values rendered by both; "indirect" is derived (3 minus 2)
DEPTHS = (2, 3, 6)
CASES = ("direct", "one_bounce", "indirect", "full")
CASE_LABEL = {"direct": "direct (md 2)", "one_bounce": "one bounce (md 3)",
              "indirect": "indirect only (md 3 - md 2)", "full": "full GI (md 6)"}
CHANNELS = "RGB"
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

def box_filter_xml(path: str) -> str:
    """The scene file's text with its film's reconstruction filter replaced by a box."""
    with open(path, encoding="utf-8") as f:
        return edit_xml(f.read(), path)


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
        """Pixels on geometric edges (:func:`aic_cl.groundtruth.edge_mask`)."""
        return edge_mask(self.mi, self.load(1, 1), n)

# }}}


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

"""Ground truth from Mitsuba 3's path tracer, and the statistics that compare aic_cl with it.

Mitsuba is optional (the ``test`` and ``mitsuba`` extras install it); nothing here imports it
before :func:`setup_mitsuba` is called.  One library for the tests
(``tests/test_mitsuba_*.py``) and the scripts (``scripts/compare_mitsuba*.py``,
``scripts/validate_mitsuba.py``):

* :func:`setup_mitsuba` picks the variant: ``llvm_ad_rgb`` when an LLVM 17-19 library
  works (``DRJIT_LIBLLVM_PATH``, else the usual install places; each candidate is probed in
  a subprocess first, so a library that crashes drjit cannot take the caller down), else
  ``scalar_rgb``.
* :func:`edit_xml` / :func:`stage_scene` give a scene file the comparison's film (size, box
  filter), integrator depth and sample count, without touching the original; a staged copy
  links the original's folders and decompresses ``models/*.obj.gz`` (aic_cl reads them,
  Mitsuba does not).
* :class:`MitsubaTruth` renders one scene file in independent batches: the mean image, the
  per-pixel variance of that mean (from the batches' spread), the pixels that see an emitter
  and the pixels on geometric edges.
* :func:`aic_reference` renders aic_cl's all-VPL reference of the same file.
* :func:`render_rounds` renders rounds of a few samples per pixel until a sample count or a
  time budget (what ``scripts/groundtruth.py`` and the Mitsuba curve of ``aic-compare`` use);
  :class:`MitsubaCurve` is that curve: Mitsuba's path tracer at the comparison's budgets.
* :func:`channel_means`, :func:`mean_se`, :func:`block_sums`, :func:`block_ratios` and
  :func:`table_row` are the statistics: means per channel over the kept pixels, their
  standard errors, and 8 x 8 block luminance ratios.
"""

from __future__ import annotations

import glob
import gzip
import json
import os
import re
import shutil
import subprocess
import sys
import time

import numpy as np

from .contrib import LUMINANCE

__all__ = ["setup_mitsuba", "find_llvm", "edit_xml", "stage_scene", "edge_mask", "MitsubaTruth", "aic_reference",
           "dilate", "render_rounds", "MitsubaCurve", "channel_means", "mean_se", "block_sums", "block_ratios", "table_row", "cached_truth", "compare",
           "LUMINANCE"]

#: where LLVM 17-19 shared libraries usually live (Debian / Ubuntu packages, llvm.org builds)
LLVM_GLOBS = tuple(f"{d}/libLLVM{sep}{v}*.so*" for v in (19, 18, 17) for sep in ("-", ".so.")
                   for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", f"/usr/lib/llvm-{v}/lib",
                             "/usr/lib64", "/usr/local/lib"))
#: camera rays per Mitsuba render call: bounds the LLVM variant's memory
MAX_LANES = 1 << 22

_PROBE = ("import numpy as np, mitsuba as mi, drjit as dr; mi.set_variant('llvm_ad_rgb'); "
          "x = mi.Float([1.0, 2.0]) * 2; dr.eval(x); assert np.allclose(np.array(x), [2, 4]); print('ok')")
_llvm_found: dict = {}


def find_llvm() -> str | None:
    """An LLVM library that drjit's LLVM backend runs a kernel with, or ``None``.

    ``DRJIT_LIBLLVM_PATH`` first, then :data:`LLVM_GLOBS`; each tried in a fresh Python
    (``DRJIT_LIBLLVM_PATH`` set to it), so a crash or hang (60 s) only rules it out.
    """
    if "path" in _llvm_found:
        return _llvm_found["path"]
    env_path = os.environ.get("DRJIT_LIBLLVM_PATH")
    cands = [env_path] if env_path else []
    for pattern in LLVM_GLOBS:
        cands += sorted(p for p in glob.glob(pattern) if os.path.isfile(p))
    found = None
    seen = set()
    for c in cands:
        real = os.path.realpath(c)
        if real in seen:
            continue
        seen.add(real)
        env = dict(os.environ, DRJIT_LIBLLVM_PATH=c)
        try:
            p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=60)
        except (subprocess.TimeoutExpired, OSError):
            continue
        if p.returncode == 0 and p.stdout.strip().endswith("ok"):
            found = c
            break
    _llvm_found["path"] = found
    return found


def setup_mitsuba(variant: str | None = None):
    """Import mitsuba and set a variant: ``variant`` if given, else ``llvm_ad_rgb`` when
    :func:`find_llvm` finds a working library, else ``scalar_rgb``.  Returns ``(mi, name)``.
    ``AIC_MITSUBA_VARIANT`` in the environment overrides the default choice."""
    variant = variant or os.environ.get("AIC_MITSUBA_VARIANT") or None
    if variant is None or variant.startswith("llvm"):
        lib = find_llvm()
        if lib is not None:
            os.environ["DRJIT_LIBLLVM_PATH"] = lib
        elif variant is not None:
            raise RuntimeError(f"Mitsuba variant {variant} needs LLVM 17-19; none works here")
        variant = variant or ("llvm_ad_rgb" if lib is not None else "scalar_rgb")
    import mitsuba as mi
    mi.set_variant(variant)
    return mi, variant


# {{{ scene files

def _sub_one(pattern: str, repl, text: str, what: str, path: str, flags=re.S) -> str:
    new, n = re.subn(pattern, repl, text, count=1, flags=flags)
    if n == 0:
        raise ValueError(f"{path}: no {what} to edit")
    return new


def edit_xml(text: str, path: str = "scene", width: int | None = None, height: int | None = None,
             max_depth: int | None = None, spp: int | None = None, box_filter: bool = True) -> str:
    """The scene text with its film's size, reconstruction filter (a box, as aic_cl's pixel
    centres need), integrator ``max_depth`` and sampler ``sample_count`` replaced (the
    camelCase names of 0.5 files too).  ``None`` leaves that part as it is.  The 0.5 film's
    ``high_quality_edges`` (an option Mitsuba 3 refuses as unreferenced) is dropped."""
    text = re.sub(r'<boolean\s+name="high_?[qQ]uality_?[eE]dges"[^>]*/>', "", text)
    def set_int(block_tag, names, value, text):
        m = re.search(rf"<{block_tag}\b[^>]*?(/>|>.*?</{block_tag}>)", text, flags=re.S)
        if m is None:
            raise ValueError(f"{path}: no <{block_tag}> to edit")
        block = m.group(0)
        pat = rf'(<integer\s+name="(?:{"|".join(names)})"\s+value=")[^"]*(")'
        new, n = re.subn(pat, rf"\g<1>{int(value)}\g<2>", block, count=1)
        if n == 0:
            if block.endswith("/>"):
                new = block[:-2] + f'><integer name="{names[-1]}" value="{int(value)}"/></{block_tag}>'
            else:
                new = re.sub(r"(<%s\b[^>]*>)" % block_tag, rf'\1<integer name="{names[-1]}" value="{int(value)}"/>',
                             block, count=1)
        return text[:m.start()] + new + text[m.end():]

    if max_depth is not None:
        text = set_int("integrator", ("maxDepth", "max_depth"), max_depth, text)
    if width is not None:
        text = set_int("film", ("width",), width, text)
    if height is not None:
        text = set_int("film", ("height",), height, text)
    if spp is not None:
        text = set_int("sampler", ("sampleCount", "sample_count"), spp, text)
    if box_filter:
        new, n = re.subn(r"<rfilter\b[^>]*?(/>|>.*?</rfilter>)", '<rfilter type="box"/>', text, flags=re.S)
        if n == 0:  # no filter: Mitsuba's default is a Gaussian, so give the film a box
            new = _sub_one(r"(<film\b[^>]*>)", r'\1<rfilter type="box"/>', text, "<film>", path)
        text = new
    return text


def stage_scene(src: str, folder: str, name: str = "scene.xml", **edits) -> str:
    """Write ``src`` edited by :func:`edit_xml` (``edits``) to ``folder/name`` and make the
    original's files reachable from there: every entry beside ``src`` is linked, except
    ``models/`` holding ``*.obj.gz``, which is copied decompressed (once; Mitsuba reads no
    ``.gz``).  Returns the new file's path."""
    src = os.path.abspath(src)
    base = os.path.dirname(src)
    os.makedirs(folder, exist_ok=True)
    for entry in sorted(os.listdir(base)):
        full, dst = os.path.join(base, entry), os.path.join(folder, entry)
        if full == src or entry.endswith(".xml") or os.path.lexists(dst):
            continue
        if os.path.isdir(full) and glob.glob(os.path.join(full, "*.obj.gz")):
            os.makedirs(dst + ".part", exist_ok=True)
            for f in sorted(os.listdir(full)):
                s = os.path.join(full, f)
                if f.endswith(".obj.gz"):
                    with gzip.open(s, "rb") as fi, open(os.path.join(dst + ".part", f[:-3]), "wb") as fo:
                        shutil.copyfileobj(fi, fo)
                else:
                    os.symlink(s, os.path.join(dst + ".part", f))
            os.rename(dst + ".part", dst)
        else:
            os.symlink(full, dst)
    with open(src, encoding="utf-8") as f:
        text = edit_xml(f.read(), src, **edits)
    out = os.path.join(folder, name)
    with open(out, "w", encoding="utf-8") as f:
        f.write(text)
    return out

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


def edge_mask(mi, scene, n: int = 4, cos_max: float = 0.95, rel_plane: float = 0.01) -> np.ndarray:
    """Pixels on a geometric edge: their n x n sub-pixel camera rays do not all hit, or
    hit with normals more than ``acos(cos_max)`` (18 degrees) from the first sub-ray's, or
    off the first hit's tangent plane by more than ``rel_plane`` x its distance.  A
    curved surface (a sphere's pixel spans a few degrees of normal) is not an edge; a
    crease, a silhouette or a step between parallel planes is."""
    sensor = scene.sensors()[0]
    w, h = (int(x) for x in sensor.film().crop_size())
    off = (np.arange(n) + 0.5) / n
    ys, xs, oy, ox = np.meshgrid(np.arange(h), np.arange(w), off, off, indexing="ij")
    fx = ((xs + ox) / w).ravel()
    fy = ((ys + oy) / h).ravel()
    if mi.variant().startswith("scalar"):
        pos = np.zeros((fx.size, 3))
        nrm = np.zeros((fx.size, 3))
        dist = np.zeros(fx.size)
        valid = np.zeros(fx.size, bool)
        for i in range(fx.size):
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(fx[i], fy[i]), mi.Point2f(0.5, 0.5))
            si = scene.ray_intersect(ray)
            valid[i] = bool(si.is_valid())
            if valid[i]:
                pos[i], nrm[i], dist[i] = np.array(si.p), np.array(si.n), float(si.t)
    else:
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(fx.astype(np.float32), fy.astype(np.float32)),
                                   mi.Point2f(0.5, 0.5))
        si = scene.ray_intersect(ray)
        valid = np.asarray(si.is_valid(), bool)
        pos = np.where(valid[:, None], np.asarray(si.p, np.float64).reshape(3, -1).T, 0.0)
        nrm = np.where(valid[:, None], np.asarray(si.n, np.float64).reshape(3, -1).T, 0.0)
        dist = np.where(valid, np.asarray(si.t, np.float64).ravel(), 0.0)
    s = n * n
    valid = valid.reshape(h, w, s)
    pos = pos.reshape(h, w, s, 3)
    nrm = nrm.reshape(h, w, s, 3)
    tol = rel_plane * dist.reshape(h, w, s)[:, :, :1]
    n0, p0 = nrm[:, :, :1], pos[:, :, :1]
    same_normal = np.einsum("hwsk,hwsk->hws", nrm, np.broadcast_to(n0, nrm.shape)) > cos_max
    same_plane = np.abs(np.einsum("hwsk,hwsk->hws", pos - p0, np.broadcast_to(n0, pos.shape))) <= tol
    all_miss = ~valid.any(axis=-1)
    one_surface = (valid.all(axis=-1) & (same_normal & same_plane).all(axis=-1)) | all_miss
    return ~one_surface


def declared_params(path: str) -> set:
    """The ``$`` parameters a Mitsuba scene file declares (its ``<default name=...>``)."""
    with open(path, encoding="utf-8") as f:
        return set(re.findall(r'<default\s+name="([^"]+)"', f.read()))


class MitsubaTruth:
    """Mitsuba renders of one scene file: ``path`` is loaded with ``params`` (its ``$name``
    parameters, e.g. ``resx``, ``max_depth``); each render call is given its samples per
    pixel.  The film should already have a box filter (:func:`edit_xml`)."""

    def __init__(self, mi, path: str, **params):
        self.mi = mi
        self.path = os.path.abspath(path)
        self.params = params

    def load(self, **extra):
        kw = dict(self.params)
        kw.update(extra)
        return self.mi.load_file(self.path, **kw)

    def _size(self, scene):
        film = scene.sensors()[0].film()
        w, h = (int(x) for x in film.crop_size())
        return h, w

    def render(self, spp: int, batches: int = 4, seed: int = 0, **extra):
        """``batches`` independent renders of ``spp // batches`` samples each (split further
        to at most :data:`MAX_LANES` rays a call).  Returns ``(mean (H, W, 3), var (H, W, 3),
        seconds)``: ``var`` is the per-pixel variance *of the mean*, the batches' sample
        variance / batches (pixels are independent: Mitsuba's ``independent`` sampler)."""
        mi = self.mi
        t0 = time.perf_counter()
        per_batch = max(1, spp // batches)
        scene = self.load(**extra)
        h, w = self._size(scene)
        per_call = max(1, min(per_batch, MAX_LANES // (h * w)))
        imgs = []
        for b in range(batches):
            acc, done, k = np.zeros((h, w, 3)), 0, 0
            while done < per_batch:
                n = min(per_call, per_batch - done)
                img = mi.render(scene, spp=n, seed=(seed * 1000 + b) * 1000 + k)
                acc += np.asarray(img, np.float64)[..., :3] * n
                done += n
                k += 1
            imgs.append(acc / per_batch)
        imgs = np.stack(imgs)
        var = imgs.var(axis=0, ddof=1) / batches if batches > 1 else np.full(imgs.shape[1:], np.nan)
        return imgs.mean(axis=0), var, time.perf_counter() - t0

    def _declared(self) -> set:
        if not hasattr(self, "_decl"):
            self._decl = declared_params(self.path)
        return self._decl

    def light_mask(self, spp: int = 16) -> np.ndarray:
        """Pixels that see an emitter (max_depth 1 image nonzero), dilated by one pixel."""
        extra = {"max_depth": 1} if "max_depth" in self._declared() else {}
        if not extra:
            raise ValueError(f"{self.path}: declares no $max_depth; stage it with max_depth=1 for the light mask")
        img, _, _ = self.render(spp, batches=1, seed=7, **extra)
        return dilate(img.max(axis=-1) > 0)

    def edge_mask(self, n: int = 4, **kw) -> np.ndarray:
        """:func:`edge_mask` of this scene."""
        return edge_mask(self.mi, self.load(), n, **kw)


def render_rounds(mi, scene, chunk: int = 8, spp: int | None = None, time_budget: float | None = None,
                  seed: int = 0) -> tuple[np.ndarray, dict]:
    """The mean of rounds of ``chunk`` samples per pixel of a loaded Mitsuba ``scene``, each
    with its own seed, until ``spp`` samples or until one more round would pass ``time_budget``
    seconds (at least one round); round k has seed ``seed * 1000003 + k`` (mod 2^32).  Returns ``(image (H, W, 3) float64, info)``: info has
    ``spp``, ``rounds``, ``time_s`` and ``round_means`` (each round's image mean, whose spread
    estimates the standard error of the mean)."""
    if spp is None and time_budget is None:
        raise ValueError("render_rounds needs spp or time_budget")
    t0 = time.perf_counter()
    acc, means, rounds = None, [], 0
    while True:
        img = np.asarray(mi.render(scene, spp=chunk, seed=(seed * 1_000_003 + rounds) % 2 ** 32), np.float64)[..., :3]
        acc = img if acc is None else acc + img
        means.append(float(img.mean()))
        rounds += 1
        elapsed = time.perf_counter() - t0
        if spp is not None and rounds * chunk >= spp:
            break
        if time_budget is not None and elapsed * (rounds + 1) / rounds > time_budget:
            break
    return acc / rounds, {"spp": rounds * chunk, "rounds": rounds, "time_s": time.perf_counter() - t0,
                          "round_means": means}


class MitsubaCurve:
    """Mitsuba 3's path tracer on the scene file of a comparison, at its budgets: the error an
    unbiased path tracer reaches in the same wall time on the same machine.

    The file is staged (:func:`stage_scene`) with the comparison's film size and integrator
    depth, its own reconstruction filter kept; ``params`` are the file's ``$`` parameters
    (those it declares).  :meth:`load` loads it and renders two warm-up rounds (Mitsuba's
    kernel compilation is left out of the timed renders, as aic_cl's kernel builds are);
    :meth:`render` is one timed render of ``budget`` seconds in rounds of :attr:`chunk` spp,
    chosen so that the smallest budget holds about 8 rounds.
    """

    def __init__(self, scene_path: str, width: int, height: int, max_depth: int, params: dict | None = None,
                 variant: str | None = None, folder: str | None = None):
        self.scene_path, self.width, self.height, self.max_depth = scene_path, width, height, max_depth
        self.params = dict(params or {})
        self.variant_wanted = variant
        self.folder = folder
        self.mi = self.scene = self.variant = None
        self.chunk = 1
        self.round_s = float("nan")

    def load(self, smallest_budget: float):
        """Import Mitsuba, stage and load the scene, warm it up and choose :attr:`chunk`.
        Raises ``ValueError`` (with Mitsuba's message) when Mitsuba cannot load the file."""
        import tempfile
        self.mi, self.variant = setup_mitsuba(self.variant_wanted)
        folder = self.folder or tempfile.mkdtemp(prefix="aic-mitsuba-")
        staged = stage_scene(self.scene_path, folder, width=self.width, height=self.height,
                             max_depth=self.max_depth, box_filter=False)
        declared = declared_params(self.scene_path)
        kw = {k: str(v) for k, v in self.params.items() if k in declared}
        try:
            self.scene = self.mi.load_file(staged, **kw)
        except Exception as exc:  # Mitsuba raises RuntimeError with its parser's message
            raise ValueError(f"Mitsuba cannot load {self.scene_path}: {str(exc).strip().splitlines()[-1]}") from None
        render_rounds(self.mi, self.scene, chunk=1, spp=1, seed=1000)
        _, info = render_rounds(self.mi, self.scene, chunk=1, spp=1, seed=1001)
        self.round_s = info["time_s"]
        target = smallest_budget / 8
        self.chunk = int(max(1, min(1024, 2 ** np.floor(np.log2(max(target / max(self.round_s, 1e-6), 1))))))
        return self

    def render(self, budget: float, seed: int) -> tuple[np.ndarray, dict]:
        """One timed render of ``budget`` seconds: ``(image, info)`` as :func:`render_rounds`."""
        return render_rounds(self.mi, self.scene, chunk=self.chunk, time_budget=budget, seed=seed)


def aic_reference(path: str, vpls: int, vpl_seed: int = 0, clamp_mode: str = "rmin", passes: int = 1,
                  compensate: int = 0, camera_seed: int = 0, **params):
    """aic_cl's all-VPL reference of ``path`` (``params``: the loader's ``$name`` values):
    ``(image (H, W, 3) float64, stats)``.

    ``passes`` 1: one camera ray through each pixel centre; more: that many camera passes
    jittered within the pixel and splatted with the scene film's filter (the box of a
    staged scene, :func:`edit_xml`), so each pixel is the area average Mitsuba's film
    computes: thin features (edges one or two pixels wide) then weigh as in Mitsuba.
    The VPL set is the same every pass; the cost grows with ``passes``.  ``camera_seed``
    decides the jitter (``RenderSettings.camera_seed``): renders that should have
    independent jitter, e.g. one per VPL seed whose spread measures the noise, give
    different ones.  ``compensate`` K > 0 pays the bound's loss back by K levels of
    gathering (``RenderSettings.compensate``).
    """
    import aic_cl
    scene = aic_cl.load_scene(path, **params)
    film = {} if passes == 1 else {"pixel_filter": "scene", "spp": passes, "camera_seed": camera_seed}
    if compensate:
        film["compensate"] = compensate
    r = aic_cl.render(scene, method="reference", vpls=vpls, vpl_seed=vpl_seed, clamp_mode=clamp_mode,
                      clamp=None, quiet=True, **film)
    return np.asarray(r.image, np.float64), r.stats


# {{{ statistics

def channel_means(img: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(3,) mean per channel over the kept pixels."""
    return img[keep].mean(axis=0)


def mean_se(var: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(3,) standard error of :func:`channel_means` for independent pixels of variance ``var``."""
    return np.sqrt(var[keep].sum(axis=0)) / max(1, int(keep.sum()))


def block_sums(img: np.ndarray, keep: np.ndarray, block: int = 8):
    """Luminance summed over the kept pixels of each ``block`` x ``block`` block (partial
    blocks at the right / bottom edge included): ``(sums (by, bx), kept counts (by, bx))``.
    ``img`` may be an (H, W, 3) image or an (H, W) per-pixel quantity (e.g. a variance of
    luminance, which sums the same way)."""
    y = img @ LUMINANCE if img.ndim == 3 else img
    y = np.where(keep, y, 0.0)
    h, w = y.shape
    by, bx = -(-h // block), -(-w // block)
    pad = np.zeros((by * block, bx * block))
    pad[:h, :w] = y
    cnt = np.zeros_like(pad)
    cnt[:h, :w] = keep
    return (pad.reshape(by, block, bx, block).sum(axis=(1, 3)),
            cnt.reshape(by, block, bx, block).sum(axis=(1, 3)))


def luminance_var(var: np.ndarray) -> np.ndarray:
    """Per-pixel variance of the luminance, treating channel errors as fully correlated (an
    upper bound: ``(sum_c Y_c sqrt(var_c))^2``)."""
    return (np.sqrt(np.maximum(var, 0.0)) @ LUMINANCE) ** 2


def block_ratios(aic: np.ndarray, mit: np.ndarray, keep: np.ndarray, block: int = 8, min_kept: float = 0.5,
                 min_lum: float = 0.0):
    """aic / Mitsuba luminance ratio per block over blocks whose kept share is at least
    ``min_kept`` and whose Mitsuba mean luminance exceeds ``min_lum``: ``(ratios (n,), block
    mask (by, bx))``."""
    sa, cnt = block_sums(aic, keep, block)
    sm, _ = block_sums(mit, keep, block)
    use = (cnt >= min_kept * block * block) & (sm > min_lum * np.maximum(cnt, 1))
    return sa[use] / sm[use], use


def table_row(aic: np.ndarray, mit: np.ndarray, keep: np.ndarray, block: int = 8) -> dict:
    """The validation table's numbers: mean radiance ratio per channel over the kept
    pixels, and the 10th / 50th / 90th percentile of the block luminance ratios."""
    ratio = channel_means(aic, keep) / channel_means(mit, keep)
    br, use = block_ratios(aic, mit, keep, block, min_lum=1e-12)
    pct = np.percentile(br, [10, 50, 90]) if br.size else np.full(3, np.nan)
    return {"mean_ratio": ratio.tolist(), "block_pct": pct.tolist(), "blocks": int(use.sum()),
            "kept": int(keep.sum()), "pixels": int(keep.size)}

# }}}


def cached_truth(truth: MitsubaTruth, folder: str, key: str, spp: int, batches: int = 4, log=None, **extra):
    """:meth:`MitsubaTruth.render` cached under ``folder`` as ``key.exr`` (the mean),
    ``key.var.exr`` (its per-pixel variance) and ``key.json`` (spp, batches, seconds,
    variant): rendered once, read back afterwards when the cached spp is at least ``spp``."""
    from .film import write_image
    from .imageio import read_linear
    os.makedirs(folder, exist_ok=True)
    meta_path = os.path.join(folder, key + ".json")
    if os.path.isfile(meta_path):
        with open(meta_path, encoding="utf-8") as f:
            meta = json.load(f)
        if meta.get("spp", 0) >= spp:
            return (read_linear(os.path.join(folder, key + ".exr")).astype(np.float64),
                    read_linear(os.path.join(folder, key + ".var.exr")).astype(np.float64), meta)
    mean, var, secs = truth.render(spp, batches=batches, **extra)
    write_image(os.path.join(folder, key + ".exr"), mean.astype(np.float32))
    write_image(os.path.join(folder, key + ".var.exr"), var.astype(np.float32))
    meta = {"spp": int(spp), "batches": int(batches), "seconds": round(secs, 2), "variant": truth.mi.variant(),
            "scene": truth.path, "params": {k: v for k, v in truth.params.items()}, "extra": extra}
    with open(meta_path, "w", encoding="utf-8") as f:
        json.dump(meta, f, indent=1)
    if log:
        log(f"mitsuba {key}: {spp} spp in {secs:.1f} s ({truth.mi.variant()})")
    return mean, var, meta


# {{{ the tolerance

#: the systematic difference allowed either way: aic_cl traces one ray through each pixel's
#: centre, Mitsuba box-filters the pixel (largest effect measured on the Cornell box, edges
#: left out: 0.13 %)
FILTER_ALLOWANCE = 0.005
#: standard deviations in the windows: the mean per channel, and each block
K_MEAN, K_BLOCK = 3.0, 4.0


def sd_upper(sd: np.ndarray, n: int, level: float = 0.10) -> np.ndarray:
    """One-sided upper confidence bound (at ``1 - level``) of a standard deviation estimated
    from ``n`` samples: ``sd sqrt((n - 1) / chi2_level(n - 1))`` (x 2.27 for n = 4)."""
    from scipy.stats import chi2
    return sd * np.sqrt((n - 1) / chi2.ppf(level, n - 1))


def compare(aic: np.ndarray, mit: np.ndarray, var: np.ndarray, keep: np.ndarray, clamp_loss=None,
            block: int = 8, model_allowance: float = 0.0) -> dict:
    """aic_cl's reference against Mitsuba with windows derived from both renderers' noise.

    ``aic`` (S, H, W, 3): S >= 2 renders with independent VPL sets (seeds); ``mit``, ``var``:
    Mitsuba's mean image and its per-pixel variance (:meth:`MitsubaTruth.render`); ``keep``:
    the pixels compared; ``clamp_loss`` (3,): the fraction of light the VPL bound removes
    (``1 - rmin / none`` on one VPL set, >= 0), allowed downwards only, twice over.

    The mean per channel over the kept pixels of the seeds' average, ``d = aic / mit - 1``,
    must lie in ``[-(K_MEAN s + F + 2 b), K_MEAN s + F]`` with ``s^2 = s_m^2 + s_v^2``:
    ``s_m`` Mitsuba's relative s.e. (:func:`mean_se`), ``s_v`` the s.d. of the seeds'
    relative means / sqrt(S) raised to its 90 % upper confidence bound (:func:`sd_upper`),
    ``F`` = :data:`FILTER_ALLOWANCE`, ``b`` the clamp loss.  Each block (``block`` x
    ``block``, at least half kept) the same with ``K_BLOCK`` and its luminance: Mitsuba's
    block s.e. from the per-pixel variances, the VPL s.d. from the seeds' block ratios.
    ``model_allowance`` widens every window on both sides by a material model's measured
    error against Mitsuba's own ``bsdf.eval`` (0 where the model is exact).  Returns the
    numbers and ``failures``, a list of readable reasons (empty: it passes)."""
    aic = np.asarray(aic, np.float64)
    s = aic.shape[0]
    if s < 2:
        raise ValueError("compare needs renders of at least two VPL seeds")
    bias = np.zeros(3) if clamp_loss is None else np.maximum(0.0, np.asarray(clamp_loss, np.float64))
    mm = channel_means(mit, keep)
    per_seed = np.array([channel_means(a, keep) / mm - 1 for a in aic])
    d = per_seed.mean(axis=0)
    s_m = mean_se(var, keep) / mm
    s_v = sd_upper(per_seed.std(axis=0, ddof=1), s) / np.sqrt(s)
    sig = np.sqrt(s_m ** 2 + s_v ** 2)
    hi = K_MEAN * sig + FILTER_ALLOWANCE + model_allowance
    lo = -(hi + 2 * bias)
    failures = [f"mean {c}: {100 * d[k]:+.2f} % outside [{100 * lo[k]:+.2f}, {100 * hi[k]:+.2f}] %"
                for k, c in enumerate("RGB") if not lo[k] <= d[k] <= hi[k]]
    # blocks
    sm, cnt = block_sums(mit, keep, block)
    sv, _ = block_sums(luminance_var(var), keep, block)
    use = (cnt >= 0.5 * block * block) & (sm > 0)
    seeds_b = np.array([block_sums(a, keep, block)[0][use] for a in aic]) / sm[use]
    rb = seeds_b.mean(axis=0)
    sb_m = np.sqrt(sv[use]) / sm[use]
    sb_v = sd_upper(seeds_b.std(axis=0, ddof=1), s) / np.sqrt(s)
    sb = np.sqrt(sb_m ** 2 + sb_v ** 2)
    bhi = K_BLOCK * sb + FILTER_ALLOWANCE + model_allowance
    blo = -(bhi + 2 * float(bias @ LUMINANCE))
    bad = ~((rb - 1 >= blo) & (rb - 1 <= bhi))
    if bad.any():
        idx = np.flatnonzero(use.ravel())[bad]
        worst = int(np.argmax(np.abs(rb - 1) / sb))
        failures.append(f"{int(bad.sum())} of {rb.size} blocks outside their windows (blocks {idx.tolist()[:8]}; "
                        f"worst ratio {rb[worst]:.3f}, window [{1 + blo[worst]:.3f}, {1 + bhi[worst]:.3f}])")
    return {"diff": d, "lo": lo, "hi": hi, "sigma_mitsuba": s_m, "sigma_vpl": s_v, "clamp_loss": bias,
            "block_ratio": rb, "block_sigma": sb, "blocks": int(use.sum()), "failures": failures}

# }}}

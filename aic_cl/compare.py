"""What accuracy costs in time: equal-time comparisons of methods on any scene (``aic-compare``).

    from aic_cl.compare import CompareConfig, prepare, run_comparison
    plan = prepare(CompareConfig(scene="scenes/two-rooms/scene.xml", out="cmp", budgets=(1, 2, 4)))
    results = run_comparison(plan)      # renders, then writes report.md/.html, results.json, pictures

1. **Reference**: every pixel sums every VPL (method ``reference``).  It depends only on the
   scene, the resolution, the VPL count and seed and the geometry-term bound, so it is
   cached under ``OUT/cache/reference-<key>.exr`` (+ ``.json``, ``.png``), the key being a
   hash of the scene file's bytes, the loaded scene's arrays (meshes and textures included),
   the ``--set`` parameters, resolution, VPLs, VPL seed, clamp and the library version.
   A second run with the same key reads it back instead of rendering it again.
2. **Equal time**: each method at each time budget (``time_budget``: progressive passes
   until the wall time, cache generation included, is spent) with seeds ``0 .. seeds-1``;
   RMSE and relative MSE against the reference (and against an external ground truth
   when given); the measured time split into cache generation (the ``cache_*``,
   ``lookup`` and ``weights`` stages) and rendering (everything else).  The methods run
   interleaved (budget, seed, method), so slow drifts of the machine hit all of them alike.
   Every kernel is built once before anything is timed.
3. **Knobs** (``sweep``): at one budget, RMSE against the number of cache points (cache
   methods), against VPL samples per pixel at the fixed cache (``spp``, every method; time
   then varies and is reported) and against the insertion threshold ``delta`` (methods that
   insert).  Runs equal to a main run (same budget, value and seed) are reused.
4. **Pictures** at one budget (``crop_budget``): each method's image (seed 0), a false-colour
   map of the per-pixel RMSE over channels and seeds (one colour scale for every method:
   0 to the 99th percentile of all maps), and close-ups side by side with the reference,
   at the regions where the methods' mean errors differ most (or at given ``crops``).
5. ``report.md`` and ``report.html`` (the same content), ``results.json`` (every number in
   the report and every run), ``accuracy_time.png`` and ``knob_*.png``.

Every user mistake (unknown method, bad budget list, missing scene, ground truth of another
size, crops outside the image, ...) is an :class:`aic_cl.AicError` raised by :func:`prepare`,
which writes nothing.
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from . import __version__
from .errors import AicError, SceneError, SettingsError
from .metrics import MC_SLOPE, RELMSE_EPS, error_map, load_ground_truth, loglog_interp, rel_mse, rmse, spread, time_to_error
from .stages import CACHE, SHARED

__all__ = ["CompareConfig", "Plan", "prepare", "run_comparison", "compare", "parse_number_list", "parse_crops",
           "reference_key", "CACHE_STAGES", "SHARED_STAGES", "INSERTING_METHODS", "REFERENCE_RENDERS"]

#: stages that build the cache (records, their distributions, the receivers' lookups and weights):
#: the registry's ``cache`` group (:mod:`aic_cl.stages`)
CACHE_STAGES = CACHE
#: stages every method shares before its own work (the rest is rendering): the ``shared`` group
SHARED_STAGES = SHARED
#: methods with adaptive insertion, the ones the ``delta`` knob changes
INSERTING_METHODS = ("aic", "aic-insert-only")
#: a mean time above this many budgets is reported as over budget (not at equal time)
OVER_BUDGET = 1.1
#: how many all-VPL references this process has rendered (the cache's reads do not count)
REFERENCE_RENDERS = 0


@dataclass
class CompareConfig:
    """What to compare.  ``None`` defers to the scene (resolution, VPLs, cache points) or to
    the derived defaults described at each field."""

    scene: str | None = None                 # scene file; None: the bundled Cornell box
    out: str = "compare"                     # output folder (created; reused when it exists)
    methods: tuple = ("uniform", "ic", "aic")
    budgets: tuple = (2.0, 4.0, 8.0, 16.0, 32.0)   # seconds of wall time per render
    seeds: int = 3
    width: int | None = None
    height: int | None = None
    vpls: int | None = None
    cache_points: int | None = None
    vpl_seed: int = 0
    params: dict = field(default_factory=dict)     # scene $parameters (--set)
    clamp_mode: str = "rmin"
    clamp: float | None = None
    mis: str = "alpha-max"
    ground_truth: str | None = None
    sweep: bool = True
    sweep_budget: float | None = None        # None: the crop budget
    sweep_cache_points: tuple | None = None  # None: C/2, C, 2C
    sweep_spp: tuple | None = None           # None: s/2, s, 2s around the spp the baseline reached
    sweep_delta: tuple | None = None         # None: delta/2, delta, 2 delta
    crop_budget: float | None = None         # None: the middle budget
    crops: tuple | None = None               # ((x, y, w, h), ...); None: chosen from the errors
    n_crops: int = 2
    baseline: str = "ic"                     # ratios are RMSE(method) / RMSE(baseline); first method if absent
    cache_dir: str | None = None             # None: OUT/cache
    threads: int | None = None
    quiet: bool = False
    command: str | None = None               # the command line, for the report
    scheduler: str | None = None             # Dask scheduler address: renders run as its tasks
    workers: int | None = None               # or a local Dask cluster of this many worker processes


@dataclass
class Plan:
    """A checked configuration: the loaded scene, resolved settings and everything derived."""

    config: CompareConfig
    scene: object
    scene_path: str
    scene_name: str
    settings: object            # RenderSettings with time_budget/spp/seed left to each run
    resolved: object            # settings.resolve(scene)
    methods: tuple
    budgets: tuple
    crop_budget: float
    sweep_budget: float
    baseline: str
    ground_truth: np.ndarray | None
    key: dict
    key_hash: str
    out: str
    cache_dir: str
    log: object = None


# ----------------------------------------------------------------------------- parsing / checks

def parse_number_list(text, what: str, kind=float, lower=0.0, upper=None, strict_lower=True) -> tuple:
    """``"2,4,8"`` -> ``(2.0, 4.0, 8.0)``; a :class:`SettingsError` naming ``what`` for an
    empty list, a non-number, a non-whole number where ``kind`` is int, or a value out of range."""
    if isinstance(text, (list, tuple)):
        items = list(text)
    else:
        items = [t.strip() for t in str(text).split(",")]
        if not any(items):
            raise SettingsError(f"{what}: empty list (give comma-separated numbers, e.g. 2,4,8)")
    out = []
    for item in items:
        if isinstance(item, str) and not item:
            raise SettingsError(f"{what}: empty entry in {text!r}")
        try:
            v = float(item)
        except (TypeError, ValueError):
            raise SettingsError(f"{what}: {item!r} is not a number") from None
        if not math.isfinite(v):
            raise SettingsError(f"{what}: {item!r} is not a finite number")
        if kind is int:
            if not v.is_integer():
                raise SettingsError(f"{what}: {item!r} is not a whole number")
            v = int(v)
        if (strict_lower and not v > lower) or (not strict_lower and not v >= lower):
            raise SettingsError(f"{what}: {item!r} must be {'above' if strict_lower else 'at least'} {lower:g}")
        if upper is not None and v > upper:
            raise SettingsError(f"{what}: {item!r} must be at most {upper:g}")
        out.append(v)
    return tuple(sorted(set(out)))


def parse_crops(text) -> tuple:
    """``"x,y,w,h;x,y,w,h"`` -> ``((x, y, w, h), ...)`` (pixels from the top-left corner)."""
    if isinstance(text, (list, tuple)):
        boxes = [tuple(b) for b in text]
    else:
        boxes = []
        for part in str(text).split(";"):
            part = part.strip()
            if not part:
                continue
            boxes.append(tuple(p.strip() for p in part.split(",")))
    if not boxes:
        raise SettingsError(f"--crops {text!r}: give regions as x,y,w,h;x,y,w,h")
    out = []
    for b in boxes:
        if len(b) != 4:
            raise SettingsError(f"--crops: region {','.join(map(str, b))!r} must be four whole numbers x,y,w,h")
        try:
            x, y, w, h = (int(str(v)) for v in b)
        except ValueError:
            raise SettingsError(f"--crops: region {','.join(map(str, b))!r} must be four whole numbers x,y,w,h") \
                from None
        if x < 0 or y < 0 or w < 1 or h < 1:
            raise SettingsError(f"--crops: region {x},{y},{w},{h} needs x, y >= 0 and w, h >= 1")
        out.append((x, y, w, h))
    return tuple(out)


def _scene_name(path: str) -> str:
    base = os.path.basename(path)
    if base == "scene.xml":
        return os.path.basename(os.path.dirname(os.path.abspath(path))) or "scene"
    return os.path.splitext(base[:-3] if base.lower().endswith(".gz") else base)[0]


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def _digest_scene(scene) -> str:
    """A hash of everything in the loaded scene that the reference depends on."""
    h = hashlib.sha256()
    for a in (scene.positions, scene.normals, scene.uvs, scene.triangles, scene.tri_material, scene.tri_emission):
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    for m in scene.materials:
        h.update(repr((m.name, m.kind, m.twosided, np.asarray(m.reflectance, np.float32).tobytes())).encode())
        if m.texture is not None:
            h.update(np.ascontiguousarray(m.texture.image).tobytes())
            h.update(m.texture.filter.encode())
    for pl in scene.point_lights:
        h.update(np.asarray(pl.position, np.float64).tobytes() + np.asarray(pl.intensity, np.float64).tobytes())
    # lights added later hash only when present, so older scenes keep their digests
    for sl in scene.spot_lights:
        h.update(b"spot" + np.concatenate([sl.position, sl.axis, sl.intensity, [sl.cutoff, sl.beam]]).tobytes())
    for dl in scene.directional_lights:
        h.update(b"directional" + np.concatenate([dl.direction, dl.irradiance]).tobytes())
    env = scene.environment
    if env is not None:
        h.update(b"environment" + np.asarray(env.to_world, np.float64).tobytes())
        h.update(np.ascontiguousarray(env.image).tobytes() if env.image is not None
                 else np.asarray(env.radiance, np.float64).tobytes())
    cam = scene.camera
    h.update(np.asarray(cam.to_world, np.float64).tobytes())
    h.update(repr((cam.fov_x, cam.near, cam.far, scene.max_depth)).encode())
    return h.hexdigest()


def reference_key(scene_path: str, scene, resolved, params: dict) -> tuple[dict, str]:
    """The cache key of a scene's all-VPL reference: ``(key material, short hash)``."""
    with open(scene_path, "rb") as fh:
        file_hash = hashlib.sha256(fh.read()).hexdigest()
    key = {
        "scene_file_sha256": file_hash,
        "scene_content_sha256": _digest_scene(scene),
        "params": {str(k): str(v) for k, v in sorted(params.items())},
        "width": resolved.width, "height": resolved.height, "vpls": resolved.vpls, "vpl_seed": resolved.vpl_seed,
        "clamp_mode": resolved.clamp_mode, "clamp": resolved.clamp, "max_depth": scene.max_depth,
        "version": __version__,
    }
    return key, hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def prepare(config: CompareConfig, log=None) -> Plan:
    """Check everything and load the scene; raises :class:`AicError` on any mistake, writes nothing."""
    from . import bundled_scene, load_scene
    from .methods import get_method, method_names
    from .settings import RenderSettings

    c = config
    methods = []
    names = [m.strip() for m in c.methods.split(",")] if isinstance(c.methods, str) else [str(m) for m in c.methods]
    if not names or not any(names):
        raise SettingsError("--methods: empty list (give e.g. uniform,ic,aic)")
    for m in names:
        if not m:
            raise SettingsError(f"--methods: empty entry in {','.join(names)!r}")
        get_method(m)  # unknown names: SettingsError with the known ones
        if m == "reference":
            raise SettingsError("--methods: 'reference' is the yardstick every method is measured against, "
                                f"not a compared method; choose from {', '.join(n for n in method_names() if n != 'reference')}")
        if m not in methods:
            methods.append(m)
    budgets = parse_number_list(c.budgets, "--budgets")
    if isinstance(c.seeds, bool) or not isinstance(c.seeds, int) or c.seeds < 1:
        raise SettingsError(f"--seeds {c.seeds!r} must be a whole number of at least 1")
    if isinstance(c.n_crops, bool) or not isinstance(c.n_crops, int) or not 1 <= c.n_crops <= 5:
        raise SettingsError(f"n_crops={c.n_crops!r} must lie in 1..5")
    crop_budget = budgets[(len(budgets) - 1) // 2] if c.crop_budget is None else float(c.crop_budget)
    if not any(_same(crop_budget, b) for b in budgets):
        raise SettingsError(f"--crop-budget {crop_budget:g} is not one of the budgets "
                            f"{', '.join(f'{b:g}' for b in budgets)}")
    crop_budget = next(b for b in budgets if _same(crop_budget, b))
    sweep_budget = crop_budget if c.sweep_budget is None else parse_number_list([c.sweep_budget], "--sweep-budget")[0]
    sweep_budget = next((b for b in budgets if _same(sweep_budget, b)), sweep_budget)
    sweep_cp = None if c.sweep_cache_points is None else parse_number_list(c.sweep_cache_points,
                                                                            "--sweep-cache-points", int)
    sweep_spp = None if c.sweep_spp is None else parse_number_list(c.sweep_spp, "--sweep-spp", int)
    sweep_delta = None if c.sweep_delta is None else parse_number_list(c.sweep_delta, "--sweep-delta", float,
                                                                       0.0, 2.0, strict_lower=False)
    crops = None if c.crops is None else parse_crops(c.crops)

    if c.scheduler is not None or c.workers is not None:
        if c.scheduler is not None and c.workers is not None:
            raise SettingsError("--scheduler and --workers exclude each other: give one")
        from .distributed import require
        require("--scheduler" if c.scheduler is not None else "--workers")
        if c.workers is not None and (isinstance(c.workers, bool) or not isinstance(c.workers, int) or c.workers < 1):
            raise SettingsError(f"--workers {c.workers!r} must be a whole number of at least 1")
    scene_path = c.scene or bundled_scene("cornell-box")
    if not os.path.isfile(scene_path):
        raise SceneError(f"scene file {scene_path!r} not found")
    settings = RenderSettings(width=c.width, height=c.height, vpls=c.vpls, vpl_seed=c.vpl_seed,
                              cache_points=c.cache_points, clamp_mode=c.clamp_mode, clamp=c.clamp, mis=c.mis,
                              threads=c.threads, quiet=True)
    for cp in sweep_cp or ():
        settings.replace(cache_points=cp)
    for d in sweep_delta or ():
        settings.replace(delta=d)
    out = os.path.abspath(c.out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise SettingsError(f"--out {c.out!r} exists and is not a folder")
    if os.path.isdir(out) and not os.access(out, os.W_OK):
        raise SettingsError(f"--out {c.out!r}: folder is not writable")
    parent = os.path.dirname(out)
    if not os.path.isdir(out) and not (os.path.isdir(parent) and os.access(parent, os.W_OK)):
        raise SettingsError(f"--out {c.out!r}: cannot create it (folder {parent!r} is missing or not writable)")
    cache_dir = os.path.abspath(c.cache_dir) if c.cache_dir else os.path.join(out, "cache")
    if os.path.exists(cache_dir) and not os.path.isdir(cache_dir):
        raise SettingsError(f"cache folder {cache_dir!r} exists and is not a folder")
    if c.ground_truth is not None and not os.path.isfile(c.ground_truth):
        raise SettingsError(f"ground truth {c.ground_truth!r} not found")

    scene = load_scene(scene_path, **{str(k): str(v) for k, v in dict(c.params).items()})
    resolved = settings.resolve(scene)
    if crops is not None:
        for x, y, w, h in crops:
            if x + w > resolved.width or y + h > resolved.height:
                raise SettingsError(f"--crops: region {x},{y},{w},{h} leaves the {resolved.width}x{resolved.height} image")
    gt = None if c.ground_truth is None else load_ground_truth(c.ground_truth, resolved.width, resolved.height)
    key, key_hash = reference_key(scene_path, scene, resolved, dict(c.params))
    baseline = c.baseline if c.baseline in methods else methods[0]
    c = CompareConfig(**{**c.__dict__, "sweep_cache_points": sweep_cp, "sweep_spp": sweep_spp,
                         "sweep_delta": sweep_delta, "crops": crops})
    return Plan(config=c, scene=scene, scene_path=os.path.abspath(scene_path), scene_name=_scene_name(scene_path),
                settings=settings, resolved=resolved, methods=tuple(methods), budgets=budgets,
                crop_budget=crop_budget, sweep_budget=sweep_budget, baseline=baseline, ground_truth=gt, key=key,
                key_hash=key_hash, out=out, cache_dir=cache_dir, log=log)


# ----------------------------------------------------------------------------- running

def _log(plan: Plan, msg: str):
    if plan.log is not None:
        plan.log(msg)
    elif not plan.config.quiet:
        print(f"aic-compare: {msg}", file=sys.stderr, flush=True)


def _stage_split(stats: dict) -> tuple[float, float]:
    cache = sum(v for k, v in stats["stages"].items() if k in CACHE_STAGES)
    return cache, stats["time_s"] - cache


def _reference(plan: Plan, client=None):
    """The all-VPL reference: read from the cache when its key matches, else rendered and cached."""
    global REFERENCE_RENDERS
    from . import render
    from .film import read_image, write_outputs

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
    r = render(plan.scene, method="reference", settings=plan.settings.replace(seed=0), client=client)
    REFERENCE_RENDERS += 1
    os.makedirs(plan.cache_dir, exist_ok=True)
    write_outputs(exr, r.image, {"key": plan.key, "stats": r.stats})
    _log(plan, f"reference: {r.stats['time_s']:.2f} s, cached as {os.path.relpath(exr, plan.out)}")
    return r.image, r.stats, exr, False


def _warm_up(plan: Plan, methods, client=None):
    """Build every kernel variant the timed renders use, on a tiny film, before timing
    (in this process, and in every worker process of a Dask ``client``)."""
    s = plan.settings.replace(width=min(16, plan.resolved.width), height=min(16, plan.resolved.height),
                              cache_points=min(16, plan.resolved.cache_points), spp=1, time_budget=None)
    if client is not None:
        client.run(_warm_up_here, plan.scene, tuple(methods), s)
    _warm_up_here(plan.scene, methods, s)


def _warm_up_here(scene, methods, settings):
    from . import render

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
        from . import render

        items = list(items)
        runs = [(m, self.plan.settings.replace(seed=seed, **changes)) for m, seed, _, changes in items]
        if self.client is not None:
            from .distributed import render_many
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
               "time_s": st["time_s"], "cache_s": cache_s, "render_s": render_s, "spp": st["spp"],
               "passes": st.get("passes"), "cache_points_used": st.get("cache_points_used"),
               "stages": dict(st["stages"]), "rays": int(sum(st["rays"].values()))}
        rec.update({k: v for k, v in st.items() if k.startswith("aic_")})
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
    from .distributed import connect
    return connect(c.scheduler, c.workers)


def _run_comparison(plan: Plan, t_all: float, client) -> dict:
    from .methods import get_method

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
                     "clamp": {"mode": res.clamp_mode, "value": res.clamp}, "mis": res.mis, "delta": res.delta,
                     "initial_fraction": res.initial_fraction, "crop_budget": plan.crop_budget,
                     "sweep_budget": plan.sweep_budget if c.sweep else None, "threads": res.threads,
                     "relmse_eps": RELMSE_EPS, "device": ref_stats.get("device"), "version": __version__},
        "statistics": {"triangles": plan.scene.triangle_count, "vpls": int(ref_stats.get("vpls", res.vpls)),
                       "cache_points": res.cache_points},
        "reference": {"path": os.path.relpath(ref_path, plan.out), "cached": cached, "key": plan.key,
                      "key_hash": plan.key_hash, "time_s": ref_stats.get("time_s"),
                      "rays": int(sum(ref_stats.get("rays", {}).values()))},
        "ground_truth": gt_info,
        "summary": {m: [{"budget": b, **summary[m][b]} for b in plan.budgets] for m in plan.methods},
        "runs": runs,
        "sweep": sweep,
        "pictures": pictures,
        "total_s": time.perf_counter() - t_all,
    }
    _write_report(plan, results)
    _log(plan, f"done in {results['total_s']:.1f} s: {os.path.join(plan.out, 'report.md')}")
    return results


def _ratios(summary: dict, baseline: str, budgets):
    """Equal-time ratios and equal-error speed-ups of every method against the baseline.

    ``ratio``: mean RMSE over the baseline's at the same budget.  ``ratio_at_time``: over the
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
            at = loglog_interp(bt, be, t, slope=MC_SLOPE)
            row["ratio_at_time"] = e / at if at > 0 else float("nan")
            row["ratio_at_time_extrapolated"] = not (lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9))
            tb = time_to_error(bt, be, e, slope=MC_SLOPE)
            row["speedup"] = tb / t if t > 0 else float("nan")
            row["speedup_extrapolated"] = not (lo * (1 - 1e-9) <= tb <= hi * (1 + 1e-9))


def _pictures(plan: Plan, ref: np.ndarray, kept: dict, mean_rmse: dict) -> dict:
    from .film import (BOX_COLOURS, crop, outline_boxes, srgb_encode, write_crop_sheet, write_error_image, write_image,
                       write_srgb_png)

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


# ----------------------------------------------------------------------------- plots

def _plot_accuracy_time(plan: Plan, results: dict, path: str):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.6), dpi=120)
    ax = fig.add_subplot()
    colours = {}
    for i, m in enumerate(plan.methods):
        rows = results["summary"][m]
        t = np.array([r["time_s"]["mean"] for r in rows])
        e = np.array([r["rmse"]["mean"] for r in rows])
        sd = np.array([r["rmse"]["std"] for r in rows])
        lo, hi = np.array([r["rmse"]["min"] for r in rows]), np.array([r["rmse"]["max"] for r in rows])
        line = ax.errorbar(t, e, yerr=np.vstack([np.minimum(sd, e * 0.999), sd]), marker="o", ms=4, capsize=3,
                           label=m, lw=1.5)
        col = line[0].get_color()
        colours[m] = col
        ax.fill_between(t, lo, hi, color=col, alpha=0.15, lw=0)
        pts = [(r["time_s"], r["rmse"]) for r in results["runs"] if r["method"] == m]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=6, color=col, alpha=0.5, lw=0)
        if results["ground_truth"] is not None:
            eg = np.array([r["rmse_gt"]["mean"] for r in rows])
            ax.plot(t, eg, ls="--", color=col, lw=1, label=f"{m} vs ground truth")
    if results["ground_truth"] is not None:
        ax.axhline(results["ground_truth"]["reference_rmse"], color="k", ls=":", lw=1,
                   label="reference vs ground truth (bias)")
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
    ax.set_ylabel("RMSE against the reference")
    ax.set_title(f"{plan.scene_name}: {plan.resolved.width}x{plan.resolved.height}, "
                 f"{results['statistics']['vpls']} VPLs, {len(results['settings']['seeds'])} seeds", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def _plot_knob(plan: Plan, knob: dict, name: str, path: str):
    from matplotlib.figure import Figure

    two = name == "spp"
    fig = Figure(figsize=(6.4 * (1.6 if two else 1), 4.4), dpi=120)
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
    _save(fig, path)


def _save(fig, path):
    from .film import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


# ----------------------------------------------------------------------------- report

def _g(x, digits=6) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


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


def _write_report(plan: Plan, results: dict):
    from .film import atomic_path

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
            ["MIS / delta / initial fraction", f"{st['mis']} / {st['delta']:g} / {st['initial_fraction']:g}"],
            ["methods", ", ".join(methods)],
            ["time budgets (s)", ", ".join(f"{b:g}" for b in budgets)],
            ["seeds", ", ".join(map(str, st["seeds"]))],
            ["baseline of the ratios", base],
            ["reference", f"`{ref['path']}` ({'read from the cache' if ref['cached'] else 'rendered now'}; "
                          f"rendered in {_g(ref['time_s'], 4)} s, {ref['rays']:,} rays)"],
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
        d.table(["method"] + bh, [[m] + [_pm(r["rmse_gt"]) for r in summ[m]] for m in methods]
                + [["reference (bias)"] + [_g(g["reference_rmse"])] * len(budgets)])
        d.h(3, "Relative MSE against the ground truth")
        d.table(["method"] + bh, [[m] + [_pm(r["relmse_gt"]) for r in summ[m]] for m in methods]
                + [["reference (bias)"] + [_g(g["reference_relmse"])] * len(budgets)])
    d.h(3, f"Equal-time ratio RMSE(method) / RMSE({base})")
    d.p("At the same budget. Below 1: the method is more accurate than the baseline in the same time.")
    d.table(["method"] + bh, [[m] + [_g(r["ratio"], 4) for r in summ[m]] for m in methods])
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
                                    "band: min to max, dots: single runs)")])

    d.h(2, "Time split")
    d.p("Mean wall seconds per image: cache generation (stages " + ", ".join(CACHE_STAGES) + ") and rendering "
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
    kind = {k: "cache" if k in CACHE_STAGES else "shared" if k in SHARED_STAGES else "render" for k in stages}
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


def compare(config: CompareConfig, log=None) -> dict:
    """:func:`prepare` then :func:`run_comparison`."""
    return run_comparison(prepare(config, log=log))

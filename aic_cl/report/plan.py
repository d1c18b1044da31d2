"""What to compare, checked: :class:`CompareConfig`, and :func:`prepare`, which makes every
check and loads the scene before any work, returning the :class:`Plan` that
:mod:`aic_cl.report.run` carries out.  Also the parsers of the command line's lists and the
cache key of the all-VPL reference."""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..errors import SceneError, SettingsError
from ..metrics import load_ground_truth

__all__ = ["CompareConfig", "Plan", "prepare", "parse_number_list", "parse_crops", "reference_key",
           "INSERTING_METHODS", "OVER_BUDGET", "REFERENCE_COMPENSATE_PASSES", "REFERENCE_COMPENSATE_SEED"]

#: methods with adaptive insertion, the ones the ``delta`` knob changes
INSERTING_METHODS = ("aic", "aic+", "aic-insert-only")
#: a mean time above this many budgets is reported as over budget (not at equal time)
OVER_BUDGET = 1.1
#: with ``compensate``: the independent compensation passes the reference averages (its own
#: compensation noise then a quarter of a timed render's single pass)
REFERENCE_COMPENSATE_PASSES = 16
#: with ``compensate``: the seed of the reference's compensation, one no timed render uses
#: (they use seeds 0 .. seeds - 1)
REFERENCE_COMPENSATE_SEED = (1 << 32) - 1


@dataclass
class CompareConfig:
    """What to compare.  ``None`` defers to the scene (resolution, VPLs, cache points) or to
    the derived defaults described at each field."""

    scene: str | None = None                 # scene file; None: the bundled Cornell box
    out: str = "compare"                     # output folder (created; reused when it exists)
    methods: tuple = ("uniform", "ic", "aic")
    budgets: tuple = (2.0, 4.0, 8.0, 16.0, 32.0)   # seconds of wall time per render
    seeds: int = 8  # aic_cl.protocol.MIN_SEEDS: fewer decide nothing
    width: int | None = None
    height: int | None = None
    vpls: int | None = None
    cache_points: int | None = None
    vpl_seed: int = 0
    params: dict = field(default_factory=dict)     # scene $parameters (--set)
    clamp_mode: str = "rmin"
    clamp: float | None = None
    sampler: str | None = None               # None: RenderSettings' default
    mis: str | None = None                   # None: the sampler's own (RenderSettings.mis)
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
    consistent: bool = False                 # timed renders draw a new VPL set per pass (the reference stays fixed-set)
    mitsuba: bool | None = None              # Mitsuba's path tracer at the budgets, against the ground truth;
                                             # None: on when a ground truth is given and Mitsuba is installed
    # the convergence options, as aic-render's; every timed render and the reference take them
    compensate: int = 0                      # bias compensation levels (0: off)
    compensate_samples: int = 1              # its BSDF rays per receiver and camera pass
    compensate_vpls: int = 1024              # VPLs per gather (0: all)
    reference_compensate_passes: int = REFERENCE_COMPENSATE_PASSES  # independent compensation passes the
                                                                     # reference averages
    vpl_importance: float = 0.0              # VPLs where the camera looks: candidate factor (0: off)
    vpl_importance_rounds: int = 1           # ... in this many rounds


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
    mitsuba: object = None      # a loaded aic_cl.groundtruth.MitsubaCurve, or None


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


def reference_key(scene_path: str, scene, resolved, params: dict,
                  compensate_passes: int = REFERENCE_COMPENSATE_PASSES) -> tuple[dict, str]:
    """The cache key of a scene's all-VPL reference: ``(key material, short hash)``.  The
    convergence options enter only when on (``compensate``: its levels, samples, VPLs and
    the reference's ``compensate_passes``; ``vpl_importance``: the factor and rounds), so a
    reference without them keeps its key."""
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
    if resolved.compensate:
        key["compensate"] = {"levels": resolved.compensate, "samples": resolved.compensate_samples,
                             "vpls": resolved.compensate_vpls, "passes": int(compensate_passes),
                             "seed": REFERENCE_COMPENSATE_SEED}
    if resolved.vpl_importance:
        key["vpl_importance"] = {"factor": resolved.vpl_importance, "rounds": resolved.vpl_importance_rounds}
    return key, hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def prepare(config: CompareConfig, log=None) -> Plan:
    """Check everything and load the scene; raises :class:`AicError` on any mistake, writes nothing."""
    from .. import bundled_scene, load_scene
    from ..methods import get_method, method_names
    from ..settings import RenderSettings, check_scene_params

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
        from ..distributed import require
        require("--scheduler" if c.scheduler is not None else "--workers")
        if c.workers is not None and (isinstance(c.workers, bool) or not isinstance(c.workers, int) or c.workers < 1):
            raise SettingsError(f"--workers {c.workers!r} must be a whole number of at least 1")
    scene_path = c.scene or bundled_scene("cornell-box")
    if not os.path.isfile(scene_path):
        raise SceneError(f"scene file {scene_path!r} not found")
    settings = RenderSettings(width=c.width, height=c.height, vpls=c.vpls, vpl_seed=c.vpl_seed,
                              cache_points=c.cache_points, clamp_mode=c.clamp_mode, clamp=c.clamp, mis=c.mis,
                              threads=c.threads, quiet=True, consistent=bool(c.consistent),
                              compensate=c.compensate, compensate_samples=c.compensate_samples,
                              compensate_vpls=c.compensate_vpls, vpl_importance=c.vpl_importance,
                              vpl_importance_rounds=c.vpl_importance_rounds,
                              **({} if c.sampler is None else {"sampler": c.sampler}))
    rcp = c.reference_compensate_passes
    if isinstance(rcp, bool) or not isinstance(rcp, int) or not 1 <= rcp <= 1024:
        raise SettingsError(f"--reference-compensate-passes {rcp!r} must be a whole number in [1, 1024]")
    if c.consistent and (c.scheduler is not None or c.workers is not None):
        raise SettingsError("--consistent renders run on this machine: no --scheduler / --workers")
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
    check_scene_params(scene, dict(c.params))
    resolved = settings.resolve(scene)
    if crops is not None:
        for x, y, w, h in crops:
            if x + w > resolved.width or y + h > resolved.height:
                raise SettingsError(f"--crops: region {x},{y},{w},{h} leaves the {resolved.width}x{resolved.height} image")
    gt = None if c.ground_truth is None else load_ground_truth(c.ground_truth, resolved.width, resolved.height)
    curve = _mitsuba_curve(c, scene_path, scene, resolved, budgets, log)
    key, key_hash = reference_key(scene_path, scene, resolved, dict(c.params), rcp)
    baseline = c.baseline if c.baseline in methods else methods[0]
    c = CompareConfig(**{**c.__dict__, "sweep_cache_points": sweep_cp, "sweep_spp": sweep_spp,
                         "sweep_delta": sweep_delta, "crops": crops})
    return Plan(config=c, scene=scene, scene_path=os.path.abspath(scene_path), scene_name=_scene_name(scene_path),
                settings=settings, resolved=resolved, methods=tuple(methods), budgets=budgets,
                crop_budget=crop_budget, sweep_budget=sweep_budget, baseline=baseline, ground_truth=gt, key=key,
                key_hash=key_hash, out=out, cache_dir=cache_dir, log=log, mitsuba=curve)


def _mitsuba_curve(c: CompareConfig, scene_path: str, scene, resolved, budgets: tuple, log):
    """The loaded Mitsuba curve the configuration asks for, or ``None``.  ``mitsuba=True``
    without a ground truth, without Mitsuba, or with a file Mitsuba cannot load is a
    :class:`SettingsError`; ``None`` (the default) turns the curve on only where all three
    hold, and says so when a file Mitsuba cannot load leaves it out."""
    import importlib.util

    if c.mitsuba is False:
        return None
    explicit = c.mitsuba is True
    if c.ground_truth is None:
        if explicit:
            raise SettingsError("--mitsuba: the Mitsuba curve is an error against the truth; give --ground-truth")
        return None
    if importlib.util.find_spec("mitsuba") is None:
        if explicit:
            raise SettingsError("--mitsuba: Mitsuba 3 is not installed (pip install mitsuba, or aic_cl's test extra)")
        return None
    if not scene_path.endswith(".xml"):
        if explicit:
            raise SettingsError(f"--mitsuba: {scene_path!r} is not a Mitsuba scene file (.xml)")
        return None
    from ..groundtruth import MitsubaCurve

    curve = MitsubaCurve(scene_path, resolved.width, resolved.height, scene.max_depth,
                         {str(k): str(v) for k, v in dict(c.params).items()})
    try:
        return curve.load(min(budgets))
    except (ValueError, RuntimeError, ImportError) as exc:
        if explicit:
            raise SettingsError(f"--mitsuba: {exc}") from None
        if log is not None:
            log(f"no Mitsuba curve: {exc}")
        return None

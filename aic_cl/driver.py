"""The driver: from a loaded scene to an image, in the order of the paper's Fig. 2.

    frame = prepare_frame(scene, settings)        # aic_cl.frame: the shared stages, in order:
        # open_frame (settings resolved, features, BVH), shading_point_stage (camera rays:
        # the receivers), vpl_stage (light paths: the VPLs, --vpl-seed)
    cache = method.cache(frame)                   # sampled methods: cache points, distributions, lookup
    radiance = render_passes(frame, cache.mixture, executor)   # or executor.reference(frame)
    image = film_stage(frame, radiance)           # emission + radiance scattered to pixels

The features a scene calls for (:func:`aic_cl.features.scene_features`: materials, light
kinds, bounces, clamp) decide which kernels are built (``-D`` flags) and which stages run;
they are listed in the stats.  Where the per-pixel work runs is the ``executor``'s business
(:mod:`aic_cl.executor`); what each stage costs is the ``instruments``'
(:mod:`aic_cl.instruments`, stage names from :mod:`aic_cl.stages`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import __version__
from .compensate import Compensation, compensation
from .executor import LocalExecutor
from .errors import SettingsError
from .film import pixel_filter
from .frame import Frame, open_frame, prepare_frame
from .instruments import Instruments
from .methods import get_method
from .passes import render_passes
from .progressive import render_progressive
from .points import VPLs
from .scene import Scene
from .settings import RenderSettings

__all__ = ["render", "RenderResult", "film_stage"]


@dataclass(frozen=True, repr=False)
class RenderResult:
    """``image`` (H, W, 3) float32 linear RGB; ``stats`` the JSON sidecar's dict; ``vpls``
    the VPL set; ``cache_points`` the cached method's :class:`aic_cl.cache.CachePoints`."""

    image: np.ndarray
    stats: dict
    vpls: VPLs | None = None
    cache_points: object = None

    @property
    def records(self):
        """The former name of :attr:`cache_points`."""
        return self.cache_points

    def __repr__(self):
        h, w = self.image.shape[:2]
        return f"RenderResult({self.stats.get('method')!r}, {w}x{h}, time_s={self.stats.get('time_s', 0):.3f})"


def film_stage(frame: Frame, radiance: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32: the emission the camera sees (none at ``max_depth`` 0) plus
    ``radiance`` at each receiver's pixel (added per receiver: behind a specular chain a
    pixel may have several)."""
    s = frame.settings
    with frame.stage("film"):
        return frame.pixel_values(radiance).reshape(s.height, s.width, 3).astype(np.float32)


def render(scene: Scene, method: str = "reference", settings: RenderSettings | None = None, executor=None,
           instruments: Instruments | None = None, **overrides) -> RenderResult:
    """Render ``scene`` with ``method`` on ``executor`` (default: :class:`LocalExecutor`).

    ``instruments``: the :class:`aic_cl.instruments.Instruments` that times the stages
    (a fresh one by default; a profiler passes its own).  Keyword ``overrides`` replace
    fields of ``settings``.  The public :func:`aic_cl.render` also takes a Dask client.
    """
    settings = (settings or RenderSettings()).replace(**overrides)
    meth = get_method(method)
    if settings.progressive:
        if executor is not None and not isinstance(executor, LocalExecutor):
            raise SettingsError("consistent renders and pixel filters other than 'centre' run on this machine "
                                "(no --workers / --scheduler / client)")
        return _render_progressive(scene, meth, settings, instruments)
    executor = executor if executor is not None else LocalExecutor()
    frame = prepare_frame(scene, settings, instruments)  # BVH, shading points, VPLs
    cache, run, comp = None, None, None
    try:
        if frame.vpls is None:
            radiance = np.zeros((len(frame.receivers), 3), np.float32)
        elif meth.sampled:
            cache = meth.cache(frame)
            run = render_passes(frame, cache.mixture, executor)
            radiance = run.radiance
        else:
            radiance = executor.reference(frame) if len(frame.receivers) and len(frame.vpls) else \
                np.zeros((len(frame.receivers), 3), np.float32)
        if frame.settings.compensate:  # the light the bound removed, paid back (aic_cl.compensate)
            comp = Compensation(frame.settings.compensate, frame.settings.compensate_samples,
                                frame.settings.compensate_vpls)
            radiance = radiance + compensation(frame, 0, record=comp)
        image = film_stage(frame, radiance)
        rays = dict(frame.tracer.rays)
        for k, v in executor.rays().items():
            rays[k] = rays.get(k, 0) + v
    finally:
        frame.close()
        executor.release(frame)
    stats = _stats(frame, meth, cache, run, executor, rays)
    if comp is not None:
        stats["compensation"] = comp.stats()
    return RenderResult(image=image, stats=stats, vpls=frame.vpls,
                        cache_points=None if cache is None else cache.cache_points)


def _render_progressive(scene: Scene, meth, settings: RenderSettings, instruments) -> RenderResult:
    """The progressive loop of :mod:`aic_cl.progressive` (new camera rays every pass, new VPL
    sets in consistent renders), on this machine."""
    executor = LocalExecutor()
    frame = open_frame(scene, settings, instruments)
    try:
        image, cache, run = render_progressive(frame, meth, executor)
        rays = dict(frame.tracer.rays)
    finally:
        frame.close()
    stats = _stats(frame, meth, cache, None, executor, rays)
    s = frame.settings
    stats.update(passes=run.passes, spp=run.spp, interrupted=run.interrupted, pixel_filter=s.pixel_filter,
                 camera_seed=s.camera_seed, consistent=s.consistent, vpl_sets=run.vpl_sets, vpl_paths=run.vpl_paths,
                 set_passes=s.set_passes, pass_spp=s.pass_spp if meth.sampled else 0, clamp_fade=s.clamp_fade,
                 clamp_values=run.clamps)
    if meth.sampled:
        stats["max_sample_weight"] = run.max_sample_weight
    if run.compensation is not None:
        stats["compensation"] = run.compensation.stats()
    if s.pixel_filter != "centre":
        f = pixel_filter(s.pixel_filter, frame.scene.camera)
        stats["pixel_filter_radius"] = f.radius
        stats["pixel_filter"] = f.name
    return RenderResult(image=image, stats=stats, vpls=frame.vpls,
                        cache_points=None if cache is None else cache.cache_points)


def _features(frame: Frame) -> dict:
    """The sidecar's ``features``: the scene's (:meth:`aic_cl.features.Features.stats`) and
    the optional paths the settings turned on (listed only when on)."""
    out = frame.features.stats(frame.vpls)
    s = frame.settings
    if s.compensate:
        out["compensation"] = s.compensate
    if s.vpl_importance:
        out["vpl_importance"] = s.vpl_importance
    return out


def _importance_stats(records: list) -> dict:
    """The sidecar's ``vpl_importance``: the first set's record, with counts summed over
    the sets of a consistent render."""
    out = dict(records[0])
    for key in ("candidates", "candidate_paths", "kept", "lit_candidates"):
        out[key] = sum(r[key] for r in records)
    out["min_probability"] = min(r["min_probability"] for r in records)
    out["sets"] = len(records)
    return out


def _stats(frame: Frame, meth, cache, run, executor, rays: dict) -> dict:
    """The JSON sidecar's dict (DESIGN.md, "The JSON sidecar")."""
    scene, s, clamp, vpls = frame.scene, frame.settings, frame.clamp, frame.vpls
    stats = {
        "method": meth.name,
        "scene": scene.path or scene.name,
        "width": s.width,
        "height": s.height,
        "vpls": len(vpls) if vpls is not None else 0,
        "vpl_paths": vpls.paths if vpls is not None else 0,
        "cache_points": s.cache_points if meth.uses_cache else 0,
        "spp": (run.spp if run is not None else s.spp) if meth.sampled else len(vpls or ()),
        "seed": s.seed,
        "vpl_seed": s.vpl_seed,
        "max_depth": scene.max_depth,
        "clamp": {"mode": clamp.mode, "value": clamp.value},
        "features": _features(frame),
        "triangles": scene.triangle_count,
        "time_s": time.perf_counter() - frame.t_start,
        "stages": {k: round(v, 6) for k, v in frame.instruments.seconds.items()},
        "rays": rays,
        "device": frame.queue.device.name.strip(),
        "version": __version__,
    }
    if frame.vpl_importance:
        stats["vpl_importance"] = _importance_stats(frame.vpl_importance)
    if cache is not None:
        stats.update(cache.stats)
    stats.update(executor.stats())
    if run is not None:
        stats.update(passes=run.passes, interrupted=run.interrupted, max_sample_weight=run.max_sample_weight)
    if meth.uses_cache:
        stats["sampler"] = s.sampler
    if meth.sampled:
        stats["mis"] = s.mis
        stats["time_budget"] = s.time_budget
    return stats

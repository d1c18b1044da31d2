"""The driver: from a loaded scene to an image, one named stage at a time.

    settings  = RenderSettings(...).resolve(scene)         # checked before any work
    tracer    = Tracer(scene)                               # Embree BVH
    receivers = shading_points(scene, tracer)               # one camera ray per pixel
    vpls      = trace_vpls(scene, tracer, settings.vpls)    # light paths, --vpl-seed
    radiance  = method.run(job)                             # reference / sampled methods
    image     = emitted + radiance scattered to pixels

The features a scene calls for (:func:`aic_cl.features.scene_features`: materials, light
kinds, bounces, clamp) decide which kernels are built (``-D`` flags) and which stages run;
they are listed in the stats.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from . import __version__, opencl
from .contrib import DeviceVPLs
from .embree import Tracer
from .features import Features, scene_features
from .methods import get_method
from .points import Clamp, VPLs
from .rays import RayBuilder
from .sample import sample_order
from .scene import Scene
from .settings import RenderSettings
from .surface import SurfaceCache, shading_points
from .tiles import TileWork, pass_plan, sampled_tile, stage_timer, visible_pairs
from .vpl import light_table, trace_vpls

__all__ = ["render", "start_job", "RenderResult", "RenderJob"]


@dataclass(frozen=True, repr=False)
class RenderResult:
    """``image`` (H, W, 3) float32 linear RGB; ``stats`` the JSON sidecar's dict."""

    image: np.ndarray
    stats: dict
    vpls: VPLs | None = None
    records: object = None

    def __repr__(self):
        h, w = self.image.shape[:2]
        return f"RenderResult({self.stats.get('method')!r}, {w}x{h}, time_s={self.stats.get('time_s', 0):.3f})"


@dataclass
class RenderJob:
    """What a method's ``run`` sees: the scene, settings and every shared stage's output."""

    scene: Scene
    settings: RenderSettings
    clamp: Clamp
    tracer: Tracer
    queue: object
    features: Features = None
    receivers: object = None
    emitted: np.ndarray | None = None
    vpls: VPLs | None = None
    device_vpls: DeviceVPLs | None = None
    rays: RayBuilder | None = None
    stages: dict = field(default_factory=dict)
    t_start: float = field(default_factory=time.perf_counter)
    records: object = None
    extra: dict = field(default_factory=dict)
    client: object = None  # a dask.distributed.Client: tiles run as its tasks (aic_cl.distributed)
    remote_rays: dict = field(default_factory=dict)  # rays traced by the client's workers
    dask_state: object = None  # the scattered tile inputs of this render (aic_cl.distributed)

    def stage(self, name: str):
        """Time a block and add its wall seconds to ``stages[name]``."""
        return stage_timer(self.stages)(name)

    def visibility(self, tile, lum: np.ndarray, kind: str = "shadow") -> np.ndarray:
        """(len(tile), n_vpls) uint8: 1 where receiver and VPL see each other, traced only for
        the pairs with a positive unoccluded contribution ``lum`` (0 for the others)."""
        return visible_pairs(self.tracer, self.rays, tile.ray_origin, lum, kind=kind)

    def tile_work(self, mix=None, receivers=None) -> TileWork:
        """This job's :class:`aic_cl.tiles.TileWork` (``mix``: a sampled method's mixture, uploaded
        here, for ``receivers``: the job's by default, or the same in another order)."""
        receivers = self.receivers if receivers is None else receivers
        w = TileWork(queue=self.queue, tracer=self.tracer, receivers=receivers, vpls=self.vpls,
                     device_vpls=self.device_vpls, seed=self.settings.seed, tile_entries=self.settings.tile_entries,
                     stage=self.stage, rays=self.rays)
        if mix is not None:
            with self.stage("upload"):
                w.upload_mixture(mix)
        return w

    def render_passes(self, mix) -> np.ndarray:
        """Progressive passes with a :class:`aic_cl.sample.Mixture`: (n_receivers, 3) float32 radiance.

        Stops after ``spp`` samples per pixel, or when the next pass would end past the
        ``time_budget`` (counted from the start of the render, cache generation included;
        at least one pass), or after the pass in hand when the user presses Ctrl-C.

        A *round* renders every receiver for some passes (:func:`aic_cl.tiles.sampled_tile`):
        locally one pass; with a Dask ``client`` (:mod:`aic_cl.distributed`) every pass of a
        fixed ``spp`` in one round of tile tasks, or one pass per round under a time budget.
        """
        s, n = self.settings, len(self.receivers)
        # The passes take the receivers grouped by their nearest record: neighbouring
        # receivers draw from the same rows of the cache table, which then stay in cache.
        # Every value is per receiver (random numbers keyed by its pixel), so the order
        # changes nothing but the time; the result goes back to the job's order below.
        order = sample_order(mix)
        receivers = self.receivers if order is None else self.receivers.take(order)
        mix = mix if order is None else mix.take(order)
        if self.client is not None:
            from . import distributed
            run_round = distributed.sampled_rounds(self, mix, receivers)
        else:
            work = self.tile_work(mix, receivers)
            run_round = lambda passes: sampled_tile(work, 0, n, passes)[0]  # noqa: E731
        total = np.zeros((n, 3), np.float64)
        done, passes, pass_spp, last = 0, 0, 1, 0.0
        stop = threading.Event()
        old = None
        if threading.current_thread() is threading.main_thread():
            old = signal.signal(signal.SIGINT, lambda *_: stop.set())
        try:
            while n:
                if s.spp:
                    plan = pass_plan(done, s.spp)
                    plan = plan if self.client is not None and done == 0 else plan[:1]
                else:
                    plan = [(done, pass_spp)]
                k = sum(p[1] for p in plan)
                t0 = time.perf_counter()
                # rounds of several passes only start from zero: total + (a + b) could differ from (total + a) + b
                total += run_round(plan)
                done += k
                passes += len(plan)
                last = time.perf_counter() - t0
                if stop.is_set() or (s.spp and done >= s.spp):
                    break
                if s.time_budget:
                    elapsed = time.perf_counter() - self.t_start
                    if last < 0.25 and pass_spp < 64:
                        pass_spp *= 2
                    if elapsed + last * (pass_spp / k) > s.time_budget:
                        break
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        self.extra.update(spp=done, passes=passes, interrupted=stop.is_set())
        out = (total / max(done, 1)).astype(np.float32)
        if order is not None:
            back = np.empty_like(out)
            back[order] = out
            out = back
        return out

    def progress(self, iterable, **kw):
        """A progress bar over ``iterable`` unless the settings say quiet."""
        if self.settings.quiet:
            return iterable
        from tqdm import tqdm
        return tqdm(iterable, leave=False, **kw)


def start_job(scene: Scene, settings: RenderSettings) -> RenderJob:
    """Resolve the settings against the scene and run the stages every method shares:
    the BVH, the camera's shading points and the VPLs.  The caller closes ``job.tracer``."""
    t_start = time.perf_counter()
    s = settings.resolve(scene)
    if (s.width, s.height) != (scene.camera.width, scene.camera.height):
        scene = scene.replace(camera=scene.camera.with_resolution(s.width, s.height))
    clamp = Clamp(s.clamp_mode, s.clamp or 0.0)
    feats = scene_features(scene, clamp)
    cache = SurfaceCache(scene)
    has_vpls = feats.vpl_stage  # max_depth 0, 1: no light paths
    if has_vpls:
        light_table(scene, cache)  # fails early on lights without power
    job = RenderJob(scene=scene, settings=s, clamp=clamp, tracer=None, queue=opencl.get_queue(opencl.get_context()),
                    features=feats, t_start=t_start)
    with job.stage("bvh"):
        job.tracer = Tracer(scene.positions, scene.triangles, threads=s.threads)
    try:
        with job.stage("shading_points"):
            job.receivers, job.emitted = shading_points(scene, job.tracer, cache)
        if has_vpls:
            with job.stage("vpls"):
                job.vpls = trace_vpls(scene, job.tracer, s.vpls, seed=s.vpl_seed, cache=cache)
                job.device_vpls = DeviceVPLs(job.queue, job.vpls, clamp, feats.kernel)
                job.rays = RayBuilder.for_vpls(job.queue, job.vpls, job.tracer.eps, feats.kernel)
    except BaseException:
        job.tracer.close()
        raise
    return job


def render(scene: Scene, method: str = "reference", settings: RenderSettings | None = None, client=None,
           **overrides) -> RenderResult:
    """Render ``scene`` with ``method``.

    Parameters
    ----------
    scene : from :func:`aic_cl.load_scene`
    method : a registered method name (``aic_cl.methods.method_names()``)
    settings : a :class:`RenderSettings`; keyword ``overrides`` replace its fields
        (``render(scene, vpls=4096, width=128, height=128)``)
    client : a ``dask.distributed.Client``: the image tiles render as its tasks, the rest
        here (:mod:`aic_cl.distributed`); the image is bitwise the one rendered without it

    Returns
    -------
    RenderResult with ``.image`` (H, W, 3) float32 and ``.stats`` (see DESIGN.md)
    """
    settings = (settings or RenderSettings()).replace(**overrides)
    meth = get_method(method)
    if client is not None:
        from .distributed import check_client
        check_client(client)
    job = start_job(scene, settings)
    job.client = client
    scene, s = job.scene, job.settings
    try:
        if job.vpls is not None:
            radiance = meth.run(job)
        else:
            radiance = np.zeros((len(job.receivers), 3), np.float32)
        with job.stage("film"):
            pixels = job.emitted if scene.max_depth != 0 else np.zeros_like(job.emitted)
            pixels[job.receivers.pixel] += radiance
            image = pixels.reshape(s.height, s.width, 3).astype(np.float32)
        rays = dict(job.tracer.rays)
        for k, v in job.remote_rays.items():
            rays[k] = rays.get(k, 0) + v
    finally:
        job.tracer.close()
        if client is not None:
            from .distributed import release
            release(job)
    clamp = job.clamp
    elapsed = time.perf_counter() - job.t_start

    stats = {
        "method": meth.name,
        "scene": scene.path or scene.name,
        "width": s.width,
        "height": s.height,
        "vpls": len(job.vpls) if job.vpls is not None else 0,
        "vpl_paths": job.vpls.paths if job.vpls is not None else 0,
        "cache_points": s.cache_points if getattr(meth, "uses_cache", False) else 0,
        "spp": job.extra.get("spp", s.spp) if meth.name != "reference" else len(job.vpls or ()),
        "seed": s.seed,
        "vpl_seed": s.vpl_seed,
        "max_depth": scene.max_depth,
        "clamp": {"mode": clamp.mode, "value": clamp.value},
        "features": job.features.stats(job.vpls),
        "triangles": scene.triangle_count,
        "time_s": elapsed,
        "stages": {k: round(v, 6) for k, v in job.stages.items()},
        "rays": rays,
        "device": job.queue.device.name.strip(),
        "version": __version__,
    }
    stats.update({k: v for k, v in job.extra.items() if k != "spp"})
    if meth.name != "reference":
        stats["mis"] = s.mis
        stats["time_budget"] = s.time_budget
    return RenderResult(image=image, stats=stats, vpls=job.vpls, records=job.records)

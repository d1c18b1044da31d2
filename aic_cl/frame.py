"""The shared stages of a render and their outputs: a :class:`Frame`.

    frame = open_frame(scene, settings)   # settings resolved, features, the BVH
    shading_point_stage(frame)            # one camera ray per pixel: the receivers
    vpl_stage(frame)                      # light paths to VPLs (unless max_depth is 0 or 1)

(:func:`prepare_frame` runs the three.)  A frame is what a method's cache and the render
passes read: the scene, the resolved settings, the clamp and features, the device queue,
the tracer, the receivers and the VPLs with their device forms.  It holds no method state
and knows no executor; its ``instruments`` time every stage and count the rays.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import opencl
from .contrib import DeviceVPLs
from .embree import Tracer
from .features import Features, scene_features
from .instruments import Instruments
from .mask import SurfaceMask, crossing_budget, receiver_limits
from .points import Clamp, VPLs
from .rays import RayBuilder
from .scene import Scene
from .settings import RenderSettings
from .surface import SurfaceCache, shading_points
from .tiles import TileWork, visible_pairs
from .vpl import light_table, trace_vpls

__all__ = ["Frame", "open_frame", "shading_point_stage", "vpl_stage", "vpl_set_seed", "set_clamp", "prepare_frame"]


@dataclass
class Frame:
    """A render's shared inputs: set by :func:`open_frame` and the shared stages.

    ``receivers`` (:class:`aic_cl.points.Receivers`) and ``emitted`` ((W H, 3) float32, the
    emission the camera sees) come from :func:`shading_point_stage`; ``vpls``,
    ``device_vpls`` and ``rays`` (the shadow-ray builder towards them) from
    :func:`vpl_stage`, None when the scene traces no light paths.
    """

    scene: Scene
    settings: RenderSettings
    clamp: Clamp
    features: Features
    queue: object
    tracer: Tracer
    instruments: Instruments
    t_start: float = field(default_factory=time.perf_counter)
    surfaces: SurfaceCache = None
    receivers: object = None
    emitted: np.ndarray | None = None
    vpls: VPLs | None = None
    device_vpls: DeviceVPLs | None = None
    rays: RayBuilder | None = None
    #: what :mod:`aic_cl.vpl_importance` did for each VPL set (``vpl_importance`` only)
    vpl_importance: list = field(default_factory=list)

    def __repr__(self):
        n = None if self.receivers is None else len(self.receivers)
        m = None if self.vpls is None else len(self.vpls)
        return f"Frame({self.scene.name!r}, receivers={n}, vpls={m})"

    def stage(self, name: str):
        """Time a block as stage ``name`` (:mod:`aic_cl.stages`)."""
        return self.instruments.stage(name)

    def visibility(self, tile, lum: np.ndarray, kind: str = "shadow") -> np.ndarray:
        """(len(tile), n_vpls) uint8: 1 where receiver and VPL see each other, traced only for
        the pairs with a positive unoccluded contribution ``lum`` (0 for the others)."""
        return visible_pairs(self.tracer, self.rays, tile.ray_origin, lum, kind=kind,
                             layers=crossing_budget(receiver_limits(self.tracer.mask, tile), self.vpls.depth))

    def tile_work(self, mix=None, receivers=None) -> TileWork:
        """This frame's :class:`aic_cl.tiles.TileWork` (``mix``: a sampled method's mixture,
        uploaded here, for ``receivers``: the frame's by default, or the same in another order)."""
        receivers = self.receivers if receivers is None else receivers
        w = TileWork(queue=self.queue, tracer=self.tracer, receivers=receivers, vpls=self.vpls,
                     device_vpls=self.device_vpls, seed=self.settings.seed, tile_entries=self.settings.tile_entries,
                     instruments=self.instruments, rays=self.rays)
        if mix is not None:
            with self.stage("upload"):
                w.upload_mixture(mix)
                self.instruments.count_bytes(receivers, mix.rec, mix.weight)
        return w

    def pixel_values(self, radiance: np.ndarray) -> np.ndarray:
        """(H W, 3): the emission the camera sees (none at ``max_depth`` 0) plus ``radiance``
        (one row per receiver) added at each receiver's pixel; behind a specular chain a
        pixel may have several receivers."""
        pixels = self.emitted.copy() if self.scene.max_depth != 0 else np.zeros_like(self.emitted)
        if self.features.specular_chain:
            np.add.at(pixels, self.receivers.pixel, np.asarray(radiance, np.float32))
        else:  # one receiver per pixel at most
            pixels[self.receivers.pixel] += radiance
        return pixels

    def progress(self, iterable, **kw):
        """A progress bar over ``iterable`` unless the settings say quiet."""
        if self.settings.quiet:
            return iterable
        from tqdm import tqdm
        return tqdm(iterable, leave=False, **kw)

    def close(self):
        """Stop the tracer's threads."""
        self.tracer.close()


def open_frame(scene: Scene, settings: RenderSettings, instruments: Instruments | None = None) -> Frame:
    """Resolve ``settings`` against ``scene`` (the film size, the clamp), inspect what the
    scene calls for (:func:`aic_cl.features.scene_features`) and build the BVH (stage
    ``bvh``).  Lights without power fail here, before any work.  The caller closes the frame."""
    t_start = time.perf_counter()
    s = settings.resolve(scene)
    if (s.width, s.height) != (scene.camera.width, scene.camera.height):
        scene = scene.replace(camera=scene.camera.with_resolution(s.width, s.height))
    clamp = Clamp(s.clamp_mode, s.clamp or 0.0)
    feats = scene_features(scene, clamp)
    if feats.specular_chain:
        from .specular import warn_caustics
        warn_caustics(scene)
    surfaces = SurfaceCache(scene)
    if feats.vpl_stage:
        light_table(scene, surfaces)  # fails early on lights without power
    inst = instruments if instruments is not None else Instruments()
    queue = opencl.get_queue(opencl.get_context())
    with inst.stage("bvh"):
        tracer = Tracer(scene.positions, scene.triangles, threads=s.threads,
                        mask=SurfaceMask.from_scene(scene) if feats.mask else None)
    tracer.instruments = inst
    return Frame(scene=scene, settings=s, clamp=clamp, features=feats, queue=queue, tracer=tracer, instruments=inst,
                 t_start=t_start, surfaces=surfaces)


def shading_point_stage(frame: Frame, film_pos: np.ndarray | None = None) -> None:
    """One camera ray per pixel, through its centre or its film position ``film_pos`` (H W, 2)
    (:func:`aic_cl.surface.camera_samples`): ``frame.receivers`` and ``frame.emitted``."""
    with frame.stage("shading_points"):
        frame.receivers, frame.emitted = shading_points(frame.scene, frame.tracer, frame.surfaces, film_pos)
        frame.instruments.count_bytes(frame.receivers, frame.emitted)


def vpl_set_seed(vpl_seed: int, index: int) -> int:
    """The light-path seed of a consistent render's VPL set ``index``: ``vpl_seed`` itself for
    the first, then streams of the same key with the set's index in the high word."""
    return int(vpl_seed) | (int(index) << 64)


def set_clamp(frame: Frame, clamp: Clamp) -> None:
    """Use the geometry-term bound ``clamp`` from now on: the frame's clamp and kernel
    features (the bound is a build flag); the next :func:`vpl_stage` uploads for it."""
    frame.clamp = clamp
    frame.features = scene_features(frame.scene, clamp)


def vpl_stage(frame: Frame, index: int = 0) -> None:
    """Light paths to ``frame.settings.vpls`` VPLs (``--vpl-seed``; the ``index``-th set of a
    consistent render, :func:`vpl_set_seed`), their device form and shadow-ray builder;
    nothing when ``max_depth`` is 0 or 1 (no light paths).  With ``vpl_importance`` the VPLs
    are drawn from candidates by their light at the frame's receivers
    (:mod:`aic_cl.vpl_importance`; the receivers come first)."""
    if not frame.features.vpl_stage:
        return
    s = frame.settings
    seed = vpl_set_seed(s.vpl_seed, index)
    if s.vpl_importance:  # VPLs where the camera looks, from a larger set of candidates
        from .vpl_importance import importance_vpls
        frame.vpls, record = importance_vpls(frame, seed)  # stages vpls (the candidates) and vpl_importance
        frame.vpl_importance.append(record)
    with frame.stage("vpls"):
        if not s.vpl_importance:
            frame.vpls = trace_vpls(frame.scene, frame.tracer, s.vpls, seed=seed, cache=frame.surfaces)
        frame.device_vpls = DeviceVPLs(frame.queue, frame.vpls, frame.clamp, frame.features.kernel)
        frame.rays = RayBuilder.for_vpls(frame.queue, frame.vpls, frame.tracer.eps, frame.features.kernel)
        frame.instruments.count_bytes(frame.vpls, frame.vpls.nbytes)  # written, then uploaded


def prepare_frame(scene: Scene, settings: RenderSettings, instruments: Instruments | None = None) -> Frame:
    """:func:`open_frame`, then the shading points and the VPLs: the stages every method
    shares.  The caller closes the frame (``frame.close()``)."""
    frame = open_frame(scene, settings, instruments)
    try:
        shading_point_stage(frame)
        vpl_stage(frame)
    except BaseException:
        frame.close()
        raise
    return frame

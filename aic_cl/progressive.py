"""Progressive renders: camera rays that change every pass, VPL sets that change every few.

    frame = open_frame(scene, settings)             # BVH, settings resolved
    for k in passes:                                # until spp, the time budget or Ctrl-C
        shading_point_stage(frame, camera_samples(camera, k, camera_seed, jitter))
        if a new VPL set is due (consistent: every set_passes passes; else only the first):
            set_clamp(frame, fade(clamp, set index)); vpl_stage(frame, set index)
            cache = method.cache(frame)             # sampled methods: rebuilt for the set
        else:
            cache = method.remix(frame, cache)      # same cache points, new receivers' lookup
        radiance = render_samples(...) or executor.reference(frame)
        film.splat(film positions, emission + radiance)
    image = film.image()

Every pass is one camera ray per pixel, at the pixel centre (``pixel_filter="centre"``) or
jittered uniformly within the pixel (:func:`aic_cl.surface.camera_samples`, keyed by
``camera_seed`` and the pass index alone, so every method sees the same rays in the same
pass).  The film (:class:`aic_cl.film.Film`) splats each pass's pixel values with the
pixel filter and divides by the summed weights, as Mitsuba's film does.  The film weights
depend on the camera rays only, so a sampled method's image is unbiased against the
reference rendered with the same passes (same ``camera_seed``, same number of passes).

A sampled method renders ``pass_spp`` VPL samples per pixel each pass (sample indices
continue from pass to pass); ``spp`` is the total, so ``ceil(spp / pass_spp)`` passes.
The reference renders every VPL each pass; its ``spp`` is its number of passes.

``consistent``: VPL set j (:func:`aic_cl.frame.vpl_set_seed`) lights passes
``j * set_passes .. (j + 1) * set_passes - 1``; the bound fades with j (``clamp_fade`` b:
r_min (j + 1)^-b, g_max (j + 1)^2b, in quarter-octave steps so that kernel builds repeat).
The bound's bias at set j goes to zero while the variance it allows grows as (j + 1)^2b,
so the average of J sets has variance of order J^(2b - 1): it converges for b < 1/2.
"""

from __future__ import annotations

import math
import signal
import threading
import time

import numpy as np

from .compensate import Compensation, compensation
from .film import Film, PixelFilter, pixel_filter
from .frame import Frame, set_clamp, shading_point_stage, vpl_stage
from .passes import render_samples
from .points import Clamp
from .surface import camera_samples

__all__ = ["ProgressiveRun", "faded_clamp", "render_progressive"]


def faded_clamp(clamp: Clamp, index: int, fade: float) -> Clamp:
    """The bound of VPL set ``index``: r_min 2^(-q/4) (g_max 2^(q/2)) with
    q = floor(4 fade log2(index + 1)), so r_min ~ (index + 1)^-fade."""
    if clamp.mode == "none" or fade <= 0 or index <= 0:
        return clamp
    q = math.floor(4 * fade * math.log2(index + 1) + 1e-9)
    if clamp.mode == "rmin":
        return Clamp("rmin", clamp.value * 2.0 ** (-q / 4))
    return Clamp("gmax", clamp.value * 2.0 ** (q / 2))


class ProgressiveRun:
    """What a progressive render did: ``passes`` (camera passes), ``spp`` (VPL samples per
    pixel in all; for the reference, its passes), ``vpl_sets``, ``clamps`` (the bound of each
    set), ``interrupted``, ``max_sample_weight``, ``vpl_paths`` (light paths of all sets),
    ``compensation`` (what the bias compensation traced, or None)."""

    def __init__(self):
        self.passes = self.spp = self.vpl_sets = self.vpl_paths = 0
        self.clamps: list[float] = []
        self.interrupted = False
        self.max_sample_weight = 0.0
        #: the :class:`aic_cl.compensate.Compensation` record, None without one
        self.compensation = None

    def __repr__(self):
        return f"ProgressiveRun(passes={self.passes}, spp={self.spp}, vpl_sets={self.vpl_sets})"


def render_progressive(frame: Frame, meth, executor) -> tuple[np.ndarray, object, ProgressiveRun]:
    """Render the passes of ``meth`` on ``frame`` (opened, no shading points yet).

    Returns the (H, W, 3) float32 image, the last cache (None for the reference) and the
    :class:`ProgressiveRun`."""
    s = frame.settings
    cam = frame.scene.camera
    filt = pixel_filter(s.pixel_filter, cam)
    # pixel centres: the box filter keeps each sample in its pixel, so the film is the pass average
    film = Film(s.width, s.height, filt if filt is not None else PixelFilter("box"))
    base_clamp = frame.clamp
    per_pass = s.pass_spp if meth.sampled else 1
    total = s.spp if s.spp else None
    run = ProgressiveRun()
    if s.compensate:
        run.compensation = Compensation(s.compensate, s.compensate_samples, s.compensate_vpls)
    cache, vpl_set, last = None, -1, 0.0
    stop = threading.Event()
    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        while True:
            k = run.passes
            t0 = time.perf_counter()
            pos = camera_samples(cam, k, s.camera_seed, jitter=filt is not None)
            shading_point_stage(frame, pos)
            set_index = k // s.set_passes if s.consistent else 0
            if set_index != vpl_set:
                clamp = faded_clamp(base_clamp, set_index, s.clamp_fade)
                if clamp != frame.clamp:
                    set_clamp(frame, clamp)
                vpl_stage(frame, set_index)
                vpl_set, cache = set_index, None
                run.vpl_sets += 1
                run.clamps.append(frame.clamp.value)
                run.vpl_paths += frame.vpls.paths if frame.vpls is not None else 0
            count = per_pass if total is None else min(per_pass, total - run.spp)
            n = len(frame.receivers)
            if frame.vpls is None or not n:
                radiance = np.zeros((n, 3), np.float32)
            elif meth.sampled:
                cache = meth.cache(frame) if cache is None else meth.remix(frame, cache)
                radiance, weight = render_samples(frame, cache.mixture, executor, run.spp, count)
                run.max_sample_weight = max(run.max_sample_weight, weight)
            else:
                radiance = executor.reference(frame)
            if s.compensate and n:
                radiance = radiance + compensation(frame, k, record=run.compensation)
            with frame.stage("film"):
                film.splat(pos, frame.pixel_values(radiance))
            run.passes += 1
            run.spp += count
            last = time.perf_counter() - t0
            if stop.is_set():
                run.interrupted = True
                break
            if total is not None and run.spp >= total:
                break
            if s.time_budget and time.perf_counter() - frame.t_start + last > s.time_budget:
                break
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    return film.image(), cache, run

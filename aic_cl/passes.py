"""The progressive render passes of a sampled method.

    run = render_passes(frame, mixture, executor)   # run.radiance: (n, 3) float32
    run.spp, run.passes, run.interrupted

Stops after ``spp`` samples per pixel, or when the next pass would end past the
``time_budget`` (counted from the start of the render, cache generation included; at
least one pass), or after the pass in hand when the user presses Ctrl-C.  A *round*
renders every receiver for some passes (:func:`aic_cl.tiles.sampled_tile`): one pass,
or with an executor whose ``whole_plan`` is true every pass of a fixed ``spp`` at once.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass

import numpy as np

from .points import LUMINANCE
from .sample import sample_order
from .tiles import PASS_SAMPLES, pass_plan

__all__ = ["PassesRun", "render_passes", "render_samples"]


@dataclass(frozen=True)
class PassesRun:
    """``radiance`` (n, 3) float32 at the frame's receivers, in their order; ``spp`` the
    samples per pixel taken, ``passes`` how many, ``interrupted`` whether Ctrl-C ended them;
    ``max_sample_weight`` the largest single sample's estimate over its pixel's mean
    (luminance; the tail of the estimator, 0 for a black image)."""

    radiance: np.ndarray
    spp: int
    passes: int
    interrupted: bool
    max_sample_weight: float = 0.0

    def __repr__(self):
        return f"PassesRun(spp={self.spp}, passes={self.passes}, interrupted={self.interrupted})"


def render_passes(frame, mix, executor) -> PassesRun:
    """Render the passes of :class:`aic_cl.sample.Mixture` ``mix`` on ``executor``."""
    s, n = frame.settings, len(frame.receivers)
    # The passes take the receivers grouped by their nearest cache point: neighbouring
    # receivers draw from the same rows of the cache table, which then stay in cache.
    # Every value is per receiver (random numbers keyed by its pixel), so the order
    # changes nothing but the time; the result goes back to the frame's order below.
    order = sample_order(mix)
    receivers = frame.receivers if order is None else frame.receivers.take(order)
    mix = mix if order is None else mix.take(order)
    run_round = executor.sampled_rounds(frame, mix, receivers)
    total = np.zeros((n, 3), np.float64)
    peak = np.zeros(n, np.float32)
    done, passes, pass_samples, last = 0, 0, 1, 0.0
    stop = threading.Event()
    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        while n:
            if s.spp:
                plan = pass_plan(done, s.spp)
                plan = plan if executor.whole_plan and done == 0 else plan[:1]
            else:
                plan = [(done, pass_samples)]
            k = sum(p[1] for p in plan)
            t0 = time.perf_counter()
            # rounds of several passes only start from zero: total + (a + b) could differ from (total + a) + b
            sums, round_peak = run_round(plan)
            total += sums
            np.maximum(peak, round_peak, out=peak)
            done += k
            passes += len(plan)
            last = time.perf_counter() - t0
            if stop.is_set() or (s.spp and done >= s.spp):
                break
            if s.time_budget:
                elapsed = time.perf_counter() - frame.t_start
                if last < 0.25 and pass_samples < 64:
                    pass_samples *= 2
                if elapsed + last * (pass_samples / k) > s.time_budget:
                    break
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    out, weight = _mean_in_frame_order(total, max(done, 1), peak, order)
    return PassesRun(radiance=out, spp=done, passes=passes, interrupted=stop.is_set(), max_sample_weight=weight)


def render_samples(frame, mix, executor, first: int, count: int) -> tuple[np.ndarray, float]:
    """Samples ``first .. first + count - 1`` of every receiver of ``mix`` (one camera pass of
    a progressive render, :mod:`aic_cl.progressive`): their mean estimate (n, 3) float32 in
    the frame's receiver order, and the largest sample weight (as :class:`PassesRun`'s)."""
    n = len(frame.receivers)
    if not n:
        return np.zeros((0, 3), np.float32), 0.0
    order = sample_order(mix)
    receivers = frame.receivers if order is None else frame.receivers.take(order)
    mix = mix if order is None else mix.take(order)
    run_round = executor.sampled_rounds(frame, mix, receivers)
    total = np.zeros((n, 3), np.float64)
    peak = np.zeros(n, np.float32)
    for b in range(first, first + count, PASS_SAMPLES):
        sums, round_peak = run_round([(b, min(PASS_SAMPLES, first + count - b))])
        total += sums
        np.maximum(peak, round_peak, out=peak)
    return _mean_in_frame_order(total, count, peak, order)


def _mean_in_frame_order(total: np.ndarray, count: int, peak: np.ndarray, order) -> tuple[np.ndarray, float]:
    """The mean estimate ``total / count`` (n, 3) float32 put back in the frame's receiver
    order (``order``: the sampling order, None for the frame's), and the largest sample
    weight: the biggest single estimate ``peak`` over its receiver's mean luminance."""
    out = (total / count).astype(np.float32)
    mean_y = out.astype(np.float64) @ LUMINANCE
    lit = mean_y > 0
    weight = float((peak[lit] / mean_y[lit]).max()) if lit.any() else 0.0
    if order is not None:
        back = np.empty_like(out)
        back[order] = out
        out = back
    return out, weight

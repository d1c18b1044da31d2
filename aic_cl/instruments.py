"""The instrumentation hook of a render: a per-stage timer and ray counter.

The driver times every stage through one :class:`Instruments` (``with inst.stage(name):``,
names from :mod:`aic_cl.stages`), and the tracer and the passes report to it what they do.
The default object only keeps the stage seconds and the rays traced per stage; a
profiler subclasses it and overrides the callbacks::

    class RayLog(Instruments):
        def traced(self, query, origins, directions, tfar, count, seconds):
            ...   # self.current is the stage in hand
    aic_cl.render(scene, "aic", instruments=RayLog())

Callbacks run on the thread that called the tracer or launched the pass (the driver's);
the tracer's own worker threads never call them.
"""

from __future__ import annotations

import contextlib
import time

from .stages import STAGES

__all__ = ["Instruments"]


class Instruments:
    """Stage seconds (``seconds``), rays traced per stage (``rays``) and the callbacks.

    ``stage(name)`` adds a block's wall seconds to ``seconds[name]``; nested stages count
    in both, and ``current`` is the innermost one (None outside every stage).
    """

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.rays: dict[str, int] = {}
        self.current: str | None = None

    def __repr__(self):
        return f"{type(self).__name__}(stages={list(self.seconds)})"

    @contextlib.contextmanager
    def stage(self, name: str):
        if name not in STAGES:
            raise KeyError(f"stage {name!r} is not in aic_cl.stages.STAGES")
        prev, self.current = self.current, name
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            self.seconds[name] = self.seconds.get(name, 0.0) + dt
            self.current = prev
            self.stage_done(name, dt)

    def count_rays(self, n: int):
        """Add ``n`` rays to the stage in hand."""
        key = self.current or "other"
        self.rays[key] = self.rays.get(key, 0) + int(n)

    # {{{ callbacks (no-ops here)

    def stage_done(self, name: str, seconds: float):
        """A block of stage ``name`` ended after ``seconds``."""

    def traced(self, query: str, origins, directions, tfar, count: int, seconds: float):
        """The tracer answered a batch: ``query`` ``"closest"`` (``tfar`` None when the rays
        are unbounded), ``"occluded"`` (rays with ``tfar < 0`` are padding that Embree
        rejects) or ``"visible"`` (segments: ``origins`` and ``directions`` are their two
        offset ends, ``tfar`` None); ``count`` the rays counted for the batch and ``seconds``
        the tracer's wall time on it."""

    def sampled(self, samples: int):
        """The sampling kernel drew ``samples`` VPL samples (one launch)."""

    # }}}

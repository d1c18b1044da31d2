"""The instrumentation hook of a render: a per-stage timer, ray counter and byte counter.

The driver times every stage through one :class:`Instruments` (``with inst.stage(name):``,
names from :mod:`aic_cl.stages`), and the tracer and the passes report to it what they do.
The default object only keeps the stage seconds, the rays traced per stage and the bytes
each stage moves; a profiler subclasses it and overrides the callbacks::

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

import numpy as np

from .stages import STAGES

__all__ = ["Instruments"]


class Instruments:
    """Stage seconds (``seconds``), rays traced per stage (``rays``), bytes moved per stage
    (``bytes``) and the callbacks.

    ``stage(name)`` adds a block's wall seconds to ``seconds[name]``; nested stages count
    in both, and ``current`` is the innermost one (None outside every stage).  ``own[name]``
    leaves out the seconds of the stages nested in it, so ``own`` sums to the time spent in
    stages (rays and bytes go to the innermost stage too).

    ``bytes`` is what a stage cannot avoid moving through memory: the arrays it reads from
    earlier stages and the ones it writes for later ones, each counted once (not its
    temporaries).  Over a copy bandwidth it gives the stage's memory-bound time, the bound
    of a stage that traces no rays (``scripts/bench/profile_render.py``).
    """

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.rays: dict[str, int] = {}
        self.bytes: dict[str, int] = {}
        self.own: dict[str, float] = {}
        self.current: str | None = None
        self._nested: list[float] = []  # seconds of the stages nested in each open one

    def __repr__(self):
        return f"{type(self).__name__}(stages={list(self.seconds)})"

    @contextlib.contextmanager
    def stage(self, name: str):
        if name not in STAGES:
            raise KeyError(f"stage {name!r} is not in aic_cl.stages.STAGES")
        prev, self.current = self.current, name
        self._nested.append(0.0)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            inner = self._nested.pop()
            if self._nested:
                self._nested[-1] += dt
            self.seconds[name] = self.seconds.get(name, 0.0) + dt
            self.own[name] = self.own.get(name, 0.0) + (dt - inner)
            self.current = prev
            self.stage_done(name, dt)

    def count_rays(self, n: int):
        """Add ``n`` rays to the stage in hand."""
        key = self.current or "other"
        self.rays[key] = self.rays.get(key, 0) + int(n)

    def count_bytes(self, *arrays):
        """Add the bytes of ``arrays`` (numpy or pyopencl arrays, or byte counts) to the stage
        in hand: what it read from earlier stages or wrote for later ones."""
        key = self.current or "other"
        n = sum(int(a) if isinstance(a, (int, np.integer)) else int(a.nbytes) for a in arrays if a is not None)
        self.bytes[key] = self.bytes.get(key, 0) + n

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

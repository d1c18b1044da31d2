"""Where a render's tiles run: the executor seam between the driver and the machines.

The driver (:mod:`aic_cl.driver`) and the pass loop (:mod:`aic_cl.passes`) hand their
per-pixel work to an executor; the image does not depend on which one ran it (random
numbers are keyed by pixel and sample, every tile's sums by its receivers alone, see
:mod:`aic_cl.tiles`).  An executor has

* ``reference(frame) -> (n, 3) float32``: the all-VPL sums at every receiver (the driver
  calls it only with receivers and VPLs);
* ``sampled_rounds(frame, mix, receivers) -> run_round``: a function that renders one
  round of passes (``[(first sample, samples), ...]``) at every receiver and returns the
  (n, 3) float64 sums of the visible estimates and the (n,) float32 largest visible
  estimate's luminance at each receiver;
* ``whole_plan``: True when a round may take every pass of a fixed sample count at once
  (one round of tasks on a cluster), False when a round is one pass (local passes, so
  Ctrl-C and time budgets act between passes);
* ``release(frame)``, ``rays()`` (rays traced elsewhere, by kind) and ``stats()`` (the
  JSON sidecar's entries of the executor, ``{}`` when there are none).

:class:`LocalExecutor` runs them here; :class:`aic_cl.distributed.DaskExecutor` as Dask
tasks (the only executor that imports Dask, plugged in from above the driver).
"""

from __future__ import annotations

import numpy as np

from .tiles import reference_tile, sampled_tile

__all__ = ["LocalExecutor"]


class LocalExecutor:
    """Every tile in this process, on the frame's queue and tracer."""

    whole_plan = False

    def __repr__(self):
        return "LocalExecutor()"

    def reference(self, frame) -> np.ndarray:
        n, m = len(frame.receivers), len(frame.vpls)
        out = np.zeros((n, 3), np.float32)
        work = frame.tile_work()
        rows = max(1, frame.settings.tile_entries // m)
        for s in frame.progress(range(0, n, rows), desc="reference", unit="tile"):
            cnt = min(rows, n - s)
            out[s:s + cnt] = reference_tile(work, s, cnt)[0]
        return out

    def sampled_rounds(self, frame, mix, receivers):
        work = frame.tile_work(mix, receivers)
        n = len(receivers)
        def run_round(passes):
            sums, _, peak = sampled_tile(work, 0, n, passes)
            return sums, peak
        return run_round

    def release(self, frame) -> None:
        pass

    def rays(self) -> dict:
        return {}

    def stats(self) -> dict:
        return {}

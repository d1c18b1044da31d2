"""What accuracy costs in time: equal-time comparisons of methods on any scene (``aic-compare``).

    from aic_cl.report import CompareConfig, prepare, run_comparison
    plan = prepare(CompareConfig(scene="scenes/two-rooms/scene.xml", out="cmp", budgets=(1, 2, 4)))
    results = run_comparison(plan)      # renders, then writes report.md/.html, results.json, pictures

1. **Reference**: every pixel sums every VPL (method ``reference``).  It depends only on the
   scene, the resolution, the VPL count and seed, the geometry-term bound and the
   convergence options (``vpl_importance``: the same kept VPL set as the timed renders;
   ``compensate``: the same compensation averaged over ``reference_compensate_passes``
   independent passes), so it is cached under ``OUT/cache/reference-<key>.exr`` (+ ``.json``,
   ``.png``), the key being a hash of the scene file's bytes, the loaded scene's arrays
   (meshes and textures included), the ``--set`` parameters, resolution, VPLs, VPL seed,
   clamp, the options that are on and the library version.  A second run with the same key
   reads it back instead of rendering it again.
2. **Equal time**: each method at each time budget (``time_budget``: progressive passes
   until the wall time, cache generation included, is spent) with seeds ``0 .. seeds-1``;
   RMSE and relative MSE against the reference (and against an external ground truth
   when given); the measured time split into cache generation (the registry's ``cache``
   stages, :mod:`aic_cl.stages`) and rendering (everything else).  The methods run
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

The modules, by role:

* :mod:`~aic_cl.report.plan`: :class:`CompareConfig`, :func:`prepare` and its checks, the
  reference's cache key;
* :mod:`~aic_cl.report.run`: the reference (cached), the timed renders, their statistics;
* :mod:`~aic_cl.report.figures`: every picture and plot (matplotlib);
* :mod:`~aic_cl.report.document`: ``report.md``, ``report.html`` and ``results.json``.
"""

from ..stages import CACHE, SHARED
from . import run as _run
from .plan import (INSERTING_METHODS, REFERENCE_COMPENSATE_PASSES, REFERENCE_COMPENSATE_SEED, CompareConfig, Plan,
                   parse_crops, parse_number_list, prepare, reference_key)
from .run import compare, run_comparison

__all__ = ["CompareConfig", "Plan", "prepare", "run_comparison", "compare", "parse_number_list", "parse_crops",
           "reference_key", "CACHE_STAGES", "SHARED_STAGES", "INSERTING_METHODS", "REFERENCE_RENDERS",
           "REFERENCE_COMPENSATE_PASSES", "REFERENCE_COMPENSATE_SEED"]

#: stages that build the cache (cache points, their distributions, the receivers' lookups and weights):
#: the registry's ``cache`` group
CACHE_STAGES = CACHE
#: stages every method shares before its own work (the rest is rendering): the ``shared`` group
SHARED_STAGES = SHARED


def __getattr__(name):
    if name == "REFERENCE_RENDERS":  # a count that grows: read where it is kept, at each access
        return _run.REFERENCE_RENDERS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

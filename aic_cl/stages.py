"""The stages of a render, in the order of the paper's Fig. 2: the one registry that the
driver's timers, the JSON sidecar's ``stages`` and the report read.

    from aic_cl.stages import STAGES, SHARED, CACHE, PASSES
    STAGES["cache_insertion"].group     # "cache"
    [s.name for s in STAGES.values()]   # in order

Each stage has a ``group``:

* ``shared``: what every method needs before its own work (the BVH, the camera's shading
  points, the VPLs and, with ``vpl_importance``, their choice among candidates);
* ``cache``: building a cached method's cache points (placement, their distributions, the
  receivers' lookups and interpolation weights);
* ``render``: the per-pixel work (the reference's sums, or the sampled passes) and the film;
  with a Dask executor also the scatter and the wait for tile tasks (and, in the workers'
  own timings, their setup).

``rays`` says which Embree query a stage's rays are (``closest`` or ``occluded``; None
when it traces none): the ray-bound profile divides each stage's rays by the raw rate of
its own query.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Stage", "STAGES", "SHARED", "CACHE", "RENDER", "PASSES", "stage_names"]


@dataclass(frozen=True)
class Stage:
    name: str
    group: str
    rays: str | None
    what: str


_ORDER = (
    Stage("bvh", "shared", None, "the Embree BVH of the scene's triangles"),
    Stage("shading_points", "shared", "closest", "camera rays to the receivers (hit points, normals, albedo)"),
    Stage("vpls", "shared", "closest", "light paths traced to VPLs, uploaded with their shadow-ray builder"),
    Stage("vpl_importance", "shared", "occluded",
          "VPLs where the camera looks: candidates' light at sampled shading points, the accepted set"),
    Stage("cache_clusters", "cache", None, "aic: 6-D clustering of the shading points, one initial cache point each"),
    Stage("cache_contributions", "cache", None, "cache points' unoccluded contributions from every VPL (kernels)"),
    Stage("cache_shadow_rays", "cache", "occluded", "cache points' shadow rays to every VPL"),
    Stage("cache_insertion", "cache", None, "aic: interpolation errors and new cache points, round by round"),
    Stage("cache_points", "cache", None, "the cache points' final set (regions, radii)"),
    Stage("cache_distributions", "cache", None, "the cache points' four distributions, alpha-max split, CDF table"),
    Stage("weights", "cache", None, "aic: Clarberg interpolation weights of every receiver"),
    Stage("lookup", "cache", None, "each receiver's nearest cache points and their weights"),
    Stage("upload", "render", None, "the receivers and the mixture put on the device for the passes"),
    Stage("contributions", "render", None, "reference: unoccluded contributions of each tile (kernels)"),
    Stage("sampling", "render", None, "the passes' VPL samples and their shadow rays (kernel)"),
    Stage("shadow_rays", "render", "occluded", "shadow rays of the reference's pairs or the passes' samples"),
    Stage("accumulate", "render", None, "visible contributions summed per receiver (kernels)"),
    Stage("compensate_rays", "render", "closest", "bias compensation: BSDF rays from the receivers, the pairs cut"),
    Stage("compensate_gather", "render", "occluded", "bias compensation: the VPLs' light at the points those rays hit"),
    Stage("film", "render", None, "radiance scattered to pixels, emission added"),
    Stage("scatter", "render", None, "distributed: the tile inputs sent to every worker once"),
    Stage("tiles", "render", "occluded", "distributed: the driver's wait for the workers' tile tasks"),
    Stage("setup", "render", None, "distributed, on a worker: its tracer and device inputs of a render"),
)

#: every stage by name, in the order a render runs them
STAGES: dict[str, Stage] = {s.name: s for s in _ORDER}
#: the stage names of each group, in order
SHARED = tuple(s.name for s in _ORDER if s.group == "shared")
CACHE = tuple(s.name for s in _ORDER if s.group == "cache")
RENDER = tuple(s.name for s in _ORDER if s.group == "render")
#: the stages of the sampled render passes (the rest runs once per render, before them)
PASSES = ("sampling", "shadow_rays", "accumulate", "film")


def stage_names(group: str | None = None) -> tuple[str, ...]:
    """The stage names in order, of one ``group`` or all."""
    return tuple(s.name for s in _ORDER if group is None or s.group == group)

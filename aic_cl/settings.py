"""Render settings: one frozen dataclass, validated before any work starts.

``None`` defers to the scene: ``vpls`` and ``cache_points`` come from the scene file's
``$vpls`` / ``$cache_points`` parameters when it has them, then from the defaults
here; ``width`` / ``height`` from the scene's film.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

from .errors import SettingsError
from .scene import Scene

__all__ = ["RenderSettings", "SAMPLERS", "DEFAULT_VPLS", "DEFAULT_CACHE_POINTS", "DEFAULT_SPP", "DEFAULT_RMIN_FRACTION"]

DEFAULT_VPLS = 1024
DEFAULT_CACHE_POINTS = 1024
DEFAULT_SPP = 16
#: default r_min of the geometry-term bound, as a fraction of the scene's bounding-box
#: diagonal (0.1 for a Cornell box of size 2, where it costs under 0.5 % of the energy)
DEFAULT_RMIN_FRACTION = 0.03
#: largest image side and VPL count accepted (beyond them memory and time are absurd here)
MAX_SIDE = 1 << 14
MAX_VPLS = 1 << 22
#: ``pixel_filter`` values (see :class:`RenderSettings`)
PIXEL_FILTER_SETTINGS = ("centre", "scene", "box", "tent", "gaussian")
#: the bound's fading exponent of consistent renders (r_min halves every 16-fold of VPL sets)
DEFAULT_CLAMP_FADE = 0.25
#: the most gathers deep of the bias compensation (``compensate``)
MAX_COMPENSATE = 4
#: the largest candidate factor of ``vpl_importance``
MAX_VPL_IMPORTANCE = 64
#: the most rounds of ``vpl_importance``
MAX_VPL_IMPORTANCE_ROUNDS = 16
#: ``sampler`` values (see :class:`RenderSettings`)
SAMPLERS = ("techniques", "mixture")
#: ``table`` values (see :class:`RenderSettings`)
TABLES = ("float32", "fixed16")
#: ``search`` values (see :class:`RenderSettings`)
SEARCH_SETTINGS = ("guided", "fixed")
#: the most cache points a receiver may interpolate (``neighbours``, the kernels' AIC_M)
MAX_NEIGHBOURS = 16
#: aic's clustering stop rules (``cluster_stop``)
CLUSTER_STOPS = ("target", "thresholds")


def _positive_int(name, value, upper=None):
    if isinstance(value, bool) or not isinstance(value, (int,)) and not (isinstance(value, float) and value.is_integer()):
        raise SettingsError(f"setting {name}={value!r} must be a whole number")
    value = int(value)
    if value < 1:
        raise SettingsError(f"setting {name}={value} must be at least 1")
    if upper is not None and value > upper:
        raise SettingsError(f"setting {name}={value} is larger than the supported maximum {upper}")
    return value


#: scene parameters the render settings read (``$vpls``, ``$cache_points``): meaningful for
#: every scene, declared or not
SETTINGS_PARAMS = ("cache_points", "vpls")


def check_scene_params(scene: Scene, params: dict) -> None:
    """A :class:`SettingsError` for a parameter in ``params`` (``--set``) that ``scene``
    neither defines nor uses, nor the settings read: it would change nothing.  The message
    lists the ones it does."""
    known = set(scene.param_names) | set(SETTINGS_PARAMS)
    unknown = [n for n in params if n not in known]
    if unknown:
        where = os.path.basename(scene.path) if scene.path else scene.name
        raise SettingsError(f"--set {', '.join(unknown)}: {where} has no such parameter; it defines "
                            f"{', '.join(sorted(known))}"
                            + (" (the integrator's depth: --max-depth)" if "max_depth" in unknown else ""))


def _scene_int(scene: Scene, key: str, default: int) -> int:
    raw = scene.params.get(key)
    if raw is None:
        return default
    try:
        val = float(raw)
    except (TypeError, ValueError):
        raise SettingsError(f"scene parameter {key}={raw!r} is not a number") from None
    if not val.is_integer():
        raise SettingsError(f"scene parameter {key}={raw!r} must be a whole number")
    return int(val)


@dataclass(frozen=True)
class RenderSettings:
    """Everything a render needs besides the scene and the method.

    width, height : film size in pixels (None: the scene's film)
    vpls : number of VPLs (None: the scene's ``$vpls``, else 1024)
    vpl_seed : decides the VPL set alone
    seed : decides cache placement and pixel sampling (not the VPL set)
    cache_points, spp, time_budget : used by the sampled methods
    clamp_mode, clamp : geometry-term bound (see :class:`aic_cl.points.Clamp`); clamp None
        means r_min = 0.03 x the scene diagonal for ``rmin`` (no default for ``gmax``)
    neighbours : M, the cache points each receiver interpolates (3, as in importance caching)
    sampler : how the cache methods draw a VPL (``SAMPLERS``): ``"mixture"`` (default) sums each
        cache point's techniques with their fractions into one distribution at cache
        generation (a draw picks a cache point, then a VPL, and divides by the receiver's
        mixture: the balance heuristic over techniques); ``"techniques"`` keeps each
        cache point's four techniques as separate distributions (a draw picks a technique, a
        cache point, then a VPL, and ``mis`` weighs it); DESIGN.md, "The mixture sampler"
    mis : ``"alpha-max"`` or ``"balance"``, the MIS heuristic over techniques of the
        ``techniques`` sampler; None: alpha-max there, balance (the only one) for ``mixture``
    table : the cache methods' table form (``TABLES``): ``"float32"`` (default) CDFs, or
        ``"fixed16"``, the mixture sampler's two-level 16-bit table (about half the bytes;
        ``sampler="mixture"`` only); DESIGN.md, "The 16-bit table"
    search : how the sampling kernel searches a cache method's float32 table
        (``SEARCH_SETTINGS``): ``"guided"`` (default, the guide tables) or ``"fixed"`` (a
        branch-free search of the whole row, ceil(log2 VPLs) steps); the same draws
    technique_fractions : probability of drawing with F, U, B, C (renormalised per receiver)
    alpha : alpha-max confidence factors of F, U, B, C
    initial_fraction : aic: share of ``cache_points`` placed by clustering (the rest is inserted)
    delta : aic: insertion threshold on the L1 distance of a cache point's distribution to its
        interpolation (in [0, 2])
    min_insert : aic: insertion stops when a round adds fewer cache points (None: 1 % of the budget)
    cluster_stop : aic: where the clustering stops splitting: ``"target"`` (the most populous
        cluster first until ``initial_fraction`` x ``cache_points`` clusters exist) or
        ``"thresholds"`` (the paper's rule: every cluster until it holds at most
        ``cluster_count`` points or its box is at most ``cluster_extent`` on every axis)
    cluster_count : aic, ``"thresholds"``: the count threshold (None: twice the shading points
        over ``initial_fraction`` x ``cache_points``: by count alone about as many clusters
        as the ``"target"`` rule, fewer where the box threshold stops a split first)
    cluster_extent : aic, ``"thresholds"``: the box-size threshold in the clustering's
        normalised units (positions in [-1, 1]^3 by the longest side, unit normals)
    d_max : aic: Clarberg weights' search range in scene units (None: see aic_cl.cache.weights)
    pixel_filter : ``"centre"`` (one camera ray through each pixel centre, the same every
        pass), ``"scene"`` (rays jittered within the pixel every pass, splatted with the
        scene film's ``rfilter``), or ``"box"`` / ``"tent"`` / ``"gaussian"`` (jittered, that
        filter with Mitsuba's default parameter); None: ``"scene"`` when ``consistent``,
        else ``"centre"``
    camera_seed : decides the camera rays' jitter (with the pass index), shared by every method
    consistent : draw a new VPL set every ``set_passes`` camera passes and average, so the
        image converges to the scene's solution rather than to one VPL set's reference
    set_passes : camera passes per VPL set (``consistent``)
    pass_spp : VPL samples per pixel of each camera pass of a sampled method (when the camera
        rays change per pass: a pixel filter or ``consistent``)
    clamp_fade : the bound's fading exponent b (``consistent`` only): VPL set j uses
        r_min (j + 1)^-b (g_max (j + 1)^2b), rounded to quarter octaves; None: 0.25 when
        ``consistent`` with a bound, else 0 (a fixed bound)
    compensate : bias compensation (:mod:`aic_cl.compensate`): 0 off, k > 0 pays back the
        light the bound removes, k gathers deep (at most 4); needs a bound (``rmin`` or ``gmax``)
    compensate_samples : BSDF rays per receiver and camera pass of the compensation
    compensate_vpls : VPLs each compensation gather sums (a systematic subset, reweighted;
        0: every VPL)
    vpl_importance : VPLs where the camera looks (:mod:`aic_cl.vpl_importance`): 0 off, K > 1
        traces K x ``vpls`` candidate VPLs and keeps ``vpls`` of them, each with a probability
        from its light at a sample of shading points, weighted by its inverse
    vpl_importance_rounds : ``vpl_importance`` in this many rounds: each keeps its share of
        ``vpls`` from its share of the candidates, its importance relative to the light the
        earlier rounds' VPLs bring to its shading points (1: one round, the total light)
    tile_entries : receivers x VPLs evaluated per tile (bounds memory)
    threads : Embree threads (None: every core)
    quiet : no progress bars
    """

    width: int | None = None
    height: int | None = None
    vpls: int | None = None
    vpl_seed: int = 0
    seed: int = 0
    cache_points: int | None = None
    spp: int | None = None
    time_budget: float | None = None
    clamp_mode: str = "rmin"
    clamp: float | None = None
    neighbours: int = 3
    sampler: str = "mixture"
    mis: str | None = None
    table: str = "float32"
    search: str = "guided"
    technique_fractions: tuple = (0.85, 0.05, 0.05, 0.05)
    alpha: tuple = (1.0, 1.0, 1.0, 1.0)
    initial_fraction: float = 0.6
    delta: float = 0.25
    min_insert: int | None = None
    cluster_stop: str = "target"
    cluster_count: int | None = None
    cluster_extent: float = 0.1
    d_max: float | None = None
    pixel_filter: str | None = None
    camera_seed: int = 0
    consistent: bool = False
    set_passes: int = 1
    pass_spp: int = 4
    clamp_fade: float | None = None
    compensate: int = 0
    compensate_samples: int = 1
    compensate_vpls: int = 1024
    vpl_importance: float = 0.0
    vpl_importance_rounds: int = 1
    tile_entries: int = 1 << 20
    threads: int | None = None
    quiet: bool = True

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _positive_int(name, v, MAX_SIDE))
        for name, upper in (("vpls", MAX_VPLS), ("cache_points", None), ("spp", None), ("threads", 1024)):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _positive_int(name, v, upper))
        object.__setattr__(self, "tile_entries", _positive_int("tile_entries", self.tile_entries))
        object.__setattr__(self, "set_passes", _positive_int("set_passes", self.set_passes))
        object.__setattr__(self, "pass_spp", _positive_int("pass_spp", self.pass_spp))
        if self.pixel_filter is not None and self.pixel_filter not in PIXEL_FILTER_SETTINGS:
            raise SettingsError(f"setting pixel_filter={self.pixel_filter!r} is not one of "
                                f"{', '.join(PIXEL_FILTER_SETTINGS)}")
        if not isinstance(self.consistent, bool):
            raise SettingsError(f"setting consistent={self.consistent!r} must be True or False")
        if self.clamp_fade is not None:
            if not (isinstance(self.clamp_fade, (int, float)) and math.isfinite(self.clamp_fade)
                    and 0 <= self.clamp_fade < 0.5):
                raise SettingsError(f"setting clamp_fade={self.clamp_fade!r} must lie in [0, 0.5) (at 0.5 and "
                                    "beyond the variance of the average no longer falls)")
            if self.clamp_fade > 0 and not self.consistent:
                raise SettingsError("setting clamp_fade needs consistent=True: a fixed VPL set has one bound")
        object.__setattr__(self, "neighbours", _positive_int("neighbours", self.neighbours, MAX_NEIGHBOURS))
        if not (isinstance(self.initial_fraction, (int, float)) and 0 < self.initial_fraction <= 1):
            raise SettingsError(f"setting initial_fraction={self.initial_fraction!r} must lie in (0, 1]")
        if not (isinstance(self.delta, (int, float)) and math.isfinite(self.delta) and 0 <= self.delta <= 2):
            raise SettingsError(f"setting delta={self.delta!r} must lie in [0, 2] (an L1 distance of two pdfs)")
        if self.min_insert is not None:
            object.__setattr__(self, "min_insert", _positive_int("min_insert", self.min_insert))
        if self.cluster_stop not in CLUSTER_STOPS:
            raise SettingsError(f"setting cluster_stop={self.cluster_stop!r} is not one of {', '.join(CLUSTER_STOPS)}")
        if self.cluster_count is not None:
            object.__setattr__(self, "cluster_count", _positive_int("cluster_count", self.cluster_count))
        if not (isinstance(self.cluster_extent, (int, float)) and not isinstance(self.cluster_extent, bool)
                and math.isfinite(self.cluster_extent) and 0 <= self.cluster_extent <= 2):
            raise SettingsError(f"setting cluster_extent={self.cluster_extent!r} must lie in [0, 2] (a box side in "
                                "the clustering's units: positions and normals in [-1, 1])")
        if self.d_max is not None and not (math.isfinite(self.d_max) and self.d_max > 0):
            raise SettingsError(f"setting d_max={self.d_max!r} must be a positive length")
        if self.sampler not in SAMPLERS:
            raise SettingsError(f"setting sampler={self.sampler!r} is not one of {', '.join(SAMPLERS)}")
        if self.mis is not None and self.mis not in ("alpha-max", "balance"):
            raise SettingsError(f"setting mis={self.mis!r} is not one of alpha-max, balance")
        if self.sampler == "mixture" and self.mis == "alpha-max":
            raise SettingsError("setting mis='alpha-max' needs sampler='techniques': the mixture sampler draws from "
                                "one distribution per cache point, whose estimate is the balance heuristic")
        if self.table not in TABLES:
            raise SettingsError(f"setting table={self.table!r} is not one of {', '.join(TABLES)}")
        if self.table == "fixed16" and self.sampler != "mixture":
            raise SettingsError("setting table='fixed16' needs sampler='mixture': the 16-bit table holds one "
                                "distribution per cache point")
        if self.search not in SEARCH_SETTINGS:
            raise SettingsError(f"setting search={self.search!r} is not one of {', '.join(SEARCH_SETTINGS)}")
        for name in ("technique_fractions", "alpha"):
            v = tuple(getattr(self, name))
            if len(v) != 4 or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in v) \
                    or not sum(v) > 0:
                raise SettingsError(f"setting {name}={v!r} must be 4 non-negative numbers (F, U, B, C), not all zero")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        for t, name in enumerate("FUBC"):
            if (self.alpha[t] > 0) != (self.technique_fractions[t] > 0):
                raise SettingsError(f"technique {name}: alpha and technique_fractions must be both positive "
                                    "(technique on) or both zero (off); a technique that can win VPLs must draw samples")
        if self.alpha[3] <= 0:
            raise SettingsError("the conservative technique C cannot be switched off: "
                                "it is what keeps every VPL drawable (unbiasedness)")
        for name in ("seed", "vpl_seed", "camera_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise SettingsError(f"setting {name}={v!r} must be a non-negative whole number")
        if self.time_budget is not None:
            if not (isinstance(self.time_budget, (int, float)) and math.isfinite(self.time_budget) and self.time_budget > 0):
                raise SettingsError(f"setting time_budget={self.time_budget!r} must be a positive number of seconds")
            if self.spp is not None:
                raise SettingsError("settings spp and time_budget exclude each other: give one")
        if self.clamp_mode not in ("rmin", "gmax", "none"):
            raise SettingsError(f"setting clamp_mode={self.clamp_mode!r} is not one of rmin, gmax, none")
        if self.clamp is not None and not (math.isfinite(self.clamp) and self.clamp > 0):
            raise SettingsError(f"setting clamp={self.clamp!r} must be a positive number")
        if isinstance(self.compensate, bool) or not isinstance(self.compensate, int) \
                or not 0 <= self.compensate <= MAX_COMPENSATE:
            raise SettingsError(f"setting compensate={self.compensate!r} must be a whole number in [0, {MAX_COMPENSATE}] "
                                "(the gathers deep that the bound's loss is paid back; 0: off)")
        object.__setattr__(self, "compensate_samples", _positive_int("compensate_samples", self.compensate_samples))
        if self.compensate_vpls != 0:
            object.__setattr__(self, "compensate_vpls", _positive_int("compensate_vpls", self.compensate_vpls))
        if self.compensate and self.clamp_mode == "none":
            raise SettingsError("setting compensate needs a bound (clamp_mode rmin or gmax): without one "
                                "nothing is removed to pay back")
        v = self.vpl_importance
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and (v == 0 or 1 < v <= MAX_VPL_IMPORTANCE)):
            raise SettingsError(f"setting vpl_importance={v!r} must be 0 (off) or a candidate factor in "
                                f"(1, {MAX_VPL_IMPORTANCE}]")
        object.__setattr__(self, "vpl_importance", float(v))
        object.__setattr__(self, "vpl_importance_rounds",
                           _positive_int("vpl_importance_rounds", self.vpl_importance_rounds, MAX_VPL_IMPORTANCE_ROUNDS))
        if self.vpl_importance_rounds > 1 and not self.vpl_importance:
            raise SettingsError("setting vpl_importance_rounds needs vpl_importance (a candidate factor K > 1): "
                                "the rounds draw the VPLs from its candidates")
        if self.clamp_mode == "gmax" and self.clamp is None:
            raise SettingsError("setting clamp_mode=gmax needs clamp=G_MAX (there is no scale-free default)")

    @property
    def progressive(self) -> bool:
        """Whether the camera rays or the VPL set change from pass to pass (resolved settings:
        a pixel filter other than ``"centre"``, or ``consistent``)."""
        return self.consistent or self.pixel_filter not in (None, "centre")

    def replace(self, **changes) -> "RenderSettings":
        return dataclasses.replace(self, **changes)

    def resolve(self, scene: Scene) -> "RenderSettings":
        """A copy with every ``None`` filled in from the scene or the defaults, checked against it."""
        cam = scene.camera
        width = self.width or cam.width
        height = self.height or cam.height
        vpls = self.vpls or _scene_int(scene, "vpls", DEFAULT_VPLS)
        cache_points = self.cache_points or _scene_int(scene, "cache_points", DEFAULT_CACHE_POINTS)
        spp = self.spp if (self.spp or self.time_budget) else DEFAULT_SPP
        clamp = self.clamp
        if clamp is None and self.clamp_mode == "rmin":
            clamp = DEFAULT_RMIN_FRACTION * scene.extent
        pixel_filter = self.pixel_filter or ("scene" if self.consistent else "centre")
        fade = self.clamp_fade
        if fade is None:
            fade = DEFAULT_CLAMP_FADE if self.consistent and self.clamp_mode != "none" else 0.0
        mis = self.mis or ("balance" if self.sampler == "mixture" else "alpha-max")
        out = self.replace(width=width, height=height, vpls=vpls, cache_points=cache_points, spp=spp, clamp=clamp,
                           mis=mis, threads=self.threads or os.cpu_count() or 1, pixel_filter=pixel_filter,
                           clamp_fade=fade)
        if width > MAX_SIDE or height > MAX_SIDE:
            raise SettingsError(f"film size {width}x{height} from the scene exceeds {MAX_SIDE} pixels a side")
        if not 1 <= vpls <= MAX_VPLS:
            raise SettingsError(f"scene parameter vpls={vpls} must lie in [1, {MAX_VPLS}]")
        if out.vpl_importance and vpls * out.vpl_importance > MAX_VPLS:
            raise SettingsError(f"vpl_importance={out.vpl_importance:g} x {vpls} VPLs is more candidates than "
                                f"the supported {MAX_VPLS}")
        if out.vpl_importance_rounds > vpls:
            raise SettingsError(f"vpl_importance_rounds={out.vpl_importance_rounds} is more rounds than the {vpls} "
                                "VPLs: every round keeps one at least")
        return out

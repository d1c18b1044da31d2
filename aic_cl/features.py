"""What a scene calls for: one features dict decides the kernel builds and the stages run.

    feats = scene_features(scene, clamp)   # before any work: materials, lights, depth, clamp
    feats.kernel                           # {"clamp_rmin": "0.0108f", "glossy": False, "omni_vpls": True, ...}
    feats.flags                            # ("-DAIC_CLAMP_RMIN=0.0108f", "-DAIC_OMNI_VPLS")
    feats.stats(vpls)                      # the JSON sidecar's ``features``

Kernel features (``-D AIC_<NAME>`` when on, see :func:`aic_cl.opencl.flags_from_features`):

================  =====================================  ============================================
feature           on when                                what it compiles in
================  =====================================  ============================================
clamp_rmin /      the geometry-term bound (always one,   the bound of ``cl/geometry.h``
clamp_gmax        or none for ``clamp_mode=none``)
glossy            some material is not diffuse           BSDF lobes at receivers and VPLs (``AIC_GLOSSY``,
                                                         ``cl/bsdf.h``): Phong lobes
microfacet        some material is a Mitsuba 3 model     coat transmittance, GGX / Beckmann lobes and
                  (plastic, roughplastic, conductor,     conductor Fresnel (``AIC_MICROFACET``); implies
                  roughconductor)                        ``glossy``
anisotropic       some roughconductor is anisotropic     the anisotropic D and G1 in each point's
                  (``alpha_u != alpha_v``)               shading frame, and the points' tangents
                                                         (``AIC_ANISOTROPIC``, ``bsdf_f_t``);
                                                         implies ``microfacet``
omni_vpls         the scene has point or spot lights     VPLs without a cosine (``cl/geometry.h``)
spot_vpls         the scene has spot lights              the spot falloff (``vpl_term``, the bound)
directional_vpls  directional or environment lights     VPLs at infinity: ``G = max(0, n.m)`` and
                                                         shadow rays along ``m`` (``cl/rays.cl``)
depth_limit       a specular chain or a mask (below)     per-receiver VPL depth limits
                  and ``max_depth >= 3``                 (``Receivers.vpl_depth_max``): ``G = 0`` for
                                                         VPLs deeper than ``max_depth - k - 1`` at a
                                                         point behind k camera segments (mask
                                                         crossings count, ``aic_cl.mask``)
                                                         (``DEPTH_CUT``, ``cl/geometry.h``)
================  =====================================  ============================================

Glossy lobes and light kinds combine freely: emission VPLs (every light kind) carry no lobe,
a glossy receiver evaluates its lobe towards every kind (towards the light's direction for
VPLs at infinity, ``vpl_dir`` in ``cl/geometry.h``).  ``spot_vpls`` implies ``omni_vpls``,
``anisotropic`` implies ``microfacet``, which implies ``glossy``.  ``depth_limit`` is off at
``max_depth`` <= 2 and for unbounded depth: every shading point the chain keeps then takes
every VPL (at ``max_depth`` 2 only direct hits are kept, and they take the emission VPLs,
all there are).

Host features (no kernel flag; the host code runs only when they are on, listed in the
sidecar's ``features``):

================  =====================================  ============================================
mask              some material has a cut-out mask       the tracer's re-trace loop (``aic_cl.mask``)
bump              some material has a bump / normal map  perturbed shading normals (``surface_at``)
specular_chain    some material is a delta BSDF          camera rays followed through dielectrics and
                  (dielectric, thindielectric, smooth    mirrors before the VPL gather
                  conductor)                             (``aic_cl.specular``)
================  =====================================  ============================================

Stages follow the same dict: no light tracing at ``max_depth`` 0 or 1 (``vpl_stage``), no
lobes traced, stored or uploaded for a diffuse scene, textures looked up on the host only
for textured materials.  Kernels that do not evaluate VPLs (CDFs, weights, random numbers)
read no scene feature and are built without these flags.

``AIC_FORCE_FEATURES`` (environment, a comma-separated list of kernel features or ``all``)
turns kernel features on although the scene does not call for them: a *general* build, for
tests that it renders a scene as its specialised build does and for benchmarks of what the
specialisation saves.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from . import opencl
from .errors import SettingsError
from .points import Clamp, VPLs
from .scene import Scene

__all__ = ["Features", "scene_features", "KERNEL_FEATURES", "FORCE_ENV"]

#: kernel features a scene may call for (besides the clamp), in flag order
KERNEL_FEATURES = ("glossy", "microfacet", "anisotropic", "omni_vpls", "spot_vpls", "directional_vpls", "depth_limit")
#: material kinds whose evaluation needs the ``microfacet`` feature (glass is a delta lobe only:
#: black in every gather, so ``glossy`` suffices)
MICROFACET_KINDS = ("plastic", "roughplastic", "conductor", "roughconductor")
#: environment variable that forces kernel features on (a general build)
FORCE_ENV = "AIC_FORCE_FEATURES"


def forced_features() -> tuple[str, ...]:
    """Kernel features forced on by ``AIC_FORCE_FEATURES`` (empty when unset)."""
    raw = os.environ.get(FORCE_ENV, "").strip()
    if not raw:
        return ()
    names = [n.strip().lower() for n in raw.split(",") if n.strip()]
    if names == ["all"]:
        return KERNEL_FEATURES
    bad = [n for n in names if n not in KERNEL_FEATURES]
    if bad:
        raise SettingsError(f"{FORCE_ENV}={raw!r}: unknown kernel feature(s) {', '.join(bad)} "
                            f"(known: {', '.join(KERNEL_FEATURES)}, or all)")
    return tuple(n for n in KERNEL_FEATURES if n in names)


@dataclass(frozen=True)
class Features:
    """What a scene makes the renderer simulate; see the module docstring."""

    materials: tuple[str, ...]
    textures: bool
    area_lights: bool
    point_lights: bool
    spot_lights: bool
    directional_lights: bool
    environment: str | None
    glossy: bool
    vpl_stage: bool
    clamp: Clamp
    forced: tuple[str, ...] = ()
    kernel: dict = field(default_factory=dict)
    mask: bool = False
    bump: bool = False
    specular_chain: bool = False

    @property
    def flags(self) -> tuple[str, ...]:
        """``-D`` flags of every kernel build that evaluates VPLs."""
        return opencl.flags_from_features(self.kernel)

    def stats(self, vpls: VPLs | None = None) -> dict:
        """The JSON sidecar's ``features``: the scene's features, the bounces its VPLs have
        and the kernel flags used."""
        return {
            "materials": list(self.materials),
            "textures": self.textures,
            "area_lights": self.area_lights,
            "point_lights": self.point_lights,
            "spot_lights": self.spot_lights,
            "directional_lights": self.directional_lights,
            "environment": self.environment,
            "glossy": self.glossy,
            "bounces": int(vpls.depth.max(initial=0)) if vpls is not None and len(vpls) else 0,
            "vpl_stage": self.vpl_stage,
            "clamp": self.clamp.mode,
            "kernel_flags": list(self.flags),
            "forced": list(self.forced),
            "mask": self.mask,
            "bump": self.bump,
            "specular_chain": self.specular_chain,
            "depth_limit": bool(self.kernel.get("depth_limit")),
            "anisotropic": bool(self.kernel.get("anisotropic")),
        }


def scene_features(scene: Scene, clamp: Clamp, force: tuple[str, ...] | None = None) -> Features:
    """Inspect ``scene`` (materials, textures, light kinds, bounce depth) and the clamp.

    ``force``: kernel features to turn on regardless (None: from ``AIC_FORCE_FEATURES``).
    """
    force = forced_features() if force is None else tuple(force)
    glossy = any(m.glossy for m in scene.materials)
    aniso = any(getattr(m, "alpha_v", None) is not None for m in scene.materials) or "anisotropic" in force
    microfacet = any(m.kind in MICROFACET_KINDS for m in scene.materials) or "microfacet" in force or aniso
    point, spot = bool(scene.point_lights), bool(scene.spot_lights)
    env = scene.environment
    directional = bool(scene.directional_lights) or env is not None
    spot_on = spot or "spot_vpls" in force
    chain = any(m.delta_bsdf is not None for m in scene.materials)
    mask = any(m.mask is not None for m in scene.materials)
    kernel = {**clamp.features, "glossy": glossy or "glossy" in force or microfacet, "microfacet": microfacet,
              "anisotropic": aniso, "omni_vpls": point or spot_on or "omni_vpls" in force,  # spot VPLs are omni VPLs with a falloff
              "spot_vpls": spot_on, "directional_vpls": directional or "directional_vpls" in force,
              "depth_limit": ((chain or mask) and needs_depth_limit(scene.max_depth)) or "depth_limit" in force}
    return Features(
        materials=tuple(sorted({m.kind if m.glossy else "diffuse" for m in scene.materials})),
        textures=any(m.texture is not None for m in scene.materials),
        area_lights=bool(scene.emissive_mask.any()),
        point_lights=point,
        spot_lights=spot,
        directional_lights=bool(scene.directional_lights),
        environment=None if env is None else ("constant" if env.constant else "envmap"),
        glossy=glossy,
        vpl_stage=scene.max_depth < 0 or scene.max_depth >= 2,
        clamp=clamp,
        forced=tuple(force),
        kernel=kernel,
        mask=mask,
        bump=any(m.normals is not None for m in scene.materials),
        specular_chain=chain,
    )


def needs_depth_limit(max_depth: int) -> bool:
    """Whether shading points behind a specular chain need a VPL depth limit at ``max_depth``:
    only a bounded depth of 3 or more keeps points behind the chain that would otherwise take
    VPLs too deep for them (:func:`aic_cl.specular.specular_chain`)."""
    return max_depth >= 3
